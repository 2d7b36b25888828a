# The embedded synthetic demo: 6 short sequences (right, left, both hands, a large object, test objects).
# Regenerate with:  grip synth config/synth/demo.yaml --out results/synth_demo
name: demo
seed: 7
sequences: 6
subjects: 2
objects: [random_001, random_004, duck, box_large, random_009, toy_cylinder]
test_objects: [random_009]
validation_objects: [toy_cylinder]
left_share: 0.4
bimanual_small_share: 0.0
input_hands: flat
workers: 2
motion:
  hold: [0.3, 0.8]
  rest: [0.3, 0.5]
  rest_end: [0.2, 0.4]
