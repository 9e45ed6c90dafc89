"""Floor state, interaction statistics and the scoring of every policy (the same code for all)."""

from haru_sim.mediation.floor import (
    NOBODY,
    FloorConfig,
    FloorTransfer,
    floor_holder,
    floor_transfers,
    ipus,
)

__all__ = ["NOBODY", "FloorConfig", "FloorTransfer", "floor_holder", "floor_transfers", "ipus"]
