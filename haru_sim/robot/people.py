"""The two people at the table, as mocap bodies driven by the recording.

Each person has three mocap bodies, ``person_x/torso``, ``person_x/head`` and ``person_x/jaw``,
and a site ``person_x/face`` at the centre of the face (the point gaze is scored against). The
scene file gives their rest pose; :class:`Person` moves them relative to it:

- head pose: yaw (positive turns to the person's left), pitch (positive looks up), roll, in
  radians, relative to the rest orientation (facing across the table, turned a little towards
  the robot);
- jaw opening in [0, 1], rotating the jaw about its hinge under the ears (1 = ``MAX_JAW_ANGLE``);
- a nod is a pitch excursion; :meth:`Person.nod_pitch` gives its shape over time.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from haru_sim.robot.transforms import axis_angle_quat, quat_mul, quat_to_mat, yaw_pitch_roll_quat

MAX_JAW_ANGLE = math.radians(22.0)
NOD_AMPLITUDE = math.radians(12.0)
NOD_DURATION = 0.45


class Person:
    """One seated person. ``key`` is "A" or "B"; MJCF names use the prefix ``person_a/``."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, key: str):
        self.key = key
        self.prefix = f"person_{key.lower()}/"
        self._data = data
        self._body = {
            part: model.body(self.prefix + part).id for part in ("torso", "head", "jaw")
        }
        self._mocap = {part: int(model.body_mocapid[b]) for part, b in self._body.items()}
        self.face_site = model.site(self.prefix + "face").id
        self._face_local = model.site_pos[self.face_site].copy()
        self.camera = self.prefix + "front"
        self._rest_pos = {p: model.body_pos[b].copy() for p, b in self._body.items()}
        self._rest_quat = {p: model.body_quat[b].copy() for p, b in self._body.items()}
        # The jaw hinge, expressed in the head's rest frame, moves rigidly with the head.
        head_rot = quat_to_mat(self._rest_quat["head"])
        self._jaw_offset = head_rot.T @ (self._rest_pos["jaw"] - self._rest_pos["head"])
        self.yaw = self.pitch = self.roll = self.jaw = 0.0
        #: Head yaw (relative to rest) that faces the other person; set by the scene.
        self.partner_yaw = 0.0

    def reset(self) -> None:
        self.set_pose(yaw=0.0, pitch=0.0, roll=0.0, jaw=0.0)

    def set_pose(
        self,
        *,
        yaw: float | None = None,
        pitch: float | None = None,
        roll: float | None = None,
        jaw: float | None = None,
    ) -> None:
        """Set head pose (radians, relative to rest) and jaw opening (0..1); None keeps a value."""
        self.yaw = self.yaw if yaw is None else float(yaw)
        self.pitch = self.pitch if pitch is None else float(pitch)
        self.roll = self.roll if roll is None else float(roll)
        self.jaw = self.jaw if jaw is None else float(np.clip(jaw, 0.0, 1.0))
        head_q = quat_mul(self._rest_quat["head"], yaw_pitch_roll_quat(self.yaw, self.pitch, self.roll))
        head_pos = self._rest_pos["head"]
        d = self._data
        d.mocap_pos[self._mocap["head"]] = head_pos
        d.mocap_quat[self._mocap["head"]] = head_q
        d.mocap_pos[self._mocap["jaw"]] = head_pos + quat_to_mat(head_q) @ self._jaw_offset
        d.mocap_quat[self._mocap["jaw"]] = quat_mul(
            head_q, axis_angle_quat((0.0, 1.0, 0.0), self.jaw * MAX_JAW_ANGLE)
        )

    def set_pose_from_cues(self, *, yaw_from_partner: float, pitch_down: float, roll: float,
                           jaw: float) -> None:
        """Pose in the corpus's cue-track convention (``haru_sim.dialogue.synth.cues``): yaw 0
        faces the partner (positive to the person's left), positive pitch is head down."""
        self.set_pose(yaw=self.partner_yaw + yaw_from_partner, pitch=-pitch_down, roll=roll, jaw=jaw)

    def face_position(self) -> np.ndarray:
        """World position of the face centre for the current pose (no mj_forward needed)."""
        q = quat_mul(self._rest_quat["head"], yaw_pitch_roll_quat(self.yaw, self.pitch, self.roll))
        return self._rest_pos["head"] + quat_to_mat(q) @ self._face_local

    def head_position(self) -> np.ndarray:
        return self._rest_pos["head"].copy()

    def yaw_towards(self, point: np.ndarray) -> float:
        """Head yaw (relative to rest) that turns the face towards ``point``."""
        rest = quat_to_mat(self._rest_quat["head"])
        local = rest.T @ (np.asarray(point, dtype=float) - self._rest_pos["head"])
        return math.atan2(local[1], local[0])

    @staticmethod
    def nod_pitch(t_since_onset: float, amplitude: float = NOD_AMPLITUDE,
                  duration: float = NOD_DURATION) -> float:
        """Pitch offset of a nod ``t`` seconds after it starts: one smooth dip and return."""
        if not 0.0 <= t_since_onset <= duration:
            return 0.0
        return -amplitude * math.sin(math.pi * t_since_onset / duration) ** 2
