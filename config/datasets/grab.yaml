# GRAB (Taheri et al., ECCV 2020): SMPL-X grasps of 51 objects, 120 fps (ingested at 30 fps).
# Licensed: register at https://grab.is.tue.mpg.de, download, and extract with GRAB's unzip_grab.py so that
#   <root>/grab/s1 .. s10/<object>_<intent>_<n>.npz
#   <root>/tools/object_meshes/contact_meshes/<object>.ply
#   <root>/tools/subject_meshes/{male,female}/<sbj>.ply, <sbj>_betas.npy
# SMPL-X: download the npz models from https://smpl-x.is.tue.mpg.de and put SMPLX_{NEUTRAL,MALE,FEMALE}.npz in
# body_model.smplx_dir (the hand PCA basis and the pelvis come from there).
dataset: grab
source:
  adapter: grab
  root: data/GRAB                   # the folder holding grab/ and tools/
  only: []                          # e.g. [s1/mug_drink_1]
body_model:
  name: smplx
  smplx_dir: data/models/smplx      # SMPLX_NEUTRAL.npz, SMPLX_MALE.npz, SMPLX_FEMALE.npz
  gender: neutral                   # GRAB files name each subject's gender; this is the fallback
input_hands: flat
export:
  format: grab                      # the upgraded .npz next to the source (<name>_grip.npz), never over it
# Not in the workflow schema yet (adapter options, defaults shown):
#   source.flat_hand_mean: false    # GRAB's hand PCA poses are relative to the MANO mean
#   source.betas_dir: null          # subject betas (<sbj>_betas.npy); null: <root>/tools/subject_meshes/<gender>/
seed: 0

transfer:                 # `snakemake transfer`: e.g. [{sequence: <id>, object: <another object id>}]
  pairs: []               # (replaces the demo's pairs from config/config.yaml)
