"""Face crops of the scene's people, rendered from their frontal cameras.

The synthetic corpus uses these as its face stream: the same kind of input real video yields
after face detection (a square crop per frame at 25 fps), with the jaw driven by the speech
envelope and the head pose by the cue tracks. Each call poses one person, updates kinematics and
renders that person's ``person_x/front`` camera; the robot is not involved.
"""

from __future__ import annotations

import mujoco
import numpy as np

from haru_sim.robot.render import SceneRenderer
from haru_sim.robot.scene import PEOPLE, HaruScene


class FaceRenderer:
    """``FaceRenderer(size=64).render("A", yaw=0.1, jaw=0.5)`` -> ``(64, 64)`` uint8.

    Args:
        size: side of the square crop in pixels.
        grayscale: return ``(size, size)`` luminance instead of ``(size, size, 3)`` RGB.
    """

    def __init__(self, *, size: int = 64, grayscale: bool = True, scene: HaruScene | None = None):
        self.size = int(size)
        self.grayscale = grayscale
        self.scene = scene or HaruScene()
        self._renderer = SceneRenderer(self.scene)

    def render(self, person: str, *, yaw: float = 0.0, pitch: float = 0.0, roll: float = 0.0,
               jaw: float = 0.0) -> np.ndarray:
        if person not in PEOPLE:
            raise ValueError(f"person must be one of {PEOPLE}, got {person!r}")
        p = self.scene.people[person]
        p.set_pose(yaw=yaw, pitch=pitch, roll=roll, jaw=jaw)
        mujoco.mj_kinematics(self.scene.model, self.scene.data)
        mujoco.mj_camlight(self.scene.model, self.scene.data)
        rgb = self._renderer.render(p.camera, width=self.size, height=self.size)
        if not self.grayscale:
            return rgb
        # ITU-R BT.601 luma, as OpenCV's RGB2GRAY.
        return (rgb @ np.array([0.299, 0.587, 0.114])).round().astype(np.uint8)

    def render_track(self, person: str, head_pose: np.ndarray, jaw: np.ndarray) -> np.ndarray:
        """Crops for a whole track: ``head_pose`` ``(n, 3)`` yaw/pitch/roll, ``jaw`` ``(n,)``."""
        head_pose = np.asarray(head_pose, dtype=float).reshape(-1, 3)
        jaw = np.asarray(jaw, dtype=float).reshape(-1)
        if len(head_pose) != len(jaw):
            raise ValueError(f"head_pose has {len(head_pose)} frames but jaw has {len(jaw)}")
        shape = (len(jaw), self.size, self.size) + (() if self.grayscale else (3,))
        out = np.empty(shape, dtype=np.uint8)
        for i, ((yaw, pitch, roll), j) in enumerate(zip(head_pose, jaw, strict=False)):
            out[i] = self.render(person, yaw=yaw, pitch=pitch, roll=roll, jaw=j)
        return out

    def close(self) -> None:
        self._renderer.close()


def render_face_streams(dialogue, *, size: int = 64, renderer: FaceRenderer | None = None,
                        progress=None):
    """25 fps face crops of both speakers of a dialogue, from its cue tracks.

    Reads per speaker the cue tracks ``head_pose`` and ``mouth_open`` (0..1), both at 25 fps as
    the synthetic corpus writes them. ``head_pose`` is (yaw, pitch, roll) in radians in the
    corpus's convention: yaw 0 faces the partner, positive pitch is head down (see
    :meth:`Person.set_pose_from_cues`). A missing track counts as facing the partner with the
    head level / a closed mouth. Every rendered frame is present
    (the synthetic people never leave their camera's view); missing faces are a perception
    scenario applied later, not baked into the corpus.

    Returns a tuple ``(FaceStream for A, FaceStream for B)``.
    """
    from haru_sim.dialogue.model import FACE_FPS, SPEAKERS, FaceStream

    own = renderer is None
    renderer = renderer or FaceRenderer(size=size)
    n = int(round(dialogue.duration * FACE_FPS))
    streams = []
    try:
        for i, speaker in enumerate(SPEAKERS):
            cues = dialogue.cues[i]
            pose = np.zeros((n, 3))
            jaw = np.zeros(n)
            if "head_pose" in cues:
                values = np.nan_to_num(_resample(cues["head_pose"], n, FACE_FPS))
                pose[:, : values.shape[1]] = values[:, :3]
            if "mouth_open" in cues:
                jaw = np.nan_to_num(_resample(cues["mouth_open"], n, FACE_FPS))[:, 0]
            # Cue convention -> Person convention (relative to rest, positive pitch up).
            pose[:, 0] += renderer.scene.people[speaker].partner_yaw
            pose[:, 1] *= -1.0
            frames = renderer.render_track(speaker, pose, jaw)
            if progress is not None:
                progress(len(frames))
            streams.append(FaceStream(fps=FACE_FPS, frames=frames, present=np.ones(n, dtype=bool)))
    finally:
        if own:
            renderer.close()
    return tuple(streams)


def _resample(track, n: int, rate: float) -> np.ndarray:
    """A cue track's values at ``n`` frames of ``rate`` Hz (nearest earlier sample)."""
    values = track.values
    if track.rate == rate and len(values) >= n:
        return values[:n]
    idx = np.minimum((np.arange(n) / rate * track.rate).astype(int), len(values) - 1)
    return values[np.maximum(idx, 0)]
