# Written by `haru-sim tune` from agent 'last_speaker': the best of 6 grid trials on the validation split
# (never the test split). Evaluate it with `haru-sim evaluate --agents out/s/tuned/last_speaker_tuned.yaml`.
description: last_speaker tuned by haru-sim tune on validation (gaze_correctness +
  mediation_recall - inappropriate_rate)
policy: last_speaker
params:
  va_threshold: 0.5
  silence_threshold_s: 1.0
  min_seconds_between_interventions: 5.0
env: {}
provenance:
  tool: haru-sim tune
  command: haru-sim tune --agent last_speaker --split validation --seeds 0 --objective
    'gaze_correctness + mediation_recall - inappropriate_rate' --preset default --corpus
    corpora/synth_demo --set annotations=corpora/synth_demo/annotations --workers
    2 --no-progress --out out/s/tune_last_speaker --write out/s/tuned/last_speaker_tuned.yaml
  date: '2026-12-16T20:39:45+00:00'
  base_agent: last_speaker
  base_preset: last_speaker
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
    silence_threshold_s:
    - null
    - 0.5
    - 1.0
    - 1.5
    - 2.0
    - 2.5
  trials: 6
  feasible_trials: 5
  best_value: 1.286452453144858
  best_params:
    silence_threshold_s: 1.0
  best_at_grid_edge: {}
  best_metrics:
    gaze_correctness: 0.801409718102123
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
