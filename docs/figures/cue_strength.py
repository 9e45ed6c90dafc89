"""Synthetic difficulty against cue strength: the tables ``cue_strength_events.{md,csv}`` and
``cue_strength_gain.{md,csv,png}`` in this folder, made by the repository's own commands.

One corpus per cue strength S (``haru-sim corpus synth --timing mediation_rich --cue-strength
S --minutes 42 --seed 1 --dialogue-minutes 3 --splits 0,0.5,0.5``: 14 sessions of 3 minutes,
7 validation and 7 test; the shipped models were trained on seed 0, so nothing here was seen).
The seed is the same at every strength, so the corpora share their timing, words and voices
and differ only in the planted cues (``haru_sim.dialogue.synth.cues.scaled_cues``). At S = 1
the recipe is that of ``corpora/synth_eval``, which is used where it exists (its recipe is
checked).

``events``: the shipped audio+face MM-VAP (``assets/mmvap/synth_audio_face``), never retrained,
scored on each corpus by ``haru-sim vap eval`` (thresholds tuned on the validation half, scored
on the test half). Not retraining is the point: the question is what perception of a given
quality gives the mediator, so the perception model is fixed and only the input's difficulty
moves. The matched strength is the searched strength whose S/H weighted F1 is closest to the
seed paper's real-data figure, 0.85.

``gain``: on each corpus, the reactive baseline and the MM-VAP mediator are tuned on the
validation half (``haru-sim tune``, :data:`SPACES`, the grids of the demo's ``agents/*_tuned.yaml``), then the
tuned pair and the oracle are evaluated on the test half (``haru-sim evaluate``, closed loop,
seed 0, 7 dialogues x 3 disjoint 60 s windows).

Every step is skipped when its output exists, so a killed run resumes::

    .venv/bin/python docs/figures/cue_strength.py events --strengths 0,0.25,0.5,0.75,1
    .venv/bin/python docs/figures/cue_strength.py gain --strengths 0,0.25,0.5,0.75,1
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
FIGURES = Path(__file__).resolve().parent
MODEL = "assets/mmvap/synth_audio_face/model.pt"
OBJECTIVE = "gaze_correctness + mediation_recall - inappropriate_rate"
#: The search spaces of `haru-sim tune` (the demo's agents/*_tuned.yaml used the same): 6 trials
#: each, 21 validation episodes a trial.
SPACES = {
    "reactive": ["--space", "hangover_s=0.05,0.2", "--space", "silence_threshold_s=1.0,1.5,2.0"],
    "mmvap": ["--space", "quiet_min_p_silence=0.3,0.5,0.7", "--space", "silence_s=0.8,1.2"],
}
TARGETS = {"S/H": 0.85, "S-pred": 0.90, "BC-pred": 0.60}  # the seed paper's real-data rows
WORK = [Path("out/cue_strength")]  # where the runs go (--work)
RECIPE = ["--minutes", "42", "--seed", "1", "--dialogue-minutes", "3", "--splits", "0,0.5,0.5"]


def tag(strength: float) -> str:
    return f"{int(round(strength * 100)):03d}"


def corpus_of(strength: float) -> Path:
    """The corpus of one strength (relative to the repository root)."""
    if strength == 1.0 and _recipe_matches(Path("corpora/synth_eval"), 1.0):
        return Path("corpora/synth_eval")
    return Path(f"corpora/synth_cue_{tag(strength)}")


def _expected_config(strength: float) -> dict:
    from dataclasses import asdict

    from haru_sim.dialogue.synth import SynthConfig
    from haru_sim.dialogue.synth.cues import scaled_cues
    from haru_sim.dialogue.synth.timing import timing_preset

    return json.loads(json.dumps(asdict(SynthConfig(timing=timing_preset("mediation_rich"),
                                                    cues=scaled_cues(strength),
                                                    dialogue_minutes=3.0))))


def _recipe_matches(corpus: Path, strength: float) -> bool:
    manifest = ROOT / corpus / "manifest.json"
    if not manifest.exists():
        return False
    first = json.loads(manifest.read_text())["sessions"][0]
    meta = json.loads((ROOT / corpus / first / "meta.json").read_text())
    return meta["extra"]["config"] == _expected_config(strength)


def _run(argv: list[str]) -> None:
    from haru_sim.cli import main

    print("+ haru-sim " + " ".join(argv), flush=True)
    code = main(argv)
    if code:
        raise SystemExit(f"haru-sim {' '.join(argv)} failed with exit status {code}")


def make_corpus(strength: float, workers: int) -> Path:
    corpus = corpus_of(strength)
    if not (ROOT / corpus / "manifest.json").exists():
        _run(["corpus", "synth", "--out", str(corpus), *RECIPE, "--timing", "mediation_rich",
              "--cue-strength", f"{strength:g}", "--workers", str(workers)])
    elif not _recipe_matches(corpus, strength):
        raise SystemExit(f"{corpus}: its sessions were not made by this recipe at strength "
                         f"{strength:g}; remove it or choose another strength")
    _run(["corpus", "faces", str(corpus)])
    return corpus


def _done(name: str) -> list[tuple[float, Path]]:
    """(strength, file) of every strength under the work folder with a result ``name``: the
    tables show every strength run so far, not only this call's."""
    found = [(int(d.name) / 100, d / name) for d in sorted((ROOT / WORK[0]).glob("[0-9][0-9][0-9]"))]
    return [(s, f) for s, f in found if f.exists()]


