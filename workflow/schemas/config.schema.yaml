$schema: "https://json-schema.org/draft/2020-12/schema"
description: grip workflow configuration
type: object
properties:
  dataset:
    type: string
    pattern: "^[A-Za-z0-9][A-Za-z0-9_.-]*$"
    description: dataset name; results go to results/<dataset>/
  source:
    type: object
    properties:
      adapter:
        type: string
        enum: [synth, canonical, generic, grab, intercap, mogaze, behave, skeleton]
        default: synth
        description: how the dataset is read (synth generates it; canonical is a folder of canonical .h5 files)
      config:
        type: [string, "null"]
        default: null
        description: "synth only: what to generate, a synth config YAML (config/datasets/synth.yaml)"
      root:
        type: [string, "null"]
        default: null
        description: the dataset's folder (every adapter but synth); relative paths also from the workflow's folder
      only:
        type: array
        items: {type: string}
        default: []
        description: restrict the dataset to these sequence ids
      options:
        type: object
        description: adapter options (mogaze mesh_dir, objects, scene_file; behave smplh_dir, smplh_as_smplx, objects_dir; ...)
        default: {}
      units:
        type: string
        enum: [m, cm, mm]
        default: m
        description: units of the dataset's translations and object meshes, converted to metres (every sequence is checked and a likely mismatch warned about with this fix)
      up_axis:
        type: string
        enum: [z, y, -y]
        default: z
        description: the up axis of the dataset's world, rotated to +z (a y-up SMPL-X body needs body_model.smplx_dir)
      mesh_root:
        type: array
        items: {type: string}
        default: []
        description: folders outside root where object meshes that data files name may be (a mesh path elsewhere is refused)
    additionalProperties: false
    default: {}
    description: the dataset to upgrade
  body_model:
    type: object
    properties:
      name:
        type: string
        enum: [anny, smplx]
        default: anny
        description: the body model of the dataset's sequences (anny, or smplx with the user's model files)
      smplx_dir:
        type: [string, "null"]
        default: null
        description: folder with the user's SMPLX_{NEUTRAL,MALE,FEMALE}.npz (smplx only)
      gender:
        type: string
        enum: [neutral, male, female]
        default: neutral
        description: body-model gender (smplx)
      retarget:
        type: string
        enum: [auto, "off"]
        default: auto
        description: >-
          auto: when the weights are for another body model than the dataset's (the shipped Anny weights on an
          SMPL-X dataset), fit Anny to each sequence (retarget_body) and map the generated fingers back
          (retarget_hands); off: never (the weights must then be for the dataset's body model)
    additionalProperties: false
    default: {}
  input_hands:
    type: string
    enum: [flat, mean, keep]
    default: flat
    description: "fingers the upgrade starts from: flat, the body model's mean hand, or keep the file's own"
  arms:
    type: object
    properties:
      denoise:
        type: boolean
        default: false
        description: "run ANet on noisy arms first (clean mocap: leave off; see the model card)"
    additionalProperties: false
    default: {}
  meshes:
    type: object
    properties:
      scale:
        type: number
        exclusiveMinimum: 0
        default: 1.0
        description: scale of every object mesh (after unit conversion)
      face_budget:
        type: integer
        minimum: 100
        default: 20000
        description: decimate each cleaned mesh to at most this many faces
      allow_open:
        type: boolean
        default: false
        description: >-
          let a mesh that stays open (not watertight) after repair pass, marked open in its cleaning report
          (grip clean-mesh --allow-open); false: such a mesh fails its clean_mesh job
      max_faces:
        type: integer
        minimum: 4
        default: 1000000
        description: >-
          refuse a raw mesh with more faces than this before loading it (1 M faces take about 1.2 GB and two
          minutes to clean; raise the clean_mesh job's mem_mb with it)
      max_bytes:
        type: integer
        minimum: 1
        default: 200000000
        description: refuse a raw mesh file larger than this many bytes before reading it
      objects:
        type: object
        description: "per-object overrides of scale, face_budget and allow_open, e.g. {duck: {scale: 0.5}}"
        additionalProperties:
          type: object
          properties:
            scale: {type: number, exclusiveMinimum: 0}
            face_budget: {type: integer, minimum: 100}
            allow_open: {type: boolean}
          additionalProperties: false
        default: {}
    additionalProperties: false
    default: {}
  sensors:
    type: object
    properties:
      hand_input:
        type: string
        enum: [flat, mean, sequence]
        default: mean
        description: "stage-1 hands for the sensors: flat, the model's mean hand, or the sequence's own"
      n_future:
        type: integer
        minimum: 0
        default: 10
        description: future frames of the future cues
    additionalProperties: false
    default: {}
  weights:
    type: object
    description: "the networks' weights files; null: the shipped default weights (grip/models/weights/)"
    properties:
      cnet: {type: [string, "null"], default: null}
      rnet: {type: [string, "null"], default: null}
      anet: {type: [string, "null"], default: null}
    additionalProperties: false
    default: {}
  mirror:
    type: string
    enum: [none, left, average]
    default: none
    description: >-
      CNet and RNet on the mirror-image scene too (grip.sensors.mirror): left: the left hand is the networks' right
      hand there, mirrored back; average: both hands the mean of both passes; none: one pass
  projection:
    type: object
    description: >-
      after RNet, the fingers smoothed in time and moved just enough to leave the object (grip.inference.projection;
      its settings are recorded in every upgraded file)
    properties:
      enabled: {type: boolean, default: true, description: "false: the networks' hands as they are"}
      smooth_sigma: {type: number, minimum: 0, default: 3.0, description: "frames: the fingers' Gaussian smoothing (0: none)"}
      margin_mm: {type: number, minimum: 0, default: 0.5, description: finger depth inside the object left alone}
    additionalProperties: false
    default: {}
  physics:
    type: object
    description: >-
      the physics checks (pybullet) at carried frames (a hand touches the object, which is off its support) and at
      supported frames (touched while it rests; checked with the support present)
    properties:
      every: {type: integer, minimum: 1, default: 3, description: check every N-th carried or supported frame ...}
      max_frames: {type: integer, minimum: 1, default: 24, description: ... at most this many carried frames}
      max_supported: {type: integer, minimum: 0, default: 8, description: ... and this many supported frames}
      input_max_frames:
        type: [integer, "null"]
        minimum: 0
        default: null
        description: the input hands (the reference beside the upgraded ones) on at most this many of those carried frames, evenly spaced (null - all of them)
      input_max_supported:
        type: [integer, "null"]
        minimum: 0
        default: null
        description: ... and on at most this many of the supported ones (null - all)
      protocol:
        type: string
        enum: [grip, grasptta]
        default: grip
        description: "grip: soft pads, 0.2 kg, friction 1 (calibrated on ground truth); grasptta: rigid, 1 kg, friction 3"
    additionalProperties: false
    default: {}
  preview:
    type: object
    description: >-
      which sequences get rendered previews, and their size (pixels): the video frame holds the input and the
      upgraded close-ups side by side (each width / 2 x height); contact-sheet cells are half a close-up each way
    properties:
      width: {type: integer, minimum: 64, default: 1920}
      height: {type: integer, minimum: 64, default: 720}
      sample:
        oneOf:
          - {type: integer, minimum: 0}
          - {const: all}
        default: 2
        description: >-
          previews for this many sequences per object (the first in table order), or `all`; the report links
          the previews that exist
      sequences:
        type: array
        items: {type: string}
        default: []
        description: sequence ids previewed as well as the sample (e.g. the ones a first report named worst)
    additionalProperties: false
    default: {}
  export:
    type: object
    properties:
      format:
        type: string
        enum: [hdf5, grab, intercap, generic]
        default: hdf5
        description: "hdf5 (canonical), or the source format: grab, intercap, generic (next to the raw data)"
    additionalProperties: false
    default: {}
  train:
    type: object
    description: the `train` target (snakemake train)
    properties:
      cnet: {type: string, default: config/train/cnet.yaml, description: CNet training config (grip train --config)}
      rnet: {type: string, default: config/train/rnet.yaml}
      anet: {type: string, default: config/train/anet.yaml}
      epochs:
        type: [integer, "null"]
        minimum: 1
        default: null
        description: at most this many epochs for every network (null = each training config's)
      device: {type: string, pattern: "^(cpu|cuda(:[0-9]+)?)$", default: cpu, description: "cpu | cuda | cuda:N"}
      split_file:
        type: [string, "null"]
        default: null
        description: JSON/YAML split -> sequence ids (train, val, test); null = each sequence's own split
      variants:
        type: object
        description: CNet ablations, name -> training config; trained by `train`, rows of `evaluate`
        propertyNames: {pattern: "^[A-Za-z0-9][A-Za-z0-9_.-]*$"}
        additionalProperties: {type: string}
        default: {}
    additionalProperties: false
    default: {}
  evaluate:
    type: object
    description: the `evaluate` target (snakemake evaluate)
    properties:
      weights:
        type: string
        enum: [configured, trained]
        default: configured
        description: configured = weights (shipped by default); trained = the `train` target's networks
      split: {type: string, default: test, description: the split evaluated}
      perturbation: {type: boolean, default: true, description: the perturbation benchmark}
      optimisation:
        type: boolean
        default: true
        description: the optimisation baseline (TOCH-like test-time fitting, about 50 ms a frame)
    additionalProperties: false
    default: {}
  transfer:
    type: object
    description: the `transfer` target (snakemake transfer)
    properties:
      pairs:
        type: array
        description: sequence id -> another object id of this dataset
        items:
          type: object
          properties:
            sequence: {type: string, pattern: "^[A-Za-z0-9][A-Za-z0-9_.+-]*(/[A-Za-z0-9][A-Za-z0-9_.+-]*)*$"}
            object: {type: string, pattern: "^[A-Za-z0-9][A-Za-z0-9_.+-]*$"}
          required: [sequence, object]
          additionalProperties: false
        default: []
    additionalProperties: false
    default: {}
  seed:
    type: integer
    default: 0
    description: the seed of training and evaluation
  chunk:
    type: integer
    minimum: 1
    default: 32
    description: >-
      sequences per job of each per-sequence stage (one process runs a chunk: imports, body model, networks and
      the object's structures load once); a chunk holds one object's sequences, about this many
      (grip.workflow.chunks); one failed sequence fails alone
required: [dataset]
additionalProperties: false
