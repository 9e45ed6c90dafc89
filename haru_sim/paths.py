"""Where the project's shipped files live, and where it caches what it builds.

The shipped folders ``assets/`` (robot and scene models, MM-VAP models), ``envs/`` (environment
presets) and ``agents/`` (agent specs) sit beside the ``haru_sim`` package in a checkout of the
repository. A wheel carries the same folders as package data, under ``haru_sim/_shipped/``
(symbolic links in the checkout that the wheel build copies through), so an installed package
finds them with :mod:`importlib.resources` and needs no checkout. The lookup, in order:

1. ``$HARU_SIM_ROOT``, a folder holding ``assets/``, ``envs/`` and ``agents/`` (another checkout);
2. the checkout around this package, when it has ``assets/`` (an editable install, or running
   from the source tree);
3. the package data ``haru_sim/_shipped`` (a regular install from a wheel).

``REPO_ROOT`` is that folder: relative paths in presets and agent specs (``assets/mmvap/...``)
are resolved under it. Nothing is ever written there (it may be a read-only site-packages);
what the project builds goes to :func:`cache_root`, and what a command writes goes where its
``--out`` says.
"""

from __future__ import annotations

import importlib.resources
import os
from pathlib import Path

#: The marker file that says a folder holds the shipped files.
_MARKER = Path("assets") / "haru" / "scene.xml"
_CHECKOUT = Path(__file__).resolve().parents[1]


def shipped_root(checkout: Path = _CHECKOUT, env: str | None = None) -> Path:
    """The folder holding ``assets/``, ``envs/`` and ``agents/`` (see the module docstring).

    Raises:
        FileNotFoundError: no candidate holds ``assets/haru/scene.xml`` (a broken install).
    """
    env = os.environ.get("HARU_SIM_ROOT") if env is None else env
    if env:
        return Path(env).expanduser()
    if (checkout / _MARKER).is_file():
        return checkout
    packaged = importlib.resources.files("haru_sim") / "_shipped"
    if packaged.joinpath(*_MARKER.parts).is_file():
        return Path(str(packaged))  # wheels install unpacked: a real folder
    raise FileNotFoundError(
        f"haru-sim's shipped files ({_MARKER}) are neither in the checkout {checkout} nor in the "
        f"package data {packaged}; reinstall the package (pip install haru-sim from a wheel or a "
        "checkout), or set HARU_SIM_ROOT to a checkout of the repository")


def in_checkout() -> bool:
    """Whether the shipped files come from a checkout of the repository (not a wheel)."""
    return (_CHECKOUT / _MARKER).is_file() or bool(os.environ.get("HARU_SIM_ROOT"))


def cache_root() -> Path:
    """Where the project caches what it builds on first use (the built-in corpus, face render
    tables): ``$HARU_SIM_CACHE`` if set, else the platform's user cache folder for haru-sim."""
    env = os.environ.get("HARU_SIM_CACHE")
    if env:
        return Path(env).expanduser()
    import platformdirs

    return Path(platformdirs.user_cache_dir("haru-sim"))


REPO_ROOT = shipped_root()
ASSETS_DIR = REPO_ROOT / "assets"
HARU_DIR = ASSETS_DIR / "haru"
SCENE_XML = HARU_DIR / "scene.xml"
ROBOT_XML = HARU_DIR / "haru.xml"
ENVS_DIR = REPO_ROOT / "envs"
AGENTS_DIR = REPO_ROOT / "agents"
#: The shipped audio+face MM-VAP (the built-in corpus's annotations and the demo use it).
MMVAP_AUDIO_FACE = ASSETS_DIR / "mmvap" / "synth_audio_face" / "model.pt"
