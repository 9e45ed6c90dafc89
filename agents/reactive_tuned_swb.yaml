# Written by `haru-sim tune` from agent 'reactive': the best of 6 grid trials on the train split
# (never the test split). Evaluate it with `haru-sim evaluate --agents /work/main/out/e/tuned/reactive_tuned_swb.yaml`.
description: reactive tuned by haru-sim tune on train (gaze_correctness + mediation_recall
  - inappropriate_rate)
policy: reactive
params:
  hangover_s: 0.05
  silence_threshold_s: 1.0
  min_seconds_between_interventions: 5.0
  va_threshold: 0.5
env: {}
provenance:
  tool: haru-sim tune
  command: haru-sim tune --agent reactive --preset switchboard --workers 2 --no-progress
    --corpus swb:train --split train --seeds 0 --max-dialogues 10 --max-windows 1
    --objective 'gaze_correctness + mediation_recall - inappropriate_rate' --space
    hangover_s=0.05,0.2 --space silence_threshold_s=1.0,1.5,2.0 --out /work/main/out/e/swb_tune_reactive
    --write /work/main/out/e/tuned/reactive_tuned_swb.yaml
  date: '2026-12-16T18:09:42+00:00'
  base_agent: reactive
  base_preset: reactive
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
    hangover_s:
    - 0.05
    - 0.2
    silence_threshold_s:
    - 1.0
    - 1.5
    - 2.0
  trials: 6
  feasible_trials: 6
  best_value: 0.3639465135350397
  best_params:
    hangover_s: 0.05
    silence_threshold_s: 1.0
  best_metrics:
    gaze_correctness: 0.9240638155878257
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
