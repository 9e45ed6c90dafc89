# The ceiling (haru_sim/policies/ceiling.py): reads what the scorer will reward, not the
# observation. From the environment's privileged look-ahead (reset info["lookahead"]): the
# gaze on the expected gaze lead_s ahead (the head's travel time) of the conversation the
# scorer will read (closed loop the simulated one, the answers to its own prompts included),
# and a prompt in every mediation opportunity, addressed as the judge expects, at the first
# step the judge would rule it appropriate (closed loop tried on a copy of the conversation).
# An upper bound for the tables' headroom, not a robot.
description: upper bound from the scorer's ground truth (expected gaze ahead, every opportunity the judge would approve)
policy: ceiling
params:
  # Seconds ahead the expected gaze is read: about the head's travel between the two people.
  lead_s: 0.45
  # Prompt in every opportunity (false: gaze only).
  prompt: true
env: {}
