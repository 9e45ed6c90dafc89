"""Mediation policies: scripted agents (reactive baseline, MM-VAP mediator, oracle, random)
behind one :class:`~haru_sim.policies.base.Policy` protocol and a preset registry."""

from haru_sim.policies.base import (
    AgentPreset,
    Policy,
    as_obs_dict,
    load_agent,
    make_policy,
    policy_names,
    preset_names,
)
from haru_sim.policies.mediator import MediatorConfig, MediatorPolicy
from haru_sim.policies.oracle import OracleConfig, OraclePolicy
from haru_sim.policies.random_policy import RandomConfig, RandomPolicy
from haru_sim.policies.reactive import ReactiveConfig, ReactivePolicy

__all__ = [
    "AgentPreset", "MediatorConfig", "MediatorPolicy", "OracleConfig", "OraclePolicy", "Policy",
    "RandomConfig", "RandomPolicy", "ReactiveConfig", "ReactivePolicy", "as_obs_dict",
    "load_agent", "make_policy", "policy_names", "preset_names",
]
