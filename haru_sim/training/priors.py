"""An informed start for the learner's intervention choice: interventions are rare.

A freshly built SB3 policy picks each of the three intervention choices a third of the time,
so a new learner asks to speak in two of every three decisions (about 55 requests an episode,
most of them inappropriate) and spends its first updates only unlearning that. The zoo key
``intervention_prior: p`` sets the starting probability of "no intervention" to ``p`` through
the action head's bias (SB3 initialises the head's weights with gain 0.01, so at the start the
bias alone sets the distribution; learning moves it from there). The gaze choice keeps its
uniform start. Policy-gradient learners only (PPO, A2C, RecurrentPPO): DQN has no action
distribution to shift.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym

from haru_sim.errors import ConfigError
from haru_sim.mediation.contract import ACTION_NVEC, NO_INTERVENTION, encode_discrete


def intervention_logit(p_none: float) -> float:
    """The bias of "none" (the other choices at 0) that gives it probability ``p_none``."""
    if not 0.0 < p_none < 1.0:
        raise ConfigError(f"intervention_prior must be in (0, 1), got {p_none}",
                          field="intervention_prior")
    others = ACTION_NVEC[1] - 1
    return math.log(others * p_none / (1.0 - p_none))


def apply_intervention_prior(model: Any, p_none: float) -> None:
    """Start ``model`` (a fresh PPO / A2C / RecurrentPPO) with P(no intervention) = ``p_none``
    in every state, for the MultiDiscrete([3, 3]) or the Discrete(9) action space."""
    import torch

    head = getattr(getattr(model, "policy", None), "action_net", None)
    if head is None or not hasattr(head, "bias"):
        raise ConfigError(f"intervention_prior needs a policy-gradient learner with an action "
                          f"head (ppo, a2c, ppo_lstm), not {type(model).__name__}",
                          field="intervention_prior")
    bias = intervention_logit(p_none)
    space = model.action_space
    with torch.no_grad():
        if isinstance(space, gym.spaces.MultiDiscrete):
            head.bias[ACTION_NVEC[0] + NO_INTERVENTION] += bias  # gaze logits come first
        elif isinstance(space, gym.spaces.Discrete):
            for gaze in range(ACTION_NVEC[0]):
                head.bias[encode_discrete(gaze, NO_INTERVENTION)] += bias
        else:
            raise ConfigError(f"intervention_prior: unsupported action space {space}",
                              field="intervention_prior")
