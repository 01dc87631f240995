# GAIL-GRU (Kuefler et al. 2017): a GRU Gaussian policy over ego features and a 20-beam
# lidar, one vehicle per scene driven while the others replay their recorded futures,
# trained by GAIL with recurrent PPO in place of the paper's TRPO (docs/gail.md).
model:
  n_beams: 20
  max_range: 50.0
  accel_max: 5.0
  steer_max: 0.5
  gru_dim: 64
  hidden_dim: 64
  n_scenes: 16
  agents_per_scene: 1
  n_steps: 64
  ppo_batch_size: 256
  ppo_epochs: 4
  ppo_lr: 0.0003
  disc_lr: 0.0003
  demo_batch_size: 512
  disc_updates: 2
  demo_windows: 500
  val_windows: 128
sample:
  samples: 6
train:
  # Rounds (one PPO rollout and update, then the discriminator's updates), validated
  # every 20; the packaged run's best validation came at round 2,500 of 4,263 (docs/gail.md).
  max_steps: 4000
  val_every_steps: 20
