# MM-VAP recipe: words + voice activity on the real Switchboard timing (the shipped
# haru_sim/data/swb train split). Identical to swb_va_20hz.yaml except for the lexical branch.
# Trained with: haru-sim vap train --swb --config assets/mmvap/recipes/swb_words_va.yaml --out runs/swb_words_va
# Each word (ms98 alignment) enters when it ends plus a 0.3 s recognition delay (a streaming
# recogniser's latency), so the model stays causal; per frame and speaker the branch reads the
# hashed last two known words and five timing features (haru_sim/vap/words.py). Its 2 x 1024
# x 64 embeddings add 131 k parameters.
variant: words_va
model:
  frame_hz: 20
  dim: 64
  heads: 4
  conv_layers: 3
  self_layers: 1
  cross_layers: 1
  context_seconds: 5.0
  dropout: 0.0
  word_buckets: 1024
  word_delay_s: 0.3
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
