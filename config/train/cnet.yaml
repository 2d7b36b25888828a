# The shipped default CNet (Anny). Narrower than the paper's (2048 -> 1024 encoder, 1024 decoder) so that
# CNet and RNet fit the 30 MB budget as float16; trained on config/synth/train.yaml's training split.
train:
  max_epochs: 6
  half_weights: true
  loss:
    rotation_anneal_epochs: 4
model:
  encoder_widths: [768, 512]
  latent: 256
  decoder_width: 512
  decoder_blocks: 2
