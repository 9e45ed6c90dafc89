# MM-VAP recipe: voice-activity-only model on the real Switchboard timing (the shipped haru_sim/data/swb train split).
# Trained with: haru-sim vap train --swb --config assets/mmvap/recipes/swb_va.yaml --out runs/swb_va
# Sized for a 2-core CPU: 1000 steps of 8 x 20 s (44 hours of calls, a third of the split).
# (Planned for 1500 steps; stopped at the step-1000 checkpoint and finished with --steps 1000.)
variant: va
model:
  dim: 64
  heads: 4
  conv_layers: 3
  self_layers: 1
  cross_layers: 1
  context_seconds: 5.0
chunk_seconds: 20.0
batch_size: 8
lr: 0.001
warmup_steps: 50
steps: 1000
checkpoint_every: 100
seed: 0
threads: 1
