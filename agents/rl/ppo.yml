# PPO (rl-baselines3-zoo style: one entry per env id; every key other than n_envs,
# n_timesteps, policy, policy_kwargs, frame_stack and env_kwargs is a PPO keyword).
# An episode is a 60 s window at 20 Hz = 1200 control steps = 300 decisions (action_repeat 4);
# an intervention's verdict arrives 1 s (5 decisions) after it starts; gamma 0.99 (a horizon of
# ~100 decisions = 20 s) spans it and the turn that follows.
haru_sim/Mediation-v0:
  n_envs: 1
  n_timesteps: 300000
  policy: MlpPolicy
  policy_kwargs: {net_arch: [64, 64]}
  frame_stack: 4              # the last 4 decisions' observations (0.8 s); the search: 4 beat 1
  action_repeat: 4            # a decision every 4 control steps (0.2 s): coherent exploration
  intervention_prior: 0.98    # start with P(no intervention) = 0.98 (haru_sim/training/priors.py)
  env_kwargs:
    # action_mode: multidiscrete (the env's default): gaze and intervention factorised
    physics: kinematic        # the fast settings: no MuJoCo dynamics ...
    motor_rate_hz: 20         # ... and motor goals at the control rate
    # The reward design (haru_sim/env/reward.py): per-second gaze credit relative to the
    # recording's floor shares (a static gaze earns nothing), a bonus per floor transfer
    # reached in time, interventions priced by the closed-loop judge.
    reward_gaze: 1.0
    reward_gaze_baseline: 1.0
    reward_gaze_shift: 0.5
    reward_false_shift: 0.0      # per false gaze shift; -0.5 froze PPO's gaze (validation 0.0 and 0.63)
    reward_appropriate: 2.0
    reward_inappropriate: -1.0
    reward_head_motion: -0.01
  n_steps: 256                # the validation search (agents/rl/README.md): 256 beat 1024 (more updates)
  batch_size: 256
  n_epochs: 10
  learning_rate: 3.0e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.01              # keeps the rare intervention actions explored
