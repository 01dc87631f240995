# CS-LSTM (Deo & Trivedi 2018) defaults at the reference implementation's size:
# encoder 64, decoder 128, embeddings 32, social convs 64 and 16.  Maneuvers are off
# (they need NGSIM's labels to mean anything); --set model.use_maneuvers=true
# turns them on.
model:
  embed_dim: 32
  hidden_dim: 64
  dyn_dim: 32
  decoder_dim: 128
  pooling: social-conv
  use_maneuvers: false
  train_rows: all
  augment_rotation: false
  # Heading-aligned frames make the network rotation-invariant (rotation
  # augmentation would change nothing).
  frame: heading
train:
  lr: 0.003
  batch_size: 32
  max_epochs: 20
  patience: 5
