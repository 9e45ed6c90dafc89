"""The face render table: exact at its nodes, a multilinear blend between them close to the direct
render, direct drawing off the grid, built once into the cache (under a lock), deterministic."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
from filelock import FileLock

from haru_sim.errors import ConfigError
from haru_sim.robot import face_table
from haru_sim.robot.face_table import FaceGrid, FaceTable, table_dir, table_key
from haru_sim.robot.faces import (
    FaceRenderer,
    ensure_face_table,
    render_face_streams,
    render_session_faces,
)

pytestmark = pytest.mark.render

# Small enough to build in a second or two, with the default grid's steps (0.05 rad of yaw,
# 0.04 of pitch, 0.05 of roll, 0.2 of jaw), so the blend is as far from the direct render as
# the default table's.
SMALL = FaceGrid(yaw=(-0.05, 0.0, 0.05), pitch=(-0.04, 0.0), roll=(0.0, 0.05), jaw=(0.0, 0.2, 0.4))


@pytest.fixture(scope="module")
def renderer():
    r = FaceRenderer(size=32)
    yield r
    r.close()


@pytest.fixture(scope="module")
def table(renderer):
    return FaceTable.build(renderer, SMALL)


def _absolute(renderer, person, yaw, pitch, roll, jaw):
    return np.array([[renderer.scene.people[person].partner_yaw + yaw, pitch, roll]]), np.array([jaw])


def test_nodes_are_the_direct_renders(renderer, table):
    for person in "AB":
        for yaw, pitch, roll, jaw in [(-0.05, -0.04, 0.0, 0.0), (0.05, 0.0, 0.05, 0.4),
                                      (0.0, 0.0, 0.0, 0.2)]:
            pose, j = _absolute(renderer, person, yaw, pitch, roll, jaw)
            got, inside = table.lookup(person, pose, j)
            assert inside.all()
            want = renderer.render(person, yaw=pose[0, 0], pitch=pitch, roll=roll, jaw=jaw)
            np.testing.assert_array_equal(got[0], want)


def test_between_nodes_is_the_blend_and_close_to_the_direct_render(renderer, table):
    rng = np.random.default_rng(0)
    for person in "AB":
        y0 = renderer.scene.people[person].partner_yaw
        # Halfway along yaw only: the mean of the two neighbouring renders.
        pose, j = _absolute(renderer, person, 0.025, 0.0, 0.0, 0.2)
        got, _ = table.lookup(person, pose, j)
        a = renderer.render(person, yaw=y0, jaw=0.2).astype(np.float32)
        b = renderer.render(person, yaw=y0 + 0.05, jaw=0.2).astype(np.float32)
        np.testing.assert_array_equal(got[0], np.rint(0.5 * a + 0.5 * b).astype(np.uint8))
        # Anywhere inside: within a few grey levels of the direct render on average.
        n = 12
        poses = np.stack([y0 + rng.uniform(-0.05, 0.05, n), rng.uniform(-0.04, 0.0, n),
                          rng.uniform(0.0, 0.05, n)], 1)
        jaws = rng.uniform(0.0, 0.4, n)
        got, inside = table.lookup(person, poses, jaws)
        assert inside.all()
        direct = np.stack([renderer.render(person, yaw=p[0], pitch=p[1], roll=p[2], jaw=q)
                           for p, q in zip(poses, jaws, strict=True)])
        error = np.abs(got.astype(int) - direct)
        assert error.mean() < 3.0
        assert (error > 32).mean() < 0.03  # only edge pixels, softened


def test_render_pair_draws_the_poses_off_the_grid(renderer, table):
    y0 = renderer.scene.people["A"].partner_yaw
    pose = np.array([[y0, 0.0, 0.0], [y0 + 0.3, 0.0, 0.0], [y0, -0.2, 0.0]])
    jaw = np.array([0.1, 0.1, 0.9])
    with_table = renderer.render_pair({"A": (pose, jaw)}, table=table)["A"]
    direct = renderer.render_pair({"A": (pose, jaw)})["A"]
    np.testing.assert_array_equal(with_table[1:], direct[1:])  # off the grid: drawn
    lookup, inside = table.lookup("A", pose, jaw)
    assert inside.tolist() == [True, False, False]
    np.testing.assert_array_equal(with_table[0], lookup[0])
    again = renderer.render_pair({"A": (pose, jaw)}, table=table)["A"]
    np.testing.assert_array_equal(again, with_table)
    with pytest.raises(ValueError, match="crops of shape"):
        FaceRenderer(size=16).render_pair({"A": (pose, jaw)}, table=table)


def test_bad_grids_and_foreign_geoms_are_refused(renderer, monkeypatch):
    with pytest.raises(ValueError, match="FaceGrid.jaw needs at least 2 increasing nodes"):
        FaceGrid(jaw=(0.0, 0.5, 0.5))
    with pytest.raises(ValueError, match="FaceGrid.yaw"):
        FaceGrid(yaw=(0.0,))
    robot_geom = renderer.render_model.geom(0).name
    own = renderer.drawn_geoms("A")
    monkeypatch.setattr(renderer, "drawn_geoms", lambda person: own + [robot_geom])
    with pytest.raises(ValueError, match="a render table cannot stand in"):
        FaceTable.build(renderer, SMALL)


def test_cached_table_is_built_once_and_keyed_by_what_the_pixels_depend_on(tmp_path, monkeypatch,
                                                                            renderer, table):
    monkeypatch.setenv("HARU_SIM_CACHE", str(tmp_path))
    said = []
    folder = ensure_face_table(size=32, grid=SMALL, log=said.append)
    assert len(said) == 1 and folder.parent == tmp_path / "faces"
    assert not list(folder.parent.glob("*.tmp-*"))
    assert ensure_face_table(size=32, grid=SMALL, log=said.append) == folder and len(said) == 1
    FileLock(str(folder) + ".lock").acquire(timeout=0).lock.release()  # released after building
    loaded = FaceTable.load(folder)
    for p in "AB":  # the same renders as built in this process
        np.testing.assert_array_equal(loaded.frames[p], table.frames[p])
    assert table_dir(table_key(renderer, SMALL)) == folder
    # Another size, colour mode or grid is another table.
    with FaceRenderer(size=32, grayscale=False) as rgb:
        keys = {table_key(renderer, SMALL), table_key(rgb, SMALL),
                table_key(renderer, FaceGrid(jaw=(0.0, 1.0)))}
    assert len(keys) == 3
    # A cache that cannot be written is a clear error.
    (tmp_path / "a_file").write_text("")
    monkeypatch.setenv("HARU_SIM_CACHE", str(tmp_path / "a_file"))
    with pytest.raises(ConfigError, match="cannot write the face render table there"):
        ensure_face_table(size=32, grid=SMALL)


def test_corpus_face_streams_come_from_the_table(tmp_path, monkeypatch, renderer):
    from haru_sim.dialogue.corpus import read_session, write_session
    from haru_sim.dialogue.model import CueTrack, Dialogue, DialogueMeta

    monkeypatch.setenv("HARU_SIM_CACHE", str(tmp_path / "cache"))
    n = 10
    # Cue convention: yaw from the partner, pitch down; all inside SMALL but the last frame.
    pose = np.tile([0.02, 0.01, 0.01], (n, 1))
    pose[-1, 0] = 0.4
    mouth = np.linspace(0.0, 0.4, n)
    d = Dialogue(meta=DialogueMeta(id="s0"), duration=n / 25, va=([], []),
                 cues=({"mouth_open": CueTrack("mouth_open", 25, mouth),
                        "head_pose": CueTrack("head_pose", 25, pose, ("yaw", "pitch", "roll"))},
                       {}))
    directory = write_session(d, tmp_path / "s0")
    assert render_session_faces([directory], size=32, workers=1, grid=SMALL) == 1
    got = read_session(directory).faces
    table = FaceTable.load(next((tmp_path / "cache" / "faces").glob("table-*")))
    want = render_face_streams(d, renderer=renderer, table=table)
    exact = render_face_streams(d, renderer=renderer)
    for g, w, e in zip(got, want, exact, strict=True):
        np.testing.assert_array_equal(g.frames, w.frames)
        np.testing.assert_array_equal(g.frames[-1], e.frames[-1])  # off the grid: drawn
        assert np.abs(g.frames.astype(int) - e.frames).mean() < 3.0
    assert face_table.DEFAULT_GRID.shape == (27, 9, 3, 6)


def test_two_processes_at_once_build_the_table_once(tmp_path):
    script = ("from haru_sim.robot.faces import ensure_face_table\n"
              "from haru_sim.robot.face_table import FaceGrid\n"
              f"grid = FaceGrid(**{dict(yaw=SMALL.yaw, pitch=SMALL.pitch, roll=SMALL.roll, jaw=SMALL.jaw)!r})\n"
              "print(ensure_face_table(size=24, grid=grid, log=lambda m: print('BUILT')))\n")
    env = {**os.environ, "HARU_SIM_CACHE": str(tmp_path), "MUJOCO_GL": "egl"}
    procs = [subprocess.Popen([sys.executable, "-c", script], env=env, text=True,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE) for _ in range(2)]
    outs = [p.communicate(timeout=300) for p in procs]
    assert all(p.returncode == 0 for p in procs), [err[-2000:] for _, err in outs]
    assert sum(out.count("BUILT") for out, _ in outs) == 1
    folders = {out.split()[-1] for out, _ in outs}
    assert len(folders) == 1 and FaceTable.load(folders.pop()).crop_shape == (24, 24)
