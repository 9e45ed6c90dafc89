"""What the package needs at run time ships inside it: the shipped folders resolve from the package
data (importlib.resources) when there is no checkout, and a wheel built from this tree carries
them and works unpacked, away from the checkout."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import pytest

from haru_sim import paths

ROOT = Path(__file__).resolve().parents[2]
# What the default environment, its built-in corpus and the demo read at run time.
RUNTIME_FILES = ["assets/haru/scene.xml", "assets/haru/haru.xml", "envs/default.yaml",
                 "assets/mmvap/synth_audio_face/model.pt", "agents/reactive.yaml",
                 "agents/mmvap.yaml", "agents/oracle.yaml"]


def test_lookup_order_env_then_checkout_then_package_data(tmp_path):
    assert paths.shipped_root(env=str(tmp_path)) == tmp_path
    assert paths.shipped_root(checkout=ROOT, env="") == ROOT
    packaged = paths.shipped_root(checkout=tmp_path / "no_checkout", env="")
    assert packaged == Path(paths.__file__).resolve().parent / "_shipped"
    for name in RUNTIME_FILES:
        assert (packaged / name).is_file(), name
    assert paths.MMVAP_AUDIO_FACE == paths.ASSETS_DIR / "mmvap" / "synth_audio_face" / "model.pt"


def test_cache_root_follows_the_override(tmp_path, monkeypatch):
    monkeypatch.setenv("HARU_SIM_CACHE", str(tmp_path))
    assert paths.cache_root() == tmp_path
    monkeypatch.delenv("HARU_SIM_CACHE")
    assert paths.cache_root().name == "haru-sim"


def _copy_source(dest: Path) -> Path:
    """The files a wheel is built from (not the shared checkout itself: no build/ left there)."""
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info")
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, dest / name)
    for name in ("haru_sim", "assets", "envs", "agents"):
        shutil.copytree(ROOT / name, dest / name, symlinks=True, ignore=ignore)
    return dest


@pytest.mark.slow
def test_a_wheel_carries_the_shipped_files_and_runs_without_the_checkout(tmp_path):
    (tmp_path / "src").mkdir()
    src = _copy_source(tmp_path / "src")
    built = subprocess.run([sys.executable, "-m", "pip", "wheel", str(src), "--no-deps",
                            "--no-build-isolation", "-q", "-w", str(tmp_path / "dist")],
                           capture_output=True, text=True, timeout=300)
    assert built.returncode == 0, built.stderr[-3000:]
    wheel = next((tmp_path / "dist").glob("haru_sim-*.whl"))
    with zipfile.ZipFile(wheel) as z:
        names = set(z.namelist())
        for name in RUNTIME_FILES:
            assert f"haru_sim/_shipped/{name}" in names, name
        z.extractall(tmp_path / "site")
    # Imported from the unpacked wheel (first on the path), from a folder with no checkout.
    script = textwrap.dedent("""
        import haru_sim, haru_sim.paths as p
        from pathlib import Path
        from haru_sim.env.config import load_config
        from haru_sim.robot.scene import HaruScene
        from haru_sim.policies.base import load_agent
        site = Path(r"{site}")
        assert Path(haru_sim.__file__).is_relative_to(site), haru_sim.__file__
        assert p.REPO_ROOT == site / "haru_sim" / "_shipped", p.REPO_ROOT
        assert not p.in_checkout()
        assert load_config("default").corpus == "builtin:synth_small"
        assert p.MMVAP_AUDIO_FACE.is_file()
        HaruScene()
        load_agent("mmvap").build()
        print("OK")
    """).format(site=tmp_path / "site")
    env = {k: v for k, v in os.environ.items() if k != "HARU_SIM_ROOT"}
    env["PYTHONPATH"] = str(tmp_path / "site")
    run = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0 and run.stdout.strip() == "OK", run.stderr[-3000:]
