"""The physics of ``haru_sim/Mediation-v0``: the MuJoCo robot in its scene, and the people in it.

:class:`MediationPhysics` is everything the environment does with MuJoCo (dm_control's
"Physics"): it poses the two people as the recording says (:class:`~haru_sim.env.people.
PeopleAnimator`), runs the robot's motor loop for one control period towards a gaze target or
joint goals, and reports what the robot's body then senses as a :class:`~haru_sim.env.task.
Sensed`: whom the gaze ray is on, which faces are in the eye camera's view, how far the head
hinges travelled and the observed joints. It knows nothing of rewards, scores or observations
(that is :class:`haru_sim.env.task.MediationTask`).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

import haru_sim.env.kinematic_kernel as kinematic_kernel
from haru_sim.dialogue.model import Dialogue
from haru_sim.env.people import PeopleAnimator
from haru_sim.env.task import OBSERVED_JOINTS, Sensed
from haru_sim.mediation.contract import GAZE_TARGETS
from haru_sim.robot.config import JOINTS, RobotConfig
from haru_sim.robot.robot import GAZE_TARGETS as ROBOT_GAZE_TARGETS
from haru_sim.robot.robot import HaruRobot

#: Head travel counts the hinges only (the eyes' stroke and the pupils slide).
HINGES: tuple[str, ...] = ("base_yaw", "neck_tilt", "eyes_tilt", "eyes_roll")
#: Size of the "joint" action: the joints' goals, then "intervene" and "addressee".
JOINT_ACTION_SIZE = len(JOINTS) + 2

if set(GAZE_TARGETS) != set(ROBOT_GAZE_TARGETS):  # the action's gaze targets are the robot's
    raise ImportError(f"gaze targets differ: contract {GAZE_TARGETS}, robot {ROBOT_GAZE_TARGETS}")
if not set(OBSERVED_JOINTS) <= set(JOINTS):  # the robot block's joint columns are joint names
    raise ImportError(f"observed joints {OBSERVED_JOINTS} are not all joints of {JOINTS}")


class MediationPhysics:
    """The robot in its scene: gaze commands in, joint motion and gaze geometry out.

    ``physics="mujoco"`` runs the position servos in MuJoCo (``HaruRobot.advance``);
    ``"kinematic"`` puts the joints exactly on the controller's ramped, speed-limited
    setpoints every motor tick and only recomputes the kinematics (no dynamics), which is
    several times faster; the servos are critically damped and follow those ramps closely, so
    the gaze timing is nearly the same (the servo lag of a few ms is lost).

    ``timestep``: MuJoCo's step (None: the MJCF's 2 ms). The environment's default
    (``EnvConfig.physics_timestep_s``) is 10 ms, one implicitfast step per 100 Hz motor tick,
    five per 20 Hz control step instead of 25: the servos stay stable (no MuJoCo warnings) and
    follow the 2 ms reference closely. Measured against it with the same commands and people
    (heads jittering every step, the worst case; ``tests/env/test_env.py`` asserts it): the
    gaze ray within 3.6 degrees at every step (p99 about 3 degrees during saccades, where the
    discretised servo's lag differs by a few ms; a few hundredths of a degree at rest); whom
    the gaze is on differs in at most 1 of 1,200 steps for a policy that switches targets a
    few times per 10 s and in 1.1-1.4 % of the steps for one that draws a new target every
    step; the joints within 0.0063 (rad or m). The sensed gaze is that of the pose at the
    start of the last physics step (MuJoCo's kinematics in ``mj_step`` precede the
    integration), so 10 ms old at 10 ms, as it was 2 ms old at 2 ms; the tolerance above
    includes it.
    """

    def __init__(self, *, speed_scale: float = 1.0, motor_rate_hz: float = 100.0,
                 mode: str = "mujoco", tolerance_deg: float = 5.0, view_margin: float = 0.0,
                 timestep: float | None = None):
        self.robot = HaruRobot(RobotConfig(speed_scale=speed_scale, motor_rate_hz=motor_rate_hz,
                                           timestep=timestep))
        self.scene = self.robot.scene
        self.people = PeopleAnimator(self.scene)
        self.mode = mode
        self.tolerance_deg = tolerance_deg
        self.view_margin = view_margin
        idx = {n: i for i, n in enumerate(JOINTS)}
        self.hinges = np.array([idx[n] for n in HINGES])
        self.obs_joints = np.array([idx[n] for n in OBSERVED_JOINTS])
        s = self.scene
        self.joint_scale = np.maximum(np.abs(s.lows), np.abs(s.highs))
        self._obs_scale = self.joint_scale[self.obs_joints]
        self._face_sites = np.array([s.people[k].face_site for k in ("A", "B")])
        # A face within tolerance_deg of the ray: cos(angle) >= cos(tolerance).
        self._cos_tol = math.cos(math.radians(tolerance_deg))
        self._half_h = math.tan(math.radians(s.model.cam_fovy[s.eye_camera]) / 2.0)
        self._half_w = self._half_h * 4.0 / 3.0  # the eye camera's 4:3 image (gaze.py)
        self.target = GAZE_TARGETS.index("group")  # the commanded gaze target; -1: joint goals
        # MjData's arrays are fixed buffers: views taken once (a property read costs per step).
        d = s.data
        adr = s.qpos_adr
        if np.array_equal(adr, np.arange(adr[0], adr[0] + len(adr))):  # one slice, no gather
            self._qpos, self._qpos_index = d.qpos[int(adr[0]):int(adr[0]) + len(adr)], slice(None)
        else:
            self._qpos, self._qpos_index = d.qpos, adr
        self._hinge_list = self.hinges.tolist()
        self._obs_pairs = list(zip(self.obs_joints.tolist(), self._obs_scale.tolist(),
                                   strict=True))
        self._set_q()
        self._site_xpos, self._cam_xpos, self._cam_xmat = d.site_xpos, d.cam_xpos, d.cam_xmat
        self._sense_sites = np.array([*self._face_sites, s.gaze_origin_site, s.pupil_site])
        self._eye_camera = s.eye_camera

    # -- an episode ------------------------------------------------------------------------------
    def start_episode(self, dialogue: Dialogue, start_s: float, n_steps: int, dt: float) -> Sensed:
        """The robot at home looking at the group, the people in their first recorded pose."""
        self.reset()
        self.people.prepare(dialogue, start_s, n_steps, dt)
        self.people.apply(0)
        self.forward()
        self.target = GAZE_TARGETS.index("group")
        self.look_at(GAZE_TARGETS[self.target])
        self._set_q()
        return self._sensed(0.0)

    def _set_q(self) -> None:
        """Remember the joints now (the next step's head travel starts here)."""
        self._q_list = self._qpos[self._qpos_index].tolist()

    def step(self, k: int, dt: float, *, gaze_target: int | None = None,
             joint_goals: np.ndarray | None = None, people_step: int | None = None,
             people_silent: bool = False) -> Sensed:
        """Control step ``k``: the people in their recorded pose for it (closed loop: for
        recording step ``people_step``, mouths shut when ``people_silent``), the robot moving
        ``dt`` seconds towards ``gaze_target`` (an index of the contract's ``GAZE_TARGETS``)
        or, in joint mode, ``joint_goals``."""
        self.people.apply(k if people_step is None else people_step, mouths_closed=people_silent)
        if joint_goals is not None:
            self.set_joint_goals(joint_goals)
            self.target = -1
        elif gaze_target is not None and gaze_target != self.target:
            self.look_at(GAZE_TARGETS[gaze_target])
            self.target = gaze_target
        self.advance(dt)
        # Plain floats: a handful of numbers per step, where numpy's per-call costs dominate.
        before, q = self._q_list, self._qpos[self._qpos_index].tolist()
        travel = 0.0
        for i in self._hinge_list:
            travel += abs(q[i] - before[i])
        self._q_list = q
        return self._sensed(travel)

    def joint_goals(self, unit: np.ndarray) -> np.ndarray:
        """Joint goals (``JOINTS`` order) of values in [-1, 1], mapped linearly onto each range."""
        s = self.scene
        return s.lows + (unit + 1.0) * 0.5 * (s.highs - s.lows)

    def _sensed(self, travel: float) -> Sensed:
        who, in_view = self.sense()
        # minimum/maximum: np.clip's values at less cost per step
        q = self._q_list
        joints = np.array([min(max(q[i] / scale, -1.0), 1.0) for i, scale in self._obs_pairs])
        return Sensed(looked_at=who, faces_in_view=in_view, head_travel=travel, joints=joints)

    # -- the robot -------------------------------------------------------------------------------
    def reset(self) -> None:
        self.robot.reset()

    def forward(self) -> None:
        mujoco.mj_forward(self.scene.model, self.scene.data)

    def look_at(self, target: str) -> None:
        self.robot.look_at(target)

    def set_joint_goals(self, goals: np.ndarray) -> None:
        """Joint goals in ``JOINTS`` order; the controller ramps to them at the speed limits."""
        self.robot.look_at(None)
        c = self.robot.controller
        c.set_target(None)
        c.goal[:] = np.clip(goals, self.scene.lows, self.scene.highs)

    def advance(self, seconds: float) -> None:
        if self.mode == "mujoco":
            self.robot.advance(seconds)
            return
        r, s = self.robot, self.scene
        m, d = s.model, s.data
        ctrl, qpos, lows, highs, tick = r.controller._ctrl, self._qpos, s.lows, s.highs, r.tick
        if ctrl is None or self._qpos_index != slice(None):  # scattered joints: the long way
            for _ in range(r.ticks_for(seconds)):
                if r._target_name is not None:  # track the person's face where it is now
                    r.controller.set_target(r.target_point(r._target_name))
                setpoint = r.controller.update(r.tick)
                d.qpos[s.qpos_adr] = np.minimum(np.maximum(setpoint, s.lows), s.highs)
                d.qvel[s.dof_adr] = 0.0
                mujoco.mj_kinematics(m, d)
                mujoco.mj_camlight(m, d)
                d.time += r.tick
            return

        def put_joints() -> None:  # the joints on the tick's setpoints (ctrl holds them)
            np.minimum(np.maximum(ctrl, lows), highs, out=qpos)
            d.qvel[s.dof_adr] = 0.0
            mujoco.mj_kinematics(m, d)
            mujoco.mj_camlight(m, d)
            d.time += tick

        r.controller.drive(r.ticks_for(seconds), tick, put_joints, track=r.tracked_sites())

    def sense(self) -> tuple[int, tuple[bool, bool]]:
        """``(who the gaze is on: -1 / 0 = A / 1 = B, (face A in view, face B in view))``.

        The same geometry as ``haru_sim.robot.gaze.looked_at`` and ``face_in_eye_view`` for
        both faces at once (one read of the site and camera poses, plain float arithmetic:
        this runs every step and its answers are discrete; the tests compare them).
        """
        (ax, ay, az), (bx, by, bz), (ox, oy, oz), (px, py, pz) = \
            self._site_xpos[self._sense_sites].tolist()
        rx, ry, rz = px - ox, py - oy, pz - oz
        ray = math.sqrt(rx * rx + ry * ry + rz * rz)
        cos = []
        for fx, fy, fz in ((ax, ay, az), (bx, by, bz)):
            tx, ty, tz = fx - ox, fy - oy, fz - oz
            cos.append((tx * rx + ty * ry + tz * rz) / (math.sqrt(tx * tx + ty * ty + tz * tz) * ray))
        best = 1 if cos[1] > cos[0] else 0
        who = best if cos[best] >= self._cos_tol else -1
        cx, cy, cz = self._cam_xpos[self._eye_camera].tolist()
        m = self._cam_xmat[self._eye_camera].tolist()
        limit_w = (1.0 - self.view_margin) * self._half_w
        limit_h = (1.0 - self.view_margin) * self._half_h
        vis = []
        for fx, fy, fz in ((ax, ay, az), (bx, by, bz)):
            dx, dy, dz = fx - cx, fy - cy, fz - cz  # camera frame: (f - c) @ R
            depth = -(dx * m[2] + dy * m[5] + dz * m[8])
            if not depth > 0:  # behind the camera: never in view
                vis.append(False)
                continue
            vis.append(abs((dx * m[0] + dy * m[3] + dz * m[6]) / depth) <= limit_w
                       and abs((dx * m[1] + dy * m[4] + dz * m[7]) / depth) <= limit_h)
        return who, (vis[0], vis[1])

    def looked_at(self) -> int:
        return self.sense()[0]

    def faces_in_view(self) -> tuple[bool, bool]:
        return self.sense()[1]

    def joints(self) -> np.ndarray:
        return self.scene.data.qpos[self.scene.qpos_adr]


class BatchedKinematicRobot:
    """``n`` robots under the kinematic motor model at once, in NumPy (the vectorised env's
    physics, :mod:`haru_sim.env.vector`).

    Per motor tick exactly what ``MediationPhysics(mode="kinematic")`` does: the look-at
    controller's goals (``haru_sim.robot.lookat``: dead bands, neck share, pupils aimed in the
    eye unit's current frame) from the previous tick's kinematics, speed-limited setpoint ramps,
    joints put on the clipped setpoints; then the forward kinematics of the robot's chain, and
    after the step the gaze geometry of :meth:`MediationPhysics.sense`. The kinematics use
    rotation matrices (a hinge about a coordinate axis mixes two columns) where MuJoCo uses
    quaternions, so values agree with the single environment's to floating-point rounding
    (about 1e-15; the tests compare them). The chain must be hinges about coordinate axes and
    slides, with ``qpos0 = 0`` (the Haru model's); anything else raises ``ValueError``.

    The people's faces come in per step (``faces``: ``(n, 2, 3)`` world positions of the face
    sites); as in MuJoCo the first tick of a step still aims at the faces of the previous
    step's pose (the site positions of the last kinematics pass).
    """

    def __init__(self, physics: MediationPhysics, n: int, *, compiled: bool = True):
        s, robot = physics.scene, physics.robot
        m = s.model
        c = robot.controller
        self.n = n = int(n)
        self.tick = robot.tick
        self.config = c.config
        self.lows, self.highs = s.lows.copy(), s.highs.copy()
        self.max_step = s.max_speeds * self.tick
        self.pupil_depth = s.pupil_depth
        self.hinges, self.obs_joints = physics.hinges, physics.obs_joints
        self.joint_scale = physics.joint_scale
        self._cos_tol, self._half_w, self._half_h = physics._cos_tol, physics._half_w, physics._half_h
        self.view_margin = physics.view_margin
        robot.reset()  # the home keyframe: joints, setpoints and the fixed root frame
        d = s.data
        self.home_q = d.qpos[s.qpos_adr].copy()
        self.home_setpoint = c.setpoint.copy()
        self.root_pos = d.xpos[s.root_body].copy()
        self.root_mat = d.xmat[s.root_body].reshape(3, 3).copy()
        self._root_identity = bool(np.array_equal(self.root_mat, np.eye(3)))
        # The chain below the fixed root, parents first, as a plan of array operations:
        # (parent slot or -1, offset terms, constant rotation or None, joints), a joint being
        # ("hinge", joint index, column i, column j, sign) or ("slide", joint index, column,
        # sign); a hinge about +-axis k mixes the columns i, j = k + 1, k + 2 (mod 3).
        qadr = {int(a): i for i, a in enumerate(s.qpos_adr)}
        slot = {s.root_body: -1}
        self._plan = []
        for b in range(m.nbody):
            parent = int(m.body_parentid[b])
            if b == s.root_body or parent not in slot:
                continue
            quat = m.body_quat[b]
            rot = None if np.array_equal(quat, (1.0, 0.0, 0.0, 0.0)) else _quat_mat(quat)
            joints = []
            for j in range(m.body_jntadr[b], m.body_jntadr[b] + m.body_jntnum[b]):
                kind, axis = int(m.jnt_type[j]), m.jnt_axis[j]
                name = m.joint(j).name
                if kind not in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE):
                    raise ValueError(f"joint {name}: only hinges and slides are batched")
                if (m.qpos0[m.jnt_qposadr[j]] != 0 or np.count_nonzero(axis) != 1
                        or abs(abs(axis).max() - 1.0) > 1e-12 or np.any(m.jnt_pos[j])):
                    raise ValueError(f"joint {name}: batching needs qpos0 = 0, no anchor "
                                     "offset and an axis along a coordinate axis")
                k = int(np.argmax(np.abs(axis)))
                sign = float(axis[k])
                qi = qadr[int(m.jnt_qposadr[j])]
                if kind == mujoco.mjtJoint.mjJNT_HINGE:
                    joints.append(("hinge", qi, (k + 1) % 3, (k + 2) % 3, sign))
                else:
                    joints.append(("slide", qi, k, sign))
            slot[b] = len(self._plan)
            self._plan.append((slot[parent], _terms(m.body_pos[b]), rot, joints))
        hinges = [j for _, _, _, joints in self._plan for j in joints if j[0] == "hinge"]
        self._hinge_joints = np.array([j[1] for j in hinges], np.int64)
        self._hinge_signs = np.array([j[4] for j in hinges])
        # The root's children sit at constant poses (the root is fixed).
        self._root_child = {
            s_: (self.root_pos + self.root_mat @ _vector(offset),
                 self.root_mat if brot is None else self.root_mat @ brot)
            for s_, (parent, offset, brot, _) in enumerate(self._plan) if parent < 0}
        self._eye = slot[s.eye_body]
        self._pupil_body = slot[int(m.site_bodyid[s.pupil_site])]
        if int(m.site_bodyid[s.gaze_origin_site]) != s.eye_body or int(
                m.cam_bodyid[s.eye_camera]) != s.eye_body:
            raise ValueError("the gaze origin and the eye camera must sit on the eye unit")
        if int(m.cam_mode[s.eye_camera]) != mujoco.mjtCamLight.mjCAMLIGHT_FIXED:
            raise ValueError("the eye camera must be fixed to its body")
        self._origin_local = _terms(m.site_pos[s.gaze_origin_site])
        self._pupil_local = _terms(m.site_pos[s.pupil_site])
        self._cam_local = _terms(m.cam_pos[s.eye_camera])
        self._cam_rot = _quat_mat(m.cam_quat[s.eye_camera])
        self.setpoint = np.repeat(self.home_setpoint[None], n, 0)
        self.goal = self.setpoint.copy()
        self.q = np.repeat(self.home_q[None], n, 0)
        self.target = np.full(n, GAZE_TARGETS.index("group"), np.int64)  # -1: joint goals
        self._yaw_goal = self.goal[:, 0].copy()
        self._pitch_goal = self.goal[:, 1] + self.goal[:, 2]
        self.faces = np.zeros((n, 2, 3))
        # The compiled motor loop where numba is installed (the same arithmetic; set
        # ``compiled = False`` for the NumPy one).
        self.compiled = compiled and kinematic_kernel.AVAILABLE
        cfg, lows, highs = self.config, self.lows, self.highs
        self._params = np.array([
            math.radians(cfg.head_yaw_deadband_deg), math.radians(cfg.head_pitch_deadband_deg),
            cfg.use_base, cfg.use_neck, cfg.use_eyes, cfg.use_pupils, cfg.neck_share,
            min(max(math.radians(cfg.roll_deg), lows[3]), highs[3]),
            min(max(cfg.stroke, lows[4]), highs[4]), self.pupil_depth], np.float64)
        chain = kinematic_kernel.chain_arrays(self._plan, self._root_child)
        self._chain = tuple(chain[k] for k in ("parent", "offset", "has_rot", "rot", "fixed_pos",
                                               "fixed_rot", "start", "count", "kind", "qi",
                                               "col_i", "col_j", "sign"))
        self._origin_vec, self._pupil_vec, self._cam_vec = (
            _vector(self._origin_local), _vector(self._pupil_local), _vector(self._cam_local))
        self._kinematics()

    # -- kinematics ------------------------------------------------------------------------------
    def _forward(self, q: np.ndarray, upto: int) -> tuple[list, list]:
        """World positions ``(n, 3)`` and rotations ``(n, 3, 3)`` of the chain's bodies up to
        slot ``upto``."""
        m = len(q)
        cos = np.cos(q[:, self._hinge_joints])  # every hinge's at once
        sin = np.sin(q[:, self._hinge_joints]) * self._hinge_signs
        pos: list[np.ndarray] = []
        rot: list[np.ndarray] = []
        h = 0
        for parent, offset, brot, joints in self._plan[:upto + 1]:
            if parent < 0:
                p0, r0 = self._root_child[len(pos)]
                p = np.repeat(p0[None], m, 0)
                r = np.repeat(r0[None], m, 0)
            else:
                p = _shifted(pos[parent], rot[parent], offset)
                r = rot[parent].copy() if brot is None else _times(rot[parent], brot)
            for joint in joints:
                if joint[0] == "hinge":
                    i, j = joint[2], joint[3]
                    c, s = cos[:, h:h + 1], sin[:, h:h + 1]
                    h += 1
                    ci, cj = r[:, :, i].copy(), r[:, :, j]
                    r[:, :, i] = c * ci + s * cj
                    r[:, :, j] = c * cj - s * ci
                else:
                    angle = q[:, joint[1]]
                    p = p + r[:, :, joint[2]] * (angle if joint[3] > 0 else -angle)[:, None]
            pos.append(p)
            rot.append(r)
        return pos, rot

    def _kinematics(self, *, sensing: bool = True) -> None:
        """Recompute the gaze origin and the eye unit's frame from the joints (what the
        controller reads); with ``sensing`` also the pupil and the eye camera."""
        last = self._pupil_body if sensing else self._eye
        pos, rot = self._forward(self.q, max(last, self._eye))
        e, re = pos[self._eye], rot[self._eye]
        # Arrays of their own (copies where a shift had no terms): the compiled loop writes
        # them in place.
        self.origin = np.array(_shifted(e, re, self._origin_local))
        self.eye_rot = np.array(re)
        if sensing:
            self.cam_pos = np.array(_shifted(e, re, self._cam_local))
            self.cam_rot = np.ascontiguousarray(_times(re, self._cam_rot))
            self.pupil = np.array(_shifted(pos[self._pupil_body], rot[self._pupil_body],
                                           self._pupil_local))

    # -- episodes and steps ----------------------------------------------------------------------
    def reset(self, i: int, faces: np.ndarray) -> None:
        """Robot ``i`` at home looking at the group, the people's faces at ``faces`` ``(2, 3)``."""
        self.setpoint[i] = self.home_setpoint
        self.goal[i] = self.home_setpoint
        self.q[i] = self.home_q
        self._yaw_goal[i] = self.home_setpoint[0]
        self._pitch_goal[i] = self.home_setpoint[1] + self.home_setpoint[2]
        self.target[i] = GAZE_TARGETS.index("group")
        self.faces[i] = faces
        self._kinematics()

    def sensed(self, i: int) -> Sensed:
        """What robot ``i`` senses now (no head travel)."""
        looked, in_view = self._sense()
        joints = np.clip(self.q[i, self.obs_joints] / self.joint_scale[self.obs_joints], -1, 1)
        return Sensed(looked_at=int(looked[i]), faces_in_view=(bool(in_view[i, 0]),
                                                               bool(in_view[i, 1])),
                      joints=joints)

    def step(self, targets: np.ndarray, joint_goals: np.ndarray | None, faces: np.ndarray,
             seconds: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Move every robot for ``seconds`` (whole ticks) towards its gaze target ``targets``
        ``(n,)`` (contract indices) or, in joint mode, ``joint_goals`` ``(n, 7)``, with the
        people's faces at ``faces`` ``(n, 2, 3)`` from this step on. Returns ``(looked_at
        (n,), faces_in_view (n, 2), head_travel (n,), observed joints (n, 4))``."""
        if joint_goals is not None:
            self.target[:] = -1
            self.goal = np.minimum(np.maximum(joint_goals, self.lows), self.highs)
        else:
            self.target = np.asarray(targets, np.int64).copy()
        before = self.q[:, self.hinges]
        ticks = int(round(seconds / self.tick))
        if self.compiled and ticks > 0:
            self._compiled_ticks(ticks, np.array(faces, np.float64))
        for t in range(ticks if not self.compiled else 0):
            self._tick(sensing=t == ticks - 1)
            if t == 0:  # the next kinematics pass sees the people's new pose
                self.faces = np.array(faces, np.float64)
        q = self.q
        travel = np.abs(q[:, self.hinges] - before).sum(axis=1)
        looked, in_view = self._sense()
        joints = np.clip(q[:, self.obs_joints] / self.joint_scale[self.obs_joints], -1, 1)
        return looked, in_view, travel, joints

    def _compiled_ticks(self, ticks: int, faces: np.ndarray) -> None:
        """``ticks`` motor ticks of every robot in the compiled loop
        (:func:`haru_sim.env.kinematic_kernel.run_ticks`: :meth:`_tick`'s arithmetic), the
        state updated in place; the people's faces ``faces`` from the second tick on."""
        self.goal = np.ascontiguousarray(self.goal)
        kinematic_kernel.run_ticks(
            ticks, self.target, self.q, self.setpoint, self.goal, self._yaw_goal,
            self._pitch_goal, self.faces, faces, self.origin, self.eye_rot, self.cam_pos,
            self.cam_rot, self.pupil, self.lows, self.highs, self.max_step, self.root_pos,
            self.root_mat, self._root_identity, self._params, self._eye, self._pupil_body,
            self._origin_vec, self._pupil_vec, self._cam_vec, self._cam_rot,
            *self._chain)
        self.faces = faces

    def _tick(self, *, sensing: bool) -> None:
        target = self.target
        aim = target >= 0
        if aim.any():
            faces = self.faces
            a, b = faces[:, 0], faces[:, 1]
            point = np.where((target == 0)[:, None], a,
                             np.where((target == 1)[:, None], b, 0.5 * (a + b)))
            self._update_goals(point, None if aim.all() else aim)
        step = self.max_step
        self.setpoint = self.setpoint + np.minimum(np.maximum(self.goal - self.setpoint, -step),
                                                   step)
        self.q = np.minimum(np.maximum(self.setpoint, self.lows), self.highs)
        self._kinematics(sensing=sensing)

    def _update_goals(self, target: np.ndarray, aim: np.ndarray | None) -> None:
        """``LookAtController._update_goals`` for the robots ``aim`` (None: all), with the
        same formulas."""
        cfg, lows, highs = self.config, self.lows, self.highs
        o = self.origin
        lp, lo = target - self.root_pos, o - self.root_pos
        if not self._root_identity:  # v @ R = R^T v: the root frame's coordinates
            lp = np.einsum("ni,ij->nj", lp, self.root_mat)
            lo = np.einsum("ni,ij->nj", lo, self.root_mat)
        yaw = np.arctan2(lp[:, 1], lp[:, 0])
        pitch = np.arctan2(lp[:, 2] - lo[:, 2], np.hypot(lp[:, 0] - lo[:, 0],
                                                         lp[:, 1] - lo[:, 1]))
        yg, pg = self._yaw_goal, self._pitch_goal
        move_yaw = np.abs(yaw - yg) > math.radians(cfg.head_yaw_deadband_deg)
        move_pitch = np.abs(pitch - pg) > math.radians(cfg.head_pitch_deadband_deg)
        if aim is not None:
            move_yaw &= aim
            move_pitch &= aim
        yg = self._yaw_goal = np.where(move_yaw, yaw, yg)
        pg = self._pitch_goal = np.where(move_pitch, pitch, pg)
        goal = self.goal.copy()
        if cfg.use_base:
            goal[:, 0] = np.minimum(np.maximum(yg, lows[0]), highs[0])
        neck = pg * cfg.neck_share if cfg.use_neck else np.zeros_like(pg)
        neck = np.minimum(np.maximum(neck, lows[1]), highs[1])
        goal[:, 1] = neck
        if cfg.use_eyes:
            goal[:, 2] = np.minimum(np.maximum(pg - neck, lows[2]), highs[2])
            goal[:, 3] = min(max(math.radians(cfg.roll_deg), lows[3]), highs[3])
            goal[:, 4] = min(max(cfg.stroke, lows[4]), highs[4])
        if cfg.use_pupils:
            local = np.einsum("ni,nij->nj", target - o, self.eye_rot)  # E^T w
            ex = local[:, 0]
            ahead = ex > 1e-6
            if aim is not None:
                ahead &= aim
            safe = np.where(ahead, ex, 1.0)[:, None]
            pupils = np.minimum(np.maximum(self.pupil_depth * local[:, 1:] / safe, lows[5:]),
                                highs[5:])
            goal[:, 5:] = np.where(ahead[:, None], pupils, goal[:, 5:])
        self.goal = goal if aim is None else np.where(aim[:, None], goal, self.goal)

    def _sense(self) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`MediationPhysics.sense` of every robot."""
        if self.compiled:
            who, vis = np.empty(self.n, np.int64), np.empty((self.n, 2), np.bool_)
            limit = 1.0 - self.view_margin
            kinematic_kernel.sense(self.faces, self.origin, self.pupil, self.cam_pos,
                                   self.cam_rot, self._cos_tol, limit * self._half_w,
                                   limit * self._half_h, who, vis)
            return who, vis
        faces, origin = self.faces, self.origin
        ray = self.pupil - origin
        to = faces - origin[:, None]
        cos = (to * ray[:, None]).sum(2) / (np.sqrt((to * to).sum(2))
                                            * np.sqrt((ray * ray).sum(1))[:, None])
        best = (cos[:, 1] > cos[:, 0]).astype(np.int64)  # argmax of two: the first on a tie
        who = np.where(np.where(best == 1, cos[:, 1], cos[:, 0]) >= self._cos_tol, best, -1)
        local = np.einsum("nfi,nij->nfj", faces - self.cam_pos[:, None], self.cam_rot)
        depth = -local[..., 2]
        depth = np.where(depth > 0, depth, np.nan)  # behind the camera: never in view
        limit = 1.0 - self.view_margin
        with np.errstate(invalid="ignore"):
            vis = ((np.abs(local[..., 0] / depth) <= limit * self._half_w)
                   & (np.abs(local[..., 1] / depth) <= limit * self._half_h))
        return who, vis


def _quat_mat(q: np.ndarray) -> np.ndarray:
    out = np.zeros(9)
    mujoco.mju_quat2Mat(out, np.asarray(q, np.float64))
    return out.reshape(3, 3)


def _terms(v: np.ndarray) -> tuple[tuple[int, float], ...]:
    """The nonzero components of a constant 3-vector, ``((axis, value), ...)``."""
    return tuple((int(k), float(v[k])) for k in np.flatnonzero(v))


def _vector(terms: tuple[tuple[int, float], ...]) -> np.ndarray:
    out = np.zeros(3)
    for k, value in terms:
        out[k] = value
    return out


def _shifted(pos: np.ndarray, rot: np.ndarray, terms: tuple[tuple[int, float], ...]) -> np.ndarray:
    """``pos + rot @ v`` for ``(n, 3)`` positions, ``(n, 3, 3)`` rotations and a constant
    ``v`` given by its nonzero components."""
    out = pos
    for k, value in terms:
        out = out + rot[:, :, k] * value
    return out


def _times(rot: np.ndarray, mat: np.ndarray) -> np.ndarray:
    """``rot @ mat`` for ``(n, 3, 3)`` rotations and a constant ``(3, 3)``. Small products
    are written out (einsum): a BLAS call per step costs more than the arithmetic, and its
    threads contend on a shared machine."""
    return np.einsum("nij,jk->nik", rot, mat)
