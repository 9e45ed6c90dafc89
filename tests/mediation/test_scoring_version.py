"""SCORING_VERSION is bumped by hand; this pins the scoring sources' hash to it, so an edit of
them cannot pass the tests until someone decides whether the scores changed."""

from __future__ import annotations

import hashlib
from pathlib import Path

from haru_sim.mediation import floor, outcomes, scoring

#: sha256 of the scoring sources (scoring.py, floor.py, outcomes.py, in that order) per version.
#: After editing them: if any score can change, bump ``SCORING_VERSION`` and add its line; if
#: none can (a comment, a refactor), replace the current version's hash.
PINNED = {
    1: "5707903dc6860165912b61d2df51c7e96370a58faf4a1886add5f667f48bebbb",
}


def sources_hash() -> str:
    h = hashlib.sha256()
    for module in (scoring, floor, outcomes):
        h.update(Path(module.__file__).read_bytes())
    return h.hexdigest()


def test_scoring_sources_match_their_version():
    assert scoring.SCORING_VERSION in PINNED, (
        f"SCORING_VERSION {scoring.SCORING_VERSION} has no pinned hash; add "
        f"{scoring.SCORING_VERSION}: {sources_hash()!r} to PINNED")
    assert sources_hash() == PINNED[scoring.SCORING_VERSION], (
        "the scoring sources changed without a decision: if any score can change, bump "
        "haru_sim.mediation.scoring.SCORING_VERSION (old records are then re-run) and pin "
        f"the new hash {sources_hash()!r}; if none can, re-pin the current version's hash")
