# The synthetic engine as a dataset: `grip synth` generates it (a Snakemake checkpoint: what runs downstream
# is what the engine actually wrote), then the same upgrade as any dataset. The demo's own sequences were made
# this way (config/synth/demo.yaml; scripts/make_demo_dataset.py turned them into data/demo/). For training
# sets, point source.config at config/synth/train.yaml.
dataset: synth_demo
source:
  adapter: synth
  config: config/synth/demo.yaml    # what to generate (grip synth's YAML)
  root: null
  only: []
input_hands: flat
seed: 0
transfer:
  pairs: []
