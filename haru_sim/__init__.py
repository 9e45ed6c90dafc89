"""haru-sim: a simulated embodied mediator (a MuJoCo Haru-like robot head between two people).

Importing this package makes offscreen rendering headless by default: where no display is
present and ``MUJOCO_GL`` is unset, it is set to ``egl`` before MuJoCo is imported. Set
``MUJOCO_GL`` yourself (``glfw``, ``osmesa``, ``egl``) to override it; the setting only takes
effect when it is made before ``mujoco`` is first imported.
"""

from __future__ import annotations

import os

if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"
# PyOpenGL must agree with MuJoCo on the platform, or EGL contexts fail in worker processes.
if os.environ.get("MUJOCO_GL") in ("egl", "osmesa") and "PYOPENGL_PLATFORM" not in os.environ:
    os.environ["PYOPENGL_PLATFORM"] = os.environ["MUJOCO_GL"]

__version__ = "0.1.0"

# Register the environment on import (Gymnasium 1.x reads no plugin entry points): users call
# ``gym.register_envs(haru_sim)`` and ``gym.make("haru_sim/Mediation-v0")``. The string entry
# point keeps MuJoCo and torch from being imported until an environment is made.
import gymnasium as _gymnasium  # noqa: E402

from haru_sim.mediation.contract import ENV_ID  # noqa: E402

if ENV_ID not in _gymnasium.registry:
    _gymnasium.register(id=ENV_ID, entry_point="haru_sim.env.mediation_env:HaruMediationEnv",
                        vector_entry_point="haru_sim.env.vector:MediationVectorEnv")
