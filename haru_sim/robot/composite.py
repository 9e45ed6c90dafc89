"""Frames that show the scene with the robot's own view inset in a corner."""

from __future__ import annotations

import cv2
import numpy as np

from haru_sim.robot.render import SceneRenderer


def scene_with_eye_inset(renderer: SceneRenderer, *, width: int, height: int,
                         inset_fraction: float = 0.25, label: str | None = None) -> np.ndarray:
    """The scene camera at ``width`` x ``height`` with the eye camera (4:3) inset at the top
    centre, over the wall, where it hides neither person."""
    frame = renderer.render("scene", width=width, height=height)
    iw = max(8, int(width * inset_fraction)) // 2 * 2
    ih = max(6, iw * 3 // 4) // 2 * 2
    inset = renderer.render("eye", width=iw, height=ih)
    x0 = (width - iw) // 2
    frame[2:2 + ih, x0:x0 + iw] = inset
    cv2.rectangle(frame, (x0 - 1, 1), (x0 + iw, 2 + ih), (255, 255, 255), 1)
    cv2.putText(frame, "robot view", (x0 + 4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4,
                (255, 255, 255), 1, cv2.LINE_AA)
    if label:
        cv2.putText(frame, label, (8, height - 10), cv2.FONT_HERSHEY_SIMPLEX, 0.5,
                    (255, 255, 255), 1, cv2.LINE_AA)
    return frame
