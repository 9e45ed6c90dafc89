"""A render table of the face crops: MuJoCo renders over a grid of each person's pose, looked up
and interpolated.

A person's crop depends on four numbers only: head yaw, pitch, roll and jaw opening (their
camera is fixed and it sees only their own body; :meth:`FaceTable.build` checks that). The
table holds a direct render (:class:`~haru_sim.robot.faces.FaceRenderer`) at every node of a
grid over those four (:class:`FaceGrid`); a crop is the multilinear interpolation of the 16
renders around its pose. That costs about 0.1 ms a crop instead of 1.5-2.5 ms of software
OpenGL, so the corpus's face streams render far faster than real time, and a pose outside the
grid is drawn directly. Deterministic: the same poses give the same bytes.

What it costs in pixels: the interpolated crop is the direct render's edges softened over a
sub-pixel distance (the grid steps move the nose tip and the chin about one pixel at 64 px).
Measured at 64 px against direct renders of the same poses: a mean absolute difference of 1.3
grey levels (of 255) on a synthetic corpus's cue tracks, 1.2 % of the pixels off by more than
32, all on edges (``benchmarks/bench_synthesis.py`` prints it for random poses: about 1.7).
The shipped audio+face MM-VAP, trained on direct renders, scores a 10-minute corpus rendered
either way alike: the same zero-shot event F1 in five of six columns, BC-pred 0.830 against
0.816 direct; its floor probabilities differ by 0.005 on average.

The default grid covers the synthetic corpus's cue tracks (:mod:`haru_sim.dialogue.synth.cues`):
yaw within 0.65 rad of facing the partner, pitch within 0.16 rad (nods included), roll within
0.05 rad, any jaw opening. Building it takes 4,374 renders per person (about 10 s per person on
one core); :func:`haru_sim.robot.faces.ensure_face_table` builds it once into the user cache
(:func:`haru_sim.paths.cache_root`), under a lock and with an atomic rename, keyed by everything
the pixels depend on (the compiled model, the crop size and colour mode, the grid, the MuJoCo
version and the OpenGL renderer), so a changed scene or driver never reads an old table.
"""

from __future__ import annotations

import hashlib
import itertools
import json
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass
from pathlib import Path

import mujoco
import numpy as np

from haru_sim.robot.scene import PEOPLE

FORMAT_VERSION = 1
_CHUNK = 256  # frames interpolated at once (bounds the float32 working memory to a few MB)


def _nodes(lo: float, hi: float, n: int) -> tuple[float, ...]:
    return tuple(round(float(v), 6) for v in np.linspace(lo, hi, n))


@dataclass(frozen=True)
class FaceGrid:
    """Grid nodes per axis, increasing, in :class:`~haru_sim.robot.people.Person`'s convention
    (radians relative to rest, positive pitch up; jaw 0..1). ``yaw`` is relative to the yaw that
    faces the partner (``Person.partner_yaw``), so one grid serves both people."""

    yaw: tuple[float, ...] = _nodes(-0.65, 0.65, 27)
    pitch: tuple[float, ...] = _nodes(-0.16, 0.16, 9)
    roll: tuple[float, ...] = _nodes(-0.05, 0.05, 3)
    jaw: tuple[float, ...] = _nodes(0.0, 1.0, 6)

    def __post_init__(self) -> None:
        for name, nodes in asdict(self).items():
            if len(nodes) < 2 or np.any(np.diff(nodes) <= 0):
                raise ValueError(f"FaceGrid.{name} needs at least 2 increasing nodes, got {nodes}")

    @property
    def shape(self) -> tuple[int, int, int, int]:
        return len(self.yaw), len(self.pitch), len(self.roll), len(self.jaw)

    def axes(self, partner_yaw: float) -> list[np.ndarray]:
        """The four node arrays with yaw made absolute (relative to rest)."""
        return [np.asarray(self.yaw) + partner_yaw, np.asarray(self.pitch),
                np.asarray(self.roll), np.asarray(self.jaw)]


#: The grid :func:`haru_sim.robot.faces.ensure_face_table` and the corpus face streams use when none is given.
DEFAULT_GRID = FaceGrid()


