# Written by `haru-sim tune` from agent 'reactive_tuned_swb': the best of 6 grid trials on the train split
# (never the test split). Evaluate it with `haru-sim evaluate --agents agents/quality/reactive_lat0.25.yaml`.
description: reactive_tuned_swb tuned by haru-sim tune on train (gaze_correctness
  + mediation_recall - inappropriate_rate)
policy: reactive
params:
  hangover_s: 0.05
  silence_threshold_s: 1.5
  min_seconds_between_interventions: 5.0
  va_threshold: 0.5
env: {}
provenance:
  tool: haru-sim tune
  command: haru-sim quality --qualities 0,0.4,0.5,0.6,0.65,0.7,1.0 --backbones haru_edr_whisperflamingo
    --dialogues 30 --tune-dialogues 3 --latencies 0.25,0.5,0.75,1.0 --map-qualities
    0.6,1.0 --map-dialogues 10 --out out/q/quality --figures docs/figures --agents-dir
    agents/quality --no-progress
  date: '2026-12-16T20:25:52+00:00'
  base_agent: reactive_tuned_swb
  base_preset: agents/reactive_tuned_swb.yaml
  env_preset: switchboard
  corpus: swb:train
  split: train
  dialogues:
  - sw4140
  - sw4141
  - sw4142
  seeds:
  - 0
  env_overrides:
    response: closed_loop
    perception_latency_s: 0.25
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
  feasible_trials: 2
  best_value: 0.922615355086066
  best_params:
    hangover_s: 0.05
    silence_threshold_s: 1.5
  best_at_grid_edge:
    hangover_s: lowest
    silence_threshold_s: lowest
  best_metrics:
    gaze_correctness: 0.922615355086066
    mediation_recall: 0.0
    inappropriate_rate: null
    interventions: 0.0
    opportunities: 2.3333333333333335
  best_counts:
    mediation_recall:
    - 0.0
    - 7.0
    inappropriate_rate:
    - 0.0
    - 0.0
  windows: disjoint
  max_windows: 1
  episodes_per_trial: 3
  selection: 'a trial without interventions has no inappropriate ones: its inappropriate_rate
    (0/0) counts as 0 in the objective (and a ratio of the objective with nothing
    to count, such as mediation_recall without opportunities, counts as 0 too)'
