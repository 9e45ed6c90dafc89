# DQN (rl-baselines3-zoo style; see ppo.yml for the keys and the reward design). DQN needs a
# Discrete action space: action_mode discrete, Discrete(9) = gaze * 3 + intervention.
haru_sim/Mediation-v0:
  n_envs: 1
  n_timesteps: 300000
  policy: MlpPolicy
  policy_kwargs: {net_arch: [64, 64]}
  frame_stack: 1              # the validation search (docs in agents/rl/README.md): 1 beat 4 at lr 1e-4
  action_repeat: 4
  env_kwargs:
    action_mode: discrete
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
  learning_rate: 1.0e-4
  buffer_size: 100000
  learning_starts: 1000       # about 3 episodes (300 decisions each) of random play first
  batch_size: 64
  train_freq: 4
  gradient_steps: 1
  target_update_interval: 500
  exploration_fraction: 0.2
  exploration_final_eps: 0.05
  gamma: 0.99
