# The default ANet (Anny): the paper's architecture at width 512 (4 encoder and 4 decoder blocks,
# 64-d cumulative codes, the current frame plus 5 noisy future frames), trained on clean arms with
# noise drawn per batch (train.arm_noise, rad: shoulder, elbow).
train:
  max_epochs: 6
  half_weights: true
  arm_noise: [0.01, 0.03]
model:
  width: 512
  encoder_blocks: 4
  decoder_blocks: 4
  latent: 64
  n_frames: 6
