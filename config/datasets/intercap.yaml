# InterCap (Huang et al., GCPR 2022): markerless SMPL-X + object capture, 10 subjects x 10 objects, 30 fps.
# Licensed: register at https://intercap.is.tue.mpg.de and download so that
#   <root>/Res/<subject>/<object 01-10>/Seg_<k>/res_1.pkl (body), res_2.pkl (object)
#   <root>/objs/<object 01-10>.ply
# SMPL-X: the npz models from https://smpl-x.is.tue.mpg.de in body_model.smplx_dir (12-component hand PCA basis).
dataset: intercap
source:
  adapter: intercap
  root: data/InterCap               # the folder holding Res/ and objs/
  only: []                          # e.g. [01/01/Seg_0]
body_model:
  name: smplx
  smplx_dir: data/models/smplx
  gender: neutral                   # per-subject genders are built in; subject 09 falls back to this
input_hands: flat
arms:
  denoise: true                     # InterCap's arms are noisy: run ANet on them first
export:
  format: intercap                  # res_1.pkl / res_2.pkl in a segment folder of its own (e.g. Res_grip/...)
# Not in the workflow schema yet (adapter options, defaults shown):
#   source.up_axis: "-y"            # InterCap's world up axis, rotated to +z
#   source.mesh_dir: null           # null: <root>/objs
#   source.flat_hand_mean: false
seed: 0

transfer:                 # `snakemake transfer`: e.g. [{sequence: <id>, object: <another object id>}]
  pairs: []               # (replaces the demo's pairs from config/config.yaml)
