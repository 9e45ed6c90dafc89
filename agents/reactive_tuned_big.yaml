# Written by `haru-sim tune` from agent 'reactive': the best of 12 grid trials on the validation split
# (never the test split). Evaluate it with `haru-sim evaluate --agents agents/reactive_tuned_big.yaml`.
# Best values: hangover_s 0.0 is the lowest searched and a physical limit (the gaze follows the
# first frame of voice activity); silence_threshold_s 1.5 lies inside 1.0-2.5. Tuned with the
# working tree of 19:51 UTC, 2026-12-16: MuJoCo at the 2 ms step (the default became 10 ms at
# 5ad6a78; whom the gaze is on agrees in >= 99.5 % of steps) and the interaction statistics
# primed with the speech before the window (committed in 5ad6a78).
description: reactive tuned by haru-sim tune on validation (gaze_correctness + mediation_recall
  - inappropriate_rate)
policy: reactive
params:
  hangover_s: 0.0
  silence_threshold_s: 1.5
  min_seconds_between_interventions: 5.0
  va_threshold: 0.5
env: {}
provenance:
  tool: haru-sim tune
  command: haru-sim tune --preset synth_eval_big_val --split validation --seeds 0
    --workers 1 --no-progress --agent reactive --objective 'gaze_correctness + mediation_recall
    - inappropriate_rate' --space hangover_s=0.0,0.05,0.1 --space silence_threshold_s=1.0,1.5,2.0,2.5
    --out out/e/tune_big_reactive --write agents/reactive_tuned_big.yaml
  date: '2026-12-16T20:12:28+00:00'
  base_agent: reactive
  base_preset: reactive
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
    hangover_s:
    - 0.0
    - 0.05
    - 0.1
    silence_threshold_s:
    - 1.0
    - 1.5
    - 2.0
    - 2.5
  trials: 12
  feasible_trials: 12
  best_value: 0.962799064549785
  best_params:
    hangover_s: 0.0
    silence_threshold_s: 1.5
  best_metrics:
    gaze_correctness: 0.7858659059652505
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
