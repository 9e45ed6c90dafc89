# The shipped RL policy (agents/rl/ppo_bc_mediation, training seed 0; seeds 1 and 2 beside it):
# PPO started from a behaviour-cloned copy of the tuned MM-VAP mediator, usable in
# `haru-sim evaluate` like any scripted agent. It was trained with physics: kinematic and
# motor_rate_hz: 20; pass `--set physics=kinematic --set motor_rate_hz=20` to evaluate it in the
# settings it learned in (`haru-sim rl eval` does so itself). It decides every 4 control steps on
# its last 4 observations, read by column name (agents/rl/README.md). The earlier PPO trained
# from scratch (gaze only, it never intervenes) is agents/rl/ppo_mediation.
description: PPO warm-started by behaviour cloning, trained on corpora/synth_rl (agents/rl/README.md, agents/rl/ppo_bc_mediation)
policy: rl
params:
  path: agents/rl/ppo_bc_mediation/seed_0/model.zip
  algo: ppo
