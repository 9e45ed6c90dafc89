# A tiny MM-VAP recipe for the tests (seconds of CPU, not a useful model).
variant: audio_face
model:
  dim: 16
  heads: 2
  conv_layers: 1
  conv_kernel: 3
  self_layers: 1
  cross_layers: 1
  n_mels: 16
  context_seconds: 1.0
  face_context_seconds: 0.2
  face_size: 16
  face_temporal_layers: 1
chunk_seconds: 4.0
batch_size: 4
lr: 0.003
warmup_steps: 2
steps: 20
checkpoint_every: 5
seed: 0
