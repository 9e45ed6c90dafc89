"""Evaluate agents on every dialogue of a corpus split with several seeds, resumably.

:func:`evaluate` expands (agent, dialogue, seed) into :class:`~haru_sim.evaluation.runner.EpisodeSpec`
and hands them to :func:`run_specs`, which appends one JSON line per finished episode to
``results.jsonl`` as it finishes (flushed at once). A killed run is resumed by calling it again
with the same ``out_dir``: entries whose key is already in the file are skipped (the key covers
the agent's resolved parameters and every environment setting, so a changed preset re-runs).
A half-written last line from a kill is cut off before appending.

With ``workers > 1`` episodes run in a ``spawn`` process pool (MuJoCo and renderers must be
created inside each worker, never inherited through a fork); with 1 they run in this process.
Then the tables of :mod:`haru_sim.evaluation.report` are written beside the results:
``summary.md``, ``summary.csv``, ``summary.json``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from haru_sim.errors import ConfigError
from haru_sim.evaluation.engine import Engine, get_engine
from haru_sim.evaluation.report import MetricRow, summarize, title_of, to_markdown, write_tables
from haru_sim.evaluation.runner import EpisodeSpec, dialogue_ids, run_episode
from haru_sim.policies.base import load_agent

RESULTS = "results.jsonl"

EpisodeFn = Callable[[EpisodeSpec], dict[str, Any]]


def read_results(path: str | Path) -> dict[str, dict]:
    """key -> record of a results file; unreadable lines (a kill mid-write) are ignored."""
    p = Path(path)
    out: dict[str, dict] = {}
    if not p.is_file():
        return out
    for line in p.read_text().splitlines():
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(rec, dict) and "key" in rec:
            out[rec["key"]] = rec
    return out


def _cut_partial_line(path: Path) -> None:
    """Drop a trailing line without its newline, so appended records start on a fresh line."""
    if not path.is_file() or path.stat().st_size == 0:
        return
    data = path.read_bytes()
    if data.endswith(b"\n"):
        return
    cut = data.rfind(b"\n") + 1
    with path.open("r+b") as fh:
        fh.truncate(cut)


def run_specs(specs: Sequence[EpisodeSpec], results_path: str | Path, *, workers: int = 1,
              progress: bool = True, episode_fn: EpisodeFn = run_episode,
              desc: str = "episodes", engine: str | Engine | None = None) -> list[dict]:
    """Run the specs not yet in ``results_path``; return the records of all specs, in order.

    ``episode_fn`` must be a module-level function when ``workers > 1`` (it is pickled)."""
    from tqdm import tqdm

    path = Path(results_path)
    path.parent.mkdir(parents=True, exist_ok=True)
    keys = [s.key() for s in specs]
    done = read_results(path)
    todo = [s for s, k in zip(specs, keys, strict=True) if k not in done]
    todo = list({s.key(): s for s in todo}.values())  # identical specs run once
    _cut_partial_line(path)
    bar = tqdm(total=len(specs), initial=len(specs) - len(todo), desc=desc, unit="episode",
               disable=not progress, dynamic_ncols=True)
    with path.open("a") as fh:
        def record(rec: dict) -> None:
            fh.write(json.dumps(rec) + "\n")
            fh.flush()
            os.fsync(fh.fileno())
            done[rec["key"]] = rec
            bar.update(1)

        for rec in get_engine(engine).imap_unordered(episode_fn, todo, workers):
            record(rec)
    bar.close()
    return [done[k] for k in keys]


@dataclass
class EvaluationResult:
    records: list[dict]
    rows: list[MetricRow]
    paths: dict[str, Path] = field(default_factory=dict)
    baseline: str = "reactive"

    meta: dict[str, Any] = field(default_factory=dict)

    def markdown(self) -> str:
        return to_markdown(self.rows, self.baseline, title_of(self.meta) if self.meta else None)


def build_specs(agents: Sequence[str], dialogues: Sequence[str], seeds: Sequence[int], *,
                preset: str = "default", corpus: str | None = None, split: str = "test",
                overrides: dict[str, Any] | None = None, tag: str = "",
                agent_params: dict[str, Any] | None = None) -> list[EpisodeSpec]:
    return [EpisodeSpec(agent=a, dialogue_id=d, seed=int(s), preset=preset, corpus=corpus,
                        split=split, env_overrides=dict(overrides or {}),
                        agent_params=dict(agent_params or {}), tag=tag)
            for a in agents for d in dialogues for s in seeds]


def evaluate(agents: Sequence[str], preset: str = "default", corpus: str | None = None,
             split: str = "test", seeds: Sequence[int] = (0, 1, 2),
             out_dir: str | Path = "out/evaluate", *, workers: int = 1,
             overrides: dict[str, Any] | None = None, max_dialogues: int | None = None,
             baseline: str = "reactive", progress: bool = True, n_boot: int = 2000,
             episode_fn: EpisodeFn = run_episode, dialogues: Sequence[str] | None = None,
             engine: str | Engine | None = None) -> EvaluationResult:
    """Run every agent on every dialogue of ``split`` with every seed; write the results and
    the tables under ``out_dir``. ``overrides`` are environment parameters (``--set``)."""
    if not agents:
        raise ConfigError("no agents given")
    if not seeds:
        raise ConfigError("no seeds given")
    names = [load_agent(a).name for a in agents]  # fails early on an unknown agent
    if len(set(names)) != len(names):
        raise ConfigError(f"agents must have distinct names, got {names}")
    if dialogues is None:
        dialogues = dialogue_ids(preset, corpus, split, overrides)
    dialogues = list(dialogues)[:max_dialogues] if max_dialogues else list(dialogues)
    if not dialogues:
        raise ConfigError(f"no dialogues in split {split!r}")
    out = Path(out_dir)
    specs = build_specs(agents, dialogues, seeds, preset=preset, corpus=corpus, split=split,
                        overrides=overrides)
    records = run_specs(specs, out / RESULTS, workers=workers, progress=progress,
                        episode_fn=episode_fn, desc="evaluate", engine=engine)
    rows = summarize(records, names, baseline=baseline, n_boot=n_boot)
    meta = {"preset": preset, "corpus": corpus, "split": split, "seeds": list(seeds),
            "agents": names, "dialogues": len(dialogues), "overrides": overrides or {},
            "baseline": baseline}
    paths = write_tables(rows, out, baseline, meta)
    paths["results"] = out / RESULTS
    return EvaluationResult(records, rows, paths, baseline, meta)
