"""Evaluate agents on every dialogue of a corpus split with several seeds, resumably.

:func:`evaluate` expands (agent, dialogue, window, seed) into
:class:`~haru_sim.evaluation.spec.EpisodeSpec` and hands them to :func:`run_specs`, which
resolves each once (:mod:`haru_sim.evaluation.spec`) and appends one JSON line per finished
episode to ``results.jsonl`` as it finishes (:mod:`haru_sim.evaluation.results`). A killed run
is resumed by calling it again with the same ``out_dir``: entries whose key is already in the
file are skipped (the key covers the agent's resolved parameters and every environment setting,
so a changed preset re-runs).

With ``workers > 1`` episodes run in a ``spawn`` process pool (MuJoCo and renderers must be
created inside each worker, never inherited through a fork); with 1 they run in this process.
An episode that fails (a bad session file, a missing model) does not stop the others: at the
end :class:`EpisodesFailed` names every failed (agent, dialogue, seed) with its error, and the
records of the finished episodes are in the file. Then the tables of
:mod:`haru_sim.evaluation.report` are written beside the results: ``summary.md``,
``summary.csv``, ``summary.json``.
"""

from __future__ import annotations

import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from haru_sim.errors import ConfigError, HaruSimError
from haru_sim.evaluation.engine import Engine, WorkerDied, get_engine
from haru_sim.evaluation.report import (
    HeadroomRow,
    MetricRow,
    headroom,
    headroom_markdown,
    summarize,
    title_of,
    to_markdown,
    write_headroom,
    write_tables,
)
from haru_sim.evaluation.results import ResultsWriter, read_results, repair_tail
from haru_sim.evaluation.runner import dialogue_ids, run_episode
from haru_sim.evaluation.spec import EpisodeSpec, ResolvedSpec, SpecResolver
from haru_sim.evaluation.windows import Windows, check_mode, plan_windows

RESULTS = "results.jsonl"
#: The agent the differences are paired against when none is named: the first of these that
#: is evaluated (the tuned reactive baseline before the untuned one), else no differences.
BASELINE_PREFERENCE: tuple[str, ...] = ("reactive_tuned", "reactive")
DEFAULT_BASELINE = "reactive"
#: The agent whose headroom over the baseline is shared out when none is named.
DEFAULT_BOUND = "ceiling"
#: How many failed episodes an :class:`EpisodesFailed` message lists one by one.
_LISTED_FAILURES = 10

EpisodeFn = Callable[[ResolvedSpec], dict[str, Any]]

__all__ = ["RESULTS", "EpisodeFailure", "EpisodesFailed", "EvaluationResult", "build_specs",
           "check_max_dialogues", "check_seeds", "check_workers", "evaluate", "read_results",
           "repair_tail", "run_specs", "select_dialogues"]


# --- checks of the user's choices ---------------------------------------------------------------

def _is_int(x: Any) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def check_seeds(seeds: Sequence[Any], option: str = "seeds") -> list[int]:
    """The seeds as a list of distinct non-negative integers, or a ConfigError naming ``option``."""
    seeds = list(seeds)
    if not seeds:
        raise ConfigError(f"{option}: no seeds given", field=option)
    bad = [s for s in seeds if not _is_int(s) or s < 0]
    if bad:
        raise ConfigError(f"{option}: seeds must be non-negative integers, got {bad}", field=option)
    dup = sorted({s for s in seeds if seeds.count(s) > 1})
    if dup:
        raise ConfigError(f"{option}: seed(s) {dup} given more than once (each episode would be "
                          "counted twice)", field=option)
    return [int(s) for s in seeds]


def check_max_dialogues(n: Any, option: str = "max_dialogues") -> int | None:
    """None (every dialogue) or a positive integer, else a ConfigError naming ``option``."""
    if n is None:
        return None
    if not _is_int(n) or n < 1:
        raise ConfigError(f"{option} must be a positive integer (or left out for every "
                          f"dialogue), got {n!r}", field=option)
    return int(n)


def check_workers(n: Any, option: str = "workers") -> int:
    if not _is_int(n) or n < 1:
        raise ConfigError(f"{option} must be a positive integer, got {n!r}", field=option)
    return int(n)


# --- running specs -----------------------------------------------------------------------------

@dataclass(frozen=True)
class EpisodeFailure:
    """An episode that raised instead of returning its record (it is not in the results)."""

    key: str
    label: str  # "agent on dialogue (seed s)"
    error: str  # the exception's type name
    message: str
    traceback: str | None = None  # for errors other than the typed ones (a bug)

    def line(self) -> str:
        return f"{self.label}: {self.error}: {self.message}"


