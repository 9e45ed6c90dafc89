"""The gaze sweep: look at A, then B, then A again, and measure each gaze shift.

For each shift the controller is given the new target at ``start``; we record

- ``arrival_s``: the first time the gaze ray is within the tolerance of the new target (a
  person's face centre, or the midpoint between the faces for "group");
- ``settle_s``: the time from which, to the end of the dwell, the gaze stays within the tolerance
  and every robot joint moves slower than ``settle_speed`` (head and pupils at rest).

Times are measured at the motor rate (10 ms resolution by default).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass

import numpy as np

from haru_sim.robot.gaze import angle_to
from haru_sim.robot.robot import HaruRobot


@dataclass(frozen=True)
class GazeShift:
    source: str | None
    target: str
    start: float
    arrival_s: float | None
    settle_s: float | None
    final_error_deg: float

    def as_dict(self) -> dict:
        return asdict(self)


def gaze_sweep(
    robot: HaruRobot,
    sequence: Sequence[str] = ("A", "B", "A"),
    *,
    dwell: float = 1.6,
    tolerance_deg: float = 5.0,
    settle_speed: float = 0.02,
    on_tick: Callable[[HaruRobot], None] | None = None,
) -> list[GazeShift]:
    """Run the sweep from the robot's current state; ``on_tick`` is called after every tick
    (for example to render video frames)."""
    shifts = []
    previous: str | None = None
    ticks = robot.ticks_for(dwell)
    for target in sequence:
        robot.look_at(target)
        start = robot.time
        arrival = None
        settled_since = None
        for _ in range(ticks):
            robot.advance(robot.tick)
            if on_tick is not None:
                on_tick(robot)
            error = angle_to(robot.scene, robot.target_point(target))
            on_target = error <= math.radians(tolerance_deg)
            if on_target and arrival is None:
                arrival = robot.time - start
            still = bool(np.all(np.abs(robot.scene.qvel()) < settle_speed))
            if on_target and still:
                if settled_since is None:
                    settled_since = robot.time - start
            else:
                settled_since = None
        shifts.append(GazeShift(
            source=previous, target=target, start=round(start, 6),
            arrival_s=None if arrival is None else round(arrival, 3),
            settle_s=None if settled_since is None else round(settled_since, 3),
            final_error_deg=round(math.degrees(angle_to(robot.scene, robot.target_point(target))), 3),
        ))
        previous = target
    return shifts


def format_shifts(shifts: Sequence[GazeShift]) -> str:
    rows = ["| shift | gaze arrives (s) | settled (s) | final error (deg) |",
            "|---|---|---|---|"]
    for s in shifts:
        name = f"{s.source or 'home'} -> {s.target}"
        arrive = "never" if s.arrival_s is None else f"{s.arrival_s:.2f}"
        settle = "never" if s.settle_s is None else f"{s.settle_s:.2f}"
        rows.append(f"| {name} | {arrive} | {settle} | {s.final_error_deg:.2f} |")
    return "\n".join(rows)
