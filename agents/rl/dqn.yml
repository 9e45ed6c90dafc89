# DQN on the discrete action space (rl-baselines3-zoo style; see ppo.yml). DQN needs Discrete:
# action_mode must stay "discrete".
haru_sim/Mediation-v0:
  n_envs: 1
  n_timesteps: 500000
  policy: MlpPolicy
  policy_kwargs: {net_arch: [64, 64]}
  env_kwargs:
    action_mode: discrete
    physics: kinematic
    motor_rate_hz: 20
  learning_rate: 1.0e-4
  buffer_size: 100000
  learning_starts: 5000       # about 4 episodes of random play before the first update
  batch_size: 64
  train_freq: 4
  gradient_steps: 1
  target_update_interval: 2000
  exploration_fraction: 0.2
  exploration_final_eps: 0.05
  gamma: 0.99
