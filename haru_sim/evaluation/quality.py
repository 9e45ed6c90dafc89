"""How good must perception be? The perception-quality curve and the latency map (``haru-sim quality``).

The mediator and the tuned reactive baseline run on the same dialogues, windows and seeds
behind **calibrated perception** (:mod:`haru_sim.vap.calibrated`: MM-VAP outputs of a chosen
quality simulated from the true future, ``perception: calibrated``) at a ladder of qualities
from chance (``ladder:0``) to the oracle (``ladder:1``), and every mediation metric of the
scorer is reported at each point with the paired difference (mediator - baseline) and its
cluster bootstrap interval over dialogues (:func:`haru_sim.evaluation.report.summarize`).

1. **Quality curve** (:func:`run_quality`, ``quality_curve.{csv,png,md}``): the ladder points,
   some of the shipped calibrated points (the seed paper's backbones, as fitted on Switchboard
   training calls), the VA-only model (the preset's own ``va_only`` perception), the oracle
   (the mediator's rules on the true future, online) and the ceiling (the scorer's ground
   truth) as markers. Each calibrated point is placed on the quality axis by its **measured**
   event scores (S/H, S-pred, BC-pred weighted F1) on the curve's own validation calls with
   thresholds tuned on training calls (:func:`perception_scores`), the VA-only model likewise.
2. **Latency map** (``quality_latency.{csv,png,md}``): the gain over quality x
   ``perception_latency_s`` on a subset of the calls.

**Nothing reported is tuned on the reported split.** At every (quality, latency) the
mediator's thresholds are tuned by :func:`haru_sim.evaluation.tune.tune` (a small documented
grid, :data:`MEDIATOR_GRID`, on a handful of training calls) and the tuned preset is cached
with its provenance (``agents/quality/<name>.yaml``; reused when its provenance matches, so
a rerun tunes nothing). The baseline is the Switchboard-tuned reactive preset at latency 0;
at each latency above 0 it is re-tuned the same way (:data:`BASELINE_GRID`), because a
delayed voice activity changes the silence it should wait for.

Every episode goes through :func:`haru_sim.evaluation.evaluate.run_specs` into one
``results.jsonl`` (the tuning episodes into ``tune/<name>/``), so a killed run resumes where it
stopped; the tables are rewritten from the records after each phase.
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from haru_sim.errors import ConfigError
from haru_sim.evaluation.evaluate import (
    EpisodeFn,
    build_specs,
    check_seeds,
    check_workers,
    run_specs,
    select_dialogues,
)
from haru_sim.evaluation.report import METRICS, MetricRow, summarize
from haru_sim.evaluation.runner import run_episode
from haru_sim.evaluation.spec import SpecResolver
from haru_sim.evaluation.tune import check_split, parse_objective, tune, write_tuned_preset
from haru_sim.evaluation.windows import plan_windows
from haru_sim.mediation.scoring import metric as metric_spec

RESULTS = "results.jsonl"
PERCEPTION = "perception.json"
#: The mediator's search grid at each quality: how sure a predicted shift must be before the
#: gaze moves (noisy predictions need a higher bar), how long voice activity must last before
#: the floor changes (the fallback when prediction is weak), and how sure "nobody will speak"
#: must be before a prompt.
MEDIATOR_GRID: dict[str, tuple[float, ...]] = {
    "shift_threshold": (0.7, 0.9),
    "hangover_s": (0.05, 0.2),
    "quiet_min_p_silence": (0.1, 0.5),
}
#: At latencies above 0 the mediator is re-tuned on a smaller grid (its hangover kept from the
#: latency-0 preset of the same quality).
MAP_MEDIATOR_GRID: dict[str, tuple[float, ...]] = {
    "shift_threshold": (0.7, 0.9),
    "quiet_min_p_silence": (0.1, 0.5),
}
#: The reactive baseline's grid (the one its Switchboard preset was tuned on).
BASELINE_GRID: dict[str, tuple[float, ...]] = {
    "hangover_s": (0.05, 0.2),
    "silence_threshold_s": (1.0, 1.5, 2.0),
}
#: Metrics the Markdown tables, the figure and the answer show (the CSV has every metric).
KEY_METRICS: tuple[str, ...] = (
    "gaze_correctness", "shift_within_quick", "false_gaze_shifts_per_min", "inappropriate_rate",
    "mediation_recall", "pre_empted_onsets",
)
EVENTS: tuple[str, ...] = ("S/H", "S-pred", "BC-pred")
KINDS: tuple[str, ...] = ("ladder", "backbone", "va_only", "oracle", "ceiling")
#: The shipped calibrated points fitted to the seed paper's reported backbones.
SHIPPED_BACKBONES: tuple[str, ...] = (
    "noxi_cpc_3dresnet", "noxij_talknet", "haru_edr_whisperflamingo", "noxi_talknet",
    "noxi_whisperflamingo",
)


@dataclass(frozen=True)
class QualityConfig:
    """What :func:`run_quality` runs. Defaults: the documented Switchboard run."""

    preset: str = "switchboard"
    corpus: str | None = "swb:val"
    split: str = "validation"
    seeds: tuple[int, ...] = (0,)
    dialogues: int = 40  # the first N calls of the split, one window each
    max_windows: int = 1
    response: str = "closed_loop"
    overrides: dict[str, Any] = field(default_factory=dict)  # more env settings (--set)
    qualities: tuple[float, ...] = (0.0, 0.4, 0.5, 0.55, 0.6, 0.65, 0.7, 0.8, 1.0)
    #: shipped points evaluated like the ladder (tuned mediator each) ...
    backbones: tuple[str, ...] = ("noxi_cpc_3dresnet", "haru_edr_whisperflamingo")
    #: ... and shipped points only placed on the axis by their measured event scores
    marked_backbones: tuple[str, ...] = SHIPPED_BACKBONES
    markers: bool = True  # the VA-only model, the oracle and the ceiling
    open_loop_qualities: tuple[float, ...] = ()
    latencies: tuple[float, ...] = (0.25, 0.5, 0.75, 1.0)
    map_qualities: tuple[float, ...] = (0.5, 0.6, 0.7, 1.0)
    map_dialogues: int = 20  # the first N of the curve's calls
    mediator: str = "agents/mmvap_tuned_swb.yaml"  # the base preset tuned at each point
    baseline: str = "agents/reactive_tuned_swb.yaml"
    oracle: str = "oracle"
    ceiling: str = "ceiling"
    tune_preset: str = "switchboard"
    tune_corpus: str | None = "swb:train"
    tune_split: str = "train"
    tune_dialogues: int = 6
    tune_seeds: tuple[int, ...] = (0,)
    objective: str = "gaze_correctness + mediation_recall - inappropriate_rate"
    mediator_grid: Mapping[str, Sequence[Any]] = field(default_factory=lambda: dict(MEDIATOR_GRID))
    map_mediator_grid: Mapping[str, Sequence[Any]] = field(
        default_factory=lambda: dict(MAP_MEDIATOR_GRID))
    baseline_grid: Mapping[str, Sequence[Any]] = field(default_factory=lambda: dict(BASELINE_GRID))
    retune_baseline_per_latency: bool = True
    event_train_calls: int = 30  # training calls the event thresholds are tuned on
    agents_dir: str = "agents/quality"
    n_boot: int = 2000

    def check(self) -> QualityConfig:
        """Every option checked before anything runs (a ConfigError names the option)."""
        from haru_sim.vap.calibrated import ladder, load_point

        check_seeds(list(self.seeds), "seeds")
        check_seeds(list(self.tune_seeds), "tune_seeds")
        check_split(self.tune_split, self.tune_corpus, option="tune_split")
        for name in ("dialogues", "map_dialogues", "tune_dialogues", "max_windows",
                     "event_train_calls", "n_boot"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ConfigError(f"quality: {name} must be a positive integer, got {v!r}",
                                  field=name)
        if not self.qualities:
            raise ConfigError("quality: qualities names no ladder value", field="qualities")
        for option in ("qualities", "open_loop_qualities", "map_qualities"):
            values = getattr(self, option)
            for q in values:
                try:
                    ladder(q)
                except (ConfigError, TypeError, ValueError):
                    raise ConfigError(f"quality: {option} must be numbers in [0, 1] (0 = chance, "
                                      f"1 = the oracle), got {q!r}", field=option) from None
            if len(set(values)) != len(values):
                raise ConfigError(f"quality: {option} names a value twice: {list(values)}",
                                  field=option)
        for lat in self.latencies:
            if isinstance(lat, bool) or not isinstance(lat, (int, float)) or not math.isfinite(lat) \
                    or lat <= 0:
                raise ConfigError(f"quality: latencies must be seconds > 0 (latency 0 is the "
                                  f"curve itself), got {lat!r}", field="latencies")
        for name in (*self.backbones, *self.marked_backbones):
            load_point(name)  # a ConfigError lists the shipped points
        bad = sorted({"perception", "calibration", "perception_latency_s", "response"}
                     & set(self.overrides))
        if bad:
            raise ConfigError(f"quality: {bad} are set by the quality run itself; do not "
                              "--set them", field="overrides")
        if self.response not in ("closed_loop", "open_loop"):
            raise ConfigError(f"quality: response must be closed_loop or open_loop, got "
                              f"{self.response!r}", field="response")
        parse_objective(self.objective)
        return self


@dataclass(frozen=True)
class Point:
    """One point of the curve or the map: a perception (env settings) and a latency."""

    name: str  # "ladder:0.6", "noxi_talknet", "va_only", "oracle", "ceiling"
    kind: str  # one of KINDS
    quality: float | None  # the ladder value (a backbone: the ladder quality of its fit)
    latency_s: float = 0.0
    response: str = "closed_loop"

    @property
    def perception(self) -> dict[str, Any]:
        """The env settings of this point's perception (the VA-only model, the oracle and
        the ceiling keep the preset's or the agent's own)."""
        if self.kind in ("ladder", "backbone"):
            return {"perception": "calibrated", "calibration": self.name}
        if self.kind == "va_only":  # the preset's VA-only model, or the history heuristic
            return {"perception": "va_only"}
        return {}

    @property
    def slug(self) -> str:
        """A file-name form: ``ladder_0.6``, ``noxi_talknet_lat0.5``, ``ladder_0.6_open``."""
        s = self.name.replace(":", "_")
        if self.latency_s:
            s += f"_lat{self.latency_s:g}"
        if self.response != "closed_loop":
            s += "_open"
        return s

    @property
    def tag(self) -> str:
        return f"quality:{self.slug}"


@dataclass
class PointResult:
    """A point's rows: per metric the mediator's and the baseline's :class:`MetricRow`."""

    point: Point
    mediator: str  # the preset path or name that ran
    baseline: str
    events: dict[str, float | None]
    rows: dict[str, tuple[MetricRow, MetricRow]]  # metric -> (mediator, baseline)
    dialogues: int = 0


