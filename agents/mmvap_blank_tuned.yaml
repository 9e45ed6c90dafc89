# mmvap_tuned.yaml (written by haru-sim tune, provenance below) with blank_predictions: true:
# the ablation of the tuned mediator, made from it by copying its parameters.
description: 'the validation-tuned mediator with its predictions blanked (ablation: its rules
  alone)'
policy: mmvap
params:
  va_threshold: 0.5
  hangover_s: 0.0
  shift_threshold: 0.95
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
  blank_predictions: true
env: {}
provenance:
  tool: haru-sim tune
  command: haru-sim tune --split validation --seeds 0 --objective 'gaze_correctness
    + mediation_recall - inappropriate_rate' --preset default --corpus corpora/synth_demo
    --set annotations=corpora/synth_demo/annotations --workers 2 --no-progress --agent
    mmvap --space hangover_s=0.0,0.05 --space shift_threshold=0.9,0.95 --space silence_s=0.4,0.8
    --space quiet_min_p_silence=0.5 --out out/lead/tune_mmvap2 --write agents/mmvap_tuned.yaml
  date: '2026-12-16T21:30:51+00:00'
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
    hangover_s:
    - 0.0
    - 0.05
    shift_threshold:
    - 0.9
    - 0.95
    silence_s:
    - 0.4
    - 0.8
    quiet_min_p_silence:
    - 0.5
  trials: 8
  feasible_trials: 8
  best_value: 0.9650948664253625
  best_params:
    hangover_s: 0.0
    shift_threshold: 0.95
    silence_s: 0.8
    quiet_min_p_silence: 0.5
  best_at_grid_edge:
    hangover_s: lowest (physical limit)
    shift_threshold: highest
    silence_s: highest
  best_metrics:
    gaze_correctness: 0.7909013180382658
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
