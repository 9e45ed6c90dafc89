"""The HaruMediation Gymnasium environment and its registration.

Importing this package registers ``haru_sim/Mediation-v0`` (no ``max_episode_steps``: the
environment truncates itself at the end of the dialogue window)::

    import gymnasium as gym
    import haru_sim.env  # or: gym.register_envs(haru_sim.env)
    env = gym.make("haru_sim/Mediation-v0", preset="default")
    envs = gym.make_vec("haru_sim/Mediation-v0", num_envs=64,  # N at once, in NumPy
                        vectorization_mode="vector_entry_point")

The observation and action layout is :mod:`haru_sim.mediation.contract`; the environment is a
shell over :mod:`haru_sim.env.physics` (MuJoCo) and :mod:`haru_sim.env.task` (no MuJoCo; it
imports without MuJoCo, which loads on the first use of ``HaruMediationEnv``); the vectorised
environment is :class:`haru_sim.env.vector.MediationVectorEnv`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import gymnasium

from haru_sim.env.config import EnvConfig, load_config, preset_names
from haru_sim.env.task import MediationTask, Sensed
from haru_sim.mediation.contract import ENV_ID

if TYPE_CHECKING:
    from haru_sim.env.mediation_env import HaruMediationEnv
    from haru_sim.env.physics import MediationPhysics
    from haru_sim.env.vector import MediationVectorEnv

if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="haru_sim.env.mediation_env:HaruMediationEnv",
                       vector_entry_point="haru_sim.env.vector:MediationVectorEnv")

# MuJoCo loads with the first use of the environment or the physics, so that the task
# (haru_sim.env.task) and the configs import without it.
_LAZY = {"HaruMediationEnv": "haru_sim.env.mediation_env", "MediationPhysics": "haru_sim.env.physics",
         "MediationVectorEnv": "haru_sim.env.vector"}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["ENV_ID", "EnvConfig", "HaruMediationEnv", "MediationPhysics", "MediationTask",
           "MediationVectorEnv", "Sensed", "load_config", "preset_names"]
