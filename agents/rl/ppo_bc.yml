# PPO warm-started by behaviour cloning (rl-baselines3-zoo style: one entry per env id; every
# key other than the zoo keys is a PPO keyword; agents/rl/README.md lists the zoo keys).
# The learner first clones the tuned MM-VAP mediator's decisions on its own training episodes
# (haru_sim/training/imitation.py: gaze and intervention heads by cross-entropy, the critic on
# the teacher's discounted returns), then PPO fine-tunes the clone on the env's reward, with a
# small step size and no entropy bonus so that the cloned interventions are kept unless the
# closed-loop judge's prices say otherwise.
haru_sim/Mediation-v0:
  n_envs: 8                   # rl train --vec-env vector: 8 episodes stepped at once
  n_timesteps: 30000          # decisions (120k env steps)
  policy: MlpPolicy
  policy_kwargs: {net_arch: [64, 64]}
  frame_stack: 4              # the last 4 decisions' observations (0.8 s), as agents/rl/ppo.yml
  action_repeat: 4            # a decision every 4 control steps (0.2 s)
  imitation:
    teacher: agents/rl/ppo_bc_mediation/teacher_mmvap_tuned.yaml  # mmvap_tuned, frozen
    episodes: 48              # 48 x 300 decisions on the training split
    epochs: 40
    batch_size: 256
    learning_rate: 1.0e-3
    intervention_weight: 3.0   # a request weighs 3 "none"s: at 1 the clone almost never asks (1 of 77)
    value_coef: 0.5
  env_kwargs:
    physics: kinematic        # the fast settings, as agents/rl/ppo.yml ...
    motor_rate_hz: 20
    reward_gaze: 1.0          # ... and the same reward (haru_sim/env/reward.py)
    reward_gaze_baseline: 1.0
    reward_gaze_shift: 0.5
    reward_false_shift: 0.0
    reward_appropriate: 2.0
    reward_inappropriate: -1.0
    reward_head_motion: -0.01
  n_steps: 64                 # x 8 envs = 512 decisions a rollout
  batch_size: 256
  n_epochs: 5
  learning_rate: 1.0e-4       # fine-tuning: a tenth of PPO's usual step size
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.1
  ent_coef: 0.0               # no push back towards uniform interventions
