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
  augment_rotation: false
  # Heading-aligned frames make the network rotation-invariant (rotation
  # augmentation would change nothing).
  frame: heading
  # Means trained by the ADE, spreads by the NLL around them (docs/training.md,
  # "Why the means did not learn"): the likelihood alone leaves easy agents' means behind.
  ade_weight: 1.0
  nll_trains_means: false
  # The prediction evaluated, the decode of the prior mean, trained by its own ADE: the
  # decoder otherwise only ever sees posterior latents (docs/baselines.md, "VAE").
  prior_ade_weight: 1.0
sample:
  samples: 20
train:
  lr: 0.003
  batch_size: 32
  # Budget in steps, validated every 500: the steps of the convergence study
  # (docs/training.md, "Convergence study"), where the last-third rule found the curve
  # flat; the cosine schedule ends there (the study's run annealed over its first
  # 6,000 steps and held the floor rate after them: train.cosine_steps=6000).
  max_epochs: 100000
  max_steps: 13000
  val_every_steps: 500
  ema_decay: 0.998
  patience: 8
