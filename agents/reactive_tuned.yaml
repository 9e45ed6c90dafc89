# Written by `haru-sim tune` from agent 'reactive': the best of 16 grid trials on the validation split
# (never the test split). Evaluate it with `haru-sim evaluate --agents agents/reactive_tuned.yaml`.
description: reactive tuned by haru-sim tune on validation (gaze_correctness + mediation_recall
  - inappropriate_rate)
policy: reactive
params:
  hangover_s: 0.0
  silence_threshold_s: 1.0
  min_seconds_between_interventions: 5.0
  va_threshold: 0.5
env: {}
provenance:
  tool: haru-sim tune
  command: haru-sim tune --split validation --seeds 0 --objective 'gaze_correctness
    + mediation_recall - inappropriate_rate' --preset default --corpus corpora/synth_demo
    --set annotations=corpora/synth_demo/annotations --workers 2 --no-progress --agent
    reactive --space hangover_s=0.0,0.05,0.1,0.2 --space silence_threshold_s=0.5,1.0,1.5,2.0
    --out out/lead/tune_reactive --write agents/reactive_tuned.yaml
  date: '2026-12-16T21:29:56+00:00'
  base_agent: reactive
  base_preset: reactive
  env_preset: default
  corpus: corpora/synth_demo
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
    annotations: corpora/synth_demo/annotations
  objective: gaze_correctness + mediation_recall - inappropriate_rate
  direction: maximize
  constraints: []
  search: grid
  search_space:
    hangover_s:
    - 0.0
    - 0.05
    - 0.1
    - 0.2
    silence_threshold_s:
    - 0.5
    - 1.0
    - 1.5
    - 2.0
  trials: 16
  feasible_trials: 16
  best_value: 1.2741700000244132
  best_params:
    hangover_s: 0.0
    silence_threshold_s: 1.0
  best_at_grid_edge:
    hangover_s: lowest (physical limit)
  best_metrics:
    gaze_correctness: 0.7891272649816781
    mediation_recall: 0.8461538461538461
    inappropriate_rate: 0.3611111111111111
    interventions: 3.4285714285714284
    opportunities: 0.619047619047619
  best_counts:
    mediation_recall:
    - 11.0
    - 13.0
    inappropriate_rate:
    - 26.0
    - 72.0
  windows: disjoint
  max_windows: null
  episodes_per_trial: 21
