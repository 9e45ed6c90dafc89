"""Corpus statistics: definitions on fixtures, published ranges, KS distance to Switchboard."""

from __future__ import annotations

import numpy as np
import pytest

from haru_sim.dialogue.stats import (
    DEFAULT_SWB,
    TimingSample,
    format_table,
    ks_distances,
    merge_ipus,
    summary,
    switchboard_sample,
)
from haru_sim.dialogue.synth import TimingConfig, sample_timeline

needs_swb = pytest.mark.skipif(not DEFAULT_SWB.exists(), reason=f"Switchboard timing not at {DEFAULT_SWB}")


def test_definitions_on_a_fixture():
    a = np.array([[0.0, 1.5], [1.6, 2.0], [2.5, 3.0], [6.5, 6.9]])  # 1.6 merges (gap < 180 ms)
    b = np.array([[3.2, 5.0], [5.5, 5.8]])
    assert len(merge_ipus(a)) == 3
    s = TimingSample()
    s.add(a, b, 10.0)
    assert s.offsets == pytest.approx([0.2])  # B takes the floor 0.2 s after A's last end
    assert s.pauses == pytest.approx([0.5, 0.5])  # a pause inside each turn
    assert s.turns == pytest.approx([3.0])
    assert s.backchannels == []  # A at 6.5 is not within 0.5 s of B's speech


def _timing_sample(minutes: float, seed: int) -> tuple[TimingSample, int]:
    rng = np.random.default_rng(seed)
    s, planted = TimingSample(), 0
    for _ in range(int(minutes / 3)):
        tl = sample_timeline(TimingConfig(), 180.0, rng)
        s.add(*tl.va(), 180.0)
        planted += sum(e.kind == "backchannel" for e in tl.events)
    return s, planted


def test_published_ranges():
    s, planted = _timing_sample(60, seed=0)
    m = summary(s)
    assert 0 <= m["offset_peak_ms"] <= 300
    assert 0.2 < m["overlap_share"] < 0.6
    assert 200 <= m["backchannels_per_h"] <= 500  # Switchboard's rule count 258/h
    assert 5.0 <= m["turn_mean_s"] <= 15.0  # Switchboard 10.9 s (the default is fitted to it)
    assert 200 <= planted / s.hours <= 500  # SWDA val 279 labels an hour
    from haru_sim.dialogue.synth.fit import timing_sample
    from haru_sim.dialogue.synth.timing import timing_preset

    rich = summary(timing_sample(timing_preset("mediation_rich"), hours=1.0, seed=0))
    assert 1.0 <= rich["turn_mean_s"] <= 4.0  # the 1-4 s many corpora show


@pytest.fixture(scope="module")
def swb():
    return switchboard_sample()  # all 1,283 calls: about 3 s


@needs_swb
def test_ks_vs_switchboard(swb):
    s, _ = _timing_sample(60, seed=1)
    ks = ks_distances(s, swb)
    # One hour (~400 transfers); the fitted default's offsets sit at KS ~0.09 on 5 h samples.
    assert ks["offsets"] < 0.13 and ks["pauses"] < 0.1 and ks["turns"] < 0.2
    table = format_table(s, swb)
    assert "KS distance" in table and "offset peak" in table


@needs_swb
def test_default_timing_is_fitted_to_switchboard(swb):
    """What `corpus stats` shows for the default timing: turn lengths within KS 0.15 of
    Switchboard train and a long-silence rate near its 3.3 an hour; the mediation-rich timing
    is far from both (the reason it is a named preset, not the default)."""
    from haru_sim.dialogue.synth.fit import timing_sample
    from haru_sim.dialogue.synth.timing import timing_preset

    s = timing_sample(TimingConfig(), hours=5.0, seed=11)
    ks, m, ref = ks_distances(s, swb), summary(s), summary(swb)
    assert ks["turns"] <= 0.15 and ks["offsets"] < 0.12 and ks["pauses"] < 0.08
    assert ref["long_silences_per_h"] / 2 <= m["long_silences_per_h"] <= 2.5 * ref["long_silences_per_h"]
    rich = timing_sample(timing_preset("mediation_rich"), hours=2.0, seed=11)
    assert ks_distances(rich, swb)["turns"] > 0.3
    assert summary(rich)["long_silences_per_h"] > 5 * ref["long_silences_per_h"]
    text = format_table(s, swb)
    assert "turn length KS vs Switchboard train" in text and "long silences" in text


