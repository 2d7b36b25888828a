# Any dataset converted to grip's generic format (docs/generic_format.md): one .npz or .h5 per sequence with the
# body (Anny or SMPL-X parameters), the object's rigid motion and the path of its mesh; any frame rate.
#   <root>/<subject>/<sequence>.npz  (ids: <subject>/<sequence>)
#   meshes wherever each file's object_mesh points (relative to the file's folder, or absolute)
dataset: generic
source:
  adapter: generic
  root: data/my_dataset
  only: []
body_model:
  name: anny                        # anny (no licensed files) or smplx (then set smplx_dir)
  smplx_dir: null                   # SMPL-X files only: the folder with SMPLX_{NEUTRAL,MALE,FEMALE}.npz
  gender: neutral
input_hands: flat
export:
  format: generic                   # the upgraded .npz in the same format, next to the source
seed: 0

transfer:                 # `snakemake transfer`: e.g. [{sequence: <id>, object: <another object id>}]
  pairs: []               # (replaces the demo's pairs from config/config.yaml)
