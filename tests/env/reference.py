"""Reference episodes: rewards, reward terms, observations and scores of fixed episodes.

``test_reference_episodes.py`` replays these cases and compares them with
``data/reference_episodes.json``, recorded before the environment was split into physics and
task, so a refactor that changes any step's reward or any score fails. To record anew (only
when a change of behaviour is intended, and say so in the commit)::

    .venv/bin/python tests/env/reference.py --write
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import sys
import tempfile
from pathlib import Path

import numpy as np


def _conftest():
    """tests/env/conftest.py's corpus builders, loaded by path (pytest's importlib mode has no
    tests package, and another folder's conftest may already be imported as "conftest")."""
    path = Path(__file__).resolve().parent / "conftest.py"
    spec = importlib.util.spec_from_file_location("_reference_tiny_corpus", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


DATA = Path(__file__).resolve().parent / "data" / "reference_episodes.json"
#: (name, env keyword arguments, reset seed). Full 24 s windows (every opportunity inside).
CASES: tuple[tuple[str, dict, int], ...] = (
    ("default", {}, 0),
    ("default", {}, 1),
    ("default", {}, 5),
    ("intervention_0.5", {"intervention_s": 0.5}, 2),
    ("dict", {"obs_mode": "dict"}, 3),
    ("discrete", {"action_mode": "discrete"}, 4),
    ("joint", {"action_mode": "joint"}, 6),
    ("kinematic", {"physics": "kinematic", "motor_rate_hz": 20.0}, 7),
    ("oracle", {"perception": "oracle"}, 8),
    ("va_only", {"perception": "va_only"}, 9),
    ("degraded", {"face_dropout": 0.3, "perception_latency_s": 0.1, "audio_snr_db": 10.0}, 10),
    ("window", {"episode_seconds": 10.0}, 11),
)


#: The MJCF's 2 ms physics step (the reference the default 10 ms step is held to): the MuJoCo
#: cases above at ``physics_timestep_s=0.002``, recorded in ``DATA_2MS`` (they equal the
#: recordings made when 2 ms was the default).
DATA_2MS = DATA.with_name("reference_episodes_2ms.json")
CASES_2MS: tuple[tuple[str, dict, int], ...] = tuple(
    (f"{name}_2ms", {**kw, "physics_timestep_s": 0.002}, seed) for name, kw, seed in CASES
    if name in ("default", "joint", "oracle") and seed in (0, 6, 8))


def actions(env, seed: int, n: int) -> list:
    """A mix of gaze changes and rare interventions (uniform random actions would ask to speak
    a third of the time and almost never hit an opportunity)."""
    rng = np.random.default_rng(seed)
    mode = env.config.action_mode
    out = []
    gaze = 2
    for _ in range(n):
        if rng.random() < 0.08:
            gaze = int(rng.integers(3))
        iv = int(rng.integers(1, 3)) if rng.random() < 0.04 else 0
        if mode == "multidiscrete":
            out.append(np.array([gaze, iv]))
        elif mode == "discrete":
            out.append(gaze * 3 + iv)
        else:
            a = rng.uniform(-1, 1, 9).astype(np.float32)
            a[7] = 1.0 if iv else -1.0
            a[8] = -0.5 if iv == 1 else 0.5
            out.append(a)
    return out


def obs_digest(obs) -> str:
    flat = (np.concatenate([np.asarray(v, np.float32).reshape(-1) for v in obs.values()])
            if isinstance(obs, dict) else np.asarray(obs, np.float32).reshape(-1))
    return flat.tobytes().hex()


def run_case(corpus_root: Path, annotations: Path, kw: dict, seed: int) -> dict:
    from haru_sim.env import HaruMediationEnv

    # Recorded before the people responded to the robot: compared open loop.
    env = HaruMediationEnv(corpus=str(corpus_root), annotations=str(annotations),
                           episode_seconds=kw.pop("episode_seconds", None),
                           response="open_loop", **kw)
    obs, info = env.reset(seed=seed)
    digest = hashlib.sha256(obs_digest(obs).encode())
    n = int(round(env.episode.duration_s / env.dt))
    rewards, terms, looked = [], [], []
    truncated = False
    for a in actions(env, seed, n):
        obs, reward, terminated, truncated, info = env.step(a)
        digest.update(obs_digest(obs).encode())
        rewards.append(reward)
        terms.append([info["reward_terms"][k] for k in sorted(info["reward_terms"])])
        looked.append(int(info["looked_at"]))
    assert truncated
    return {"dialogue_id": info["dialogue_id"], "start_s": env.episode.start_s,
            "rewards": rewards, "terms": terms, "looked_at": looked,
            "obs_sha256": digest.hexdigest(), "scores": info["episode_scores"]}


def run_all() -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        helpers = _conftest()
        corpus = helpers.write_tiny_corpus(Path(tmp) / "corpus")
        ann = helpers.write_fake_annotations(corpus, Path(tmp) / "annotations")
        return {f"{name}/seed{seed}": run_case(corpus.root, ann, dict(kw), seed)
                for name, kw, seed in CASES + CASES_2MS}


if __name__ == "__main__":
    if sys.argv[1:] != ["--write"]:
        raise SystemExit(__doc__)
    DATA.parent.mkdir(exist_ok=True)
    runs = run_all()
    for path, names in ((DATA, CASES), (DATA_2MS, CASES_2MS)):
        keys = {f"{name}/seed{seed}" for name, _, seed in names}
        path.write_text(json.dumps({k: v for k, v in runs.items() if k in keys},
                                   sort_keys=True) + "\n")
        print(f"wrote {path}")
