"""Face crops of the scene's people, rendered from their frontal cameras.

The synthetic corpus uses these as its face stream: the same kind of input real video yields
after face detection (a square crop per frame at 25 fps), with the jaw driven by the speech
envelope and the head pose by the cue tracks. The robot is not involved.

Speed (software OpenGL on a CPU; ``benchmarks/bench_synthesis.py`` prints the figures), with the
same pixels as rendering the whole scene from the person's camera:

- only what a face camera can see is drawn: the person's own body and any other geom whose
  bounding box reaches into that camera's view with some slack (a separating-axis test; the
  cameras track heads that rotate in place, so the view is fixed), less the geoms that the
  people's still parts hide (see :meth:`FaceRenderer._drop_hidden`); for the shipped scene
  that leaves 18 of the 65 geoms (the head, jaw, neck and chest of that person);
- one kinematics update poses both people for a frame, then each camera's view is drawn.

Drawing the crops into tiles of one buffer and reading them back together was tried and was
slower with Mesa's software renderer (and moved a few edge pixels); the cost is the geometry
itself (the people's primitives at MuJoCo's default tessellation), which this cannot change
without changing the pixels.

That is about 2 ms a crop (10x real time for two people at 25 fps). The corpus's face streams
(:func:`render_session_faces`) instead interpolate a render table of these crops over a grid
of poses (:mod:`haru_sim.robot.face_table`, about 0.1 ms a crop; poses off its grid are
drawn), built once per machine into the user cache by :func:`ensure_face_table`;
``exact=True`` draws every crop.

:func:`render_face_reference` keeps the straightforward path (the whole scene through
:class:`SceneRenderer`, one crop at a time) for tests and the benchmark.
"""

from __future__ import annotations

import copy
import math
import os
import shutil
from collections.abc import Callable
from pathlib import Path

import mujoco
import numpy as np

from haru_sim.errors import ConfigError
from haru_sim.robot import face_table
from haru_sim.robot.face_table import FaceGrid, FaceTable
from haru_sim.robot.render import SceneRenderer, _ensure_headless_context
from haru_sim.robot.scene import PEOPLE, HaruScene

# Geom groups of the renderer's private model copy: drawn for A's camera, B's, both, neither.
_GROUP_BOTH, _GROUP_A, _GROUP_B, _GROUP_NONE = 0, 1, 2, 5
# Slack of the view test: extra angle on each side of the camera's view, and extra size for
# the other person's parts (their head turns about its centre and the jaw opens).
_VIEW_MARGIN_DEG = 3.0
_MOVING_MARGIN_M = 0.15
_LUMA = np.array([0.299, 0.587, 0.114])  # ITU-R BT.601, as OpenCV's RGB2GRAY


def _box_meets_pyramid(centre: np.ndarray, rot: np.ndarray, half: np.ndarray, apex: np.ndarray,
                       cam_rot: np.ndarray, tan_half: float, far: float = 100.0) -> bool:
    """Separating-axis test of an oriented box against a camera's square view pyramid.

    The pyramid has its apex at the camera, looks along the camera's -z axis and opens by
    ``tan_half`` on each side, out to ``far`` metres; False means no point of the box is in view.
    """
    x, y, z = cam_rot[:, 0], cam_rot[:, 1], cam_rot[:, 2]
    rays = [-z + sx * tan_half * x + sy * tan_half * y for sx in (-1, 1) for sy in (-1, 1)]
    pyramid = np.array([apex] + [apex + far * r for r in rays])
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    box = centre + (signs * half) @ rot.T
    directions = rays + [x, y] + [rot[:, 0], rot[:, 1], rot[:, 2]]
    axes = [rot[:, 0], rot[:, 1], rot[:, 2], z]
    axes += [np.cross(a, b) for i, a in enumerate(directions) for b in directions[i + 1:]]
    for axis in axes:
        if np.linalg.norm(axis) < 1e-9:
            continue
        p, b = pyramid @ axis, box @ axis
        if p.max() < b.min() or b.max() < p.min():
            return False
    return True


