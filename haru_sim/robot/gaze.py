"""Gaze geometry: the ray from the eye unit through the pupils, and who it is on.

The gaze ray starts at the virtual eye centre (site ``gaze_origin``, ``pupil_depth`` behind the
screens) and passes through the pupils (site ``pupil_centre``). A person is looked at when the
angle between the ray and the direction to the centre of their face (site ``person_x/face``) is
within a tolerance, 5 degrees by default: at 0.9 m a face is about 9 cm half-height, 5.5 deg.
"""

from __future__ import annotations

import math

import numpy as np

from haru_sim.robot.scene import PEOPLE, HaruScene

DEFAULT_TOLERANCE_DEG = 5.0


def gaze_ray(scene: HaruScene) -> tuple[np.ndarray, np.ndarray]:
    """``(origin, unit direction)`` of the gaze in world coordinates (current kinematics)."""
    origin = scene.data.site_xpos[scene.gaze_origin_site]
    through = scene.data.site_xpos[scene.pupil_site]
    direction = through - origin
    return origin.copy(), direction / np.linalg.norm(direction)


def angle_to(scene: HaruScene, point: np.ndarray) -> float:
    """Angle in radians between the gaze ray and the direction from its origin to ``point``."""
    origin, direction = gaze_ray(scene)
    to_point = np.asarray(point, dtype=float) - origin
    cos = float(direction @ to_point) / float(np.linalg.norm(to_point))
    return math.acos(max(-1.0, min(1.0, cos)))


def face_angles(scene: HaruScene) -> dict[str, float]:
    """Angle (radians) from the gaze ray to each person's face centre."""
    return {k: angle_to(scene, scene.data.site_xpos[scene.people[k].face_site]) for k in PEOPLE}


def is_looking_at(scene: HaruScene, person: str, tolerance_deg: float = DEFAULT_TOLERANCE_DEG) -> bool:
    face = scene.data.site_xpos[scene.people[person].face_site]
    return angle_to(scene, face) <= math.radians(tolerance_deg)


def looked_at(scene: HaruScene, tolerance_deg: float = DEFAULT_TOLERANCE_DEG) -> str | None:
    """The person the robot looks at ("A" or "B"), or None."""
    angles = face_angles(scene)
    best = min(angles, key=angles.get)
    return best if angles[best] <= math.radians(tolerance_deg) else None


def face_in_eye_view(scene: HaruScene, person: str, aspect: float = 4.0 / 3.0,
                     margin: float = 0.0) -> bool:
    """Whether a person's face centre lies inside the eye camera's field of view.

    ``aspect`` is width / height of the robot's camera image (4:3 by default); ``margin`` shrinks
    the view by that fraction of its half-size on every side.
    """
    u, v, depth = project_to_eye_camera(scene, scene.data.site_xpos[scene.people[person].face_site], aspect)
    limit = 1.0 - margin
    return depth > 0 and abs(u) <= limit and abs(v) <= limit


def project_to_eye_camera(scene: HaruScene, point: np.ndarray,
                          aspect: float = 4.0 / 3.0) -> tuple[float, float, float]:
    """Normalised image coordinates ``(u, v)`` in [-1, 1] (u right, v up) and depth of ``point``."""
    cam = scene.eye_camera
    pos = scene.data.cam_xpos[cam]
    rot = scene.data.cam_xmat[cam].reshape(3, 3)
    local = rot.T @ (np.asarray(point, dtype=float) - pos)
    depth = -local[2]  # MuJoCo cameras look along their -z axis
    if depth <= 0:
        return 0.0, 0.0, depth
    half_h = math.tan(math.radians(scene.model.cam_fovy[cam]) / 2.0)
    half_w = half_h * aspect
    return local[0] / depth / half_w, local[1] / depth / half_h, depth