@needs_swb
def test_timing_fit_runs_and_does_not_get_worse(swb):
    from haru_sim.dialogue.synth import fit as fit_module
    from haru_sim.dialogue.synth.fit import FIT_PARAMETERS, fit_timing, format_fit

    fit = fit_timing(swb, hours=0.3, max_evals=8, check_seeds=(1,), check_hours=0.3)
    grid = (len(fit_module.GRID_IPUS_PER_TURN) * len(fit_module.GRID_LATER_IPU_MU)
            * len(fit_module.GRID_WIDE_SCALE))
    assert fit.evaluations <= 1 + grid + 8 + 1 and fit.loss <= fit.start_loss
    assert set(fit.fitted()) == {*FIT_PARAMETERS, "later_ipu_sigma"}
    assert "ipus_per_turn" in format_fit(fit) and len(fit.checks) == 1


@needs_swb
def test_switchboard_figures(swb):
    m = summary(swb)
    assert 100 < m["offset_median_ms"] < 220 and 0.33 < m["overlap_share"] < 0.43
    assert 1.1 < m["ipu_median_s"] < 1.5 and 450 < m["pause_median_ms"] < 560


@needs_swb
def test_small_synthetic_corpus_end_to_end(tmp_path, swb):
    from haru_sim.dialogue.corpus import Corpus
    from haru_sim.dialogue.stats import dialogue_sample
    from haru_sim.dialogue.synth import SynthConfig, synthesize_corpus

    synthesize_corpus(tmp_path, 2.0, seed=0, config=SynthConfig(dialogue_minutes=1.0), progress=False)
    s = dialogue_sample(Corpus.open(tmp_path))
    assert s.planted_backchannels is not None and len(s.offsets) > 5
    # 2 minutes, ~10 transfers on the Switchboard-like timing: a loose check (the 95 % critical
    # KS value for 10 samples is about 0.41).
    assert ks_distances(s, swb)["offsets"] < 0.45


def test_cli_synth_and_stats(tmp_path, capsys):
    from haru_sim.cli import main

    out = tmp_path / "c"
    rc = main(["corpus", "synth", "--out", str(out), "--minutes", "1", "--dialogue-minutes", "0.5",
               "--seed", "2", "--dominance", "0.7", "--timing", "mediation_rich",
               "--cue-strength", "0.4", "--intonation", "0.5"])
    assert rc == 0 and (out / "manifest.json").exists()
    import json

    config = json.loads(next(out.glob("*/meta.json")).read_text())["extra"]["config"]
    assert config["timing"]["ipus_per_turn"] == 1.7 and config["timing"]["dominance"] == 0.7
    assert config["cues"]["intonation"] == 0.5  # a single knob overrides the strength
    assert config["cues"]["gaze"] == 0.4 and config["cues"]["inhalation"] == 0.2
    assert main(["corpus", "stats", str(out), "--no-swb"]) == 0
    text = capsys.readouterr().out
    assert "offset peak" in text and "backchannels/h (labelled)" in text
    assert main(["corpus", "stats", str(tmp_path / "nope"), "--no-swb"]) == 2  # one-line error
    assert main(["corpus", "synth", "--out", str(out), "--minutes", "1", "--gaze", "2"]) == 2
    assert main(["corpus", "synth", "--out", str(out), "--minutes", "1",
                 "--cue-strength", "1.5"]) == 2
