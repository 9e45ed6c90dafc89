# A2C (rl-baselines3-zoo style; see ppo.yml for the keys and the reward design).
haru_sim/Mediation-v0:
  n_envs: 1
  n_timesteps: 300000
  policy: MlpPolicy
  policy_kwargs: {net_arch: [64, 64]}
  frame_stack: 4
  action_repeat: 4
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
  n_steps: 16                 # per env: short rollouts, many updates (A2C's usual regime)
  learning_rate: 7.0e-4
  gamma: 0.99
  gae_lambda: 0.95
  ent_coef: 0.01
  vf_coef: 0.5
  max_grad_norm: 0.5
  normalize_advantage: false
