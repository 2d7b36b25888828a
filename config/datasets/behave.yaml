# BEHAVE (Bhatnagar et al., CVPR 2022): SMPL-H bodies and one object per sequence, 30 fps, in camera 1's frame
# (y down, z forward; ingestion rotates it to z-up).
# Download (https://virtualhumans.mpi-inf.mpg.de/behave/) the 30 fps parameters (behave-30fps-params-v1.tar)
# and objects.zip so that
#   <root>/sequences/<Date>_<Sub>_<object>_<action>/smpl_fit_all.npz, object_fit_all.npz
#   <root>/objects/<object>/<object>_f1000.ply     (the registration templates)
# The bodies are SMPL-H: download the "Extended SMPL+H model" (npz, <gender>/model.npz) from
# https://mano.is.tue.mpg.de into body_model.smplh_dir. grip has no SMPL-H backend yet: to ingest now, opt in to
# the SMPL-X approximation (source.smplh_as_smplx below; SMPL-H joints 0-21 and hands copied onto SMPL-X, betas
# dropped), which needs the SMPL-X npz models (https://smpl-x.is.tue.mpg.de) in body_model.smplx_dir.
dataset: behave
source:
  adapter: behave
  root: data/behave                 # the folder holding sequences/ and objects/
  only: []                          # e.g. [Date01_Sub01_boxsmall_hand]
body_model:
  name: smplx                       # the approximation's backend
  smplx_dir: data/models/smplx
  gender: neutral                   # BEHAVE files name the subject's gender; this is the fallback
input_hands: flat
export:
  format: hdf5                      # no BEHAVE writer: canonical (or generic) files
# Not in the workflow schema yet (adapter options, defaults shown):
#   body_model.smplh_dir: null      # the Extended SMPL+H model folder (or GRIP_SMPLH_DIR)
#   source.smplh_as_smplx: false    # true: read the SMPL-H bodies with SMPL-X (an approximation, see above)
#   source.objects_dir: null        # null: <root>/objects
seed: 0

transfer:                 # `snakemake transfer`: e.g. [{sequence: <id>, object: <another object id>}]
  pairs: []               # (replaces the demo's pairs from config/config.yaml)