class FaceTable:
    """Renders of both people's crops over a :class:`FaceGrid`; :meth:`lookup` interpolates.

    Args:
        grid: the grid.
        partner_yaw: ``{"A": yaw, "B": yaw}``, each person's yaw that faces the partner.
        frames: ``{"A": array, "B": array}`` of shape ``grid.shape + crop shape``, uint8.
    """

    def __init__(self, grid: FaceGrid, partner_yaw: dict[str, float],
                 frames: dict[str, np.ndarray]):
        self.grid = grid
        self.partner_yaw = {p: float(partner_yaw[p]) for p in PEOPLE}
        self.frames = frames
        for p in PEOPLE:
            if frames[p].shape[:4] != grid.shape:
                raise ValueError(f"the table of {p} has shape {frames[p].shape}, the grid "
                                 f"{grid.shape}")
        self.crop_shape = frames["A"].shape[4:]
        self._flat = {p: f.reshape(-1, int(np.prod(self.crop_shape))) for p, f in frames.items()}
        self._axes = {p: grid.axes(self.partner_yaw[p]) for p in PEOPLE}

    # -- building ----------------------------------------------------------------------------
    @classmethod
    def build(cls, renderer, grid: FaceGrid | None = None, people: Iterable[str] = PEOPLE,
              progress: Callable[[int], None] | None = None) -> FaceTable:
        """Render the table with ``renderer`` (a :class:`~haru_sim.robot.faces.FaceRenderer`)
        in this process. ``people`` other than both leaves the others' tables empty (zeros):
        for building in parts, see :func:`haru_sim.robot.faces.ensure_face_table`."""
        grid = grid or DEFAULT_GRID
        frames = {}
        for person in PEOPLE:
            shape = grid.shape + renderer.crop_shape
            frames[person] = np.zeros(shape, dtype=np.uint8)
            if person in people:
                _check_tabulable(renderer, person)
                _render_nodes(renderer, person, grid, frames[person], progress)
        return cls(grid, {p: renderer.scene.people[p].partner_yaw for p in PEOPLE}, frames)

    # -- lookup ------------------------------------------------------------------------------
    def lookup(self, person: str, head_pose: np.ndarray, jaw: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
        """Interpolated crops for poses ``head_pose`` ``(n, 3)`` (yaw, pitch, roll relative to
        rest) and ``jaw`` ``(n,)``. Returns ``(frames, inside)``: ``frames`` ``(n, *crop)``
        uint8, and ``inside`` ``(n,)`` bool, False where the pose leaves the grid (those
        frames are zeros: draw them directly)."""
        q = np.column_stack([np.asarray(head_pose, float).reshape(-1, 3),
                             np.clip(np.asarray(jaw, float).reshape(-1), 0.0, 1.0)])
        n = len(q)
        axes = self._axes[person]
        inside = np.ones(n, dtype=bool)
        cells, weights = [], []
        for k, nodes in enumerate(axes):
            v = q[:, k]
            inside &= (v >= nodes[0] - 1e-9) & (v <= nodes[-1] + 1e-9)
            i = np.clip(np.searchsorted(nodes, v, side="right") - 1, 0, len(nodes) - 2)
            w = np.clip((v - nodes[i]) / (nodes[i + 1] - nodes[i]), 0.0, 1.0)
            cells.append(i)
            weights.append(w.astype(np.float32))
        strides = np.cumprod((1,) + self.grid.shape[::-1])[::-1][1:]  # C order over the 4 axes
        flat = self._flat[person]
        out = np.zeros((n, flat.shape[1]), dtype=np.uint8)
        rows = np.flatnonzero(inside)
        for start in range(0, len(rows), _CHUNK):
            r = rows[start:start + _CHUNK]
            acc = np.zeros((len(r), flat.shape[1]), dtype=np.float32)
            for corner in itertools.product((0, 1), repeat=4):
                index = np.zeros(len(r), dtype=np.int64)
                w = np.ones(len(r), dtype=np.float32)
                for k, c in enumerate(corner):
                    index += (cells[k][r] + c) * strides[k]
                    w *= weights[k][r] if c else 1.0 - weights[k][r]
                acc += w[:, None] * flat[index]
            out[r] = np.rint(acc).astype(np.uint8)
        return out.reshape((n,) + self.crop_shape), inside

    # -- files -------------------------------------------------------------------------------
    def save(self, folder: Path) -> None:
        """``A.npy``, ``B.npy`` and, last, ``table.json`` into ``folder``."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        for p in PEOPLE:
            np.save(folder / f"{p}.npy", self.frames[p])
        write_meta(folder, self.grid, self.partner_yaw)

    @classmethod
    def load(cls, folder: Path) -> FaceTable:
        """A saved table; the renders are memory-mapped (read-only, shared between processes)."""
        folder = Path(folder)
        meta = json.loads((folder / "table.json").read_text())
        if meta.get("format") != FORMAT_VERSION:
            raise ValueError(f"{folder}: face table format {meta.get('format')}, this version "
                             f"reads {FORMAT_VERSION}")
        grid = FaceGrid(**{k: tuple(v) for k, v in meta["grid"].items()})
        frames = {p: np.load(folder / f"{p}.npy", mmap_mode="r") for p in PEOPLE}
        return cls(grid, meta["partner_yaw"], frames)


def write_meta(folder: Path, grid: FaceGrid, partner_yaw: dict[str, float]) -> None:
    (Path(folder) / "table.json").write_text(json.dumps(
        {"format": FORMAT_VERSION, "grid": asdict(grid),
         "partner_yaw": {p: float(partner_yaw[p]) for p in PEOPLE}}, indent=1) + "\n")


def _check_tabulable(renderer, person: str) -> None:
    """A table is valid only if the crop depends on nothing but the person's own pose: every
    geom drawn for it belongs to that person (the other person and the robot move)."""
    scene = renderer.scene
    own = {scene.model.body(f"{scene.people[person].prefix}{part}").id
           for part in ("torso", "head", "jaw")}
    foreign = [name for name in renderer.drawn_geoms(person)
               if scene.model.geom_bodyid[scene.model.geom(name).id] not in own]
    if foreign:
        raise ValueError(f"{person}'s face camera sees {foreign}, which do not move with "
                         f"{person}'s pose: a render table cannot stand in for its crops")


def _render_nodes(renderer, person: str, grid: FaceGrid, out: np.ndarray,
                  progress: Callable[[int], None] | None) -> None:
    axes = grid.axes(renderer.scene.people[person].partner_yaw)
    p = renderer.scene.people[person]
    saved = (p.yaw, p.pitch, p.roll, p.jaw)
    try:
        for a, b, c in itertools.product(*(range(len(x)) for x in axes[:3])):
            for d, jaw in enumerate(axes[3]):
                out[a, b, c, d] = renderer.render(person, yaw=axes[0][a], pitch=axes[1][b],
                                                  roll=axes[2][c], jaw=jaw)
            if progress is not None:
                progress(len(axes[3]))
    finally:
        p.set_pose(yaw=saved[0], pitch=saved[1], roll=saved[2], jaw=saved[3])


# ------------------------------------------------------------------ the cached default table

def table_key(renderer, grid: FaceGrid) -> str:
    """A digest of everything the table's pixels depend on (see the module docstring)."""
    renderer.gl_context()  # made current, so the driver's name can be read
    model, data = renderer.render_model, renderer.scene.data
    blob = np.empty(mujoco.mj_sizeModel(model), dtype=np.uint8)
    mujoco.mj_saveModel(model, None, blob)
    h = hashlib.sha256()
    h.update(blob.tobytes())
    for p in PEOPLE:  # the still parts' poses are data, not model
        torso = model.body_mocapid[model.body(f"{renderer.scene.people[p].prefix}torso").id]
        h.update(data.mocap_pos[torso].tobytes())
        h.update(data.mocap_quat[torso].tobytes())
    h.update(json.dumps({"format": FORMAT_VERSION, "grid": asdict(grid),
                         "crop": list(renderer.crop_shape), "mujoco": mujoco.__version__,
                         "gl": _gl_driver()}).encode())
    return h.hexdigest()[:20]


def _gl_driver() -> list[str]:
    """Vendor, renderer and version strings of the current OpenGL context (the pixels of
    software and hardware OpenGL differ a little)."""
    from OpenGL import GL

    return [(GL.glGetString(x) or b"").decode(errors="replace")
            for x in (GL.GL_VENDOR, GL.GL_RENDERER, GL.GL_VERSION)]


def table_dir(key: str) -> Path:
    from haru_sim.paths import cache_root

    return cache_root() / "faces" / f"table-{key}"
