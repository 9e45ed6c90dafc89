"""Data the environment builds itself on first use, so ``gym.make("haru_sim/Mediation-v0")``
works right after installing the package.

The default preset (and the other synthetic scenario presets) name ``corpus:
builtin:synth_small`` and ``annotations: builtin:synth_small/annotations``. A ``builtin:NAME``
path resolves (:func:`resolve_builtin`, called by ``haru_sim.env.config.resolve_path``) to a
folder of the user cache, which is built the first time it is asked for:

1. a synthetic corpus (``haru_sim.dialogue.synth``; :data:`BUILTIN` gives its length, session
   length, seed and splits), audio, voice activity, words, cue tracks;
2. the 25 fps face crops of every session (``haru_sim.robot.faces``, two worker processes),
   interpolated from the face render table (``haru_sim.robot.face_table``), which the first
   build on a machine renders into the same cache (about 10 s on two cores);
3. the shipped audio+face MM-VAP's outputs for every session, written by the same code as
   ``haru-sim vap annotate`` (``haru_sim.vap.evaluate.annotate``, one torch thread per
   process, two processes; :func:`annotate_sessions`) into ``annotations/``, so the default
   ``precomputed`` perception has its inputs.

It takes about half a minute on two cores (``synth_small``: 5 sessions of 63 s; 3 train, 1
validation, 1 test) and is deterministic. Its timing is the default one, fitted to Switchboard
(turns of about 10 s, a few long silences an hour), so its episodes hold few mediation
opportunities (the demo's corpus, preset ``mediation_rich``, is the one with many). A build
writes the same files, byte for byte, every time (tested). The bigger corpora ``make data``
writes (``corpora/synth60``, 60 minutes, for RL; ``corpora/synth_dominant``; both with the
mediation-rich timing) are named by the ``synth60`` and ``dominant_speaker`` presets.

Where: ``$HARU_SIM_CACHE`` if set, else ``platformdirs.user_cache_dir("haru-sim")``
(:func:`haru_sim.paths.cache_root`); the corpus
is ``<cache>/corpora/<name>-v<version>/`` (the version changes when the recipe does, so an old
cache is never read as a new one).

Safe when several processes ask at once (vectorised envs, parallel evaluation): the build holds
a file lock (``filelock``) next to the target; it writes into a temporary folder and renames it
into place only when complete, so a folder at the target path is always a whole corpus, and a
process that waited on the lock finds it there and reuses it. A killed build leaves only a
temporary folder, removed by the next build. The build runs in a child process
(``python -m haru_sim.env.builtin_data build``) so its worker processes never re-import the
caller's script, and the caller's torch threads and OpenGL state are left alone; its progress
bars go to the caller's standard error.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import shutil
import subprocess
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

from haru_sim.errors import ConfigError
from haru_sim.paths import MMVAP_AUDIO_FACE, cache_root

PREFIX = "builtin:"
MODEL = MMVAP_AUDIO_FACE  # package data (haru_sim.paths), so a wheel install builds it too
STAMP = "builtin.json"  # written last inside the temporary folder: the recipe and the file list
LOCK_TIMEOUT_S = 1800.0


@dataclass(frozen=True)
class BuiltinCorpus:
    """The recipe of one built-in corpus (see the module docstring)."""

    minutes: float
    dialogue_minutes: float
    seed: int = 0
    fractions: tuple[float, float, float] = (0.6, 0.2, 0.2)
    face_size: int = 64
    version: int = 1


#: The built-in corpora by name. Dialogues are a little over the presets' 60 s episodes.
BUILTIN: dict[str, BuiltinCorpus] = {
    "synth_small": BuiltinCorpus(minutes=5.25, dialogue_minutes=1.05, seed=0,
                                 # v2: annotations carry p_silence; face crops interpolated
                                 # from the render table (haru_sim.robot.face_table).
                                 # v3: the default timing fitted to Switchboard train (turns
                                 # of about 10 s, few long silences; haru_sim.dialogue.synth.fit)
                                 # v4: and its backchannel rate rescaled to Switchboard's
                                 version=4),
}


def is_builtin(value: str | Path) -> bool:
    return str(value).startswith(PREFIX)


def corpus_dir(name: str) -> Path:
    """Where corpus ``name`` lives (built or not)."""
    return cache_root() / "corpora" / f"{name}-v{_recipe(name).version}"


def _recipe(name: str) -> BuiltinCorpus:
    if name not in BUILTIN:
        raise ConfigError(f"unknown built-in corpus {PREFIX}{name}; valid: "
                          f"{', '.join(PREFIX + n for n in sorted(BUILTIN))}")
    return BUILTIN[name]


def resolve_builtin(value: str) -> Path:
    """``builtin:NAME[/sub/path]`` -> that path inside corpus NAME, built first if needed."""
    rest = str(value)[len(PREFIX):]
    name, _, sub = rest.partition("/")
    root = ensure_built(name)
    return root / sub if sub else root


def is_built(name: str) -> bool:
    return (corpus_dir(name) / STAMP).is_file()


def ensure_built(name: str) -> Path:
    """The folder of built-in corpus ``name``, building it (once, under a lock) if absent."""
    from filelock import FileLock, Timeout

    recipe = _recipe(name)
    target = corpus_dir(name)
    if (target / STAMP).is_file():
        return target
    target.parent.mkdir(parents=True, exist_ok=True)
    lock = FileLock(str(target) + ".lock")
    try:
        with lock.acquire(timeout=LOCK_TIMEOUT_S):
            if (target / STAMP).is_file():  # another process built it while we waited
                return target
            _build_in_child(name, recipe, target)
    except Timeout:
        raise ConfigError(f"{target}: waited {LOCK_TIMEOUT_S:g} s for another process building "
                          f"the built-in corpus (lock {lock.lock_file}); remove the lock file "
                          "if no such process is running") from None
    return target


def _build_in_child(name: str, recipe: BuiltinCorpus, target: Path) -> None:
    for stale in target.parent.glob(f"{target.name}.tmp-*"):
        shutil.rmtree(stale, ignore_errors=True)  # a killed build's leftovers (we hold the lock)
    if target.exists():
        shutil.rmtree(target)  # a folder without its stamp is not a corpus
    tmp = target.parent / f"{target.name}.tmp-{os.getpid()}"
    print(f"haru-sim: building the built-in corpus {PREFIX}{name} in {target} (first use only; "
          f"about half a minute on two cores)", file=sys.stderr, flush=True)
    cmd = [sys.executable, "-m", "haru_sim.env.builtin_data", "build", "--out", str(tmp),
           "--recipe", json.dumps(asdict(recipe))]
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    done = subprocess.run(cmd, env=env)
    if done.returncode != 0 or not (tmp / STAMP).is_file():
        shutil.rmtree(tmp, ignore_errors=True)
        raise ConfigError(f"building the built-in corpus {PREFIX}{name} failed (exit status "
                          f"{done.returncode}; the messages above say why)")
    os.replace(tmp, target)


def build(recipe: BuiltinCorpus, out: Path) -> Path:
    """Write the corpus of ``recipe`` with faces and annotations into ``out`` (a new folder).

    Runs in this process (and its workers); :func:`ensure_built` calls it through a child
    process. The stamp file is written last.
    """
    from haru_sim.dialogue.synth import SynthConfig, synthesize_corpus
    from haru_sim.robot.faces import render_session_faces

    if not MODEL.is_file():
        raise ConfigError(f"{MODEL}: the shipped audio+face MM-VAP model is missing (the "
                          "built-in corpus's annotations are its outputs); reinstall haru-sim, "
                          "or set HARU_SIM_ROOT to a checkout of the repository")
    out = Path(out)
    if out.exists():
        raise ConfigError(f"{out}: already exists; build() writes a new folder")
    from tqdm import tqdm

    corpus = synthesize_corpus(out, recipe.minutes, seed=recipe.seed,
                               config=SynthConfig(dialogue_minutes=recipe.dialogue_minutes),
                               workers=2, progress=True, fractions=recipe.fractions)
    sessions = corpus.sessions
    with tqdm(total=len(sessions), desc="face crops", unit="session") as bar:
        render_session_faces([out / s for s in sessions], size=recipe.face_size, workers=2,
                             progress=lambda: bar.update(1))
    with tqdm(total=len(sessions), desc="annotate", unit="session") as bar:
        annotate_sessions(out, MODEL, out / "annotations", sessions, workers=2,
                          progress=lambda n: bar.update(n))
    files = sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file())
    (out / STAMP).write_text(json.dumps({"recipe": asdict(recipe), "model": MODEL.name,
                                         "files": files}, indent=1) + "\n")
    return out


def _annotate_part(job: tuple[str, str, str, list[str]]) -> int:
    import torch

    from haru_sim.dialogue.corpus import Corpus
    from haru_sim.vap.evaluate import annotate
    from haru_sim.vap.model import load_model

    corpus_dir, model_path, out, sessions = job
    torch.set_num_threads(1)  # `vap annotate`'s default, and one fixed order of float sums
    corpus = Corpus.open(corpus_dir)
    return len(annotate(load_model(model_path)[0], (corpus[s] for s in sessions), out).written)


def annotate_sessions(corpus: str | Path, model: str | Path, out: str | Path,
                      sessions: list[str], *, workers: int = 2, progress=None) -> int:
    """What ``haru-sim vap annotate`` writes for ``sessions`` of ``corpus`` (the same function,
    one torch thread per process, so the same bytes), the sessions shared by ``workers`` spawn
    processes; ``progress(n)`` after each part. Returns how many files were written."""
    import multiprocessing as mp

    if not Path(model).is_file():
        raise ConfigError(f"{model}: model file not found")
    parts = [p for p in (sessions[i::workers] for i in range(max(1, workers))) if p]
    jobs = [(str(corpus), str(model), str(out), part) for part in parts]
    written = 0
    with mp.get_context("spawn").Pool(max(1, len(jobs))) as pool:
        for job, n in zip(jobs, pool.imap(_annotate_part, jobs), strict=True):
            written += n
            if progress is not None:
                progress(len(job[3]))
        pool.close()  # let the workers exit on their own (terminate() leaks their semaphores)
        pool.join()
    return written


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m haru_sim.env.builtin_data",
                                     description="build a built-in corpus (see the module docstring)")
    sub = parser.add_subparsers(dest="command", required=True)
    b = sub.add_parser("build", help="write one corpus into a new folder")
    b.add_argument("--out", type=Path, required=True)
    b.add_argument("--recipe", required=True, help="a BuiltinCorpus as JSON")
    args = parser.parse_args(argv)
    fields = json.loads(args.recipe)
    fields["fractions"] = tuple(fields.get("fractions", BuiltinCorpus.fractions))
    with contextlib.redirect_stdout(sys.stderr):  # the caller's stdout stays its own
        build(BuiltinCorpus(**fields), args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