class EpisodesFailed(HaruSimError):
    """Some episodes failed; the others are in the results file (a rerun retries the failed)."""

    def __init__(self, failures: Sequence[EpisodeFailure], done: int, total: int,
                 results: Path, note: str = ""):
        self.failures = list(failures)
        self.results = results
        lines = [f.line() for f in self.failures[:_LISTED_FAILURES]]
        if len(self.failures) > _LISTED_FAILURES:
            lines.append(f"... and {len(self.failures) - _LISTED_FAILURES} more")
        bug = next((f for f in self.failures if f.traceback), None)
        if bug is not None:
            lines.append(f"worker traceback of {bug.label} (not a typed error, so probably a "
                         f"bug):\n{bug.traceback.rstrip()}")
        head = (f"{len(self.failures)} of {total} episode(s) failed{note}; {done} finished "
                f"and are in {results} (rerun with the same output folder to retry only the "
                "failed ones)")
        super().__init__("\n  ".join([head, *lines]))

    def __reduce__(self):
        return _rebuild_episodes_failed, (str(self), self.failures, self.results)


def _rebuild_episodes_failed(message: str, failures: list[EpisodeFailure], results: Path):
    exc = EpisodesFailed.__new__(EpisodesFailed)
    HaruSimError.__init__(exc, message)
    exc.failures, exc.results = failures, results
    return exc


class GuardedEpisode:
    """``episode_fn`` made safe to run in a worker: an exception becomes an
    :class:`EpisodeFailure` (plain strings, so it always crosses the process boundary, and the
    pool keeps running the other episodes)."""

    def __init__(self, episode_fn: EpisodeFn):
        self.episode_fn = episode_fn

    def __call__(self, spec: ResolvedSpec) -> dict[str, Any] | EpisodeFailure:
        try:
            return self.episode_fn(spec)
        except HaruSimError as exc:
            return EpisodeFailure(spec.key, spec.label, type(exc).__name__, str(exc))
        except Exception as exc:  # noqa: BLE001  (reported with its traceback, not lost)
            return EpisodeFailure(spec.key, spec.label, type(exc).__name__, str(exc),
                                  traceback.format_exc())


def run_specs(specs: Sequence[EpisodeSpec | ResolvedSpec], results_path: str | Path, *,
              workers: int = 1, progress: bool = True, episode_fn: EpisodeFn = run_episode,
              desc: str = "episodes", engine: str | Engine | None = None) -> list[dict]:
    """Run the specs not yet in ``results_path``; return the records of all specs, in order.

    Each spec is resolved once, here; ``episode_fn`` receives the
    :class:`~haru_sim.evaluation.spec.ResolvedSpec` (it must be a module-level function when
    ``workers > 1``: it is pickled). Records are appended as episodes finish. Episodes that
    raise are collected while the others go on; then :class:`EpisodesFailed` names each
    (agent, dialogue, seed) with its error, and the finished records stay in the file."""
    from tqdm import tqdm

    workers = check_workers(workers)
    path = Path(results_path)
    resolved = SpecResolver().all(specs)
    keys = [r.key for r in resolved]
    done = read_results(path)
    todo = list({r.key: r for r in resolved if r.key not in done}.values())  # identical run once
    bar = tqdm(total=len(set(keys)), initial=len(set(keys)) - len(todo), desc=desc,
               unit="episode", disable=not progress, dynamic_ncols=True)
    failures: list[EpisodeFailure] = []
    note = ""
    with ResultsWriter(path) as out:
        try:
            for rec in get_engine(engine).imap_unordered(GuardedEpisode(episode_fn), todo, workers):
                if isinstance(rec, EpisodeFailure):
                    failures.append(rec)
                else:
                    out.write(rec)
                    done[rec["key"]] = rec
                bar.update(1)
        except WorkerDied as exc:
            # Every episode without a record is named: the pool cannot say which one it was.
            failed = {f.key for f in failures}
            failures += [EpisodeFailure(r.key, r.label, "WorkerDied", str(exc))
                         for r in todo if r.key not in done and r.key not in failed]
            note = " (a worker process died)"
        finally:
            bar.close()
    if failures:
        raise EpisodesFailed(failures, sum(k in done for k in set(keys)), len(set(keys)), path,
                             note)
    return [done[k] for k in keys]


@dataclass
class EvaluationResult:
    records: list[dict]
    rows: list[MetricRow]
    paths: dict[str, Path] = field(default_factory=dict)
    baseline: str = DEFAULT_BASELINE
    meta: dict[str, Any] = field(default_factory=dict)
    headroom: list[HeadroomRow] = field(default_factory=list)
    bound: str | None = None

    def markdown(self) -> str:
        text = to_markdown(self.rows, self.baseline, title_of(self.meta) if self.meta else None)
        if self.headroom and self.bound is not None:
            text += "\n" + headroom_markdown(self.headroom, self.baseline, self.bound)
        return text


