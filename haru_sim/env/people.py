"""Animating the two people from the recording.

Open loop, step ``k`` shows the recording's step ``k``. Closed loop (the people respond to the
robot, :mod:`haru_sim.env.response`), the poses are prepared over the recording from the window
start to the dialogue's end and each step shows the one at its mapped recording time
(:meth:`PeopleAnimator.apply` with that recording step): a held span repeats the held pose
with the mouth closed (everybody waits in silence), a skip jumps to the pose after it.

Per person and control step (the pose is set at the start of the step and held through it):

- **Jaw**: the ``mouth_open`` cue track where the recording has one (sample-and-hold, NaN -> 0);
  else the audio envelope of the person's channel over the 40 ms before the step (-50 dBFS ->
  closed, -14 dBFS -> open, square-root compressed, as the synthetic corpus's mouth cue); else
  (voice activity only, Switchboard) ``0.35 + 0.25 |sin(2 pi 3 Hz t)|`` while voice-active.
- **Head**: the ``head_pose`` cue (yaw from the partner, pitch down, roll: the corpus convention
  of :meth:`haru_sim.robot.people.Person.set_pose_from_cues`; the synthetic corpus already
  nods in it). Without one: facing the partner while either of them speaks and back to the
  rest pose (turned a little towards the robot) in mutual silence, low-passed with a 0.15 s
  time constant; plus a nod (:meth:`Person.nod_pitch`) at the onset of each backchannel (the
  recording's "backchannel" events, else voice-activity units of at most 1 s that start while
  the partner is speaking or within 1 s of it).

:meth:`PeopleAnimator.prepare` computes the mocap poses of every step at reset (vectorised: the
same quaternion algebra as :meth:`Person.set_pose`, over all steps at once), so a step only
copies two arrays into ``MjData``.
"""

from __future__ import annotations

import numpy as np

from haru_sim.dialogue.model import Dialogue
from haru_sim.robot.people import MAX_JAW_ANGLE, NOD_DURATION, Person
from haru_sim.robot.scene import PEOPLE, HaruScene
from haru_sim.robot.transforms import quat_mul, quat_to_mat

HEAD_TAU_S = 0.15
BACKCHANNEL_MAX_S = 1.0


def _sample(values: np.ndarray, rate: float, times: np.ndarray) -> np.ndarray:
    """Sample-and-hold of a cue track at ``times`` (NaN and out-of-range -> 0)."""
    idx = np.floor(times * rate + 1e-9).astype(np.int64)
    ok = (idx >= 0) & (idx < len(values))
    out = np.zeros((len(times), values.shape[1]), np.float64)
    out[ok] = values[idx[ok]]
    return np.nan_to_num(out)


def _lowpass(x: np.ndarray, tau: float, rate: float) -> np.ndarray:
    from scipy.signal import lfilter

    a = np.exp(-1.0 / (tau * rate))
    zi = np.array([a * x[0]]) if len(x) else None
    return lfilter([1 - a], [1, -a], x, zi=zi)[0] if len(x) else x


def _envelope(audio: np.ndarray, times: np.ndarray, sr: int, start_s: float) -> np.ndarray:
    """Mouth opening from the RMS of the 40 ms before each time (``audio`` starts at start_s)."""
    win = int(0.04 * sr)
    out = np.zeros(len(times))
    csum = np.concatenate([[0.0], np.cumsum(audio.astype(np.float64) ** 2)])
    end = np.clip(((times - start_s) * sr).astype(np.int64), 0, len(audio))
    begin = np.clip(end - win, 0, len(audio))
    n = np.maximum(end - begin, 1)
    rms = np.sqrt((csum[end] - csum[begin]) / n)
    db = 20 * np.log10(rms + 1e-9)
    out = np.clip((db + 50.0) / 36.0, 0.0, 1.0) ** 0.5
    return np.where(end > begin, out, 0.0)


