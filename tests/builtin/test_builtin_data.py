"""The built-in corpus: built on first use into the user cache, once, under a lock, and the
same bytes on every build. A tiny recipe keeps it quick; the real one differs only in size."""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from haru_sim.env import builtin_data
from haru_sim.env.builtin_data import BuiltinCorpus, corpus_dir, resolve_builtin
from haru_sim.env.config import load_config, resolve_path
from haru_sim.errors import ConfigError

pytestmark = [pytest.mark.render, pytest.mark.slow]

TINY = "BuiltinCorpus(minutes=0.4, dialogue_minutes=0.2, seed=3, fractions=(1.0, 0.0, 0.0))"
SCRIPT = textwrap.dedent(f"""
    from haru_sim.env import builtin_data
    from haru_sim.env.builtin_data import BuiltinCorpus
    builtin_data.BUILTIN["tiny"] = {TINY}
    import gymnasium as gym
    import haru_sim  # registers the env
    env = gym.make("haru_sim/Mediation-v0", corpus="builtin:tiny",
                   annotations="builtin:tiny/annotations", episode_seconds=5.0)
    obs, _ = env.reset(seed=0)
    env.step(env.action_space.sample())
    print("OK", obs.shape)
""")


def _run_two_at_once(cache: Path) -> list[subprocess.CompletedProcess]:
    env = {**os.environ, "HARU_SIM_CACHE": str(cache), "MUJOCO_GL": "egl"}
    procs = [subprocess.Popen([sys.executable, "-c", SCRIPT], env=env, text=True,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE) for _ in range(2)]
    out = []
    for p in procs:
        stdout, stderr = p.communicate(timeout=600)
        out.append(subprocess.CompletedProcess(p.args, p.returncode, stdout, stderr))
    return out


def _digest(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def test_gym_make_builds_once_under_a_lock_and_the_build_is_deterministic(tmp_path, monkeypatch):
    first, second = tmp_path / "cache1", tmp_path / "cache2"
    runs = _run_two_at_once(first)
    for r in runs:
        assert r.returncode == 0, r.stderr[-3000:]
        assert r.stdout.startswith("OK")
    builds = sum(r.stderr.count("building the built-in corpus builtin:tiny") for r in runs)
    assert builds == 1  # the other process waited on the lock and reused the folder
    monkeypatch.setenv("HARU_SIM_CACHE", str(first))
    monkeypatch.setitem(builtin_data.BUILTIN, "tiny", eval(TINY))
    root = corpus_dir("tiny")
    assert root.parent == first / "corpora" and not list(root.parent.glob("*.tmp-*"))
    files = _digest(root)
    assert "manifest.json" in files and "builtin.json" in files
    assert sum(n.startswith("annotations/") for n in files) == 2
    assert sum(n.endswith("faces_A.npz") for n in files) == 2
    # Resolving again reuses it (no build: nothing is started) and sub paths resolve inside.
    assert resolve_builtin("builtin:tiny/annotations") == root / "annotations"
    assert resolve_path("builtin:tiny") == root

    # A second build from nothing (another cache) writes the same bytes. It shares the first
    # cache's face render table (the table's own build is tested in tests/robot).
    (second / "faces").parent.mkdir(parents=True)
    (second / "faces").symlink_to(first / "faces", target_is_directory=True)
    again = subprocess.run([sys.executable, "-c", SCRIPT], text=True, capture_output=True,
                           env={**os.environ, "HARU_SIM_CACHE": str(second), "MUJOCO_GL": "egl"},
                           timeout=600)
    assert again.returncode == 0, again.stderr[-3000:]
    monkeypatch.setenv("HARU_SIM_CACHE", str(second))
    assert _digest(corpus_dir("tiny")) == files


def test_cache_location_names_and_leftovers(tmp_path, monkeypatch):
    monkeypatch.setenv("HARU_SIM_CACHE", str(tmp_path))
    assert corpus_dir("synth_small") == tmp_path / "corpora" / "synth_small-v4"
    with pytest.raises(ConfigError, match="unknown built-in corpus builtin:nope; valid: builtin:synth_small"):
        resolve_builtin("builtin:nope/annotations")
    monkeypatch.delenv("HARU_SIM_CACHE")
    assert builtin_data.cache_root().name == "haru-sim"
    # The shipped presets name the built-in corpus, so gym.make needs nothing else on disk.
    for preset in ("default", "high_latency", "slow_motors"):
        cfg = load_config(preset)
        assert cfg.corpus == "builtin:synth_small" and cfg.annotations == "builtin:synth_small/annotations"
    assert load_config("synth60").corpus == "corpora/synth60"


def test_a_failed_build_leaves_nothing_half_written(tmp_path, monkeypatch):
    monkeypatch.setenv("HARU_SIM_CACHE", str(tmp_path))
    # A recipe the synthesiser rejects: the child fails, nothing is left at the target.
    monkeypatch.setitem(builtin_data.BUILTIN, "bad", BuiltinCorpus(minutes=-1.0, dialogue_minutes=0.1))
    stale = tmp_path / "corpora" / f"bad-v{BuiltinCorpus.version}.tmp-1"
    stale.mkdir(parents=True)
    with pytest.raises(ConfigError, match="building the built-in corpus builtin:bad failed"):
        resolve_builtin("builtin:bad")
    assert not corpus_dir("bad").exists() and not stale.exists()
    assert not list((tmp_path / "corpora").glob("bad-v*.tmp-*"))
