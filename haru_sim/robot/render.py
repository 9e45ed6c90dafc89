"""Offscreen rendering of the scene from any camera at any size.

Headless by default: importing ``haru_sim`` sets ``MUJOCO_GL=egl`` where no display is present
(Mesa's software renderer on machines without a GPU). OpenGL contexts belong to one process and
one thread, so a :class:`SceneRenderer` is created lazily in the process that renders, is never
pickled, and worker processes (start method "spawn") create their own. Frame buffers are
limited by the model's ``visual/global offwidth/offheight`` (1920x1080 in scene.xml).
"""

from __future__ import annotations

import importlib
import os

import mujoco
import numpy as np

from haru_sim.errors import ConfigError
from haru_sim.robot.scene import CAMERAS, HaruScene


def _ensure_headless_context() -> None:
    """Fall back to EGL when mujoco was imported (before haru_sim) with no display to draw on.

    MuJoCo picks its OpenGL backend from ``MUJOCO_GL`` when it is first imported; a script that
    imports ``mujoco`` before ``haru_sim`` and has no display would otherwise fail in GLFW.
    """
    if os.environ.get("DISPLAY"):
        return
    for name in ("mujoco.rendering.classic.gl_context", "mujoco.gl_context"):
        try:
            gl_context = importlib.import_module(name)
            break
        except ImportError:
            continue
    else:
        return
    if getattr(gl_context, "_MUJOCO_GL", "egl") in ("egl", "osmesa", "disable", "disabled", "off"):
        return
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    from mujoco.egl import GLContext

    gl_context.GLContext = GLContext


class SceneRenderer:
    """Renders RGB (uint8, H x W x 3), depth (float32 metres) or segmentation images.

    One MuJoCo renderer is kept per image size, so alternating sizes costs no re-allocation.

    Args:
        scene: the scene to draw.
        multisamples: anti-aliasing samples per pixel; None keeps the scene's setting (0 in
            scene.xml: with software OpenGL, 4 samples make a frame about 3x slower).
    """

    def __init__(self, scene: HaruScene, *, multisamples: int | None = None):
        self.scene = scene
        self.multisamples = multisamples
        self._renderers: dict[tuple[int, int], mujoco.Renderer] = {}

    def _renderer(self, width: int, height: int) -> mujoco.Renderer:
        vis = self.scene.model.vis.global_
        if not (0 < width <= vis.offwidth and 0 < height <= vis.offheight):
            raise ConfigError(
                f"image size {width}x{height} is outside 1..{vis.offwidth} x 1..{vis.offheight} "
                "(the scene's offscreen buffer; raise visual/global offwidth/offheight to go larger)"
            )
        key = (width, height)
        if key not in self._renderers:
            _ensure_headless_context()
            quality = self.scene.model.vis.quality
            saved = quality.offsamples
            if self.multisamples is not None:
                quality.offsamples = self.multisamples  # read once, when the context is made
            try:
                self._renderers[key] = mujoco.Renderer(self.scene.model, height=height, width=width)
            finally:
                quality.offsamples = saved
        return self._renderers[key]

    def render(
        self,
        camera: str = "scene",
        *,
        width: int = 640,
        height: int = 480,
        depth: bool = False,
        segmentation: bool = False,
    ) -> np.ndarray:
        """Render the current state from ``camera`` (a name from ``CAMERAS`` or any MJCF camera).

        With ``segmentation=True`` the result is ``(H, W, 2)`` int32: object id and object type
        (``mjtObj``) per pixel, -1 for background.
        """
        model = self.scene.model
        if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera) < 0:
            raise ConfigError(f"unknown camera {camera!r}; the scene's cameras: {', '.join(CAMERAS)}")
        r = self._renderer(int(width), int(height))
        if depth:
            r.enable_depth_rendering()
        elif segmentation:
            r.enable_segmentation_rendering()
        try:
            r.update_scene(self.scene.data, camera=camera)
            return r.render().copy()
        finally:
            if depth:
                r.disable_depth_rendering()
            elif segmentation:
                r.disable_segmentation_rendering()

    def close(self) -> None:
        for r in self._renderers.values():
            r.close()
        self._renderers.clear()

    def __enter__(self) -> SceneRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __getstate__(self):
        raise TypeError("SceneRenderer holds an OpenGL context; create one in each process")


def geom_mask(seg: np.ndarray, scene: HaruScene, prefix: str) -> np.ndarray:
    """Boolean mask of the pixels of geoms whose names start with ``prefix``."""
    model = scene.model
    ids = [i for i in range(model.ngeom) if (model.geom(i).name or "").startswith(prefix)]
    is_geom = seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM)
    return is_geom & np.isin(seg[..., 0], ids)