@dataclass
class QualityResult:
    curve: list[PointResult]
    latency_map: list[PointResult]
    paths: dict[str, Path] = field(default_factory=dict)
    perception: dict[str, dict[str, Any]] = field(default_factory=dict)


# ---- perception quality on the quality axis ------------------------------------------------
def _source(preset: str, corpus: str | None, split: str, overrides: Mapping[str, Any]):
    from haru_sim.env.config import load_config
    from haru_sim.env.source import DialogueSource

    kw = {k: v for k, v in overrides.items() if k not in ("dialogue_id",)}
    if corpus is not None:
        kw["corpus"] = corpus
    return DialogueSource(load_config(preset, split=split, **kw))


def _ids_digest(ids: Sequence[str]) -> str:
    return hashlib.sha1(json.dumps(list(ids)).encode()).hexdigest()[:12]


def perception_scores(names: Sequence[str], val_ids: Sequence[str], train_ids: Sequence[str], *,
                      preset: str, corpus: str | None, split: str, tune_corpus: str | None,
                      tune_split: str, overrides: Mapping[str, Any], cache: Path,
                      va_model: str | None = None, seed: int = 0,
                      log: Callable[[str], None] | None = None) -> dict[str, dict[str, Any]]:
    """Event scores (weighted F1 of S/H, S-pred, BC-pred; thresholds tuned on ``train_ids``,
    scored on the whole calls of ``val_ids``) of each calibrated point in ``names`` and, as
    ``"va_only"``, of the VA-only MM-VAP ``va_model``. Cached in ``cache`` (JSON) per point
    and call lists, so a resumed run computes nothing again."""
    from haru_sim.vap.calibrated import CallSet, report_point, resolve_calibration
    from haru_sim.vap.codebook import DEFAULT_FRAME_RATE

    key = _ids_digest([*val_ids, "|", *train_ids])
    stored: dict[str, Any] = json.loads(cache.read_text()) if cache.is_file() else {}
    table = stored.get(key, {}) if isinstance(stored.get(key), dict) else {}
    todo = [n for n in names if n not in table]
    want_va = va_model is not None and table.get("va_only", {}).get("model") != _file_id(va_model)
    if not todo and not want_va:
        return table
    val_src = _source(preset, corpus, split, overrides)
    train_src = _source(preset, tune_corpus, tune_split, overrides)
    val = [val_src.get(d) for d in val_ids]
    train = [train_src.get(d) for d in train_ids]
    if todo:
        fit_calls = CallSet.build([d.va_frames(DEFAULT_FRAME_RATE) for d in train],
                                  np.random.default_rng(seed), ids=[d.id for d in train])
        val_calls = CallSet.build([d.va_frames(DEFAULT_FRAME_RATE) for d in val],
                                  np.random.default_rng(seed + 1), ids=[d.id for d in val])
        for name in todo:
            point = report_point(resolve_calibration(name), fit_calls, val_calls)
            table[name] = {"events": dict(point.achieved_val), "quality": point.quality,
                           "balanced_accuracy": dict(point.balanced_accuracy_val),
                           "source": point.source}
            if log:
                log(f"perception {name}: {_fmt_events(table[name]['events'])}")
    if want_va:
        import torch

        from haru_sim.env.config import resolve_path
        from haru_sim.vap.evaluate import evaluate_model
        from haru_sim.vap.model import load_model

        torch.set_num_threads(1)
        model, _ = load_model(resolve_path(va_model))
        res = evaluate_model(model, train, val)
        table["va_only"] = {"events": {n: float(r.f1_weighted) for n, r in res.items() if n in EVENTS},
                            "balanced_accuracy": {n: float(r.balanced_accuracy)
                                                  for n, r in res.items() if n in EVENTS},
                            "model": _file_id(va_model), "quality": None,
                            "source": f"the VA-only MM-VAP {va_model}"}
        if log:
            log(f"perception va_only: {_fmt_events(table['va_only']['events'])}")
    stored[key] = table
    stored.setdefault("calls", {})[key] = {"validation": list(val_ids), "train": list(train_ids)}
    cache.parent.mkdir(parents=True, exist_ok=True)
    cache.write_text(json.dumps(stored, indent=1, sort_keys=True))
    return table


