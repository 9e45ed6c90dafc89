# RecurrentPPO (sb3-contrib; the zoo's "ppo_lstm"; see ppo.yml for the keys and the reward
# design). Memory from an LSTM instead of stacked frames: no frame_stack.
haru_sim/Mediation-v0:
  n_envs: 1
  n_timesteps: 300000
  action_repeat: 4
  intervention_prior: 0.98    # start with P(no intervention) = 0.98 (haru_sim/training/priors.py)
  policy: MlpLstmPolicy
  policy_kwargs: {net_arch: [64], lstm_hidden_size: 64, enable_critic_lstm: false,
                  shared_lstm: true}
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
  n_steps: 512
  batch_size: 128
  n_epochs: 10
  learning_rate: 3.0e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.01
