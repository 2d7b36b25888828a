# The embedded demo: runs on a fresh machine with no licensed data.
dataset: demo
body_model:
  name: anny
  smplx_dir: null
  gender: neutral
seed: 0
