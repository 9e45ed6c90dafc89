# MM-VAP recipe: variant "va" on the synthetic corpus (corpora/synth60: 60 min, seed 0, --faces).
# Trained with: haru-sim vap train --corpus corpora/synth60 --config assets/mmvap/recipes/synth_va.yaml --out runs/synth_va
# Sized for a 2-core CPU: about 0.5 M parameters, trained for minutes, not hours.
variant: va
model:
  dim: 80
  heads: 4
  conv_layers: 4
  self_layers: 1
  cross_layers: 1
  context_seconds: 5.0
  # 1024-point FFT and 64 mel bins: finer low-frequency resolution for turn-final intonation.
  n_fft: 1024
  n_mels: 64
chunk_seconds: 10.0
batch_size: 4
lr: 0.001
warmup_steps: 50
steps: 600
checkpoint_every: 100
seed: 0
threads: 1