def _to_gray(rgb: np.ndarray) -> np.ndarray:
    return (rgb @ _LUMA).round().astype(np.uint8)


class FaceRenderer:
    """``FaceRenderer(size=64).render("A", yaw=0.1, jaw=0.5)`` -> ``(64, 64)`` uint8.

    Args:
        size: side of the square crop in pixels.
        grayscale: return ``(size, size)`` luminance instead of ``(size, size, 3)`` RGB.
        scene: the scene whose people are drawn (default: a fresh :class:`HaruScene`). Poses
            set through this renderer stay on the scene's people. Which geoms each camera can
            see is worked out once, with the robot at its home pose (the robot is never in a
            face camera's view there).
    """

    def __init__(self, *, size: int = 64, grayscale: bool = True, scene: HaruScene | None = None):
        self.size = int(size)
        self.grayscale = grayscale
        self.scene = scene or HaruScene()
        self._model = copy.copy(self.scene.model)  # geom groups changed below, physics untouched
        self._assign_view_groups()
        self._options = {}
        for person, group in zip(PEOPLE, (_GROUP_A, _GROUP_B), strict=True):
            opt = mujoco.MjvOption()
            opt.geomgroup[:] = 0
            opt.geomgroup[_GROUP_BOTH] = opt.geomgroup[group] = 1
            self._options[person] = opt
        self._cameras = {p: self._model.camera(self.scene.people[p].camera).id for p in PEOPLE}
        self._gl: mujoco.Renderer | None = None  # the OpenGL context, made on first use

    # -- which geoms each camera can see -----------------------------------------------------
    def _assign_view_groups(self) -> None:
        scene, model = self.scene, self._model
        data = mujoco.MjData(scene.model)
        mujoco.mj_resetDataKeyframe(scene.model, data, scene.home_key)
        data.mocap_pos[:] = scene.data.mocap_pos
        data.mocap_quat[:] = scene.data.mocap_quat
        mujoco.mj_kinematics(scene.model, data)
        mujoco.mj_camlight(scene.model, data)
        self._shown_by_default = mujoco.MjvOption().geomgroup.copy()
        self._moving = {p: np.isin(scene.model.geom_bodyid,
                                   [scene.model.body(f"{scene.people[p].prefix}{part}").id
                                    for part in ("head", "jaw")]) for p in PEOPLE}
        seen = {}
        for person in PEOPLE:
            own = {scene.model.body(f"{scene.people[person].prefix}{part}").id
                   for part in ("torso", "head", "jaw")}
            cam = scene.model.camera(scene.people[person].camera).id
            seen[person] = np.array([
                scene.model.geom_bodyid[g] in own or self._in_view(data, cam, g)
                for g in range(model.ngeom)])
        self._set_groups(seen)

    def _set_groups(self, seen: dict[str, np.ndarray]) -> None:
        model = self._model
        self._seen = seen
        for g in range(model.ngeom):
            if not self._shown_by_default[self.scene.model.geom_group[g]]:
                model.geom_group[g] = _GROUP_NONE
            else:
                a, b = seen["A"][g], seen["B"][g]
                model.geom_group[g] = (_GROUP_BOTH if a and b else _GROUP_A if a
                                       else _GROUP_B if b else _GROUP_NONE)

    def _drop_hidden(self, renderer: mujoco.Renderer) -> None:
        """Drop the geoms that the people's still parts (everything but the heads and jaws,
        which are the only parts a pose moves) hide from a camera: drawn without the heads,
        they win no pixel, so with the heads in any pose they cannot either (the cameras do
        not move). In the shipped scene that is the floor and the torso behind the chest."""
        model = self._model
        moving = self._moving["A"] | self._moving["B"]
        seen = {}
        for person in PEOPLE:
            still = self._seen[person] & ~moving
            saved = model.geom_group.copy()
            model.geom_group[:] = np.where(still, _GROUP_BOTH, _GROUP_NONE)
            opt = mujoco.MjvOption()
            opt.geomgroup[:] = 0
            opt.geomgroup[_GROUP_BOTH] = 1
            renderer.enable_segmentation_rendering()
            try:
                renderer.update_scene(self.scene.data, camera=self._cameras[person],
                                      scene_option=opt)
                seg = renderer.render()
            finally:
                renderer.disable_segmentation_rendering()
                model.geom_group[:] = saved
            is_geom = seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM)
            visible = np.zeros(model.ngeom, dtype=bool)
            visible[np.unique(seg[..., 0][is_geom])] = True
            seen[person] = self._seen[person] & (moving | visible)
        self._set_groups(seen)

    def _in_view(self, data: mujoco.MjData, cam: int, geom: int) -> bool:
        """Whether geom's bounding box (inflated by some slack) meets camera ``cam``'s view."""
        model = self.scene.model
        if model.geom_type[geom] == mujoco.mjtGeom.mjGEOM_PLANE:
            size = model.geom_size[geom]
            if size[0] <= 0 or size[1] <= 0:
                return True  # an infinite plane
            centre_local, half = np.zeros(3), np.array([size[0], size[1], 0.0])
        else:
            centre_local, half = model.geom_aabb[geom, :3], model.geom_aabb[geom, 3:].copy()
        body = model.geom_bodyid[geom]
        moving = model.body_mocapid[model.body_rootid[body]] >= 0
        half = half + (_MOVING_MARGIN_M if moving else 0.01)  # the other person's head turns
        rot = data.geom_xmat[geom].reshape(3, 3)
        centre = data.geom_xpos[geom] + rot @ centre_local
        half_fov = math.radians(float(model.cam_fovy[cam]) / 2 + _VIEW_MARGIN_DEG)
        return _box_meets_pyramid(centre, rot, half, data.cam_xpos[cam],
                                  data.cam_xmat[cam].reshape(3, 3), math.tan(half_fov))

    def _context(self) -> mujoco.Renderer:
        if self._gl is None:
            _ensure_headless_context()
            self._gl = mujoco.Renderer(self._model, height=self.size, width=self.size)
            self._drop_hidden(self._gl)
        return self._gl

    @property
    def crop_shape(self) -> tuple[int, ...]:
        """``(size, size)`` grayscale, ``(size, size, 3)`` RGB."""
        return (self.size, self.size) + (() if self.grayscale else (3,))

    @property
    def render_model(self) -> mujoco.MjModel:
        """The model this renderer draws (the scene's, with its own geom groups)."""
        return self._model

    def gl_context(self) -> mujoco.Renderer:
        """The MuJoCo renderer, its OpenGL context made (on first use) and current."""
        gl = self._context()
        if getattr(gl, "_gl_context", None) is not None:
            gl._gl_context.make_current()
        return gl

    def drawn_geoms(self, person: str) -> list[str]:
        """Names of the geoms drawn for ``person``'s crops."""
        self._context()
        groups = {_GROUP_BOTH, _GROUP_A if person == "A" else _GROUP_B}
        return [self._model.geom(g).name for g in range(self._model.ngeom)
                if self._model.geom_group[g] in groups]

    # -- rendering -----------------------------------------------------------------------------
    def _draw(self, person: str) -> np.ndarray:
        """``person``'s camera view of the current (kinematically updated) pose."""
        self._context()
        self._gl.update_scene(self.scene.data, camera=self._cameras[person],
                              scene_option=self._options[person])
        rgb = self._gl.render()
        return _to_gray(rgb) if self.grayscale else rgb

    def _forward(self) -> None:
        mujoco.mj_kinematics(self.scene.model, self.scene.data)
        mujoco.mj_camlight(self.scene.model, self.scene.data)

    def render(self, person: str, *, yaw: float = 0.0, pitch: float = 0.0, roll: float = 0.0,
               jaw: float = 0.0) -> np.ndarray:
        """One crop of ``person`` in this pose (radians relative to rest; jaw 0..1)."""
        _check_person(person)
        self.scene.people[person].set_pose(yaw=yaw, pitch=pitch, roll=roll, jaw=jaw)
        self._forward()
        return self._draw(person)

    def render_track(self, person: str, head_pose: np.ndarray, jaw: np.ndarray) -> np.ndarray:
        """Crops for a whole track: ``head_pose`` ``(n, 3)`` yaw/pitch/roll, ``jaw`` ``(n,)``."""
        _check_person(person)
        return self.render_pair({person: (head_pose, jaw)})[person]

    def render_pair(self, tracks: dict[str, tuple[np.ndarray, np.ndarray]],
                    table: FaceTable | None = None) -> dict[str, np.ndarray]:
        """Crops of one or both people over the same frames: ``{"A": (head_pose, jaw), ...}``
        with ``head_pose`` ``(n, 3)`` yaw/pitch/roll and ``jaw`` ``(n,)``.

        One kinematics update per frame poses everyone; returns ``{"A": frames, ...}``. With
        a render ``table`` (:class:`~haru_sim.robot.face_table.FaceTable`, of this renderer's
        crop shape), the frames whose pose is on its grid are interpolated from it and only
        the others are drawn.
        """
        for person in tracks:
            _check_person(person)
        tracks = {p: _track(*t) for p, t in tracks.items()}
        lengths = {len(j) for _, j in tracks.values()}
        if len(lengths) > 1:
            raise ValueError(f"the tracks have different lengths {sorted(lengths)}")
        n = lengths.pop() if lengths else 0
        out = {p: np.empty((n,) + self.crop_shape, dtype=np.uint8) for p in tracks}
        todo = {p: np.ones(n, dtype=bool) for p in tracks}  # frames still to draw
        if table is not None:
            if table.crop_shape != self.crop_shape:
                raise ValueError(f"the face table holds crops of shape {table.crop_shape}, "
                                 f"this renderer draws {self.crop_shape}")
            for p, (pose, jaw) in tracks.items():
                out[p][:], inside = table.lookup(p, pose, jaw)
                todo[p] = ~inside
        people = [(self.scene.people[p], pose, jaw, out[p], todo[p])
                  for p, (pose, jaw) in tracks.items()]
        for i in np.flatnonzero(np.any([t for *_, t in people], axis=0)) if people else ():
            for person, pose, jaw, _, _ in people:
                person.set_pose(yaw=pose[i, 0], pitch=pose[i, 1], roll=pose[i, 2], jaw=jaw[i])
            self._forward()
            for person, _, _, frames, draw in people:
                if draw[i]:
                    frames[i] = self._draw(person.key)
        return out

    def close(self) -> None:
        if self._gl is not None:
            self._gl.close()
            self._gl = None

    def __enter__(self) -> FaceRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __getstate__(self):
        raise TypeError("FaceRenderer holds an OpenGL context; create one in each process")


