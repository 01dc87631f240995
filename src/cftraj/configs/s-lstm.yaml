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
  # Means trained by the ADE, spreads by the NLL around them (docs/training.md,
  # "Why the means did not learn"): the likelihood alone leaves easy agents' means behind.
  ade_weight: 1.0
  nll_trains_means: false
  # The pooling reads the neighbours' encodings detached, and drops out half of its
  # social tensor in training: with the pooling's gradient reaching the encoder, the
  # encodings collapsed (a tenth of V-LSTM's size, most units constant) and the
  # embedding fitted the training scenes' layouts, losing to constant velocity on the
  # highway (docs/training.md, "S-LSTM on the highway").
  pool_detach: true
  pool_dropout: 0.5
train:
  # The checkpoint kept and the stopping rule follow the validation ADE: past a few
  # thousand steps the validation NLL rises (the spreads fit the training windows)
  # while the means still improve (docs/training.md, "Convergence study").
  monitor: ade
  lr: 0.003
  batch_size: 32
  # Budget in steps, validated every 500: the steps of the convergence study
  # (docs/training.md, "Convergence study"), where the last-third rule found the curve
  # flat; the cosine schedule ends there (the study's run annealed over its first
  # 14,000 steps and held the floor rate after them: train.cosine_steps=14000).
  max_epochs: 100000
  max_steps: 18500
  val_every_steps: 500
  ema_decay: 0.998
  patience: 8
