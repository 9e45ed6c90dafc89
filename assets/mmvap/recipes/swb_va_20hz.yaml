# MM-VAP recipe: voice-activity-only model at 20 Hz on the real Switchboard timing (the shipped
# haru_sim/data/swb train split, 1,283 calls, about 106 hours): the VA-only twin of
# swb_words_va.yaml. It did NOT beat the shipped swb_va model (swb_va.yaml) on val, so its
# weights are not shipped; its learning curve and table are in assets/mmvap/swb_va/README.md.
# Trained with: haru-sim vap train --swb --config assets/mmvap/recipes/swb_va_20hz.yaml --out runs/swb_va_20hz
# Sized for ONE CPU thread (about 0.4 CPU-seconds a step, 8 CPU-minutes in all): two channels of
# voice activity at 20 Hz (the VAP projection bins of 0.2-0.8 s are 4-16 frames), 5 s attention
# context, 16 x 10 s chunks per step, 1200 steps (53 hours of calls, half an epoch: set by the
# wall clock of a shared machine; the learning curve is in the README). No dropout and no
# augmentation: the model is far smaller than the data (underfitting, not overfitting, is the
# risk), and the speaker swap is a no-op for a speaker-symmetric model on voice activity alone.
# Snapshots every 250 steps give the learning curve (assets/mmvap/swb_va/README.md).
# (The measured run was started with steps: 2000 and resumed with 1200 at step 300.)
variant: va
model:
  frame_hz: 20
  dim: 64
  heads: 4
  conv_layers: 3
  self_layers: 1
  cross_layers: 1
  context_seconds: 5.0
  dropout: 0.0
chunk_seconds: 10.0
batch_size: 16
lr: 0.001
warmup_steps: 100
steps: 1200
augment: false
checkpoint_every: 50
snapshot_every: 250
seed: 0
threads: 1
