# A2C on the discrete action space (rl-baselines3-zoo style; see ppo.yml).
haru_sim/Mediation-v0:
  n_envs: 2
  n_timesteps: 500000
  policy: MlpPolicy
  policy_kwargs: {net_arch: [64, 64]}
  env_kwargs:
    action_mode: discrete
    physics: kinematic
    motor_rate_hz: 20
  n_steps: 16                 # per env: short rollouts, many updates (A2C's usual regime)
  learning_rate: 7.0e-4
  gamma: 0.99
  gae_lambda: 0.95
  ent_coef: 0.01
  vf_coef: 0.5
  max_grad_norm: 0.5
  normalize_advantage: false
