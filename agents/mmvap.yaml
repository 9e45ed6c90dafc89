# The MM-VAP mediator (haru_sim/policies/mediator.py): the robot interface this simulator
# reproduces (docs/design.md).
# Probabilities come from the observation's "vap" block; p_now / p_future of A and B sum to 1
# and sit at 0.5 / 0.5 when the model predicts nobody.
description: predictive gaze and mediation from MM-VAP outputs, conservative on degraded input
policy: mmvap
params:
  # --- voice activity and the floor ---
  # va_prob above this counts as speaking.
  va_threshold: 0.5
  # Seconds of voice activity before a person takes the floor (shorter than the reactive
  # baseline's 0.3 s: the gaze is usually already there thanks to the prediction).
  hangover_s: 0.2

  # --- Shift / S-pred: prepare the gaze transition ---
  # p_future of the listener at or above this (for shift_confirm_s) moves the gaze to them
  # before their voice activity changes (in a mutual silence p_now counts too: the Shift event).
  # Calibrated on the synth60 train sessions with the synth_audio model: 0.65 -> 0.7 cut false
  # gaze shifts from 1.8 to 1.5 per minute for 60 ms of median shift latency; 0.75 costs more.
  shift_threshold: 0.7
  # Seconds the prediction must persist (one 20 Hz step = 0.05 s): filters single-frame spikes.
  shift_confirm_s: 0.1
  # A prepared transition is undone when the listener's p_future falls below this while the
  # holder keeps talking (it was a hold).
  shift_release: 0.5

  # --- overlap: gaze to the one taking or contesting the floor ---
  # In overlap, the listener's p_future at or above this sends the gaze (and the floor) to them.
  overlap_threshold: 0.6

  # --- backchannel: keep the floor configuration, suppress intervention ---
  # p_bc of a person at or above this marks a coming backchannel.
  bc_threshold: 0.5
  # A listener run that starts within this many seconds of a BC prediction is a backchannel
  # (BC-pred regions are the 0.5 s before the onset).
  bc_memory_s: 0.5
  # A "backchannel" that lasts longer than this is a real turn after all (the scorer's 1 s).
  bc_max_s: 1.0

  # --- mediation: sustained silence, dominance, imbalance ---
  # "Nobody will speak": p_now (next 0-0.6 s) of both people at most quiet_max_p_now and
  # p_future (0.6-2 s) at most quiet_max_p_future. A prompt lasts 1 s, so p_now decides most
  # collisions. Calibrated on the synth60 sessions with the synth_audio model: in silences,
  # max p_now <= 0.6 kept 67 % of the moments with >= 1 s of silence left and 17 % of the others
  # (AUC 0.83), while p_future did not separate them (AUC 0.50): only a confident p_future blocks.
  quiet_max_p_now: 0.6
  quiet_max_p_future: 0.9
  # ... and the model's p_silence (P(nobody speaks in the next 1.2 s, enough for a 1 s
  # prompt), from the 256-state distribution) at least this: "more likely silent than not".
  # On the demo corpus's validation split (synth_eval, shipped audio+face model; frames >= 0.6 s
  # into a silence) p_silence tells "nobody starts within 1 s" with AUC 0.81 (max p_now 0.79,
  # max p_future 0.48); >= 0.5 keeps 76 % of those frames and 24 % of the others, and with the
  # two bounds above 73 % / 24 % (the bounds alone: 81 % / 30 %).
  # `python benchmarks/p_silence_validation.py --corpus corpora/synth_eval`
  quiet_min_p_silence: 0.5
  # Seconds of mutual silence (with a quiet prediction) before prompting the less talkative
  # person. The scorer's long-silence opportunity is 2.5 s; a prompt needs 1 s of it to run.
  silence_s: 1.2
  # One person's speaking share at or above this is imbalance (the scorer's 0.7) ...
  dominance_share: 0.7
  # ... and then a shorter silence suffices (the scorer's dominance gap is 1.0 s).
  dominance_silence_s: 0.6
  # Repeated dominance: one person's floor acquisitions per minute at least this many times
  # the other's also counts as imbalance (null = off; speaking share alone decides).
  dominance_acquisition_ratio: null
  # Prompt after this many seconds of silence even when the prediction is not quiet (not over
  # a predicted backchannel). null = off: the prediction decides. Useful with a model that is
  # uninformative in silences (the env's history heuristic keeps p_future on the last speaker).
  fallback_silence_s: null
  # ... but not when the model is this confident that someone is about to speak.
  fallback_max_p: 0.9
  # No second prompt within this many seconds of the last one.
  min_seconds_between_interventions: 5.0
  # Seconds before the prompt that the gaze turns to its addressee (orient, then prompt).
  orient_lead_s: 0.3
  # Keep looking at the addressee while the robot speaks.
  gaze_on_addressee_while_prompting: true

  # --- degraded input -> more conservative ---
  # Degradation d in [0, 1] is the worst of: the watched face missing (neither face visible
  # when the gaze is on nobody) x face_weight (faces are one of two modalities); SNR below
  # snr_good_db (1 at snr_bad_db) x snr_weight; perception latency / latency_bad_s x
  # latency_weight. Averaged over degradation_tau_s seconds (per-frame face dropout should give
  # steady caution, not flickering thresholds).
  face_weight: 0.5
  snr_weight: 1.0
  latency_weight: 1.0
  snr_good_db: 20.0
  snr_bad_db: 0.0
  latency_bad_s: 0.5
  # At d = 1 the shift and overlap thresholds rise by this, the backchannel threshold and
  # the quiet_max_p_* bounds fall by it (never below 0.5) ...
  threshold_margin: 0.15
  # ... and the silences required before prompting grow by this many seconds.
  silence_extra_s: 1.0
  degradation_tau_s: 1.0
  # The env reports SNR 0 on both channels when the perception has no audio (va_only,
  # Switchboard): no audio is no noise, so that is not degradation. (A real 0 dB SNR then
  # reads as "no audio" too; -1 dB and below do count.)
  ignore_zero_snr: true
env: {}