# ------------------------------------------------------------ the cached default render table

def _build_part(job: tuple[int, bool, FaceGrid, str, str]) -> str:
    """Worker: render ``person``'s half of the default scene's table into ``folder``."""
    size, grayscale, grid, person, folder = job
    with FaceRenderer(size=size, grayscale=grayscale) as renderer:
        key = face_table.table_key(renderer, grid)  # before posing anyone: the scene as made
        table = FaceTable.build(renderer, grid, people=(person,))
        np.save(Path(folder) / f"{person}.npy", table.frames[person])
        return key


def ensure_face_table(*, size: int = 64, grayscale: bool = True, grid: FaceGrid | None = None,
                      map_fn: Callable = map, log: Callable[[str], None] | None = None) -> Path:
    """The folder of the default scene's table for this crop size and colour mode, built into
    the user cache if it is not there yet (the two people's halves through ``map_fn``, e.g. a
    process pool's ``map``, so two cores build it in half the time). Safe when several
    processes ask at once: a file lock, a temporary folder, an atomic rename."""
    from filelock import FileLock

    grid = grid or face_table.DEFAULT_GRID
    with FaceRenderer(size=size, grayscale=grayscale) as renderer:
        key = face_table.table_key(renderer, grid)
        partner_yaw = {p: renderer.scene.people[p].partner_yaw for p in PEOPLE}
    target = face_table.table_dir(key)
    if (target / "table.json").is_file():
        return target
    lock = FileLock(str(target) + ".lock")
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        lock.acquire()
    except OSError as exc:
        raise ConfigError(f"{target.parent}: cannot write the face render table there ({exc}); "
                          "set HARU_SIM_CACHE to a writable folder, or render with exact=True "
                          "(every crop drawn)") from None
    try:
        if (target / "table.json").is_file():  # another process built it while we waited
            return target
        for stale in target.parent.glob(f"{target.name}.tmp-*"):
            shutil.rmtree(stale, ignore_errors=True)  # a killed build's leftovers
        tmp = target.parent / f"{target.name}.tmp-{os.getpid()}"
        tmp.mkdir()
        if log is not None:
            log(f"haru-sim: rendering the face table {target} (first use only; "
                f"{2 * int(np.prod(grid.shape))} renders)")
        keys = list(map_fn(_build_part, [(size, grayscale, grid, p, str(tmp)) for p in PEOPLE]))
        if any(k != key for k in keys):
            shutil.rmtree(tmp, ignore_errors=True)
            raise RuntimeError(f"face table workers rendered a different scene ({keys} != {key})")
        face_table.write_meta(tmp, grid, partner_yaw)  # last: a folder with table.json is whole
        os.replace(tmp, target)
    finally:
        lock.release()
    return target


