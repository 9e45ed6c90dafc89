"""Frames that show the scene with the robot's own view inset in a corner."""

from __future__ import annotations

import cv2
import numpy as np

from haru_sim.robot.render import SceneRenderer


def scene_with_eye_inset(renderer: SceneRenderer, *, width: int, height: int,
                         inset_fraction: float = 0.3, label: str | None = None) -> np.ndarray:
    """The scene camera at ``width`` x ``height`` with the eye camera (4:3) inset top-left."""
    frame = renderer.render("scene", width=width, height=height)
    iw = max(8, int(width * inset_fraction)) // 2 * 2
    ih = max(6, iw * 3 // 4) // 2 * 2
    inset = renderer.render("eye", width=iw, height=ih)
    frame[4:4 + ih, 4:4 + iw] = inset
    cv2.rectangle(frame, (3, 3), (4 + iw, 4 + ih), (255, 255, 255), 1)
    cv2.putText(frame, "robot view", (8, 16 + ih), cv2.FONT_HERSHEY_SIMPLEX, 0.4,
                (255, 255, 255), 1, cv2.LINE_AA)
    if label:
        cv2.putText(frame, label, (8, height - 10), cv2.FONT_HERSHEY_SIMPLEX, 0.5,
                    (255, 255, 255), 1, cv2.LINE_AA)
    return frame
