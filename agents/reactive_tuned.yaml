# Written by `haru-sim tune` from agent 'reactive': the best of 16 grid trials on the validation split
# (never the test split). Evaluate it with `haru-sim evaluate --agents /work/main/out/e/tuned/reactive_tuned.yaml`.
description: reactive tuned by haru-sim tune on validation (gaze_correctness + mediation_recall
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
  command: haru-sim tune --agent reactive --split validation --seeds 0 --objective
    'gaze_correctness + mediation_recall - inappropriate_rate' --preset default --corpus
    corpora/synth_eval --set annotations=corpora/synth_eval/annotations --workers
    2 --no-progress --out /work/main/out/e/tune_reactive --write /work/main/out/e/tuned/reactive_tuned.yaml
  date: '2026-12-16T17:38:30+00:00'
  base_agent: reactive
  base_preset: reactive
  env_preset: default
  corpus: corpora/synth_eval
  split: validation
  dialogues:
  - synth-1-0001
  - synth-1-0004
  - synth-1-0005
  - synth-1-0007
  - synth-1-0009
  - synth-1-0010
  - synth-1-0013
  seeds:
  - 0
  env_overrides:
    annotations: corpora/synth_eval/annotations
  objective: gaze_correctness + mediation_recall - inappropriate_rate
  direction: maximize
  constraints: []
  search: grid
  search_space:
    hangover_s:
    - 0.05
    - 0.1
    - 0.2
    - 0.3
    silence_threshold_s:
    - 1.0
    - 1.5
    - 2.0
    - 2.5
  trials: 16
  feasible_trials: 16
  best_value: 1.2135510646307868
  best_params:
    hangover_s: 0.05
    silence_threshold_s: 1.0
  best_metrics:
    gaze_correctness: 0.786786048824675
    mediation_recall: 0.7692307692307693
    inappropriate_rate: 0.3424657534246575
    interventions: 3.476190476190476
    opportunities: 0.619047619047619
  best_counts:
    mediation_recall:
    - 10.0
    - 13.0
    inappropriate_rate:
    - 25.0
    - 73.0
  windows: disjoint
  max_windows: null
  episodes_per_trial: 21