def build_specs(agents: Sequence[str], dialogues: Sequence[str], seeds: Sequence[int], *,
                preset: str = "default", corpus: str | None = None, split: str = "test",
                overrides: dict[str, Any] | None = None, tag: str = "",
                agent_params: dict[str, Any] | None = None,
                windows: Windows | None = None) -> list[EpisodeSpec]:
    """Every (agent, dialogue, window, seed). ``windows``: each dialogue's window starts
    (:func:`~haru_sim.evaluation.windows.plan_windows`; None: one window drawn per seed)."""
    return [EpisodeSpec(agent=a, dialogue_id=d, seed=int(s), preset=preset, corpus=corpus,
                        split=split, env_overrides=dict(overrides or {}),
                        agent_params=dict(agent_params or {}), tag=tag, start_s=w)
            for a in agents for d in dialogues
            for w in ([None] if windows is None else windows.get(d, [None])) for s in seeds]


def select_dialogues(dialogues: Sequence[str] | None, max_dialogues: int | None, *,
                     preset: str, corpus: str | None, split: str,
                     overrides: dict[str, Any] | None) -> list[str]:
    """The dialogues to run: ``dialogues`` (default: the split's), the first ``max_dialogues``."""
    n = check_max_dialogues(max_dialogues)
    if dialogues is None:
        dialogues = dialogue_ids(preset, corpus, split, overrides)
    dialogues = list(dialogues)[:n] if n is not None else list(dialogues)
    if not dialogues:
        raise ConfigError(f"no dialogues in split {split!r}")
    return dialogues


def evaluate(agents: Sequence[str], preset: str = "default", corpus: str | None = None,
             split: str = "test", seeds: Sequence[int] = (0, 1, 2),
             out_dir: str | Path = "out/evaluate", *, workers: int = 1,
             overrides: dict[str, Any] | None = None, max_dialogues: int | None = None,
             baseline: str | None = None, progress: bool = True, n_boot: int = 2000,
             episode_fn: EpisodeFn = run_episode, dialogues: Sequence[str] | None = None,
             engine: str | Engine | None = None, windows: str = "disjoint",
             max_windows: int | None = None, bound: str | None = None) -> EvaluationResult:
    """Run every agent on every window of every dialogue of ``split`` with every seed; write
    the results and the tables under ``out_dir``. ``overrides`` are environment parameters
    (``--set``). ``windows``: "disjoint" (each dialogue tiled into windows that do not
    overlap, every seed on each) or "drawn" (see :mod:`haru_sim.evaluation.windows`).
    ``baseline`` is the agent the differences are paired against; it must be one of
    ``agents`` (None: ``reactive_tuned``, else ``reactive``, when evaluated; else no
    differences). ``bound``: the
    agent whose headroom over the baseline the other agents' shares are of (``headroom.md``;
    None: ``ceiling`` when it is evaluated with the baseline)."""
    check_mode(windows)
    if not agents:
        raise ConfigError("no agents given", field="agents")
    seeds = check_seeds(seeds)
    workers = check_workers(workers)
    resolver = SpecResolver()
    names = [resolver.agent(a).name for a in agents]  # fails early on an unknown agent
    if len(set(names)) != len(names):
        raise ConfigError(f"agents must have distinct names, got {names}", field="agents")
    if baseline is None:
        baseline = next((b for b in BASELINE_PREFERENCE if b in names), DEFAULT_BASELINE)
    elif baseline not in names:
        raise ConfigError(f"baseline {baseline!r} is not one of the evaluated agents {names}; "
                          "add it to the agents or choose one of them", field="baseline")
    if bound is None:
        bound = DEFAULT_BOUND if DEFAULT_BOUND in names else None
    elif bound not in names:
        raise ConfigError(f"bound {bound!r} is not one of the evaluated agents {names}",
                          field="bound")
    dialogues = select_dialogues(dialogues, max_dialogues, preset=preset, corpus=corpus,
                                 split=split, overrides=overrides)
    out = Path(out_dir)
    plan = plan_windows(dialogues, windows, preset=preset, corpus=corpus, split=split,
                        overrides=overrides, max_windows=max_windows)
    short = [d for d in dialogues if not plan.get(d, [None])]
    specs = resolver.all(build_specs(agents, dialogues, seeds, preset=preset, corpus=corpus,
                                     split=split, overrides=overrides, windows=plan))
    records = run_specs(specs, out / RESULTS, workers=workers, progress=progress,
                        episode_fn=episode_fn, desc="evaluate", engine=engine)
    rows = summarize(records, names, baseline=baseline, n_boot=n_boot)
    meta = {"preset": preset, "corpus": corpus, "split": split, "seeds": list(seeds),
            "agents": names, "dialogues": len(dialogues) - len(short), "windows": windows,
            "left_out_shorter_than_a_window": short,
            "episodes_per_agent": len(specs) // len(names), "overrides": overrides or {},
            "baseline": baseline,
            "response": sorted({str(r.get("response", "open_loop")) for r in records})}
    paths = write_tables(rows, out, baseline, meta)
    shares: list[HeadroomRow] = []
    if bound is not None and baseline in names and bound != baseline:
        shares = headroom(records, names, baseline, bound, n_boot=n_boot)
        paths.update(write_headroom(shares, out, baseline, bound, title_of(meta)))
    paths["results"] = out / RESULTS
    return EvaluationResult(records, rows, paths, baseline, meta, shares, bound)
