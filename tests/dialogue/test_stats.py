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
    assert 250 <= m["backchannels_per_h"] <= 1500
    assert 1.0 <= m["turn_mean_s"] <= 4.0
    assert 250 <= planted / s.hours <= 1500


@pytest.fixture(scope="module")
def swb():
    return switchboard_sample()  # all 1,283 calls: about 3 s


@needs_swb
def test_ks_vs_switchboard(swb):
    s, _ = _timing_sample(60, seed=1)
    ks = ks_distances(s, swb)
    assert ks["offsets"] < 0.1 and ks["pauses"] < 0.1
    table = format_table(s, swb)
    assert "KS distance" in table and "offset peak" in table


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
    assert s.planted_backchannels is not None and len(s.offsets) > 10
    assert ks_distances(s, swb)["offsets"] < 0.35  # 2 minutes, ~30 transfers: a loose check


def test_cli_synth_and_stats(tmp_path, capsys):
    from haru_sim.cli import main

    out = tmp_path / "c"
    rc = main(["corpus", "synth", "--out", str(out), "--minutes", "1", "--dialogue-minutes", "0.5",
               "--seed", "2", "--dominance", "0.7", "--intonation", "0.5"])
    assert rc == 0 and (out / "manifest.json").exists()
    assert main(["corpus", "stats", str(out), "--no-swb"]) == 0
    text = capsys.readouterr().out
    assert "offset peak" in text and "backchannels/h (labelled)" in text
    assert main(["corpus", "stats", str(tmp_path / "nope"), "--no-swb"]) == 2  # one-line error
    assert main(["corpus", "synth", "--out", str(out), "--minutes", "1", "--gaze", "2"]) == 2
