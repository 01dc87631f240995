# V-LSTM defaults: encoder-decoder LSTM on each agent's own history.
model:
  hidden_dim: 128
  decoder_dim: 128
  # Heading-aligned frames make the network rotation-invariant (rotation
  # augmentation would change nothing).
  frame: heading
train:
  lr: 0.001
  batch_size: 32
  max_epochs: 20
  patience: 5
