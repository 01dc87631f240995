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
  # Means trained by the ADE, spreads by the NLL around them (docs/training.md,
  # "Why the means did not learn"): the likelihood alone leaves easy agents' means behind.
  ade_weight: 1.0
  nll_trains_means: false
# What it does at prediction time (cftraj.sampling.SamplingConfig).
sample:
  # The flagship's collision avoidance (docs/collisions.md): at prediction, of 20
  # coherent joint samples of each window (the mean included), keep the likeliest
  # less 2 nats per colliding agent; and 20 samples for best-of-K metrics.  The
  # paper's configuration: --set sample.joint_samples=0 (and model.ade_weight=0
  # model.nll_trains_means=true for its likelihood-only training).
  joint_samples: 20
  joint_collision_weight: 2.0
  joint_spread: 0.25
  samples: 20
train:
  # The checkpoint kept and the stopping rule follow the validation ADE: past a few
  # thousand steps the validation NLL rises (the spreads fit the training windows)
  # while the means still improve (docs/training.md, "Convergence study").
  monitor: ade
  lr: 0.003
  batch_size: 32
  # Budget in steps, validated every 500: the steps of the convergence study
  # (docs/training.md, "Convergence study"), whose 1 % rule stopped the packaged run
  # where its cosine ended; the cosine schedule ends there.
  max_epochs: 100000
  max_steps: 8000
  val_every_steps: 500
  ema_decay: 0.998
  patience: 8