def _file_id(path: str) -> str:
    """A model file's name and content digest (a retrained model is measured again)."""
    from haru_sim.env.config import resolve_path

    p = resolve_path(path)
    return f"{path}@{hashlib.sha1(p.read_bytes()).hexdigest()[:12]}" if p.is_file() else str(path)


def _fmt_events(events: Mapping[str, float | None]) -> str:
    return ", ".join(f"{n} {events[n]:.3f}" for n in EVENTS if events.get(n) is not None)


# ---- tuned presets ---------------------------------------------------------------------------
def _plain(x: Any) -> Any:
    if isinstance(x, Mapping):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    return x


def _cached_preset(path: Path, wanted: Mapping[str, Any]) -> bool:
    """Whether the preset at ``path`` was tuned exactly as ``wanted`` says (its provenance)."""
    import yaml

    if not path.is_file():
        return False
    try:
        prov = (yaml.safe_load(path.read_text()) or {}).get("provenance") or {}
    except yaml.YAMLError:
        return False
    return all(_plain(prov.get(k)) == _plain(v) for k, v in wanted.items())


def tuned_preset(name: str, base: str, grid: Mapping[str, Sequence[Any]], env: Mapping[str, Any],
                 cfg: QualityConfig, out: Path, *, progress: bool, episode_fn: EpisodeFn,
                 command: str | None, workers: int, log: Callable[[str], None] | None) -> str:
    """The preset ``<agents_dir>/<name>.yaml``: ``base`` tuned by ``haru-sim tune`` on the
    training calls under ``env``; reused as it is when its provenance matches."""
    path = Path(cfg.agents_dir) / f"{name}.yaml"
    dialogues = select_dialogues(None, cfg.tune_dialogues, preset=cfg.tune_preset,
                                 corpus=cfg.tune_corpus, split=cfg.tune_split,
                                 overrides=dict(env))
    objective = parse_objective(cfg.objective)
    wanted = {"base_preset": str(base), "env_preset": cfg.tune_preset,
              "split": check_split(cfg.tune_split, cfg.tune_corpus),
              "dialogues": list(dialogues), "seeds": list(cfg.tune_seeds),
              "env_overrides": dict(env), "objective": objective.describe(),
              "search_space": {k: list(v) for k, v in grid.items()}}
    if _cached_preset(path, wanted):
        return str(path)
    if log:
        log(f"tuning {name} on {len(dialogues)} {cfg.tune_split} calls ({env})")
    result = tune(base, preset=cfg.tune_preset, corpus=cfg.tune_corpus, split=cfg.tune_split,
                  seeds=cfg.tune_seeds, out_dir=out / "tune" / name, objective=objective,
                  space=grid, write=path, workers=workers, overrides=dict(env),
                  progress=progress, episode_fn=episode_fn, dialogues=dialogues,
                  command=command, windows="disjoint", max_windows=1)
    best = None
    for t in result.trials:  # grid order: ties go to the first, as in tune
        v = objective_value(objective, t.metrics, t.counts)
        if v is not None and (best is None or objective.better(v, best[0])):
            best = (v, t)
    if best is None:
        raise ConfigError(f"tuning {name}: no feasible trial ({objective.describe()})")
    value, trial = best
    prov = {**result.provenance, "best_value": value, "best_params": trial.params,
            "best_metrics": trial.metrics, "best_counts": trial.counts,
            "selection": NO_PROMPT_RULE}
    write_tuned_preset(base, trial.params, prov, path)
    return str(path)


