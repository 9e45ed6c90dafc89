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
_BASE, _NECK, _TILT, _ROLL, _STROKE = (_I[n] for n in ("base_yaw", "neck_tilt", "eyes_tilt", "eyes_roll", "eyes_stroke"))
_PH, _PV = _I["pupil_horizontal"], _I["pupil_vertical"]


def _head_angles(target: tuple[float, float, float], root: tuple[float, float, float],
                 r: list[float], origin: tuple[float, float, float]) -> tuple[float, float]:
    """Yaw about the base's axis and pitch from the eye centre to ``target``, both in the
    robot's root frame (R^T (p - root), ``r`` the root's row-major 3x3 rotation). Plain floats:
    this runs every motor tick, where numpy's per-call overhead on 3-vectors costs more than
    the maths."""
    tx, ty, tz = target
    rx, ry, rz = root
    ox, oy, oz = origin
    px, py, pz = tx - rx, ty - ry, tz - rz
    lx = r[0] * px + r[3] * py + r[6] * pz
    ly = r[1] * px + r[4] * py + r[7] * pz
    qx, qy, qz = ox - rx, oy - ry, oz - rz
    olx = r[0] * qx + r[3] * qy + r[6] * qz
    oly = r[1] * qx + r[4] * qy + r[7] * qz
    dz = (r[2] * px + r[5] * py + r[8] * pz) - (r[2] * qx + r[5] * qy + r[8] * qz)
    return math.atan2(ly, lx), math.atan2(dz, math.hypot(lx - olx, ly - oly))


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
        self._lows = scene.lows.tolist()
        self._highs = scene.highs.tolist()
        self.reset()

    def reset(self) -> None:
        s = self.scene
        self.setpoint = s.data.ctrl[s.actuator_ids].copy()
        self.goal = self.setpoint.copy()
        self._target: np.ndarray | None = None
        self._head_yaw_goal = self.goal[_I["base_yaw"]]
        self._pitch_goal = self.goal[_I["neck_tilt"]] + self.goal[_I["eyes_tilt"]]
        self._retarget = False
        self._ramps: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        ids = s.actuator_ids
        # ctrl as one slice view where the actuators are adjacent (a fancy-index write costs
        # more than the ramp); MjData's arrays are fixed buffers, so the view stays valid.
        self._ctrl = (s.data.ctrl[int(ids[0]):int(ids[-1]) + 1]
                      if np.array_equal(ids, np.arange(ids[0], ids[0] + len(ids))) else None)
        # A root welded to the world sits still: its frame is read once (after the reset's
        # kinematics), not every tick.
        m, root = s.model, s.root_body
        self._fixed_root = (int(m.body_jntnum[root]) == 0 and int(m.body_mocapid[root]) < 0
                            and int(m.body_parentid[root]) == 0)
        self._root = (s.data.xpos[root].tolist(), s.data.xmat[root].tolist())
        cfg, lows, highs = self.config, self._lows, self._highs
        # What drive() reads of the configuration, as plain values.
        self._constants = (
            math.radians(cfg.head_yaw_deadband_deg), math.radians(cfg.head_pitch_deadband_deg),
            min(max(math.radians(cfg.roll_deg), lows[_ROLL]), highs[_ROLL]),
            min(max(cfg.stroke, lows[_STROKE]), highs[_STROKE]),
            cfg.use_base, cfg.use_neck, cfg.use_eyes, cfg.use_pupils, cfg.neck_share,
            s.pupil_depth)
        self._tick_steps: dict[float, list[float]] = {}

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
        ramp = self._ramps.get(dt)
        if ramp is None:
            step = self.scene.max_speeds * dt
            ramp = self._ramps[dt] = (step, -step)
        # setpoint += clip(goal - setpoint, -v dt, +v dt); ufuncs with out= keep this cheap.
        delta = np.subtract(self.goal, self.setpoint)
        np.minimum(delta, ramp[0], out=delta)
        np.maximum(delta, ramp[1], out=delta)
        self.setpoint += delta
        if self._ctrl is not None:  # goals are already inside the ranges
            self._ctrl[:] = self.setpoint
        else:
            self.scene.data.ctrl[self.scene.actuator_ids] = self.setpoint
        return self.setpoint

    def drive(self, ticks: int, dt: float, step_physics, *, track: tuple[int, ...] = ()) -> None:
        """``ticks`` motor ticks of ``dt`` seconds, each :meth:`update` then
        ``step_physics()`` (the physics for one tick), in one loop with the state in plain
        floats: the same arithmetic as :meth:`update`, operation for operation (the tests
        compare the trajectories bit for bit), without its per-call costs.

        ``track``: site ids whose mean position becomes the target before every tick (a person's
        face site, or both for the group: ``HaruRobot``'s tracking of a moving face); empty:
        the target set with :meth:`set_target` (or none) is kept.
        """
        if ticks <= 0:
            return
        s, d = self.scene, self.scene.data
        lows, highs = self._lows, self._highs
        step = self._tick_steps.get(dt)
        if step is None:
            step = self._tick_steps[dt] = (s.max_speeds * dt).tolist()
        goal, setpoint = self.goal.tolist(), self.setpoint.tolist()
        n = len(goal)
        sites, xmat = d.site_xpos, d.xmat
        origin_id, eye_id = s.gaze_origin_site, s.eye_body
        (yaw_band, pitch_band, roll, stroke, use_base, use_neck, use_eyes, use_pupils, share,
         depth) = self._constants
        fixed_root, root = self._fixed_root, self._root
        yaw_goal, pitch_goal = self._head_yaw_goal, self._pitch_goal
        target = None if self._target is None else self._target.tolist()
        one = track[0] if len(track) == 1 else None
        ctrl = self._ctrl
        for _ in range(ticks):
            if one is not None:
                target = sites[one].tolist()
            elif track:  # the mean of two sites, as 0.5 * (a + b)
                (ax, ay, az), (bx, by, bz) = sites[track[0]].tolist(), sites[track[1]].tolist()
                target = [0.5 * (ax + bx), 0.5 * (ay + by), 0.5 * (az + bz)]
            if target is not None:  # _update_goals, inlined
                tx, ty, tz = target
                if fixed_root:
                    (rx, ry, rz), r = root
                else:
                    rx, ry, rz = d.xpos[s.root_body].tolist()
                    r = d.xmat[s.root_body].tolist()
                ox, oy, oz = sites[origin_id].tolist()
                yaw, pitch = _head_angles((tx, ty, tz), (rx, ry, rz), r, (ox, oy, oz))
                if abs(yaw - yaw_goal) > yaw_band:
                    yaw_goal = yaw
                if abs(pitch - pitch_goal) > pitch_band:
                    pitch_goal = pitch
                if use_base:
                    goal[_BASE] = min(max(yaw_goal, lows[_BASE]), highs[_BASE])
                neck = pitch_goal * share if use_neck else 0.0
                neck = min(max(neck, lows[_NECK]), highs[_NECK])
                goal[_NECK] = neck
                if use_eyes:
                    goal[_TILT] = min(max(pitch_goal - neck, lows[_TILT]), highs[_TILT])
                    goal[_ROLL] = roll
                    goal[_STROKE] = stroke
                if use_pupils:
                    e = xmat[eye_id].tolist()
                    wx, wy, wz = tx - ox, ty - oy, tz - oz
                    ex = e[0] * wx + e[3] * wy + e[6] * wz
                    if ex > 1e-6:
                        ey = e[1] * wx + e[4] * wy + e[7] * wz
                        ez = e[2] * wx + e[5] * wy + e[8] * wz
                        goal[_PH] = min(max(depth * ey / ex, lows[_PH]), highs[_PH])
                        goal[_PV] = min(max(depth * ez / ex, lows[_PV]), highs[_PV])
            for i in range(n):  # the ramp: setpoint += clip(goal - setpoint, -v dt, v dt)
                delta = goal[i] - setpoint[i]
                limit = step[i]
                if delta > limit:
                    delta = limit
                elif delta < -limit:
                    delta = -limit
                setpoint[i] += delta
            if ctrl is not None:
                ctrl[:] = setpoint
            else:
                d.ctrl[s.actuator_ids] = setpoint
            step_physics()
        self.goal[:] = goal
        self.setpoint[:] = setpoint
        self._head_yaw_goal, self._pitch_goal = yaw_goal, pitch_goal
        if track:
            self._target = np.array(target, dtype=float)

    def _update_goals(self, target: np.ndarray) -> None:
        # Plain float arithmetic: this runs every motor tick, and numpy's per-call overhead on
        # 3-vectors would cost more than the maths.
        cfg, s, d = self.config, self.scene, self.scene.data
        goal = self.goal
        tx, ty, tz = target.tolist()
        if self._fixed_root:
            (rx, ry, rz), r = self._root
        else:
            rx, ry, rz = d.xpos[s.root_body].tolist()
            r = d.xmat[s.root_body].tolist()
        ox, oy, oz = d.site_xpos[s.gaze_origin_site].tolist()
        yaw, pitch = _head_angles((tx, ty, tz), (rx, ry, rz), r, (ox, oy, oz))
        if abs(yaw - self._head_yaw_goal) > math.radians(cfg.head_yaw_deadband_deg):
            self._head_yaw_goal = yaw
        if abs(pitch - self._pitch_goal) > math.radians(cfg.head_pitch_deadband_deg):
            self._pitch_goal = pitch
        lows, highs = self._lows, self._highs
        if cfg.use_base:
            goal[_BASE] = min(max(self._head_yaw_goal, lows[_BASE]), highs[_BASE])
        neck = self._pitch_goal * cfg.neck_share if cfg.use_neck else 0.0
        neck = min(max(neck, lows[_NECK]), highs[_NECK])
        goal[_NECK] = neck
        if cfg.use_eyes:
            goal[_TILT] = min(max(self._pitch_goal - neck, lows[_TILT]), highs[_TILT])
            goal[_ROLL] = min(max(math.radians(cfg.roll_deg), lows[_ROLL]), highs[_ROLL])
            goal[_STROKE] = min(max(cfg.stroke, lows[_STROKE]), highs[_STROKE])
        # Pupils: aim the ray in the eye unit's current frame, so they absorb the head's lag.
        if cfg.use_pupils:
            e = d.xmat[s.eye_body].tolist()
            wx, wy, wz = tx - ox, ty - oy, tz - oz
            ex = e[0] * wx + e[3] * wy + e[6] * wz
            if ex > 1e-6:
                ey = e[1] * wx + e[4] * wy + e[7] * wz
                ez = e[2] * wx + e[5] * wy + e[8] * wz
                depth = s.pupil_depth
                goal[_PH] = min(max(depth * ey / ex, lows[_PH]), highs[_PH])
                goal[_PV] = min(max(depth * ez / ex, lows[_PV]), highs[_PV])