def backchannel_onsets(dialogue: Dialogue, person: int) -> np.ndarray:
    """Onset times (s) of the person's backchannels (events, else short units near speech)."""
    key = PEOPLE[person]
    onsets = [e.start for e in dialogue.events if e.kind == "backchannel" and e.speaker == key]
    if onsets or any(e.kind == "backchannel" for e in dialogue.events):
        return np.array(sorted(onsets))
    own, other = dialogue.va[person], dialogue.va[1 - person]
    found = []
    for s, e in own:
        if e - s > BACKCHANNEL_MAX_S:
            continue
        if len(other) and np.any((other[:, 0] < s + 1.0) & (other[:, 1] > s - 1.0)):
            found.append(s)
    return np.array(found)


def _axis_angle(axis: tuple[float, float, float], angle: np.ndarray) -> np.ndarray:
    half = 0.5 * np.asarray(angle, dtype=np.float64)
    sin = np.sin(half)
    return np.stack([np.cos(half), axis[0] * sin, axis[1] * sin, axis[2] * sin])


def mocap_poses(person: Person, yaw: np.ndarray, pitch: np.ndarray, roll: np.ndarray,
                jaw: np.ndarray | None):
    """``((head_pos, head_quat), (jaw_pos, jaw_quat))`` of ``Person.set_pose`` for arrays of
    poses at once (``(n, 3)`` / ``(n, 4)``); the tests check it against ``set_pose``.
    ``jaw=None``: the head only (the jaw pair is None)."""
    n = len(yaw)
    local = quat_mul(quat_mul(_axis_angle((0.0, 0.0, 1.0), yaw),
                              _axis_angle((0.0, -1.0, 0.0), pitch)),
                     _axis_angle((1.0, 0.0, 0.0), roll))
    head_q = quat_mul(person._rest_quat["head"][:, None], local)  # (4, n)
    head_pos = np.repeat(person._rest_pos["head"][None], n, axis=0)
    if jaw is None:
        return (head_pos, head_q.T), None
    rot = quat_to_mat(head_q)  # (3, 3, n)
    jaw_pos = head_pos + np.einsum("ijn,j->ni", rot, person._jaw_offset)
    jaw_q = quat_mul(head_q, _axis_angle((0.0, 1.0, 0.0), np.clip(jaw, 0.0, 1.0) * MAX_JAW_ANGLE))
    return (head_pos, head_q.T), (jaw_pos, jaw_q.T)