#: How a trial that never prompts is scored (haru_sim.evaluation.tune leaves it undefined).
NO_PROMPT_RULE = ("a trial without interventions has no inappropriate ones: its "
                  "inappropriate_rate (0/0) counts as 0 in the objective (and a ratio of the "
                  "objective with nothing to count, such as mediation_recall without "
                  "opportunities, counts as 0 too)")


def objective_value(objective, metrics: Mapping[str, float | None],
                    counts: Mapping[str, Sequence[float]]) -> float | None:
    """``objective`` of a trial's metrics, with :data:`NO_PROMPT_RULE`: a ratio whose pooled
    denominator is 0 (``counts``: numerator and denominator) counts as 0. At chance quality
    the mediator rightly never prompts, and every such trial would otherwise be infeasible."""
    m = dict(metrics)
    for name, (_, den) in counts.items():
        if m.get(name) is None and den == 0:
            m[name] = 0.0
    return objective.value(m)


# ---- the run -------------------------------------------------------------------------------
def curve_points(cfg: QualityConfig) -> list[Point]:
    """The curve's evaluated points, closed loop (or ``cfg.response``) then open loop."""
    from haru_sim.vap.calibrated import load_point

    pts = [Point(f"ladder:{q:g}", "ladder", float(q), response=cfg.response) for q in cfg.qualities]
    pts += [Point(n, "backbone", float(load_point(n).quality), response=cfg.response)
            for n in cfg.backbones]
    if cfg.markers:
        pts += [Point("va_only", "va_only", None, response=cfg.response),
                Point("oracle", "oracle", None, response=cfg.response),
                Point("ceiling", "ceiling", None, response=cfg.response)]
    pts += [Point(f"ladder:{q:g}", "ladder", float(q), response="open_loop")
            for q in cfg.open_loop_qualities if cfg.response != "open_loop"]
    return pts


def map_points(cfg: QualityConfig) -> list[Point]:
    return [Point(f"ladder:{q:g}", "ladder", float(q), latency_s=float(lat), response=cfg.response)
            for q in cfg.map_qualities for lat in cfg.latencies]


def _agents_of(point: Point, cfg: QualityConfig, tuned: Mapping[str, str]) -> tuple[str, str]:
    """(mediator, baseline) presets of a point. The oracle and the ceiling are paired with
    the baseline of the VA-only point (the preset's own perception)."""
    base = cfg.baseline
    if point.latency_s and cfg.retune_baseline_per_latency:
        base = tuned[f"baseline_lat{point.latency_s:g}"]
    if point.kind in ("oracle", "ceiling"):
        return getattr(cfg, point.kind), base
    # open-loop points run the preset tuned under cfg.response
    key = Point(point.name, point.kind, point.quality, point.latency_s, cfg.response).slug
    return tuned[key], base


def _env(point: Point, cfg: QualityConfig) -> dict[str, Any]:
    env = {**cfg.overrides, "response": point.response, **point.perception}
    if point.latency_s:
        env["perception_latency_s"] = float(point.latency_s)
    return env