def events(strengths: list[float], workers: int) -> list[dict]:
    for s in strengths:
        corpus = make_corpus(s, workers)
        out = ROOT / WORK[0] / tag(s) / "events.json"
        if not out.exists():
            _run(["vap", "eval", "--corpus", str(corpus), "--model", MODEL, "--json", str(out)])
    rows = [{"strength": s, "corpus": str(corpus_of(s)), **_event_scores(json.loads(f.read_text()))}
            for s, f in _done("events.json")]
    write_events(rows)
    return rows


def _event_scores(table: dict) -> dict:
    """S/H, S-pred and BC-pred (weighted F1, balanced accuracy, positive / negative test
    samples) of a ``vap eval --json`` table's one model."""
    (row,) = table.values()
    out = {}
    for key, name in (("S/H", "sh"), ("S-pred", "s_pred"), ("BC-pred", "bc_pred")):
        cell = row[key]
        out[f"{name}_f1"] = cell["f1_weighted"]
        out[f"{name}_bacc"] = cell["balanced_accuracy"]
        out[f"{name}_n"] = f"{cell['n_pos']}/{cell['n_neg']}"
    return out


def matched_strength(rows: list[dict]) -> float:
    """The searched strength whose S/H weighted F1 is closest to 0.85 (ties: the weaker)."""
    return min(rows, key=lambda r: (abs(r["sh_f1"] - TARGETS["S/H"]), r["strength"]))["strength"]


