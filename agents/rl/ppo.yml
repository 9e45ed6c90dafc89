# PPO on the discrete action space (rl-baselines3-zoo style: one entry per env id; every key
# other than n_envs, n_timesteps, policy, policy_kwargs and env_kwargs is a PPO keyword).
# An episode is a 60 s window at 20 Hz = 1200 steps; an intervention's reward arrives 1 s
# (20 steps) after it starts, so gamma 0.99 (horizon ~100 steps = 5 s) spans it.
haru_sim/Mediation-v0:
  n_envs: 2
  n_timesteps: 500000
  policy: MlpPolicy
  policy_kwargs: {net_arch: [64, 64]}
  env_kwargs:
    action_mode: discrete     # Discrete(9) = gaze * 3 + intervention
    physics: kinematic        # the fast settings: no MuJoCo dynamics ...
    motor_rate_hz: 20         # ... and motor goals at the control rate
  n_steps: 1024               # per env: 2048 steps (~1.7 episodes) per update
  batch_size: 256
  n_epochs: 10
  learning_rate: 3.0e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.01              # keeps the rare intervention actions explored
