# C-VGMM + VIM (Deo, Rangesh & Trivedi 2018): one mixture of full-covariance Gaussians
# over whole tracks per maneuver class (CS-LSTM's 3 lateral x 2 longitudinal), conditioned
# on the history, and the interaction model re-weighting the maneuvers by the closest
# approach of the agents' predicted tracks (docs/baselines.md).
model:
  components: 4
  hist_points: 4
  reg_covar: 0.001
  maneuver_labels: auto
  use_vim: true
  vim_scale: 2.0
  vim_iterations: 5
  vim_stride: 5
  frame: heading
  residual: true
  augment_rotation: false
sample:
  samples: 20
train:
  # Checkpoint and stopping on the validation ADE of the mixture's mean. At 3e-3 it
  # was best at step 500 and worse after; at 1e-3 it fell to step 1,239 and flattened
  # there by the study's rule (docs/baselines.md).
  monitor: ade
  lr: 0.001
  batch_size: 64
  # Budget in steps, validated every 500 (docs/training.md, "Convergence study").
  max_epochs: 100000
  max_steps: 1250
  val_every_steps: 500
  patience: 8
