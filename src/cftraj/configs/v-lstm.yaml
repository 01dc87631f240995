# V-LSTM defaults: encoder-decoder LSTM on each agent's own history.
model:
  hidden_dim: 128
  decoder_dim: 128
  # Heading-aligned frames make the network rotation-invariant (rotation
  # augmentation would change nothing).
  frame: heading
  # Means trained by the ADE, spreads by the NLL around them (docs/training.md,
  # "Why the means did not learn"): the likelihood alone leaves easy agents' means behind.
  ade_weight: 1.0
  nll_trains_means: false
train:
  # The checkpoint kept and the stopping rule follow the validation ADE: past a few
  # thousand steps the validation NLL rises (the spreads fit the training windows)
  # while the means still improve (docs/training.md, "Convergence study").
  monitor: ade
  lr: 0.001
  batch_size: 32
  # Budget in steps, validated every 500: the steps of the convergence study
  # (docs/training.md, "Convergence study"), where the last-third rule found the curve
  # flat; the cosine schedule ends there (the study's run annealed over its first
  # 20,000 steps and held the floor rate after them: train.cosine_steps=20000).
  max_epochs: 100000
  max_steps: 29000
  val_every_steps: 500
  ema_decay: 0.998
  patience: 8
