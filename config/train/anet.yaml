# The default ANet (Anny): the paper's architecture at width 256 (4 encoder and 4 decoder blocks,
# 64-d cumulative codes, the current frame plus 5 noisy future frames), trained on clean arms with
# noise drawn per batch (train.arm_noise, rad: shoulder, elbow). Width 256 (2.7 MB as float16) keeps
# the three shipped networks under the 30 MB budget (CNet 21.6 + RNet 4.1 MB).
train:
  max_epochs: 6
  half_weights: true
  arm_noise: [0.01, 0.03]
model:
  width: 256
  encoder_blocks: 4
  decoder_blocks: 4
  latent: 64
  n_frames: 6
