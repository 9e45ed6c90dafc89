"""Where the project's shipped files live.

The top-level ``assets/``, ``envs/`` and ``agents/`` folders sit beside the ``haru_sim`` package
in the repository (the README installs the package in editable mode). ``HARU_SIM_ROOT`` points
elsewhere when the package is used from a different checkout.
"""

from __future__ import annotations

import os
from pathlib import Path

REPO_ROOT = Path(os.environ.get("HARU_SIM_ROOT", Path(__file__).resolve().parents[1]))
ASSETS_DIR = REPO_ROOT / "assets"
HARU_DIR = ASSETS_DIR / "haru"
SCENE_XML = HARU_DIR / "scene.xml"
ROBOT_XML = HARU_DIR / "haru.xml"
ENVS_DIR = REPO_ROOT / "envs"
AGENTS_DIR = REPO_ROOT / "agents"
