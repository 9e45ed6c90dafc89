# Backbone comparison on weak cues (docs/backbones.md), row "log-mel": audio-only MM-VAP with
# the default log-mel branch, trained end to end. The three weak_* recipes share everything
# above the front-end (dim 80, 1 + 1 layers, 10 s chunks, batch 4, 200 steps, lr 1e-3) and the
# same augmentation (speaker swap, audio dropout; no channel degradation).
# Corpus: haru-sim corpus synth --out corpora/w_weak --minutes 36 --seed 15 --splits 0.5,0.25,0.25 \
#   --workers 1 --timing mediation_rich --intonation 0.35 --inhalation 0.175 --mouth 0.35 \
#   --gaze 0.35 --nod 0.35
# Train: haru-sim vap train --corpus corpora/w_weak --config assets/mmvap/backbones/weak_logmel_audio.yaml --out runs/w_logmel
variant: audio
model:
  dim: 80
  heads: 4
  conv_layers: 4
  self_layers: 1
  cross_layers: 1
  context_seconds: 5.0
  n_fft: 1024
  n_mels: 64
chunk_seconds: 10.0
batch_size: 4
lr: 0.001
warmup_steps: 20
steps: 200
checkpoint_every: 50
seed: 0
threads: 1
