# S-LSTM (Alahi et al. 2016) defaults: social pooling on the dataset's grid, LSTM
# encoder and decoder of 128 as in the paper.
model:
  embed_dim: 32
  hidden_dim: 128
  decoder_dim: 128
  pooling: social
  augment_rotation: false
  # Heading-aligned frames make the network rotation-invariant (rotation
  # augmentation would change nothing).
  frame: heading
train:
  lr: 0.003
  batch_size: 32
  max_epochs: 20
  patience: 5
