# Written by `haru-sim tune` from agent 'mmvap_ladder_1': the best of 4 grid trials on the train split
# (never the test split). Evaluate it with `haru-sim evaluate --agents agents/quality/mmvap_ladder_1_lat0.25.yaml`.
description: mmvap_ladder_1 tuned by haru-sim tune on train (gaze_correctness + mediation_recall
  - inappropriate_rate)
policy: mmvap
params:
  va_threshold: 0.5
  hangover_s: 0.05
  shift_threshold: 0.7
  shift_confirm_s: 0.1
  shift_release: 0.5
  overlap_threshold: 0.6
  bc_threshold: 0.5
  bc_memory_s: 0.5
  bc_max_s: 1.0
  quiet_max_p_now: 1.0
  quiet_max_p_future: 0.9
  quiet_min_p_silence: 0.1
  silence_s: 1.2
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
  command: haru-sim quality --qualities 0,0.4,0.5,0.55,0.6,0.65,0.7,0.8,1.0 --backbones
    haru_edr_whisperflamingo --dialogues 60 --tune-dialogues 3 --latencies 0.25,0.5,0.75,1.0
    --map-qualities 0.6,0.7,1.0 --map-dialogues 20 --out out/q/quality --figures docs/figures
    --agents-dir agents/quality --no-progress
  date: '2026-12-16T21:03:18+00:00'
  base_agent: mmvap_ladder_1
  base_preset: agents/quality/mmvap_ladder_1.yaml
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
    perception: calibrated
    calibration: ladder:1
    perception_latency_s: 0.25
  objective: gaze_correctness + mediation_recall - inappropriate_rate
  direction: maximize
  constraints: []
  search: grid
  search_space:
    shift_threshold:
    - 0.7
    - 0.9
    quiet_min_p_silence:
    - 0.1
    - 0.5
  trials: 4
  feasible_trials: 0
  best_value: 0.9682464481597051
  best_params:
    shift_threshold: 0.7
    quiet_min_p_silence: 0.1
  best_at_grid_edge: null
  best_metrics:
    gaze_correctness: 0.9682464481597051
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
