"""The ceiling: a policy that knows what the scorer will reward (an upper bound, not a robot).

It reads privileged information instead of the observation. In the environment, the reset
info's ``info["lookahead"]`` (:class:`haru_sim.env.task.Lookahead`) tells it, at every step,
what the scorer will read if the robot says nothing more, and how the judge would rule on a
prompt started now; in docs/scoring.md's terms:

- **Gaze**: the scorer's expected gaze ``lead_s`` ahead (default 0.45 s, about the head's
  travel time between the two people), so the head is on the right person when it arrives:
  the one person expected at frame ``k + round(lead_s * rate)`` of the conversation the
  scorer will read (closed loop the simulated one, the people's responses to the robot's
  earlier prompts included, as if it said nothing more); when both are (an anticipation
  window), the one who does not hold the floor then (the incoming speaker, who stays right
  after the transfer); when nobody is (before the first speech), the group.
- **Intervention**: while the recording is in a mediation opportunity's silence that it has
  not prompted in yet, a prompt addressed to that opportunity's addressee at the first step
  where the judge would rule it appropriate and covering (closed loop tried on a copy of the
  conversation: no barge-in, no collision, nobody else pre-empted). Every prompt it makes is
  therefore appropriate (live perception aside, see ``Lookahead``), and it covers every
  opportunity that any prompt could cover at the moments it is in.

Without a look-ahead (a hand-made info holding only ``info["truth"]``, the episode's
:class:`~haru_sim.mediation.scoring.GroundTruth`), it reads that truth instead, at the
recording position ``info["recording_time"] - info["start_s"]`` (else the episode time
``info["time"]``): the gaze ``lead_s`` ahead and a prompt at the first step of each
opportunity. That is exact open loop; closed loop the people's answers re-time the
conversation and it is no bound. With neither key, the policy raises a
:class:`~haru_sim.errors.ConfigError` on its first step.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from haru_sim.errors import ConfigError
from haru_sim.mediation.contract import ADDRESS_A, GAZE_A, GAZE_GROUP, NO_INTERVENTION, action
from haru_sim.mediation.scoring import APPROPRIATE, GroundTruth
from haru_sim.policies.base import Clock

#: The reset-info key that carries the episode's ground truth.
TRUTH_KEY = "truth"
#: The reset-info key that carries the environment's privileged look-ahead.
LOOKAHEAD_KEY = "lookahead"
_EPS = 1e-6


@dataclass(frozen=True)
class CeilingConfig:
    #: Seconds ahead the expected gaze is read (the head's travel time).
    lead_s: float = 0.45
    #: Prompt in every opportunity the judge would approve (False: gaze only).
    prompt: bool = True
    dt_s: float = 0.05  # control period, used only when info carries no "time"

    def __post_init__(self) -> None:
        if not 0 <= self.lead_s <= 5:
            raise ConfigError(f"lead_s must be in [0, 5] s, got {self.lead_s}")
        if self.dt_s <= 0:
            raise ConfigError(f"dt_s must be > 0, got {self.dt_s}")


class CeilingPolicy:
    name = "ceiling"

    def __init__(self, config: CeilingConfig | None = None):
        self.config = config or CeilingConfig()
        self.clock = Clock(self.config.dt_s)
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        self.clock.reset()
        self.truth: GroundTruth | None = None
        self.lookahead: Any = None
        self._start_s = 0.0
        self._prompted: set[int] = set()
        self.gaze = GAZE_GROUP

    def _read_truth(self, info: Mapping[str, Any]) -> GroundTruth:
        if self.truth is None:
            truth = info.get(TRUTH_KEY) if info else None
            if not isinstance(truth, GroundTruth):
                raise ConfigError(
                    f"the ceiling policy needs the episode's ground truth in the reset info "
                    f"(info[{TRUTH_KEY!r}], a haru_sim.mediation.scoring.GroundTruth, which "
                    "haru_sim/Mediation-v0 gives with info['lookahead']); this info has none",
                    field=TRUTH_KEY)
            self.truth = truth
            self.lookahead = info.get(LOOKAHEAD_KEY)
            self._start_s = float(info.get("start_s", 0.0))
        return self.truth

    def _position(self, info: Mapping[str, Any], t: float) -> float:
        """Seconds into the truth the coming step starts at (without a look-ahead)."""
        r = info.get("recording_time") if info else None
        return t if r is None else float(r) - self._start_s

    def _gaze(self, truth: GroundTruth, frame: int) -> None:
        """The expected gaze of ``truth`` ``lead_s`` after ``frame`` (module docstring)."""
        rate = truth.frame_rate
        ahead = min(max(frame + int(round(self.config.lead_s * rate)), 0), truth.n - 1)
        expected = truth.expected[ahead]
        if expected.all():
            holder = int(truth.holder[ahead])
            self.gaze = GAZE_A + (1 - holder if holder in (0, 1) else int(np.argmax(expected)))
        elif expected.any():
            self.gaze = GAZE_A + int(np.argmax(expected))
        elif not truth.va[:min(max(frame, 0), truth.n - 1) + 1].any():
            self.gaze = GAZE_GROUP  # before the first speech nobody is expected

    def _open(self, pos: float) -> list[int]:
        """The opportunities of the recording not prompted in whose silence ``pos`` is."""
        return [j for j, o in enumerate(self.truth.opportunities)
                if j not in self._prompted and o.start - _EPS <= pos < o.end]

    def act(self, obs: Mapping[str, Any] | np.ndarray, info: Mapping[str, Any]) -> np.ndarray:
        truth = self._read_truth(info)
        t = self.clock.tick(info)
        look = self.lookahead
        if look is not None:
            self._gaze(look.truth(), look.step)
            pos = look.recording_s
        else:
            pos = self._position(info, t)
            self._gaze(truth, int(round(pos * truth.frame_rate)))

        intervention = NO_INTERVENTION
        if self.config.prompt:
            for j in self._open(pos):
                o = truth.opportunities[j]
                if look is not None:
                    verdict = look.prompt_verdict(o.addressee)
                    if verdict is None or not (verdict.outcome == APPROPRIATE and verdict.covers
                                               and verdict.opportunity == j):
                        continue  # not now: try again at the next step
                intervention = ADDRESS_A + int(o.addressee)
                self._prompted.add(j)
                break
        return action(self.gaze, intervention)
