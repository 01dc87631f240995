# MFP (Tang & Salakhutdinov 2019): an LSTM encoder per agent, dynamic attention over the
# other agents, 3 discrete latent modes, one GRU decoder per mode that attends to the
# others at every future step, trained by EM (docs/baselines.md).
model:
  embed_dim: 32
  encoder_dim: 64
  decoder_dim: 64
  att_dim: 32
  num_modes: 3
  # The decoder reads its own rollout while training too: with teacher forcing (the true
  # positions) its RMSE at 5 s was 0.881x constant velocity's on five unseen seeds,
  # without it 0.836x (docs/baselines.md, "MFP without teacher forcing").
  teacher_forcing: false
  # Heading-aligned frames: the encoder, the attention's relative positions and the
  # decoder are rotation-invariant, so rotation augmentation would change nothing.
  frame: heading
  residual: true
  augment_rotation: false
  # The means trained by their distance to the true future (each mode's weighted by its
  # responsibility), the likelihood training the spreads and the modes' prior: trained
  # by the EM objective alone, the means did not beat constant velocity's (docs/baselines.md).
  ade_weight: 1.0
  nll_trains_means: false
train:
  # Checkpoint and stopping on the validation ADE, as for the LSTM family.
  monitor: ade
  # Without teacher forcing, 1e-3 with the cosine over 9,000 steps: the packaged run's
  # validation ADE fell from 3.26 m at step 500 to 2.44 m at step 6,500, where its
  # 4,800 s budget ended it (docs/baselines.md, "MFP trained longer").  The earlier
  # packaged run (teacher forcing, 3e-4, its cosine over 20,000 steps cut by a 1,500 s
  # budget at step 1,998) was best at its last step, 3.25 m.
  lr: 0.001
  batch_size: 32
  # Budget in steps, validated every 500 (docs/training.md, "Convergence study").
  max_epochs: 100000
  max_steps: 9000
  val_every_steps: 500
  ema_decay: 0.998
  patience: 8
