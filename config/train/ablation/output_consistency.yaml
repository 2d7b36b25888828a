# Ablation of the shipped CNet (config/train/cnet.yaml) for the paper's Table 2 / Table 4:
# the same data, schedule and seed, with one change: consistency: output.
train:
  max_epochs: 5
  half_weights: true
  loss:
    rotation_anneal_epochs: 4
model:
  encoder_widths: [768, 512]
  latent: 256
  decoder_width: 512
  decoder_blocks: 2
  consistency: output
