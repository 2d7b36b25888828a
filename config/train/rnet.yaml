# The shipped default RNet (Anny): width 512, 3 residual blocks (the paper: 1024, 3-4).
train:
  max_epochs: 4
  half_weights: true
model:
  width: 512
  blocks: 3
