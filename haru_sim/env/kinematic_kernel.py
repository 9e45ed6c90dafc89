"""The batched kinematic motor loop compiled with numba, when numba is installed.

:class:`~haru_sim.env.physics.BatchedKinematicRobot` steps N robots a control step at a time:
per motor tick the look-at goals, the speed-limited setpoint ramps and the chain's forward
kinematics. In NumPy each of those is a few dozen array operations per tick, whose per-call
cost dominates at the sizes of a vector env (tens of robots, seven joints). :func:`run_ticks`
does the same arithmetic in one compiled loop over robots and ticks. numba is optional
(``pip install haru-sim[fast]``): without it :data:`AVAILABLE` is False and the robot keeps its
NumPy path; the tests compare the two (to 1e-12; the operations are the same, their order of
summation may differ in the last bit).

The chain is passed as arrays (:func:`chain_arrays` builds them from the robot's plan): per
body, parents first, its parent slot (-1: a child of the fixed root, at a constant pose), its
offset from the parent, a constant rotation (or none), and its joints (a hinge about a
coordinate axis mixes two columns of the rotation; a slide moves along one column).
"""

from __future__ import annotations

import math

import numpy as np

try:  # optional: the vector env runs without it, more slowly
    import numba
except ImportError:  # pragma: no cover - exercised where numba is absent
    numba = None

#: Whether the compiled loop can be used (numba imports).
AVAILABLE = numba is not None

HINGE, SLIDE = 0, 1


def chain_arrays(plan, root_child) -> dict[str, np.ndarray]:
    """The robot's chain plan (``BatchedKinematicRobot._plan`` and ``_root_child``) as the
    flat arrays :func:`run_ticks` reads."""
    nb = len(plan)
    parent = np.full(nb, -1, np.int64)
    offset = np.zeros((nb, 3))
    has_rot = np.zeros(nb, np.bool_)
    rot = np.tile(np.eye(3), (nb, 1, 1))
    fixed_pos, fixed_rot = np.zeros((nb, 3)), np.tile(np.eye(3), (nb, 1, 1))
    start, count = np.zeros(nb, np.int64), np.zeros(nb, np.int64)
    kind, qi, col_i, col_j, sign = [], [], [], [], []
    for b, (p, terms, brot, joints) in enumerate(plan):
        parent[b] = p
        for k, value in terms:
            offset[b, k] = value
        if brot is not None:
            has_rot[b], rot[b] = True, brot
        if p < 0:
            fixed_pos[b], fixed_rot[b] = root_child[b]
        start[b], count[b] = len(kind), len(joints)
        for joint in joints:
            if joint[0] == "hinge":
                kind.append(HINGE)
                qi.append(joint[1])
                col_i.append(joint[2])
                col_j.append(joint[3])
                sign.append(joint[4])
            else:
                kind.append(SLIDE)
                qi.append(joint[1])
                col_i.append(joint[2])
                col_j.append(-1)
                sign.append(joint[3])
    return {"parent": parent, "offset": offset, "has_rot": has_rot, "rot": rot,
            "fixed_pos": fixed_pos, "fixed_rot": fixed_rot, "start": start, "count": count,
            "kind": np.array(kind, np.int64), "qi": np.array(qi, np.int64),
            "col_i": np.array(col_i, np.int64), "col_j": np.array(col_j, np.int64),
            "sign": np.array(sign, np.float64)}


def _forward(q, upto, ch_parent, ch_offset, ch_has_rot, ch_rot, ch_fixed_pos, ch_fixed_rot,
             ch_start, ch_count, ch_kind, ch_qi, ch_col_i, ch_col_j, ch_sign, pos, rot):
    """Forward kinematics of one robot's chain up to slot ``upto`` into ``pos`` ``(nb, 3)``
    and ``rot`` ``(nb, 3, 3)``."""
    for b in range(upto + 1):
        p = ch_parent[b]
        if p < 0:
            for a in range(3):
                pos[b, a] = ch_fixed_pos[b, a]
                for c in range(3):
                    rot[b, a, c] = ch_fixed_rot[b, a, c]
        else:
            for a in range(3):
                v = pos[p, a]
                for k in range(3):
                    if ch_offset[b, k] != 0.0:
                        v += rot[p, a, k] * ch_offset[b, k]
                pos[b, a] = v
            if ch_has_rot[b]:
                for a in range(3):
                    for c in range(3):
                        v = 0.0
                        for k in range(3):
                            v += rot[p, a, k] * ch_rot[b, k, c]
                        rot[b, a, c] = v
            else:
                for a in range(3):
                    for c in range(3):
                        rot[b, a, c] = rot[p, a, c]
        for jj in range(ch_start[b], ch_start[b] + ch_count[b]):
            angle = q[ch_qi[jj]]
            if ch_kind[jj] == HINGE:
                ci, cj = ch_col_i[jj], ch_col_j[jj]
                cs, sn = math.cos(angle), math.sin(angle) * ch_sign[jj]
                for a in range(3):
                    ri, rj = rot[b, a, ci], rot[b, a, cj]
                    rot[b, a, ci] = cs * ri + sn * rj
                    rot[b, a, cj] = cs * rj - sn * ri
            else:
                k = ch_col_i[jj]
                move = angle if ch_sign[jj] > 0 else -angle
                for a in range(3):
                    pos[b, a] += rot[b, a, k] * move