def run_quality(cfg: QualityConfig, out_dir: str | Path = "out/quality", *,
                figures: str | Path | None = None, workers: int = 1, progress: bool = True,
                episode_fn: EpisodeFn = run_episode, command: str | None = None,
                log: Callable[[str], None] | None = None) -> QualityResult:
    """The curve, then the map (module doc). Writes ``quality_curve.*`` and, when the config
    has latencies, ``quality_latency.*`` into ``figures`` (default ``out_dir``)."""
    cfg.check()
    workers = check_workers(workers)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    fig_dir = Path(figures) if figures is not None else out
    resolver = SpecResolver()
    for a in {cfg.mediator, cfg.baseline, cfg.oracle, cfg.ceiling}:
        resolver.agent(a)  # an unknown agent fails before anything runs
    dialogues = select_dialogues(None, cfg.dialogues, preset=cfg.preset, corpus=cfg.corpus,
                                 split=cfg.split, overrides=cfg.overrides)
    plan = plan_windows(dialogues, "disjoint", preset=cfg.preset, corpus=cfg.corpus,
                        split=cfg.split, overrides=cfg.overrides, max_windows=cfg.max_windows)
    dialogues = [d for d in dialogues if plan.get(d)]
    if not dialogues:
        raise ConfigError("quality: no dialogue is at least one window long")
    map_dialogues = dialogues[:cfg.map_dialogues]
    common = dict(cfg=cfg, out=out, progress=progress, episode_fn=episode_fn, command=command,
                  workers=workers, log=log)

    # -- the quality axis: measured event scores of every calibrated point and the VA model
    train_ids = select_dialogues(None, cfg.event_train_calls, preset=cfg.tune_preset,
                                 corpus=cfg.tune_corpus, split=cfg.tune_split,
                                 overrides=cfg.overrides)
    calibrated = list(dict.fromkeys(
        [f"ladder:{q:g}" for q in (*cfg.qualities, *cfg.open_loop_qualities, *cfg.map_qualities)]
        + list(cfg.backbones) + list(cfg.marked_backbones)))
    va_model = _va_model(cfg) if cfg.markers else None
    perception = perception_scores(calibrated, dialogues, train_ids, preset=cfg.preset,
                                   corpus=cfg.corpus, split=cfg.split,
                                   tune_corpus=cfg.tune_corpus, tune_split=cfg.tune_split,
                                   overrides=cfg.overrides, cache=out / PERCEPTION,
                                   va_model=va_model, log=log)
    if cfg.markers and va_model is None:
        perception["va_only"] = {"events": {}, "source": "the history heuristic (no model)"}

    # -- the curve
    points = curve_points(cfg)
    tuned: dict[str, str] = {}
    for p in points:
        if p.kind in ("ladder", "backbone", "va_only") and p.response == cfg.response:
            tuned[p.slug] = tuned_preset(f"mmvap_{p.slug}", cfg.mediator, cfg.mediator_grid,
                                         _env(p, cfg), **common)
    curve = _evaluate(points, dialogues, plan, tuned, perception, cfg, out, workers=workers,
                      progress=progress, episode_fn=episode_fn, resolver=resolver)
    paths = write_curve(curve, cfg, fig_dir, command, perception)

    # -- the map
    latency_map: list[PointResult] = []
    if cfg.latencies and cfg.map_qualities:
        mpoints = map_points(cfg)
        for lat in cfg.latencies:
            if cfg.retune_baseline_per_latency:
                env = {**cfg.overrides, "response": cfg.response, "perception_latency_s": float(lat)}
                tuned[f"baseline_lat{lat:g}"] = tuned_preset(
                    f"reactive_lat{lat:g}", cfg.baseline, cfg.baseline_grid, env, **common)
        for q in cfg.map_qualities:
            zero = Point(f"ladder:{q:g}", "ladder", float(q), response=cfg.response)
            if zero.slug not in tuned:
                tuned[zero.slug] = tuned_preset(f"mmvap_{zero.slug}", cfg.mediator,
                                                cfg.mediator_grid, _env(zero, cfg), **common)
        for p in mpoints:
            zero = Point(p.name, p.kind, p.quality, response=p.response)
            tuned[p.slug] = tuned_preset(f"mmvap_{p.slug}", tuned[zero.slug],
                                         cfg.map_mediator_grid, _env(p, cfg), **common)
        plan_map = {d: plan[d] for d in map_dialogues}
        zeros = [Point(f"ladder:{q:g}", "ladder", float(q), response=cfg.response)
                 for q in cfg.map_qualities]
        latency_map = _evaluate([*zeros, *mpoints], map_dialogues, plan_map, tuned, perception,
                                cfg, out, workers=workers, progress=progress,
                                episode_fn=episode_fn, resolver=resolver)
        paths.update(write_map(latency_map, cfg, fig_dir, command))
    return QualityResult(curve, latency_map, paths, perception)


def _va_model(cfg: QualityConfig) -> str | None:
    from haru_sim.env.config import load_config

    kw = dict(cfg.overrides)
    if cfg.corpus is not None:
        kw["corpus"] = cfg.corpus
    kw["perception"] = "va_only"
    c = load_config(cfg.preset, split=cfg.split, **kw)
    return str(c.model) if c.model else None


def _evaluate(points: Sequence[Point], dialogues: Sequence[str], plan, tuned: Mapping[str, str],
              perception: Mapping[str, Mapping[str, Any]], cfg: QualityConfig, out: Path, *,
              workers: int, progress: bool, episode_fn: EpisodeFn,
              resolver: SpecResolver) -> list[PointResult]:
    """Every point's mediator and baseline episodes in one resumable run; the summaries.

    The baseline episodes of the oracle and ceiling points are those of the VA-only point
    (same env): each agent runs once per (perception, latency)."""
    groups: list[tuple[Point, str, str, list, list]] = []
    specs = []
    common = {"preset": cfg.preset, "corpus": cfg.corpus, "split": cfg.split, "windows": plan}
    for p in points:
        mediator, baseline = _agents_of(p, cfg, tuned)
        env = _env(p, cfg)
        ms = resolver.all(build_specs([mediator], dialogues, cfg.seeds, overrides=env,
                                      tag=p.tag, **common))
        ref = p if p.kind not in ("oracle", "ceiling") else dataclasses.replace(
            p, name="va_only", kind="va_only")
        bs = resolver.all(build_specs([baseline], dialogues, cfg.seeds, overrides=_env(ref, cfg),
                                      tag=ref.tag, **common))
        groups.append((p, mediator, baseline, ms, bs))
        specs += ms + bs
    records = run_specs(specs, out / RESULTS, workers=workers, progress=progress,
                        episode_fn=episode_fn, desc="quality")
    by_key = {r["key"]: r for r in records}
    results = []
    for p, mediator, baseline, ms, bs in groups:
        recs = ([{**by_key[s.key], "agent": "mediator"} for s in ms]
                + [{**by_key[s.key], "agent": "baseline"} for s in bs])
        rows = summarize(recs, ["mediator", "baseline"], baseline="baseline", metrics=METRICS,
                         n_boot=cfg.n_boot)
        cell = {(r.agent, r.metric): r for r in rows}
        events = dict(perception.get("va_only" if p.kind == "va_only" else p.name, {})
                      .get("events", {}))
        if p.kind == "oracle":
            events = dict(perception.get("ladder:1", {}).get("events", {}))
        results.append(PointResult(p, mediator, baseline, events,
                                   {m: (cell[("mediator", m)], cell[("baseline", m)])
                                    for m in METRICS},
                                   dialogues=len({r["dialogue_id"] for r in recs})))
    return results


# ---- tables --------------------------------------------------------------------------------
#: The CSV's columns, in order.
CSV_COLUMNS: tuple[str, ...] = (
    "point", "kind", "quality", "perception_latency_s", "response", "S/H", "S-pred", "BC-pred",
    "metric", "mediator", "mediator_low", "mediator_high", "mediator_numerator",
    "mediator_denominator", "baseline", "baseline_low", "baseline_high", "baseline_numerator",
    "baseline_denominator", "diff", "diff_low", "diff_high", "verdict", "n_dialogues",
    "mediator_preset", "baseline_preset",
)


