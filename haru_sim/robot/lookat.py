"""Look-at control: a 3-D target point becomes joint setpoints, at the motor rate.

Eye-head coordination as in people and in Haru's own controller: the pupils jump to the target
at once (fast, small range) while the base and neck follow for large shifts; as the head turns,
the pupils counter-rotate so that the gaze stays on the target, and they are back at the centre
when the head arrives (then the eye camera looks straight at the target too).

- Base yaw aims the eye unit horizontally at the target; neck tilt and eyes tilt share the
  vertical angle (``neck_share`` to the neck). The head moves only when the target leaves a
  dead band around its current goal (``head_*_deadband_deg``), so small shifts (a person nodding)
  are done by the pupils alone.
- The pupils are aimed in the eye unit's current frame: the ray from the virtual eye centre
  through a pupil offset ``u`` deviates by ``atan(u / pupil_depth)``.
- Every setpoint moves towards its goal at most at the joint's maximum speed (the MJCF's
  ``max_speed:<joint>``, overridable), which is how the speed limits are respected: the
  position servos themselves are critically damped and do not overshoot a ramp.
- Base, neck, eyes and pupils can each be disabled (then they hold their home position).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from haru_sim.errors import ConfigError
from haru_sim.robot.config import JOINTS
from haru_sim.robot.scene import HaruScene

_I = {name: i for i, name in enumerate(JOINTS)}


@dataclass(frozen=True)
class LookAtConfig:
    """Parameters of the look-at controller (angles in degrees, lengths in metres)."""

    neck_share: float = 0.5
    head_yaw_deadband_deg: float = 8.0
    head_pitch_deadband_deg: float = 6.0
    stroke: float = 0.0
    roll_deg: float = 0.0
    use_base: bool = True
    use_neck: bool = True
    use_eyes: bool = True
    use_pupils: bool = True

    def __post_init__(self) -> None:
        if not 0.0 <= self.neck_share <= 1.0:
            raise ConfigError(f"neck_share must be in [0, 1], got {self.neck_share}")
        if self.head_yaw_deadband_deg < 0 or self.head_pitch_deadband_deg < 0:
            raise ConfigError("dead bands must be non-negative")


class LookAtController:
    """Turns a target point into setpoints for the robot's position servos."""

    def __init__(self, scene: HaruScene, config: LookAtConfig | None = None):
        self.scene = scene
        self.config = config or LookAtConfig()
        self.reset()

    def reset(self) -> None:
        self.setpoint = self.scene.data.ctrl[self.scene.actuator_ids].copy()
        self.goal = self.setpoint.copy()
        self._target: np.ndarray | None = None
        self._head_yaw_goal = self.goal[_I["base_yaw"]]
        self._pitch_goal = self.goal[_I["neck_tilt"]] + self.goal[_I["eyes_tilt"]]
        self._retarget = False

    def set_target(self, point: np.ndarray | None) -> None:
        """Look at ``point`` (world coordinates) from now on; None holds the current goal."""
        if point is None:
            self._target = None
            return
        new = np.asarray(point, dtype=float).copy()
        self._target = new

    @property
    def target(self) -> np.ndarray | None:
        return None if self._target is None else self._target.copy()

    def update(self, dt: float) -> np.ndarray:
        """One motor tick of ``dt`` seconds: compute goals, ramp setpoints, write ``ctrl``."""
        if self._target is not None:
            self._update_goals(self._target)
        step = self.scene.max_speeds * dt
        self.setpoint += np.clip(self.goal - self.setpoint, -step, step)
        self.scene.set_ctrl(self.setpoint)
        return self.setpoint

    def _update_goals(self, target: np.ndarray) -> None:
        cfg, s, d = self.config, self.scene, self.scene.data
        goal = self.goal
        # Head: horizontal angle about the base's yaw axis, vertical angle from the eye centre.
        root = d.xpos[s.root_body]
        root_rot = d.xmat[s.root_body].reshape(3, 3)
        rel = root_rot.T @ (target - root)
        yaw = math.atan2(rel[1], rel[0])
        origin = root_rot.T @ (d.site_xpos[s.gaze_origin_site] - root)
        dx, dy, dz = rel - origin
        pitch = math.atan2(dz, math.hypot(dx, dy))
        if abs(yaw - self._head_yaw_goal) > math.radians(cfg.head_yaw_deadband_deg):
            self._head_yaw_goal = yaw
        if abs(pitch - self._pitch_goal) > math.radians(cfg.head_pitch_deadband_deg):
            self._pitch_goal = pitch
        if cfg.use_base:
            goal[_I["base_yaw"]] = self._head_yaw_goal
        neck = self._pitch_goal * cfg.neck_share if cfg.use_neck else 0.0
        neck = min(max(neck, s.lows[_I["neck_tilt"]]), s.highs[_I["neck_tilt"]])
        goal[_I["neck_tilt"]] = neck
        if cfg.use_eyes:
            goal[_I["eyes_tilt"]] = self._pitch_goal - neck
            goal[_I["eyes_roll"]] = math.radians(cfg.roll_deg)
            goal[_I["eyes_stroke"]] = cfg.stroke
        # Pupils: aim the ray in the eye unit's current frame, so they absorb the head's lag.
        if cfg.use_pupils:
            eye_rot = d.xmat[s.eye_body].reshape(3, 3)
            e = eye_rot.T @ (target - d.site_xpos[s.gaze_origin_site])
            if e[0] > 1e-6:
                goal[_I["pupil_horizontal"]] = s.pupil_depth * e[1] / e[0]
                goal[_I["pupil_vertical"]] = s.pupil_depth * e[2] / e[0]
        np.clip(goal, s.lows, s.highs, out=goal)