def write_events(rows: list[dict]) -> None:
    rows = sorted(rows, key=lambda r: r["strength"])
    fields = list(rows[0])
    with open(FIGURES / "cue_strength_events.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        w.writerows(rows)
    m = matched_strength(rows)
    lines = ["# Event scores of the shipped audio+face MM-VAP against cue strength", "",
             "Made by `.venv/bin/python docs/figures/cue_strength.py events --strengths "
             + ",".join(f"{r['strength']:g}" for r in rows) + "` (its docstring: the corpora's "
             "recipe, the model, the rule). Weighted F1 (balanced accuracy) on each corpus's "
             "test half, thresholds tuned on its validation half (`haru-sim vap eval`), and the "
             "test samples (positive / negative). Targets: the seed paper's real-data figures, S/H about 0.85, "
             "S-pred about 0.9, BC-pred about 0.6. No retraining: the model is fixed and only "
             "the input's difficulty moves.", "",
             "| cue strength | corpus | S/H | S-pred | BC-pred |", "|---|---|---|---|---|"]
    for r in rows:
        cells = [f"{r[k + '_f1']:.3f} ({r[k + '_bacc']:.3f}; {r[k + '_n']})"
                 for k in ("sh", "s_pred", "bc_pred")]
        mark = " (matched)" if r["strength"] == m else ""
        lines.append(f"| {r['strength']:g}{mark} | `{r['corpus']}` | " + " | ".join(cells) + " |")
    lines += ["", f"Matched strength (S/H closest to 0.85): **{m:g}**."]
    (FIGURES / "cue_strength_events.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def gain(strengths: list[float], workers: int) -> list[dict]:
    for s in strengths:
        corpus = make_corpus(s, workers)
        ann = corpus / "annotations"
        _run(["vap", "annotate", "--corpus", str(corpus), "--model", MODEL, "--out", str(ann)])
        work = WORK[0] / tag(s)
        env = ["--preset", "default", "--corpus", str(corpus), "--set", f"annotations={ann}",
               "--workers", str(workers), "--no-progress"]
        for agent, space in SPACES.items():
            tuned = work / f"{agent}_tuned.yaml"
            if not (ROOT / tuned).exists():
                _run(["tune", "--agent", agent, "--split", "validation", "--seeds", "0",
                      "--objective", OBJECTIVE, *env, *space, "--out", str(work / f"tune_{agent}"),
                      "--write", str(tuned)])
        result = work / "eval_test" / "summary.json"
        if not (ROOT / result).exists():
            _run(["evaluate", "--agents", f"{work}/reactive_tuned.yaml,{work}/mmvap_tuned.yaml,"
                  "oracle", "--baseline", "reactive_tuned", "--split", "test", "--seeds", "0",
                  *env, "--out", str(work / "eval_test")])
    # The corpus a result was measured on, as its evaluation names it (the matched strength's
    # row is the demo's run on corpora/synth_demo, the same recipe; full strength may be
    # corpora/synth_eval's).
    rows = [{"strength": s, "corpus": json.loads(f.read_text())["meta"]["corpus"],
             **_gain_row(json.loads(f.read_text()))} for s, f in _done("eval_test/summary.json")]
    write_gain(rows)
    return rows


def _cell(summary: dict, agent: str, metric: str) -> dict:
    for r in summary["rows"]:
        if r["agent"] == agent and r["metric"] == metric:
            return r
    raise KeyError(f"{agent} {metric}")


def _gain_row(summary: dict) -> dict:
    out = {"dialogues": summary["meta"]["dialogues"],
           "episodes": summary["meta"]["episodes_per_agent"],
           "seeds": " ".join(str(x) for x in summary["meta"]["seeds"])}
    for agent in ("reactive_tuned", "mmvap_tuned", "oracle"):
        g = _cell(summary, agent, "gaze_correctness")
        out[f"{agent}_gaze"] = g["mean"]
        if agent != "reactive_tuned":
            out[f"{agent}_gain"], out[f"{agent}_gain_low"], out[f"{agent}_gain_high"] = (
                g["diff"], g["diff_low"], g["diff_high"])
        for metric, short in (("inappropriate_rate", "inappropriate"),
                              ("mediation_recall", "covered")):
            c = _cell(summary, agent, metric)
            out[f"{agent}_{short}"] = int(c["numerator"] or 0)
            out[f"{agent}_{short}_of"] = int(c["denominator"] or 0)
    return out


def write_gain(rows: list[dict]) -> None:
    rows = sorted(rows, key=lambda r: r["strength"])
    with open(FIGURES / "cue_strength_gain.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    lines = ["# Mediation gain against cue strength (closed loop, test halves)", "",
             "Made by `.venv/bin/python docs/figures/cue_strength.py gain --strengths "
             + ",".join(f"{r['strength']:g}" for r in rows) + "` (its docstring says how). "
             "Gaze gain: gaze correctness minus the tuned reactive baseline's, paired per "
             "dialogue, 95 % cluster BCa bootstrap interval over the 7 test dialogues. "
             "Inappropriate: inappropriate / interventions; covered: covered / opportunities "
             "(pooled counts). Both agents re-tuned on each corpus's validation half.", "",
             "| cue strength | corpus | episodes per agent (seeds) | reactive gaze | mmvap gaze | "
             "mmvap gain | oracle gain | inappropriate reactive / mmvap | "
             "covered reactive / mmvap / oracle |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(
            f"| {r['strength']:g} | `{r['corpus']}` | {r['episodes']} ({r['seeds']}) | "
            f"{r['reactive_tuned_gaze']:.3f} | {r['mmvap_tuned_gaze']:.3f} | "
            f"{r['mmvap_tuned_gain']:+.3f} [{r['mmvap_tuned_gain_low']:.3f}, "
            f"{r['mmvap_tuned_gain_high']:.3f}] | {r['oracle_gain']:+.3f} "
            f"[{r['oracle_gain_low']:.3f}, {r['oracle_gain_high']:.3f}] | "
            f"{r['reactive_tuned_inappropriate']}/{r['reactive_tuned_inappropriate_of']} / "
            f"{r['mmvap_tuned_inappropriate']}/{r['mmvap_tuned_inappropriate_of']} | "
            f"{r['reactive_tuned_covered']}/{r['reactive_tuned_covered_of']} / "
            f"{r['mmvap_tuned_covered']}/{r['mmvap_tuned_covered_of']} / "
            f"{r['oracle_covered']}/{r['oracle_covered_of']} |")
    lines += ["", "Tuned parameters (best validation trial of each `haru-sim tune`, objective "
              f"`{OBJECTIVE}`):", "", "| cue strength | reactive | mmvap |", "|---|---|---|"]
    for r in rows:
        cells = []
        for agent in ("reactive", "mmvap"):
            tuned = ROOT / WORK[0] / tag(r["strength"]) / f"{agent}_tuned.yaml"
            best = _best_params(tuned)
            cells.append(", ".join(f"{k} {v}" for k, v in best.items()) if best else "-")
        lines.append(f"| {r['strength']:g} | " + " | ".join(cells) + " |")
    notes = {"corpora/synth_demo": "the demo's table (`demo_test_closed.md`): its corpus is "
                                   "this recipe at the matched strength, its agents the shipped "
                                   "`agents/*_tuned.yaml`, tuned with the same grids",
             "corpora/synth_eval": "the demo table before the matched difficulty (the "
                                   "git history of `demo_test_closed.md`, before 760dbfd) on "
                                   "`corpora/synth_eval` (this recipe at full strength), its "
                                   "agents tuned by the grids of the time (16 reactive, 12 "
                                   "mediator trials, a superset of these)"}
    extra = [f"- {r['strength']:g}: {notes[r['corpus']]}." for r in rows if r["corpus"] in notes]
    if extra:
        lines += ["", "Rows not run by this script's own steps (3 seeds, 63 episodes):", *extra]
    (FIGURES / "cue_strength_gain.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    _plot(rows)


def _best_params(path: Path) -> dict:
    import yaml

    if not path.exists():
        return {}
    return (yaml.safe_load(path.read_text()).get("provenance") or {}).get("best_params") or {}


def _plot(rows: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = [r["strength"] for r in rows]
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.6))
    for agent, label in (("mmvap_tuned", "MM-VAP mediator"), ("oracle", "oracle")):
        y = [r[f"{agent}_gain"] for r in rows]
        err = [[r[f"{agent}_gain"] - r[f"{agent}_gain_low"] for r in rows],
               [r[f"{agent}_gain_high"] - r[f"{agent}_gain"] for r in rows]]
        ax[0].errorbar(x, y, yerr=err, marker="o", capsize=3, label=label)
    ax[0].axhline(0, color="grey", lw=0.8)
    ax[0].set(xlabel="cue strength", ylabel="gaze gain over tuned reactive",
              title="gaze correctness gain (95 % CI)")
    ax[0].legend()
    for agent, label in (("reactive_tuned", "reactive"), ("mmvap_tuned", "MM-VAP")):
        y = [r[f"{agent}_inappropriate"] / max(r[f"{agent}_inappropriate_of"], 1) for r in rows]
        ax[1].plot(x, y, marker="o", label=f"{label}: inappropriate / interventions")
        y = [r[f"{agent}_covered"] / max(r[f"{agent}_covered_of"], 1) for r in rows]
        ax[1].plot(x, y, marker="s", ls="--", label=f"{label}: covered / opportunities")
    ax[1].set(xlabel="cue strength", ylim=(0, 1), title="interventions (pooled counts)")
    ax[1].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(FIGURES / "cue_strength_gain.png", dpi=120)


def main(argv: list[str] | None = None) -> int:
    import os

    os.chdir(ROOT)
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("what", choices=("events", "gain"))
    p.add_argument("--strengths", default="0,0.25,0.5,0.75,1")
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--work", type=Path, default=WORK[0],
                   help="folder of the runs' outputs (default %(default)s)")
    args = p.parse_args(argv)
    WORK[0] = args.work
    strengths = [float(x) for x in args.strengths.split(",")]
    if not strengths or any(not 0 <= s <= 1 for s in strengths):
        raise SystemExit(f"--strengths must be values in [0, 1], got {args.strengths!r}")
    (events if args.what == "events" else gain)(strengths, args.workers)
    return 0


if __name__ == "__main__":
    sys.exit(main())