def verdict(metric: str, diff: float | None, low: float | None, high: float | None) -> str:
    """``better`` / ``worse`` (the paired 95 % interval clear of zero, in the metric's good or
    bad direction), ``no difference`` (it includes zero), ``-`` (no interval, or a metric
    neither good nor bad)."""
    up = metric_spec(metric).higher_is_better
    if up is None or diff is None or low is None or high is None:
        return "-"
    if low > 0:
        return "better" if up else "worse"
    if high < 0:
        return "worse" if up else "better"
    return "no difference"


def csv_rows(results: Sequence[PointResult]) -> list[dict[str, Any]]:
    out = []
    for r in results:
        p = r.point
        for metric, (m, b) in r.rows.items():
            out.append({
                "point": p.name, "kind": p.kind, "quality": p.quality,
                "perception_latency_s": p.latency_s, "response": p.response,
                **{e: r.events.get(e) for e in EVENTS}, "metric": metric,
                "mediator": m.mean, "mediator_low": m.low, "mediator_high": m.high,
                "mediator_numerator": m.numerator, "mediator_denominator": m.denominator,
                "baseline": b.mean, "baseline_low": b.low, "baseline_high": b.high,
                "baseline_numerator": b.numerator, "baseline_denominator": b.denominator,
                "diff": m.diff, "diff_low": m.diff_low, "diff_high": m.diff_high,
                "verdict": verdict(metric, m.diff, m.diff_low, m.diff_high),
                "n_dialogues": r.dialogues, "mediator_preset": r.mediator,
                "baseline_preset": r.baseline})
    return out


def write_csv(results: Sequence[PointResult], path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(CSV_COLUMNS))
        w.writeheader()
        for row in csv_rows(results):
            w.writerow({k: "" if row.get(k) is None else row[k] for k in CSV_COLUMNS})
    return path


def _num(v: float | None, signed: bool = False) -> str:
    if v is None:
        return "-"
    return f"{v:+.3f}" if signed else f"{v:.3f}"


def _cell(row: MetricRow, signed: bool = False) -> str:
    v = row.diff if signed else row.mean
    lo, hi = (row.diff_low, row.diff_high) if signed else (row.low, row.high)
    text = _num(v, signed)
    if v is not None and lo is not None and hi is not None:
        text += f" [{lo:.3f}, {hi:.3f}]"
    if not signed and row.numerator is not None and row.denominator is not None:
        text += f" ({row.numerator:g}/{row.denominator:g})"
    return text


def _label(r: PointResult) -> str:
    p = r.point
    sh, sp = r.events.get("S/H"), r.events.get("S-pred")
    where = f" (S/H {sh:.3f}, S-pred {sp:.3f})" if sh is not None and sp is not None else ""
    return f"{p.name}{where}"


def answer(results: Sequence[PointResult], metric: str) -> dict[str, Any]:
    """Where the mediator stops beating the baseline on ``metric`` along the ladder (closed
    loop, latency 0): ``lowest``, the lowest ladder point from which on, up to the top, it is
    shown better at every point (None: not even at the top), and ``below``, the next lower
    point (where it is not), with their differences."""
    ladder_pts = sorted((r for r in results if r.point.kind == "ladder" and not r.point.latency_s
                         and r.point.response == results[0].point.response),
                        key=lambda r: r.point.quality)
    lowest, below = None, None
    for i in range(len(ladder_pts) - 1, -1, -1):
        m = ladder_pts[i].rows[metric][0]
        if verdict(metric, m.diff, m.diff_low, m.diff_high) != "better":
            below = ladder_pts[i]
            break
        lowest = ladder_pts[i]
    return {"metric": metric, "lowest": lowest, "below": below}


def answer_sentence(a: Mapping[str, Any]) -> str:
    metric, lowest, below = a["metric"], a["lowest"], a["below"]

    def at(r: PointResult) -> str:
        m = r.rows[metric][0]
        silent = r.rows["interventions"][0].mean == 0  # "better" only by never prompting
        return (f"{_label(r)}: {_cell(m, signed=True)}, "
                f"{verdict(metric, m.diff, m.diff_low, m.diff_high)}"
                + (", the mediator never intervening there" if silent else ""))

    if lowest is None:
        return (f"{metric}: the mediator is not shown better than the baseline even at the top "
                f"of the ladder ({at(below)})." if below is not None else f"{metric}: no points.")
    if below is None:
        return f"{metric}: better at every ladder point, down to {at(lowest)}."
    return f"{metric}: better from {at(lowest)} upwards; below that, at {at(below)}."