def _shift(pos, rot, local, out):
    """``out = pos + rot @ local`` (the nonzero components of ``local`` only)."""
    for a in range(3):
        v = pos[a]
        for k in range(3):
            if local[k] != 0.0:
                v += rot[a, k] * local[k]
        out[a] = v


def _run_ticks(ticks, target, q, setpoint, goal, yaw_goal, pitch_goal,
               faces_old, faces_new, origin, eye_rot, cam_pos, cam_rot, pupil,
               lows, highs, max_step, root_pos, root_mat, root_identity, params,
               eye_slot, pupil_slot, origin_local, pupil_local, cam_local, cam_rot_c,
               ch_parent, ch_offset, ch_has_rot, ch_rot, ch_fixed_pos, ch_fixed_rot,
               ch_start, ch_count, ch_kind, ch_qi, ch_col_i, ch_col_j, ch_sign):
    n, nj = q.shape
    nb = ch_parent.shape[0]
    pos = np.empty((nb, 3))
    rot = np.empty((nb, 3, 3))
    point = np.empty(3)
    (yaw_band, pitch_band, use_base, use_neck, use_eyes, use_pupils, share, roll, stroke,
     depth) = (params[0], params[1], params[2] > 0, params[3] > 0, params[4] > 0,
               params[5] > 0, params[6], params[7], params[8], params[9])
    for i in range(n):
        for t in range(ticks):
            tg = target[i]
            if tg >= 0:  # the look-at goals, from the previous tick's kinematics
                for a in range(3):
                    fa = faces_old[i, 0, a] if t == 0 else faces_new[i, 0, a]
                    fb = faces_old[i, 1, a] if t == 0 else faces_new[i, 1, a]
                    point[a] = fa if tg == 0 else (fb if tg == 1 else 0.5 * (fa + fb))
                lp0, lp1, lp2 = (point[0] - root_pos[0], point[1] - root_pos[1],
                                 point[2] - root_pos[2])
                lo0, lo1, lo2 = (origin[i, 0] - root_pos[0], origin[i, 1] - root_pos[1],
                                 origin[i, 2] - root_pos[2])
                if not root_identity:  # R^T v: the root frame's coordinates
                    lp0, lp1, lp2 = (lp0 * root_mat[0, 0] + lp1 * root_mat[1, 0]
                                     + lp2 * root_mat[2, 0],
                                     lp0 * root_mat[0, 1] + lp1 * root_mat[1, 1]
                                     + lp2 * root_mat[2, 1],
                                     lp0 * root_mat[0, 2] + lp1 * root_mat[1, 2]
                                     + lp2 * root_mat[2, 2])
                    lo0, lo1, lo2 = (lo0 * root_mat[0, 0] + lo1 * root_mat[1, 0]
                                     + lo2 * root_mat[2, 0],
                                     lo0 * root_mat[0, 1] + lo1 * root_mat[1, 1]
                                     + lo2 * root_mat[2, 1],
                                     lo0 * root_mat[0, 2] + lo1 * root_mat[1, 2]
                                     + lo2 * root_mat[2, 2])
                yaw = math.atan2(lp1, lp0)
                pitch = math.atan2(lp2 - lo2, math.hypot(lp0 - lo0, lp1 - lo1))
                if abs(yaw - yaw_goal[i]) > yaw_band:
                    yaw_goal[i] = yaw
                if abs(pitch - pitch_goal[i]) > pitch_band:
                    pitch_goal[i] = pitch
                yg, pg = yaw_goal[i], pitch_goal[i]
                if use_base:
                    goal[i, 0] = min(max(yg, lows[0]), highs[0])
                neck = pg * share if use_neck else 0.0
                neck = min(max(neck, lows[1]), highs[1])
                goal[i, 1] = neck
                if use_eyes:
                    goal[i, 2] = min(max(pg - neck, lows[2]), highs[2])
                    goal[i, 3] = roll
                    goal[i, 4] = stroke
                if use_pupils:
                    w0, w1, w2 = (point[0] - origin[i, 0], point[1] - origin[i, 1],
                                  point[2] - origin[i, 2])
                    ex = w0 * eye_rot[i, 0, 0] + w1 * eye_rot[i, 1, 0] + w2 * eye_rot[i, 2, 0]
                    if ex > 1e-6:
                        ey = (w0 * eye_rot[i, 0, 1] + w1 * eye_rot[i, 1, 1]
                              + w2 * eye_rot[i, 2, 1])
                        ez = (w0 * eye_rot[i, 0, 2] + w1 * eye_rot[i, 1, 2]
                              + w2 * eye_rot[i, 2, 2])
                        goal[i, 5] = min(max(depth * ey / ex, lows[5]), highs[5])
                        goal[i, 6] = min(max(depth * ez / ex, lows[6]), highs[6])
            for j in range(nj):  # the ramp, then the joints on the clipped setpoints
                delta = min(max(goal[i, j] - setpoint[i, j], -max_step[j]), max_step[j])
                setpoint[i, j] = setpoint[i, j] + delta
                q[i, j] = min(max(setpoint[i, j], lows[j]), highs[j])
            sensing = t == ticks - 1
            upto = max(pupil_slot, eye_slot) if sensing else eye_slot
            _forward(q[i], upto, ch_parent, ch_offset, ch_has_rot, ch_rot, ch_fixed_pos,
                     ch_fixed_rot, ch_start, ch_count, ch_kind, ch_qi, ch_col_i, ch_col_j,
                     ch_sign, pos, rot)
            _shift(pos[eye_slot], rot[eye_slot], origin_local, origin[i])
            for a in range(3):
                for c in range(3):
                    eye_rot[i, a, c] = rot[eye_slot, a, c]
            if sensing:
                _shift(pos[eye_slot], rot[eye_slot], cam_local, cam_pos[i])
                for a in range(3):
                    for c in range(3):
                        v = 0.0
                        for k in range(3):
                            v += rot[eye_slot, a, k] * cam_rot_c[k, c]
                        cam_rot[i, a, c] = v
                _shift(pos[pupil_slot], rot[pupil_slot], pupil_local, pupil[i])


