"""The environment gives, step for step, the rewards, observations and scores it gave before
it was split into physics and task (``reference.py`` records them); and at the MJCF's 2 ms
physics step, what it gave when 2 ms was the default (``reference_episodes_2ms.json``: the
speed work on the motor loop changed no bit of it)."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest


def _reference():
    spec = importlib.util.spec_from_file_location(
        "_env_reference", Path(__file__).resolve().parent / "reference.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


_REF = _reference()
CASES, DATA, run_case = _REF.CASES, _REF.DATA, _REF.run_case


@pytest.fixture(scope="module")
def recorded() -> dict:
    return {**json.loads(DATA.read_text()), **json.loads(_REF.DATA_2MS.read_text())}


@pytest.mark.parametrize("case", CASES + _REF.CASES_2MS, ids=lambda c: f"{c[0]}-seed{c[2]}")
def test_episode_equals_the_recorded_reference(case, recorded, tiny_corpus, tiny_annotations):
    name, kw, seed = case
    ref = recorded[f"{name}/seed{seed}"]
    got = run_case(tiny_corpus.root, tiny_annotations, dict(kw), seed)
    assert (got["dialogue_id"], got["start_s"]) == (ref["dialogue_id"], ref["start_s"])
    assert got["looked_at"] == ref["looked_at"]
    assert got["rewards"] == ref["rewards"]  # exact: same terms, same order of summing
    assert got["terms"] == ref["terms"]
    assert got["obs_sha256"] == ref["obs_sha256"]
    scores = json.loads(json.dumps(got["scores"]))
    # Every score recorded then is unchanged; the raw counts added since agree with the ratios.
    assert {k: scores[k] for k in ref["scores"]} == ref["scores"]
    assert scores["covered_opportunities"] == (ref["scores"]["opportunities"]
                                               - ref["scores"]["missed_opportunities"])
    if scores["moved_shifts"]:  # the share within 300 ms is of the shifts the gaze made
        assert scores["quick_shifts"] / scores["moved_shifts"] == ref["scores"]["shift_within_quick"]
