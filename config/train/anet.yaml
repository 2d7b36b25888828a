# The default ANet (Anny): the paper's architecture at width 256 (4 encoder and 4 decoder blocks,
# 64-d cumulative codes, the current frame plus 5 noisy future frames). Width 256 (2.7 MB as float16)
# keeps the three shipped networks under the 30 MB budget (CNet 21.6 + RNet 4.1 MB).
# Unlike the paper, the current frame is noisy too (model.current_frame: noisy): inference then runs
# every window of the input arms independently and averages each frame's estimates, so nothing feeds
# back (the paper's clean current frame made the shipped ANet drift when fed its own output). The
# noise (train.arm_noise, rad: shoulder, elbow) is scaled per window by a factor drawn from
# U(arm_noise_scale), and arm_balance 0.5 weighs each joint's loss by 1 / its noise std, so the
# shoulders' small noise is learnt too. Chosen on the validation split (grip evaluate's arm benchmark).
# 4 epochs over the 302K-frame training set (1.2 M windows; the 60K-frame weights had 12 epochs, 0.72 M).
train:
  max_epochs: 4
  half_weights: true
  arm_noise: [0.01, 0.03]
  arm_noise_scale: [0.0, 3.0]
  arm_balance: 0.5
model:
  width: 256
  encoder_blocks: 4
  decoder_blocks: 4
  latent: 64
  n_frames: 6
  current_frame: noisy
