# The embedded demo: a shipped dataset in the generic input format (data/demo/: six synthetic sequences,
# Anny + pybullet_data objects, flat input hands, ground-truth hands for the metrics), upgraded end to end
# with the shipped default weights. Runs on a fresh machine with no licensed data and no generation step.
# Every option, its default and meaning: workflow/schemas/config.schema.yaml (summary: config/README.md).
dataset: demo
source:
  adapter: generic
  config: null
  root: data/demo
  only: []
  units: m
  up_axis: z
  mesh_root: []
body_model:
  name: anny
  smplx_dir: null
  gender: neutral
input_hands: flat
arms:
  denoise: false
meshes:
  scale: 1.0
  face_budget: 20000
  allow_open: false
  max_faces: 1000000  # raw meshes over this are refused before loading
  max_bytes: 200000000
  objects: {}
sensors:
  hand_input: mean
  n_future: 10
weights:
  cnet: null
  rnet: null
  anet: null
mirror: none  # CNet and RNet: left = the left hand from the mirror-image pass (the networks' right hand)
projection:  # after RNet: fingers smoothed in time, then moved out of the object
  enabled: true
  smooth_sigma: 3.0  # frames
  margin_mm: 0.5
physics:
  every: 3
  max_frames: 24
  max_supported: 8
  input_max_frames: null  # the input hands (the reference beside): on the same frames (or at most this many)
  input_max_supported: null
  protocol: grip
preview:
  width: 1920  # the video frame: input | upgraded close-ups side by side, 960 x 720 each
  height: 720
  sample: 2  # previews for 2 sequences per object (or: all)
  sequences: []  # and for these
export:
  format: hdf5
transfer:
  pairs:
    - {sequence: duck_s01_00002, object: random_001}
    - {sequence: random_009_s00_00004, object: toy_cylinder}
seed: 0
chunk: 32  # sequences per job of each per-sequence stage
train:
  cnet: config/train/cnet.yaml
  rnet: config/train/rnet.yaml
  anet: config/train/anet.yaml
  epochs: null
  device: cpu
  split_file: null
  variants: {}
evaluate:
  weights: configured
  split: test
  perturbation: true
  optimisation: true