class PeopleAnimator:
    """Precomputed per-step mocap poses of the two people of one episode."""

    def __init__(self, scene: HaruScene):
        self.scene = scene
        self._pos = np.zeros((0,) + scene.data.mocap_pos.shape)
        self._quat = np.zeros((0,) + scene.data.mocap_quat.shape)
        self._jaw_rows = np.zeros(0, np.int64)  # the mocap rows of the two jaws
        self._closed_jaw_quat = np.zeros((0, 2, 4))  # per step, the jaws closed

    def pose_tracks(self, dialogue: Dialogue, start_s: float, n_steps: int,
                    dt: float, *, jaw: bool = True) -> list[dict[str, np.ndarray]]:
        """Per person ``{"yaw_from_partner", "pitch_down", "roll", "jaw"}``, ``(n_steps,)`` each
        (``jaw=False``: the heads only, the jaw closed; no audio is read)."""
        times = start_s + np.arange(n_steps) * dt
        rate = 1.0 / dt
        va = [np.zeros(n_steps, bool), np.zeros(n_steps, bool)]
        for k in (0, 1):
            for s, e in dialogue.va[k]:
                va[k] |= (times >= s) & (times < e)
        audio = None
        needs_audio = any("mouth_open" not in (dialogue.cues[k] if k < len(dialogue.cues) else {})
                          for k in (0, 1))
        if dialogue.audio is not None and needs_audio and jaw:  # the envelope drives a jaw
            audio = dialogue.audio.read(start_s, start_s + n_steps * dt + dt)
        tracks = []
        for k in (0, 1):
            cues = dialogue.cues[k] if k < len(dialogue.cues) else {}
            if not jaw:
                jaw_open = np.zeros(n_steps)
            elif "mouth_open" in cues:
                c = cues["mouth_open"]
                jaw_open = _sample(c.values, c.rate, times)[:, 0]
            elif audio is not None:
                jaw_open = _envelope(audio[k], times, dialogue.audio.sample_rate, start_s)
            else:
                jaw_open = np.where(va[k], 0.35 + 0.25 * np.abs(np.sin(2 * np.pi * 3.0 * times)), 0.0)
            if "head_pose" in cues:
                c = cues["head_pose"]
                hp = _sample(c.values, c.rate, times)
                yaw, pitch_down, roll = hp[:, 0], hp[:, 1], hp[:, 2]
            else:
                person = self.scene.people[PEOPLE[k]]
                # Facing the partner (yaw_from_partner 0) while anyone speaks, else at rest.
                target = np.where(va[0] | va[1], 0.0, -person.partner_yaw)
                yaw = _lowpass(target, HEAD_TAU_S, rate)
                pitch_down = np.zeros(n_steps)
                for onset in backchannel_onsets(dialogue, k):
                    sel = (times >= onset) & (times <= onset + NOD_DURATION)
                    pitch_down[sel] -= [Person.nod_pitch(t - onset) for t in times[sel]]
                roll = np.zeros(n_steps)
            tracks.append({"yaw_from_partner": yaw, "pitch_down": pitch_down, "roll": roll,
                           "jaw": np.clip(jaw_open, 0.0, 1.0)})
        return tracks

    def prepare(self, dialogue: Dialogue, start_s: float, n_steps: int, dt: float) -> None:
        tracks = self.pose_tracks(dialogue, start_s, n_steps, dt)
        d = self.scene.data
        self._pos = np.repeat(d.mocap_pos[None], n_steps, axis=0)
        self._quat = np.repeat(d.mocap_quat[None], n_steps, axis=0)
        self._closed_jaw_quat = np.zeros((n_steps, 2, 4))
        rows = []
        for i, (key, tr) in enumerate(zip(PEOPLE, tracks, strict=True)):
            person = self.scene.people[key]
            yaw, pitch = person.partner_yaw + tr["yaw_from_partner"], -tr["pitch_down"]
            head, jaw = mocap_poses(person, yaw, pitch, tr["roll"], tr["jaw"])
            (hp, hq), (jp, jq) = head, jaw
            self._pos[:, person._mocap["head"]] = hp
            self._quat[:, person._mocap["head"]] = hq
            self._pos[:, person._mocap["jaw"]] = jp
            self._quat[:, person._mocap["jaw"]] = jq
            self._closed_jaw_quat[:, i] = mocap_poses(person, yaw, pitch, tr["roll"],
                                                      np.zeros(n_steps))[1][1]
            rows.append(person._mocap["jaw"])
        self._jaw_rows = np.array(rows, np.int64)
        self.apply(0)

    def face_track(self, dialogue: Dialogue, start_s: float, n_steps: int,
                   dt: float) -> np.ndarray:
        """``(n_steps, 2, 3)``: the world positions of A's and B's face sites in each step's
        pose (what :meth:`prepare` then MuJoCo's kinematics give, computed here without
        MuJoCo: the vectorised environment's faces)."""
        tracks = self.pose_tracks(dialogue, start_s, n_steps, dt, jaw=False)
        out = np.empty((n_steps, 2, 3))
        for i, (key, tr) in enumerate(zip(PEOPLE, tracks, strict=True)):
            person = self.scene.people[key]
            yaw, pitch = person.partner_yaw + tr["yaw_from_partner"], -tr["pitch_down"]
            (head_pos, head_quat), _ = mocap_poses(person, yaw, pitch, tr["roll"], None)
            quat = head_quat / np.linalg.norm(head_quat, axis=1, keepdims=True)  # as MuJoCo
            rot = quat_to_mat(quat.T)  # (3, 3, n)
            out[:, i] = head_pos + np.einsum("ijn,j->ni", rot, person._face_local)
        return out

    def apply(self, step: int, *, mouths_closed: bool = False) -> None:
        """Put the people in their pose of ``step`` (clamped to the prepared range);
        ``mouths_closed``: with both jaws shut (a held span of the closed loop)."""
        i = min(max(step, 0), len(self._pos) - 1)
        self.scene.data.mocap_pos[:] = self._pos[i]
        self.scene.data.mocap_quat[:] = self._quat[i]
        if mouths_closed:
            self.scene.data.mocap_quat[self._jaw_rows] = self._closed_jaw_quat[i]
