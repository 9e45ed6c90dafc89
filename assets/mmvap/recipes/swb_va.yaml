# MM-VAP recipe: voice-activity-only model on the real Switchboard timing (../shared/swb train split).
# Trained with: haru-sim vap train --swb --config assets/mmvap/recipes/swb_va.yaml --out runs/swb_va
variant: va
chunk_seconds: 20.0
batch_size: 16
lr: 0.0005
warmup_steps: 50
steps: 2000
checkpoint_every: 100
seed: 0
threads: 1