def render_face_reference(renderer: SceneRenderer, person: str, *, size: int = 64,
                          grayscale: bool = True, yaw: float = 0.0, pitch: float = 0.0,
                          roll: float = 0.0, jaw: float = 0.0) -> np.ndarray:
    """The straightforward crop: pose ``person`` in ``renderer``'s scene and render the whole
    scene from their camera. :class:`FaceRenderer` gives the same pixels, faster."""
    _check_person(person)
    scene = renderer.scene
    p = scene.people[person]
    p.set_pose(yaw=yaw, pitch=pitch, roll=roll, jaw=jaw)
    mujoco.mj_kinematics(scene.model, scene.data)
    mujoco.mj_camlight(scene.model, scene.data)
    rgb = renderer.render(p.camera, width=size, height=size)
    return _to_gray(rgb) if grayscale else rgb


def _check_person(person: str) -> None:
    if person not in PEOPLE:
        raise ValueError(f"person must be one of {PEOPLE}, got {person!r}")


def _track(head_pose, jaw) -> tuple[np.ndarray, np.ndarray]:
    head_pose = np.asarray(head_pose, dtype=float).reshape(-1, 3)
    jaw = np.asarray(jaw, dtype=float).reshape(-1)
    if len(head_pose) != len(jaw):
        raise ValueError(f"head_pose has {len(head_pose)} frames but jaw has {len(jaw)}")
    return head_pose, jaw


