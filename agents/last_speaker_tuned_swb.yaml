# Written by `haru-sim tune` from agent 'last_speaker': the best of 4 grid trials on the train split
# (never the test split). Evaluate it with `haru-sim evaluate --agents /work/main/out/e/tuned/last_speaker_tuned_swb.yaml`.
description: last_speaker tuned by haru-sim tune on train (gaze_correctness + mediation_recall
  - inappropriate_rate)
policy: last_speaker
params:
  va_threshold: 0.5
  silence_threshold_s: 1.0
  min_seconds_between_interventions: 5.0
env: {}
provenance:
  tool: haru-sim tune
  command: haru-sim tune --agent last_speaker --preset switchboard --workers 2 --no-progress
    --corpus swb:train --split train --seeds 0 --max-dialogues 10 --max-windows 1
    --objective 'gaze_correctness + mediation_recall - inappropriate_rate' --space
    silence_threshold_s=null,1.0,1.5,2.0 --out /work/main/out/e/swb_tune_last_speaker
    --write /work/main/out/e/tuned/last_speaker_tuned_swb.yaml
  date: '2026-12-16T18:12:01+00:00'
  base_agent: last_speaker
  base_preset: last_speaker
  env_preset: switchboard
  corpus: swb:train
  split: train
  dialogues:
  - sw4140
  - sw4141
  - sw4142
  - sw4143
  - sw4144
  - sw4145
  - sw4146
  - sw4156
  - sw4160
  - sw4161
  seeds:
  - 0
  env_overrides: {}
  objective: gaze_correctness + mediation_recall - inappropriate_rate
  direction: maximize
  constraints: []
  search: grid
  search_space:
    silence_threshold_s:
    - null
    - 1.0
    - 1.5
    - 2.0
  trials: 4
  feasible_trials: 3
  best_value: 0.3653968172279223
  best_params:
    silence_threshold_s: 1.0
  best_metrics:
    gaze_correctness: 0.9255141192807083
    mediation_recall: 0.18181818181818182
    inappropriate_rate: 0.7419354838709677
    interventions: 3.1
    opportunities: 3.3
  best_counts:
    mediation_recall:
    - 6.0
    - 33.0
    inappropriate_rate:
    - 23.0
    - 31.0
  windows: disjoint
  max_windows: 1
  episodes_per_trial: 10
