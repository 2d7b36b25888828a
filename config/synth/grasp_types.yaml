# The demo's objects with grasp types: large objects (and a third of the small ones) carried with both hands,
# half of those between two open palms (flat), the rest wrapped (power); see grip.synth.grasp_types.
# Precision pinches are planned only when a share is given to them: 5 of 96 candidates passed the physics
# gates on six small objects (bench/README.md, "synth: grasp types"). Run with:
#   grip synth config/synth/grasp_types.yaml --out results/synth_grasp_types
name: grasp_types
seed: 7
sequences: 8
subjects: 2
objects: [random_001, random_004, duck, box_large, box_flat, toy_cylinder]
test_objects: []
validation_objects: [toy_cylinder]
left_share: 0.3
bimanual_small_share: 0.3
grasp_types: {power: 1.0, flat: 1.0}
input_hands: flat
workers: 2
motion:
  hold: [0.3, 0.8]
  rest: [0.3, 0.5]
  rest_end: [0.2, 0.4]
