# The embedded demo: runs on a fresh machine with no licensed data.
dataset: demo
body_model:
  name: anny
  smplx_dir: null
  gender: neutral
meshes:
  scale: 1.0
  face_budget: 20000
sensors:
  hand_input: mean   # stage-1 hands for the sensors: flat, mean or sequence
  n_future: 10
seed: 0