def curve_markdown(results: Sequence[PointResult], cfg: QualityConfig,
                   command: str | None) -> str:
    first = results[0]
    lines = ["# The perception-quality curve on Switchboard timing" if cfg.corpus and
             str(cfg.corpus).startswith("swb:") else "# The perception-quality curve", ""]
    if command:
        lines += ["Made by (from the repository root):", "", "```bash", command, "```", ""]
    lines += [
        f"Preset {cfg.preset}, corpus {cfg.corpus or 'the preset'} ({cfg.split} split), the "
        f"first {cfg.dialogues} calls ({first.dialogues} of them at least one window long), "
        f"{cfg.max_windows} window(s) each, seeds "
        f"{','.join(map(str, cfg.seeds))}; the mediator tuned at every calibrated point on "
        f"{cfg.tune_dialogues} {cfg.tune_split} calls of {cfg.tune_corpus or 'the preset'} by "
        f"`haru-sim tune` (grid {_grid_text(cfg.mediator_grid)}, objective `{cfg.objective}`, "
        f"from `{cfg.mediator}`; presets in `{cfg.agents_dir}/`), the VA-only point's too; the "
        f"baseline `{cfg.baseline}`; both under the same "
        "perception, paired per call. S/H, S-pred, BC-pred: weighted F1 of the point's "
        "perception on the same validation calls (whole calls), thresholds tuned on "
        f"{cfg.event_train_calls} {cfg.tune_split} calls. Each cell: mediator - baseline "
        "[95 % cluster bootstrap interval over calls]; ratio metrics pooled. The oracle and "
        "the ceiling are paired with the baseline on the VA-only point's perception.", ""]
    lines += ["## Answer (closed loop, latency 0)", ""]
    lines += [f"- {answer_sentence(answer(results, m))}" for m in KEY_METRICS]
    for response in dict.fromkeys(r.point.response for r in results):
        part = [r for r in results if r.point.response == response]
        lines += ["", f"## Mediator - baseline, {response.replace('_', ' ')}", ""]
        lines += ["| point | " + " | ".join(KEY_METRICS) + " |",
                  "|---|" + "---|" * len(KEY_METRICS)]
        for r in part:
            lines.append(f"| {_label(r)} | " + " | ".join(_cell(r.rows[m][0], signed=True)
                                                        for m in KEY_METRICS) + " |")
        lines += ["", f"## Values (mediator / baseline), {response.replace('_', ' ')}", ""]
        lines += ["| point | " + " | ".join(KEY_METRICS) + " |",
                  "|---|" + "---|" * len(KEY_METRICS)]
        for r in part:
            lines.append(f"| {r.point.name} | " + " | ".join(
                f"{_cell(r.rows[m][0])} / {_cell(r.rows[m][1])}" for m in KEY_METRICS) + " |")
    lines += ["", "Every metric of the scorer, with the counts of the ratios, is in the CSV "
              "beside this file (one row per point and metric)."]
    return "\n".join(lines) + "\n"


def _grid_text(grid: Mapping[str, Sequence[Any]]) -> str:
    return "; ".join(f"{k} {', '.join(map(str, v))}" for k, v in grid.items())


def map_markdown(results: Sequence[PointResult], cfg: QualityConfig, command: str | None,
                 metric: str = "gaze_correctness") -> str:
    lats = sorted({r.point.latency_s for r in results})
    quals = sorted({r.point.quality for r in results})
    cell = {(r.point.quality, r.point.latency_s): r for r in results}
    n = max((r.dialogues for r in results), default=0)
    lines = ["# Gaze gain over perception quality x latency", ""]
    if command:
        lines += ["Made by (from the repository root):", "", "```bash", command, "```", ""]
    lines += [
        f"Mediator - baseline {metric} [95 % cluster bootstrap interval] on the first {n} calls "
        f"of the curve ({cfg.corpus or cfg.preset}, {cfg.split}, {cfg.response.replace('_', ' ')}). "
        f"At latency 0 the curve's presets; at each latency above 0 the mediator re-tuned "
        f"from its latency-0 preset (grid {_grid_text(cfg.map_mediator_grid)}) and the "
        + ("baseline re-tuned (grid " + _grid_text(cfg.baseline_grid) + ")"
           if cfg.retune_baseline_per_latency else f"baseline `{cfg.baseline}`")
        + f", both on {cfg.tune_dialogues} {cfg.tune_split} calls under that latency.", ""]
    lines += ["| quality (S/H) | " + " | ".join(f"{lat:g} s" for lat in lats) + " |",
              "|---|" + "---|" * len(lats)]
    for q in quals:
        any_r = next(r for r in results if r.point.quality == q)
        sh = any_r.events.get("S/H")
        row = [f"ladder:{q:g}" + (f" ({sh:.3f})" if sh is not None else "")]
        for lat in lats:
            r = cell.get((q, lat))
            row.append("-" if r is None else _cell(r.rows[metric][0], signed=True))
        lines.append("| " + " | ".join(row) + " |")
    lines += ["", "## Answer", ""]
    for q in quals:
        lines.append(f"- {map_answer(results, q, metric)}")
    lines += ["", "Every metric, with the values of both agents, is in the CSV beside this file."]
    return "\n".join(lines) + "\n"


def map_answer(results: Sequence[PointResult], quality: float,
               metric: str = "gaze_correctness") -> str:
    """At ``quality``: the largest latency up to which the mediator is shown better at every
    latency, and the first at which it is not."""
    row = sorted((r for r in results if r.point.quality == quality),
                 key=lambda r: r.point.latency_s)
    last, stop = None, None
    for r in row:
        m = r.rows[metric][0]
        if verdict(metric, m.diff, m.diff_low, m.diff_high) == "better":
            last = r
        else:
            stop = r
            break
    name = f"ladder:{quality:g}"
    if stop is None:
        return f"{name}: better at every latency up to {last.point.latency_s:g} s."
    m = stop.rows[metric][0]
    head = (f"{name}: better up to {last.point.latency_s:g} s" if last is not None
            else f"{name}: not shown better even at {stop.point.latency_s:g} s")
    return (f"{head}; at {stop.point.latency_s:g} s {_cell(m, signed=True)} "
            f"({verdict(metric, m.diff, m.diff_low, m.diff_high)}).")


def write_curve(results: Sequence[PointResult], cfg: QualityConfig, folder: Path,
                command: str | None, perception: Mapping[str, Mapping[str, Any]]
                ) -> dict[str, Path]:
    folder.mkdir(parents=True, exist_ok=True)
    paths = {"curve_csv": write_csv(results, folder / "quality_curve.csv")}
    md = folder / "quality_curve.md"
    md.write_text(curve_markdown(results, cfg, command))
    paths["curve_md"] = md
    paths["curve_png"] = plot_curve(results, folder / "quality_curve.png", cfg, perception)
    return paths


