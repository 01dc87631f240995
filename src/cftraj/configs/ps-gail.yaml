# PS-GAIL (Bhattacharyya et al. 2018): GAIL-GRU's policy and discriminator with the
# policy's parameters shared by several vehicles of each scene, all driven by it
# (the rest replay); recurrent PPO in place of the paper's TRPO (docs/gail.md).
model:
  n_beams: 20
  max_range: 50.0
  accel_max: 5.0
  steer_max: 0.5
  gru_dim: 64
  hidden_dim: 64
  n_scenes: 8
  agents_per_scene: 4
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
  # every 20; the packaged run's best validation came at round 1,420 of 2,907 (docs/gail.md).
  max_steps: 3000
  val_every_steps: 20
