# Written by `haru-sim tune` from agent 'mmvap': the best of 6 grid trials on the validation split
# (never the test split). Evaluate it with `haru-sim evaluate --agents out/s/tuned/mmvap_tuned.yaml`.
description: mmvap tuned by haru-sim tune on validation (gaze_correctness + mediation_recall
  - inappropriate_rate)
policy: mmvap
params:
  va_threshold: 0.5
  hangover_s: 0.2
  shift_threshold: 0.7
  shift_confirm_s: 0.1
  shift_release: 0.5
  overlap_threshold: 0.6
  bc_threshold: 0.5
  bc_memory_s: 0.5
  bc_max_s: 1.0
  quiet_max_p_now: 0.6
  quiet_max_p_future: 0.9
  quiet_min_p_silence: 0.5
  silence_s: 0.8
  dominance_share: 0.7
  dominance_silence_s: 0.6
  dominance_acquisition_ratio: null
  fallback_silence_s: null
  fallback_max_p: 0.9
  min_seconds_between_interventions: 5.0
  orient_lead_s: 0.3
  gaze_on_addressee_while_prompting: true
  face_weight: 0.5
  snr_weight: 1.0
  latency_weight: 1.0
  snr_good_db: 20.0
  snr_bad_db: 0.0
  latency_bad_s: 0.5
  threshold_margin: 0.15
  silence_extra_s: 1.0
  degradation_tau_s: 1.0
  ignore_zero_snr: true
env: {}
provenance:
  tool: haru-sim tune
  command: haru-sim tune --agent mmvap --split validation --seeds 0 --objective 'gaze_correctness
    + mediation_recall - inappropriate_rate' --preset default --corpus corpora/synth_demo
    --set annotations=corpora/synth_demo/annotations --workers 2 --no-progress --space
    quiet_min_p_silence=0.3,0.5,0.7 --space silence_s=0.8,1.2 --out out/s/tune_mmvap
    --write out/s/tuned/mmvap_tuned.yaml
  date: '2026-12-16T20:33:08+00:00'
  base_agent: mmvap
  base_preset: mmvap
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
    quiet_min_p_silence:
    - 0.3
    - 0.5
    - 0.7
    silence_s:
    - 0.8
    - 1.2
  trials: 6
  feasible_trials: 6
  best_value: 0.9226064909278862
  best_params:
    quiet_min_p_silence: 0.5
    silence_s: 0.8
  best_at_grid_edge:
    silence_s: lowest
  best_metrics:
    gaze_correctness: 0.7484129425407894
    mediation_recall: 0.4
    inappropriate_rate: 0.22580645161290322
    interventions: 1.4761904761904763
    opportunities: 0.7142857142857143
  best_counts:
    mediation_recall:
    - 6.0
    - 15.0
    inappropriate_rate:
    - 7.0
    - 31.0
  windows: disjoint
  max_windows: null
  episodes_per_trial: 21
