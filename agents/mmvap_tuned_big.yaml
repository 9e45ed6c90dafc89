# Written by `haru-sim tune` from agent 'mmvap': the best of 8 grid trials on the validation split
# (never the test split). Evaluate it with `haru-sim evaluate --agents agents/mmvap_tuned_big.yaml`.
# Two calls of haru-sim tune on the same episodes (the second resumed the first's records):
# the first searched hangover_s 0.05,0.1,0.2 x silence_s 0.4,0.8,1.2 (objective 1.226-1.273;
# best 0.05 / 1.2, both at the grid's edge), so the second (provenance below) widened it to
# hangover_s 0.0,0.05 x silence_s 1.2,1.6,2.0,2.4. Best: silence_s 1.6 inside the grid;
# hangover_s 0.0 the physical limit (gaze changes by about 0.001 per 0.05 s of hangover).
# quiet_min_p_silence (0.5) and the other thresholds are the shipped preset's. Tuned with
# MuJoCo at the 10 ms step (the default since 5ad6a78).
description: mmvap tuned by haru-sim tune on validation (gaze_correctness + mediation_recall
  - inappropriate_rate)
policy: mmvap
params:
  va_threshold: 0.5
  hangover_s: 0.0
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
  silence_s: 1.6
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
  command: haru-sim tune --preset synth_eval_big_val --split validation --seeds 0
    --workers 1 --no-progress --agent mmvap --objective 'gaze_correctness + mediation_recall
    - inappropriate_rate' --space hangover_s=0.0,0.05 --space silence_s=1.2,1.6,2.0,2.4
    --out out/e/tune_big_mmvap --write agents/mmvap_tuned_big.yaml
  date: '2026-12-16T20:38:59+00:00'
  base_agent: mmvap
  base_preset: mmvap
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
    silence_s:
    - 1.2
    - 1.6
    - 2.0
    - 2.4
  trials: 8
  feasible_trials: 8
  best_value: 1.3189309582523503
  best_params:
    hangover_s: 0.0
    silence_s: 1.6
  best_at_grid_edge:
    hangover_s: lowest (physical limit)
  best_metrics:
    gaze_correctness: 0.8464998805581145
    mediation_recall: 0.5952380952380952
    inappropriate_rate: 0.12280701754385964
    interventions: 1.0555555555555556
    opportunities: 0.7777777777777778
  best_counts:
    mediation_recall:
    - 25.0
    - 42.0
    inappropriate_rate:
    - 7.0
    - 57.0
  windows: disjoint
  max_windows: null
  episodes_per_trial: 54