def render_face_streams(dialogue, *, size: int = 64, renderer: FaceRenderer | None = None,
                        table: FaceTable | None = None, progress=None):
    """25 fps face crops of both speakers of a dialogue, from its cue tracks.

    Reads per speaker the cue tracks ``head_pose`` and ``mouth_open`` (0..1), both at 25 fps as
    the synthetic corpus writes them. ``head_pose`` is (yaw, pitch, roll) in radians in the
    corpus's convention: yaw 0 faces the partner, positive pitch is head down (see
    :meth:`Person.set_pose_from_cues`). A missing track counts as facing the partner with the
    head level / a closed mouth. Every rendered frame is present
    (the synthetic people never leave their camera's view); missing faces are a perception
    scenario applied later, not baked into the corpus. Both people are posed and drawn frame
    by frame together (:meth:`FaceRenderer.render_pair`; with a render ``table``, looked up
    where the pose is on its grid); ``progress(n)`` is called with the number of crops
    rendered.

    Returns a tuple ``(FaceStream for A, FaceStream for B)``.
    """
    from haru_sim.dialogue.model import FACE_FPS, SPEAKERS, FaceStream

    own = renderer is None
    renderer = renderer or FaceRenderer(size=size)
    n = int(round(dialogue.duration * FACE_FPS))
    tracks = {}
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
            tracks[speaker] = (pose, jaw)
        frames = renderer.render_pair(tracks, table=table)
        if progress is not None:
            progress(2 * n)
    finally:
        if own:
            renderer.close()
    return tuple(FaceStream(fps=FACE_FPS, frames=frames[s], present=np.ones(n, dtype=bool))
                 for s in SPEAKERS)


