# The train and evaluate targets on the demo data: one epoch per network, one CNet ablation, no optimisation
# baseline, the SMPL-X folder option passed to every command that loads a body.
dataset: tiny_train
source:
  adapter: generic
  root: data/demo
body_model:
  smplx_dir: /models/smplx
arms:
  denoise: true
train:
  epochs: 1
  variants: {no_ltc: config/train/ablation/no_ltc.yaml}
evaluate:
  optimisation: false
transfer:
  pairs:
    - {sequence: duck_s01_00002, object: random_001}