def _sense(faces, origin, pupil, cam_pos, cam_rot, cos_tol, limit_w, limit_h, who, vis):
    """``BatchedKinematicRobot._sense`` (whom the gaze ray is on, which faces the eye camera
    sees) into ``who`` ``(n,)`` and ``vis`` ``(n, 2)``, with the single environment's float
    formulas (``MediationPhysics.sense``) in their order."""
    n = faces.shape[0]
    for i in range(n):
        ox, oy, oz = origin[i, 0], origin[i, 1], origin[i, 2]
        rx, ry, rz = pupil[i, 0] - ox, pupil[i, 1] - oy, pupil[i, 2] - oz
        ray = math.sqrt(rx * rx + ry * ry + rz * rz)
        cos0, cos1 = 0.0, 0.0
        for f in range(2):
            tx, ty, tz = faces[i, f, 0] - ox, faces[i, f, 1] - oy, faces[i, f, 2] - oz
            c = (tx * rx + ty * ry + tz * rz) / (math.sqrt(tx * tx + ty * ty + tz * tz) * ray)
            if f == 0:
                cos0 = c
            else:
                cos1 = c
        best = 1 if cos1 > cos0 else 0
        who[i] = best if (cos1 if best == 1 else cos0) >= cos_tol else -1
        for f in range(2):
            dx, dy, dz = (faces[i, f, 0] - cam_pos[i, 0], faces[i, f, 1] - cam_pos[i, 1],
                          faces[i, f, 2] - cam_pos[i, 2])
            depth = -(dx * cam_rot[i, 0, 2] + dy * cam_rot[i, 1, 2] + dz * cam_rot[i, 2, 2])
            if not depth > 0:  # behind the camera: never in view
                vis[i, f] = False
                continue
            x = (dx * cam_rot[i, 0, 0] + dy * cam_rot[i, 1, 0] + dz * cam_rot[i, 2, 0]) / depth
            y = (dx * cam_rot[i, 0, 1] + dy * cam_rot[i, 1, 1] + dz * cam_rot[i, 2, 1]) / depth
            vis[i, f] = abs(x) <= limit_w and abs(y) <= limit_h


if AVAILABLE:
    _forward = numba.njit(cache=True, nogil=True)(_forward)
    _shift = numba.njit(cache=True, nogil=True)(_shift)
    run_ticks = numba.njit(cache=True, nogil=True)(_run_ticks)
    sense = numba.njit(cache=True, nogil=True)(_sense)
else:
    run_ticks = sense = None
