# S-GAN (Gupta et al. 2018) defaults, after the Social-GAN release's scripts: encoder
# and decoder 32, embeddings 16, noise 8, pool-net bottleneck 32, variety loss best of
# k = 20, two discriminator steps per generator step, Adam at 1e-3 for both.
model:
  embed_dim: 16
  encoder_dim: 32
  decoder_dim: 32
  noise_dim: 8
  pooling: pool-net
  pool_hidden_dim: 512
  bottleneck_dim: 32
  k: 20
  d_steps: 2
  g_steps: 1
  augment_rotation: true  # pool-net reads scene-frame offsets
  # Displacements in each agent's heading frame, decoded as offsets from constant
  # velocity (the original decodes plain displacements: --set model.residual=false).
  frame: heading
  residual: true
sample:
  samples: 20
train:
  lr: 0.001
  batch_size: 64
  # Budget in optimiser steps (two discriminator steps and one generator step per
  # batch), validated every 500: the convergence study's (docs/training.md).
  max_epochs: 100000
  max_steps: 7500
  val_every_steps: 500
  patience: 8
