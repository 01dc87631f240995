# MATF GAN (Zhao et al. 2019): LSTM encoders, the agents' encodings fused on one spatial
# tensor per window by a convolutional encoder-decoder, an LSTM decoder with noise, a
# discriminator with its own fusion; generator loss L2 (of one sample) + adversarial.
# No scene image: the tensor's scene channel is empty, or the lanes on NGSIM's lane grid.
model:
  embed_dim: 16
  encoder_dim: 32
  fusion_dim: 32
  decoder_dim: 64
  noise_dim: 16
  # 32 x 32 cells of the dataset grid's cell size around each window's ego (metric grids).
  tensor_lon: 32
  tensor_lat: 32
  k: 1
  d_steps: 1
  g_steps: 1
  # Heading frames for the encoders and decoder; the tensor is in the ego's heading frame.
  frame: heading
  residual: true
  augment_rotation: false
sample:
  samples: 20
train:
  lr: 0.001
  batch_size: 32
  # Budget in steps, validated every 500 (docs/training.md, "Convergence study").
  max_epochs: 100000
  val_every_steps: 500
  patience: 8
