# More training sequences for the default weights: jobs 420..2199 of the train config (same seed, objects,
# subjects and splits as config/synth/train.yaml, whose run holds jobs 0..419). Regenerate with:
#   grip synth config/synth/train_extra.yaml --out results/synth_extra
# and train on both runs' shards together (put both shard folders in one folder: grip train reads it merged).
name: train_extra
seed: 0
first_sequence: 420
sequences: 2200
subjects: 10
random_objects: 140
test_objects: [mug, bunny, box_medium]
validation_objects: [toy_cylinder]
input_hands: flat
workers: 2
