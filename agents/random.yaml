# A seeded random policy (haru_sim/policies/random_policy.py): the floor of every metric.
description: random gaze changes and rare random prompts
policy: random
params:
  # Per 20 Hz step: chance of picking a new gaze target (A, B, group uniformly).
  p_gaze_change: 0.05
  # Per step: chance of a prompt (to A or B uniformly): about one every 10 s at 20 Hz.
  p_intervene: 0.005
  # Used only when reset() gets no seed (the evaluation always passes the episode seed).
  seed: 0
env: {}
