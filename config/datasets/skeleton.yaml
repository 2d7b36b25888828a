# Skeleton motion capture (joint positions of any joint set, or BVH files) with the object's rigid motion:
# grip fits Anny to the joints (grip/data/adapters/skeleton.py) and upgrades it like any Anny dataset.
#   <root>/<subject>/<take>.npz   joints (T, K, 3), joint_names (K,) and the object fields of the generic format
#   or <root>/<subject>/<take>.bvh + <take>.npz (the object fields only; joints, names and fps from the BVH)
# The joint map names which of your joints is which Anny joint (grip/data/joint_maps/: smpl22, smplh52, mogaze, mixamo,
# or your own YAML file); the fit's error per joint goes into each sequence's provenance.
dataset: skeleton
source:
  adapter: skeleton
  root: data/my_capture
  only: []
  units: m                          # m, cm (BVH files often) or mm: the joints' and the object's units
  up_axis: z                        # z, y or -y: the capture's up axis, rotated to +z
  options:
    joint_map: smplh52              # smpl22, smplh52, mogaze, mixamo, or the path of your own map (YAML)
body_model:
  name: anny
input_hands: flat
export:
  format: hdf5                      # canonical files of the fitted Anny body with the new hands
seed: 0

transfer:                 # `snakemake transfer`: e.g. [{sequence: <id>, object: <another object id>}]
  pairs: []               # (replaces the demo's pairs from config/config.yaml)
