# CF-LSTM (the student) defaults: Adam at 3e-3 as in the method; the teacher is frozen.
model:
  hidden_dim: 128
  decoder_dim: 128
  pooling: social-conv
  matching: gmm
  n_components: 4
  latent_dim: 64
  l1_weight: 0.01
  combine: sum
  kl_iters: 10
  # Heading-aligned frames make the network rotation-invariant (rotation
  # augmentation would change nothing).
  frame: heading
train:
  lr: 0.003
  batch_size: 32
  max_epochs: 20
  patience: 5
