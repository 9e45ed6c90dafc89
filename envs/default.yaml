# The default scenario: the synthetic corpus, precomputed MM-VAP outputs, clean input, 20 Hz.
# Every field of haru_sim.env.config.EnvConfig may appear here; the others keep their defaults.
# builtin:synth_small is built into the user cache on first use (about a minute on two cores; see
# haru_sim/env/builtin_data.py), so this works right after install. Its timing is the default
# one, fitted to Switchboard train (turns of about 10 s, a few long silences an hour), so its
# episodes hold few mediation opportunities; the demo's corpus with many: preset mediation_rich.
# The 60-minute corpus `make data` writes, for RL: preset synth60.
corpus: builtin:synth_small
split: train
episode_seconds: 60.0
perception: precomputed
annotations: builtin:synth_small/annotations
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
