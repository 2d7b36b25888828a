# Variety on the demo's objects and a mug: grasp types (power, flat, touch, push), fingers that adjust
# while held (lift, tap, loosen) and use motions (pour, inspect, turn, pass, place, regrasp), each a share of the
# plan; the card counts each kind and shows a contact sheet of each (examples/). Run with:
#   grip synth config/synth/variety.yaml --out results/synth_variety
name: variety
seed: 7
sequences: 16
subjects: 2
objects: [random_001, random_004, duck, box_large, box_flat, toy_cylinder, mug]
test_objects: []
validation_objects: [toy_cylinder]
left_share: 0.3
bimanual_small_share: 0.3
grasp_types: {power: 1.0, flat: 1.0, touch: 0.3, push: 0.3}
finger_adjustments: {lift: 0.2, tap: 0.15, loosen: 0.15}
use_motions: {pour: 0.15, inspect: 0.15, turn: 0.15, pass: 0.1, place: 0.1, regrasp: 0.1}
input_hands: flat
workers: 2
motion:
  hold: [0.6, 1.2]
  rest: [0.3, 0.5]
  rest_end: [0.2, 0.4]
