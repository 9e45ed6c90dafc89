"""The oracle mediator: the MM-VAP mediator's rules run on perfect perception.

The oracle is not a different rule set. It is :class:`~haru_sim.policies.mediator.MediatorPolicy`
run on ``perception="oracle"``: the environment fills ``va_prob``, ``p_now``, ``p_future``,
``p_bc`` and ``p_silence`` from the true voice activity and its true next two seconds (still
delayed by ``perception_latency_s``): open loop the recording's, closed loop the simulated
conversation's, assuming the robot says nothing more (see ``haru_sim.env.perception``). Its scores are therefore the ceiling of what the interface can
reach with a perfect turn-taking model, and the gap between ``mmvap`` and ``oracle`` is the part
of the result that a better model could still win.

The preset ``agents/oracle.yaml`` asks the environment for that perception mode (its ``env:``
block, which wins over other overrides in the evaluation), and sets the oracle-specific
parameters of :class:`OracleConfig`:

- ``quiet_max_p_future`` is 0.6 like ``quiet_max_p_now`` (the MM-VAP mediator's 0.9 reflects a
  model whose p_future says little about whether anyone will speak; a true future does);
- the silence rule is the mediator's: ``p_silence`` of a true future is 0 or 1, so
  ``quiet_min_p_silence`` (0.5, at most 1 when degraded) prompts only when nobody will speak
  in the next 1.2 s, the one question ``p_now`` / ``p_future`` (0.5 / 0.5 for "nobody" and
  "both" alike) could not answer;
- ``face_weight`` and ``snr_weight`` are 0: faces and audio do not feed ground truth, so missing
  faces or noise are no reason for caution; latency still is (``latency_weight`` stays 1), since
  a delayed truth is still late.
"""

from __future__ import annotations

from dataclasses import dataclass

from haru_sim.policies.mediator import MediatorConfig, MediatorPolicy

#: The environment overrides an oracle agent needs (also in agents/oracle.yaml).
ORACLE_ENV = {"perception": "oracle"}


@dataclass(frozen=True)
class OracleConfig(MediatorConfig):
    face_weight: float = 0.0
    snr_weight: float = 0.0
    quiet_max_p_future: float = 0.6


class OraclePolicy(MediatorPolicy):
    name = "oracle"

    def __init__(self, config: OracleConfig | None = None):
        super().__init__(config or OracleConfig())
