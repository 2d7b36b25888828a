# The training set of the shipped default weights: random_urdfs 000-139, the named pybullet_data objects and
# the boxes (about 150 objects, like GRAB's 51 but more), 10 subjects; test / validation objects split by a
# hash of the id (10 % each) plus the pinned ones. Regenerate with:
#   grip synth config/synth/train.yaml --out results/synth_train
name: train
seed: 0
sequences: 420
subjects: 10
random_objects: 140
test_objects: [mug, bunny, box_medium]
validation_objects: [toy_cylinder]
input_hands: flat
workers: 2
