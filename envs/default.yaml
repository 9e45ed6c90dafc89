# The default scenario: the synthetic corpus, precomputed MM-VAP outputs, clean input, 20 Hz.
# Every field of haru_sim.env.config.EnvConfig may appear here; the others keep their defaults.
corpus: corpora/synth60
split: train
episode_seconds: 60.0
perception: precomputed
annotations: corpora/synth60/annotations
control_hz: 20.0
perception_latency_s: 0.0
audio_snr_db: null
face_dropout: 0.0
av_desync_s: 0.0
motor_speed_scale: 1.0
motor_rate_hz: 100.0
physics: mujoco
intervention_s: 1.0
obs_mode: box
action_mode: multidiscrete