def write_map(results: Sequence[PointResult], cfg: QualityConfig, folder: Path,
              command: str | None) -> dict[str, Path]:
    folder.mkdir(parents=True, exist_ok=True)
    paths = {"latency_csv": write_csv(results, folder / "quality_latency.csv")}
    md = folder / "quality_latency.md"
    md.write_text(map_markdown(results, cfg, command))
    paths["latency_md"] = md
    paths["latency_png"] = plot_map(results, folder / "quality_latency.png")
    return paths


# ---- figures -------------------------------------------------------------------------------
def _pyplot():
    import matplotlib

    matplotlib.use("Agg")  # files only
    import matplotlib.pyplot as plt

    return plt


def _x(r: PointResult) -> float | None:
    """A point's place on the quality axis: its measured S/H (the oracle and ceiling: none)."""
    return r.events.get("S/H")


def plot_curve(results: Sequence[PointResult], path: Path, cfg: QualityConfig,
               perception: Mapping[str, Mapping[str, Any]]) -> Path:
    """Mediator - baseline per key metric against the measured S/H of the perception; the
    ladder as a line with intervals, the evaluated backbones and the VA-only model as markers,
    the marked backbones as ticks, the oracle and the ceiling as horizontal lines."""
    plt = _pyplot()
    fig, axes = plt.subplots(2, 3, figsize=(14, 8))
    main = [r for r in results if r.point.response == cfg.response]
    opened = [r for r in results if r.point.response != cfg.response]
    ticks = [perception.get(n, {}).get("events", {}).get("S/H") for n in cfg.marked_backbones]
    xs = [_x(r) for r in results if _x(r) is not None] + [t for t in ticks if t is not None]
    xlim = (min(xs) - 0.03, 1.02) if xs else None
    for ax, metric in zip(axes.ravel(), KEY_METRICS, strict=True):
        for part, style, label in ((main, "-o", f"ladder, {cfg.response.replace('_', ' ')}"),
                                   (opened, "--s", "ladder, open loop")):
            lad = sorted((r for r in part if r.point.kind == "ladder" and _x(r) is not None
                          and r.rows[metric][0].diff is not None), key=lambda r: _x(r))
            if lad:
                _errorbar(ax, lad, metric, style, label)
        for r in main:
            m = r.rows[metric][0]
            if r.point.kind in ("backbone", "va_only") and _x(r) is not None and m.diff is not None:
                _errorbar(ax, [r], metric, "D" if r.point.kind == "backbone" else "^",
                          r.point.name)
            if r.point.kind in ("oracle", "ceiling") and m.diff is not None:
                ax.axhline(m.diff, ls=":", color="C3" if r.point.kind == "oracle" else "C4",
                           label=f"{r.point.kind} - baseline")
        for sh in ticks:
            if sh is not None:
                ax.axvline(sh, color="grey", lw=0.6, alpha=0.5)
        ax.axhline(0.0, color="black", lw=0.8)
        if xlim is not None:
            ax.set_xlim(*xlim)
        ax.set_title(metric, fontsize=10)
        ax.set_xlabel("perception S/H (weighted F1, validation calls)")
        ax.set_ylabel("mediator - baseline")
        ax.grid(alpha=0.3)
    handles, labels = axes.ravel()[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=4, fontsize=8)
    fig.suptitle("Mediator - tuned reactive baseline against perception quality "
                 "(grey lines: the seed paper's backbones as calibrated points; "
                 "95 % cluster intervals)", fontsize=10)
    fig.tight_layout(rect=(0, 0.07, 1, 0.96))
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _errorbar(ax, rows: Sequence[PointResult], metric: str, style: str, label: str) -> None:
    x = np.array([_x(r) for r in rows], dtype=float)
    d = np.array([r.rows[metric][0].diff for r in rows], dtype=float)
    lo = np.array([np.nan if r.rows[metric][0].diff_low is None else r.rows[metric][0].diff_low
                   for r in rows], dtype=float)
    hi = np.array([np.nan if r.rows[metric][0].diff_high is None else r.rows[metric][0].diff_high
                   for r in rows], dtype=float)
    err = np.vstack([np.nan_to_num(d - lo), np.nan_to_num(hi - d)])
    ax.errorbar(x, d, yerr=err, fmt=style, capsize=3, ms=5, label=label)


def plot_map(results: Sequence[PointResult], path: Path, metric: str = "gaze_correctness") -> Path:
    plt = _pyplot()
    lats = sorted({r.point.latency_s for r in results})
    quals = sorted({r.point.quality for r in results})
    grid = np.full((len(quals), len(lats)), np.nan)
    text = {}
    for r in results:
        i, j = quals.index(r.point.quality), lats.index(r.point.latency_s)
        m = r.rows[metric][0]
        if m.diff is not None:
            grid[i, j] = m.diff
            mark = {"better": " *", "worse": " x"}.get(verdict(metric, m.diff, m.diff_low,
                                                               m.diff_high), "")
            ci = "" if m.diff_low is None else f"\n[{m.diff_low:+.3f}, {m.diff_high:+.3f}]"
            text[(i, j)] = f"{m.diff:+.3f}{mark}{ci}"
    fig, ax = plt.subplots(figsize=(1.9 * len(lats) + 2, 0.9 * len(quals) + 2))
    lim = float(np.nanmax(np.abs(grid))) if np.isfinite(grid).any() else 1.0
    im = ax.imshow(grid, cmap="RdBu", vmin=-lim, vmax=lim, aspect="auto", origin="lower")
    for (i, j), t in text.items():
        ax.text(j, i, t, ha="center", va="center", fontsize=8)
    sh = {r.point.quality: r.events.get("S/H") for r in results}
    ax.set_xticks(range(len(lats)), [f"{lat:g}" for lat in lats])
    ax.set_yticks(range(len(quals)), [f"ladder:{q:g}" + (f"\nS/H {sh[q]:.2f}" if sh.get(q) is not None
                                                         else "") for q in quals])
    ax.set_xlabel("perception latency (s)")
    ax.set_title(f"{metric}: mediator - baseline (* interval above zero, x below)", fontsize=10)
    fig.colorbar(im, ax=ax)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