def _resample(track, n: int, rate: float) -> np.ndarray:
    """A cue track's values at ``n`` frames of ``rate`` Hz (nearest earlier sample)."""
    values = track.values
    if track.rate == rate and len(values) >= n:
        return values[:n]
    idx = np.minimum((np.arange(n) / rate * track.rate).astype(int), len(values) - 1)
    return values[np.maximum(idx, 0)]


# ---------------------------------------------------------------- whole corpora, in processes

_WORKER_RENDERER: FaceRenderer | None = None
_WORKER_TABLES: dict[str, FaceTable] = {}


def _worker_init(size: int) -> None:
    global _WORKER_RENDERER
    _WORKER_RENDERER = FaceRenderer(size=size)


def _render_session(job: tuple[str, str | None]) -> str:
    from haru_sim.dialogue.corpus import read_session, write_face_streams

    directory, table_dir = job
    table = None
    if table_dir is not None:
        if table_dir not in _WORKER_TABLES:
            _WORKER_TABLES[table_dir] = FaceTable.load(table_dir)
        table = _WORKER_TABLES[table_dir]
    dialogue = read_session(directory)
    write_face_streams(directory, render_face_streams(dialogue, renderer=_WORKER_RENDERER,
                                                      table=table))
    return directory


def render_session_faces(directories, *, size: int = 64, workers: int | None = None,
                         progress=None, exact: bool = False, grid: FaceGrid | None = None) -> int:
    """Render and write ``faces_A.npz`` / ``faces_B.npz`` for each session folder.

    Sessions are shared among ``workers`` processes (default: up to 2, one per core; start
    method "spawn", each with its own OpenGL context); each session's files are written as it
    finishes, so a killed run keeps the finished ones. The crops come from the render table of
    :mod:`haru_sim.robot.face_table` (built into the user cache on first use, by the same
    workers; ``grid`` overrides its :class:`~haru_sim.robot.face_table.FaceGrid`), or with
    ``exact=True`` are all drawn directly (slower, the same pixels as
    :func:`render_face_reference`). ``progress()`` is called once per finished session.
    Returns how many sessions were rendered.
    """
    import multiprocessing as mp
    import os
    import sys

    directories = [str(d) for d in directories]
    workers = workers or min(2, os.cpu_count() or 1)
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if not directories:
        return 0

    def log(message: str) -> None:
        print(message, file=sys.stderr, flush=True)

    if workers == 1:
        table_dir = None if exact else str(ensure_face_table(size=size, grid=grid, log=log))
        _worker_init(size)
        try:
            for d in directories:
                _render_session((d, table_dir))
                if progress is not None:
                    progress()
        finally:
            _WORKER_RENDERER.close()
        return len(directories)
    with mp.get_context("spawn").Pool(workers, initializer=_worker_init,
                                      initargs=(size,)) as pool:
        table_dir = None if exact else str(ensure_face_table(size=size, grid=grid,
                                                             map_fn=pool.map, log=log))
        for _ in pool.imap_unordered(_render_session, [(d, table_dir) for d in directories]):
            if progress is not None:
                progress()
        pool.close()  # let the workers exit on their own (terminate() leaks their semaphores)
        pool.join()
    return len(directories)
