# The teacher of agents/rl/ppo_bc_swb: a frozen copy of agents/mmvap_tuned_swb.yaml as it was when the model
# was trained (16 Dec 2026; tuned by haru-sim tune on Switchboard train calls, provenance below).
description: mmvap tuned by haru-sim tune on train (gaze_correctness + mediation_recall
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
  command: haru-sim tune --agent mmvap --preset switchboard --workers 2 --no-progress
    --corpus swb:train --split train --seeds 0 --max-dialogues 10 --max-windows 1
    --objective 'gaze_correctness + mediation_recall - inappropriate_rate' --space
    quiet_min_p_silence=0.0,0.1 --space quiet_max_p_now=0.6,1.0 --out /work/main/out/e/swb_tune_mmvap3
    --write /work/main/out/e/tuned/mmvap_tuned_swb.yaml
  date: '2026-12-16T18:26:14+00:00'
  base_agent: mmvap
  base_preset: mmvap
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
    quiet_min_p_silence:
    - 0.0
    - 0.1
    quiet_max_p_now:
    - 0.6
    - 1.0
  trials: 4
  feasible_trials: 4
  best_value: 0.3876774744384496
  best_params:
    quiet_min_p_silence: 0.1
    quiet_max_p_now: 1.0
  best_metrics:
    gaze_correctness: 0.8742846172955925
    mediation_recall: 0.28125
    inappropriate_rate: 0.7678571428571429
    interventions: 5.6
    opportunities: 3.2
  best_counts:
    mediation_recall:
    - 9.0
    - 32.0
    inappropriate_rate:
    - 43.0
    - 56.0
  windows: disjoint
  max_windows: 1
  episodes_per_trial: 10
