# C-VGMM + VIM (Deo, Rangesh & Trivedi 2018): one mixture of full-covariance Gaussians
# over whole tracks per maneuver class (CS-LSTM's 3 lateral x 2 longitudinal), conditioned
# on the history, and the interaction model re-weighting the maneuvers by the closest
# approach of the agents' predicted tracks (docs/baselines.md).
model:
  # Fitted by EM on every complete track of the training windows before the first step
  # (the paper fits by variational Bayes, also on all tracks at once); the steps below
  # then only validate.  16 Gaussians per class, every observed step of the history and
  # reg_covar 1e-4 were chosen on the validation windows of seeds 21, 25 and 26
  # (docs/baselines.md, "C-VGMM fitted by EM").
  fit: em
  components: 16
  hist_points: 14
  reg_covar: 0.0001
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
  # Checkpoint on the validation ADE of the mixture's mean.  With fit: em the mixtures
  # are fitted before the first step and the steps leave them as they are, so one step
  # and one validation make the run.
  monitor: ade
  batch_size: 64
  max_epochs: 100000
  max_steps: 1
  val_every_steps: 1
