# The tiny test configuration (the workflow catalog's .test/config): two demo sequences of two objects, small
# previews, few physics frames. tests/workflow/test_workflow.py runs it for real on its own tiny canonical
# dataset (source and weights replaced); tests/workflow/test_configs.py dry-runs every .test config.
dataset: tiny
source:
  adapter: generic
  root: data/demo
  only: [duck_s01_00002, random_001_s00_00001]
physics:
  every: 8
  max_frames: 2
preview:
  width: 128
  height: 96
transfer:
  pairs:
    - {sequence: duck_s01_00002, object: random_001}
