# Conditional VAE defaults: CF-LSTM's encoder-pooling-decoder (hidden 128, social-conv)
# with a 16-d latent, a learned prior p(z | history) and beta = 1.
model:
  hidden_dim: 128
  decoder_dim: 128
  pooling: social-conv
  z_dim: 16
  prior: learned
  beta: 1.0
  recon: nll
  eval_samples: 20
  augment_rotation: false
  # Heading-aligned frames make the network rotation-invariant (rotation
  # augmentation would change nothing).
  frame: heading
train:
  lr: 0.003
  batch_size: 32
  max_epochs: 20
  patience: 5
