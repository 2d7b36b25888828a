# The embedded demo: a shipped dataset in the generic input format (data/demo/: six synthetic sequences,
# Anny + pybullet_data objects, flat input hands, ground-truth hands for the metrics), upgraded end to end
# with the shipped default weights. Runs on a fresh machine with no licensed data and no generation step.
dataset: demo
source:
  adapter: generic                  # synth | canonical | generic | grab | intercap | mogaze | behave
  config: null                      # synth only: what to generate (config/datasets/synth.yaml)
  root: data/demo                   # the dataset's folder (all adapters but synth)
  only: []                          # restrict to these sequence ids
body_model:
  name: anny
  smplx_dir: null
  gender: neutral
input_hands: flat                   # fingers the upgrade starts from: flat, mean, keep
arms:
  denoise: false                    # run ANet on noisy arms first (clean mocap: leave off; see the model card)
meshes:
  scale: 1.0
  face_budget: 20000
  objects: {}                       # per-object overrides, e.g. {duck: {scale: 0.5}}
sensors:
  hand_input: mean                  # stage-1 hands for the sensors: flat, mean or sequence
  n_future: 10
weights:
  cnet: null                        # null: the shipped default weights (grip/models/weights/)
  rnet: null
  anet: null
physics:
  every: 3                          # check every 3rd contact frame ...
  max_frames: 24                    # ... and at most this many per sequence
preview:
  width: 480
  height: 360
export:
  format: hdf5                      # hdf5 (canonical) | grab | intercap | generic
transfer:                           # `snakemake transfer`: a sequence's motion with another object
  pairs:
    - {sequence: duck_s01_00002, object: random_001}
    - {sequence: random_009_s00_00004, object: toy_cylinder}
seed: 0
train:                              # `snakemake train`: the networks trained on this dataset's train split
  cnet: config/train/cnet.yaml      # training configs (grip train --config)
  rnet: config/train/rnet.yaml
  anet: config/train/anet.yaml
  epochs: null                      # cap every network's epochs (null: each config's)
  device: cpu                       # cpu | cuda | cuda:N
  split_file: null                  # null: each sequence's split (synth, adapters); else split -> ids
  variants: {}                      # CNet ablations, e.g. {no_ltc: config/train/ablation/no_ltc.yaml}
evaluate:                           # `snakemake evaluate`: the paper's tables on the test split
  weights: configured               # configured (the weights above) | trained (the train target's)
  split: test
  perturbation: true
  optimisation: true                # the TOCH-like test-time fitting baseline (slow)
