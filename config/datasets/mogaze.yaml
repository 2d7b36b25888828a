# MoGaze (Kratzer et al., RA-L 2020): full-body pick-and-place capture with eye gaze, 120 Hz (30 fps after
# ingestion). A 20-joint URDF skeleton without fingers: ingestion fits the body model (Anny) to its joints and
# reports the fit error per joint (mm) in each sequence's provenance.
# Download (https://humans-to-robots-motion.github.io/mogaze/) so that
#   <root>/p<n>_<k>_human_data.hdf5, <root>/p<n>_<k>_object_data.hdf5, <root>/scene.xml
# The object meshes are NOT in the download: put <object>.ply (or .obj / .stl / .off) for every object to
# upgrade, e.g. cup_red.ply, plate_blue.ply, jug.ply, bowl.ply, into the mesh folder (default <root>/meshes).
# No licensed body model is needed: Anny ships with grip.
dataset: mogaze
source:
  adapter: mogaze
  root: data/mogaze                 # the folder holding the p*_*_*.hdf5 files
  only: []                          # e.g. [p1_1/cup_red]
body_model:
  name: anny                        # the fitted model (only Anny has a MoGaze joint map)
  smplx_dir: null
  gender: neutral
input_hands: flat
export:
  format: hdf5                      # MoGaze has no hand format of its own: canonical (or generic) files
# Not in the workflow schema yet (adapter options, defaults shown):
#   source.mesh_dir: null           # null: <root>/meshes
#   source.objects: [cup_red, cup_green, cup_blue, cup_pink, plate_red, plate_green, plate_blue, plate_pink,
#                    jug, bowl]     # the rigid bodies to pair with each recording (one sequence each)
#   source.scene_file: null         # humoro's scene.xml (names the bodies); null: <root>/scene.xml
#   source.fit: {iterations: 30, smooth_weight: 1.0e-5, prior_weight: 1.0e-6, shape_frames: 16}
seed: 0

transfer:                 # `snakemake transfer`: e.g. [{sequence: <id>, object: <another object id>}]
  pairs: []               # (replaces the demo's pairs from config/config.yaml)
