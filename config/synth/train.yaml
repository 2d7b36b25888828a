# The training set of the shipped default weights: the whole pybullet_data catalogue (random_urdfs 000-999,
# the named objects and boxes), test / validation objects split by a hash of the id (10 % each) plus the
# pinned ones. Regenerate with:  grip synth config/synth/train.yaml --out results/synth_train
name: train
seed: 0
sequences: 1400
subjects: 10
test_objects: [mug, bunny, box_medium]
validation_objects: [toy_cylinder]
input_hands: flat
workers: 2
