# Synthetic data: the synth checkpoint (config/synth/demo.yaml), then every stage on what it wrote.
dataset: tiny_synth
source:
  adapter: synth
  config: config/synth/demo.yaml
physics:
  every: 8
  max_frames: 2
preview:
  width: 128
  height: 96
