# Written by `haru-sim tune` from agent 'last_speaker': the best of 4 grid trials on the validation split
# (never the test split). Evaluate it with `haru-sim evaluate --agents agents/last_speaker_tuned_big.yaml`.
description: last_speaker tuned by haru-sim tune on validation (gaze_correctness +
  mediation_recall - inappropriate_rate)
policy: last_speaker
params:
  va_threshold: 0.5
  silence_threshold_s: 1.5
  min_seconds_between_interventions: 5.0
env: {}
provenance:
  tool: haru-sim tune
  command: haru-sim tune --preset synth_eval_big_val --split validation --seeds 0
    --workers 1 --no-progress --agent last_speaker --objective 'gaze_correctness +
    mediation_recall - inappropriate_rate' --space silence_threshold_s=1.0,1.5,2.0,2.5
    --out out/e/tune_big_last_speaker --write agents/last_speaker_tuned_big.yaml
  date: '2026-12-16T20:22:55+00:00'
  base_agent: last_speaker
  base_preset: last_speaker
  env_preset: synth_eval_big_val
  corpus: corpora/synth_eval_big_val
  split: validation
  dialogues:
  - synth-2-0004
  - synth-2-0007
  - synth-2-0010
  - synth-2-0014
  - synth-2-0023
  - synth-2-0040
  - synth-2-0051
  - synth-2-0069
  - synth-2-0073
  - synth-2-0081
  - synth-2-0092
  - synth-2-0101
  - synth-2-0103
  - synth-2-0104
  - synth-2-0106
  - synth-2-0110
  - synth-2-0116
  - synth-2-0119
  seeds:
  - 0
  env_overrides: {}
  objective: gaze_correctness + mediation_recall - inappropriate_rate
  direction: maximize
  constraints: []
  search: grid
  search_space:
    silence_threshold_s:
    - 1.0
    - 1.5
    - 2.0
    - 2.5
  trials: 4
  feasible_trials: 4
  best_value: 0.9754565470473513
  best_params:
    silence_threshold_s: 1.5
  best_at_grid_edge: {}
  best_metrics:
    gaze_correctness: 0.7985233884628166
    mediation_recall: 0.5714285714285714
    inappropriate_rate: 0.3944954128440367
    interventions: 2.0185185185185186
    opportunities: 0.7777777777777778
  best_counts:
    mediation_recall:
    - 24.0
    - 42.0
    inappropriate_rate:
    - 43.0
    - 109.0
  windows: disjoint
  max_windows: null
  episodes_per_trial: 54
