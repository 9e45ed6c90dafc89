"""Floor state, interaction statistics and the scoring of every policy (the same code for all)."""

from haru_sim.mediation.floor import (
    NOBODY,
    FloorConfig,
    FloorTransfer,
    floor_holder,
    floor_transfers,
    ipus,
)
from haru_sim.mediation.scoring import (
    EpisodeScores,
    EpisodeTimeline,
    Intervention,
    Opportunity,
    ScoringConfig,
    expected_gaze,
    opportunities,
    score_episode,
)

__all__ = [
    "NOBODY", "EpisodeScores", "EpisodeTimeline", "FloorConfig", "FloorTransfer", "Intervention",
    "Opportunity", "ScoringConfig", "expected_gaze", "floor_holder", "floor_transfers", "ipus",
    "opportunities", "score_episode",
]
