# Backbone comparison on weak cues (docs/backbones.md), row "Silero": audio-only MM-VAP above the
# frozen Silero VAD's speech probability (the front-end of the shipped live model), from
# features cached once per corpus (trainer: cached_features). Everything above the front-end
# as in weak_logmel_audio.yaml. No degraded renditions (the shipped model has 4).
# Train: haru-sim vap train --corpus corpora/w_weak --config assets/mmvap/backbones/weak_silero_prob_audio.yaml --out runs/w_silero
trainer: cached_features
variant: audio
model:
  dim: 80
  heads: 4
  self_layers: 1
  cross_layers: 1
  context_seconds: 5.0
  backbone:
    audio: silero
    audio_checkpoint: "pkg:silero_vad"
    lora_r: 0
    silero_features: probability
chunk_seconds: 10.0
batch_size: 4
lr: 0.001
warmup_steps: 20
steps: 200
checkpoint_every: 50
seed: 0
threads: 1
renditions: 0
