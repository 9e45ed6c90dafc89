# The shipped PPO policy (agents/rl/ppo_default, training seed 0): usable in `haru-sim evaluate`
# like any scripted agent. It was trained with physics: kinematic and motor_rate_hz: 20; pass
# `--set physics=kinematic --set motor_rate_hz=20` to evaluate it in the settings it learned in.
description: PPO policy trained on the default preset (agents/rl/ppo_default/README.md)
policy: rl
params:
  path: agents/rl/ppo_default/model.zip
  algo: ppo
