# Audio-only MM-VAP above the frozen Silero VAD front-end's speech probability alone (50 Hz,
# one value per speaker; the network is trained on real speech and ships in the silero-vad
# package). The same recipe as silero_audio.yaml but for silero_features. Only the projection,
# the transformer and the heads train, from features cached once per corpus: the clean audio
# and 4 degraded renditions per session (haru_sim.vap.augment.degrade_audio). Train with
#   haru-sim vap train --corpus corpora/synth40_a \
#       --config assets/mmvap/recipes/silero_prob_audio.yaml --out runs/silero_prob_audio
# (trainer: cached_features; `python -m haru_sim.vap.backbones.feature_cache` runs the same)
trainer: cached_features
variant: audio
model:
  # Sized for a shared 2-core CPU (about 0.15 CPU-seconds a step): no dropout (attention dropout
  # costs a quarter of a step; the degraded renditions vary the input instead).
  dim: 64
  heads: 4
  self_layers: 1
  cross_layers: 1
  context_seconds: 5.0
  dropout: 0.0
  audio_drop_p: 0.1
  swap_p: 0.5
  backbone:
    audio: silero
    audio_checkpoint: "pkg:silero_vad"
    lora_r: 0
    silero_features: probability
chunk_seconds: 6.0
batch_size: 4
lr: 0.001
warmup_steps: 30
steps: 800
seed: 0
checkpoint_every: 100
threads: 1
channel_augment:
  reverb_p: 0.4
  rt60_s: [0.15, 0.7]
  resample_8k_p: 0.4
  telephone_p: 0.4
  noise_p: 0.7
  snr_db: [5.0, 35.0]
  level_p: 0.8
  level_db: [-20.0, 6.0]
renditions: 4
