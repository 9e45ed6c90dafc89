"""FaceRenderer draws only what a face camera sees, and gives the same pixels as the whole scene."""

from __future__ import annotations

import numpy as np
import pytest

from haru_sim.robot.faces import (
    FaceRenderer,
    render_face_reference,
    render_face_streams,
    render_session_faces,
)
from haru_sim.robot.render import SceneRenderer
from haru_sim.robot.scene import HaruScene

pytestmark = pytest.mark.render


def _poses(scene, person, n, rng):
    """Poses over (and past) the synthetic corpus's range: yaw partner +- 0.7 rad, pitch
    +- 0.25, roll +- 0.12, jaw 0..1, the four extreme corners first."""
    yaw0 = scene.people[person].partner_yaw
    pose = np.stack([yaw0 + rng.uniform(-0.7, 0.7, n), rng.uniform(-0.25, 0.25, n),
                     rng.uniform(-0.12, 0.12, n)], 1)
    pose[:4, 0] = yaw0 + np.array([-0.7, 0.7, -0.7, 0.7])
    pose[:4, 1] = [-0.25, 0.25, 0.25, -0.25]
    return pose, rng.uniform(0, 1, n)


@pytest.mark.parametrize("grayscale", [True, False])
def test_crops_equal_the_whole_scene_render(grayscale):
    rng = np.random.default_rng(0)
    fast = FaceRenderer(size=48, grayscale=grayscale)
    reference = SceneRenderer(HaruScene())
    tracks = {p: _poses(fast.scene, p, 40, rng) for p in "AB"}
    got = fast.render_pair(tracks)
    for p, (pose, jaw) in tracks.items():
        want = np.stack([render_face_reference(reference, p, size=48, grayscale=grayscale,
                                               yaw=y, pitch=q, roll=r, jaw=j)
                         for (y, q, r), j in zip(pose, jaw, strict=True)])
        assert got[p].shape == want.shape
        np.testing.assert_array_equal(got[p], want)
    one = fast.render("B", yaw=-0.2, jaw=0.7)
    np.testing.assert_array_equal(one, render_face_reference(reference, "B", size=48,
                                                             grayscale=grayscale, yaw=-0.2, jaw=0.7))
    fast.close()
    reference.close()


def test_only_the_persons_view_is_drawn():
    faces = FaceRenderer(size=32)
    for person, other in (("A", "b"), ("B", "a")):
        drawn = faces.drawn_geoms(person)
        assert f"person_{person.lower()}/skull" in drawn and f"person_{person.lower()}/teeth" in drawn
        assert not any(n.startswith(f"person_{other}/") for n in drawn)
        assert "back_wall" not in drawn and "table_leg1" not in drawn
        # Hidden behind the still chest whatever the head does: the floor, the belly, the arms.
        assert "floor" not in drawn and f"person_{person.lower()}/belly" not in drawn
        assert f"person_{person.lower()}/neck" in drawn  # seen under the chin when it lifts
        assert len(drawn) < faces.scene.model.ngeom / 2
    with pytest.raises(ValueError, match="different lengths"):
        faces.render_pair({"A": (np.zeros((2, 3)), np.zeros(2)), "B": (np.zeros((3, 3)), np.zeros(3))})
    with pytest.raises(ValueError, match="person must be one of"):
        faces.render("C")
    faces.close()


@pytest.mark.parametrize("exact", [True, False])
def test_corpus_faces_in_two_processes_match_one(tmp_path, monkeypatch, exact):
    from haru_sim.dialogue.corpus import read_session, write_session
    from haru_sim.dialogue.model import CueTrack, Dialogue, DialogueMeta
    from haru_sim.robot.face_table import FaceGrid, FaceTable

    # The render table of a small grid (quick to build), in a cache of this test's own.
    monkeypatch.setenv("HARU_SIM_CACHE", str(tmp_path / "cache"))
    grid = FaceGrid(yaw=(-0.2, 0.0, 0.2), pitch=(-0.1, 0.0), roll=(-0.05, 0.05), jaw=(0.0, 1.0))

    dirs = []
    for k in range(2):
        n = 12
        mouth = np.linspace(0, 1, n) * (k + 1) / 2
        pose = np.tile([0.1 * k, 0.05, 0.0], (n, 1))
        d = Dialogue(meta=DialogueMeta(id=f"s{k}"), duration=n / 25, va=([], []),
                     cues=({"mouth_open": CueTrack("mouth_open", 25, mouth)},
                           {"head_pose": CueTrack("head_pose", 25, pose, ("yaw", "pitch", "roll"))}))
        dirs.append(write_session(d, tmp_path / f"s{k}"))
    done = []
    assert render_session_faces(dirs, size=24, workers=2, progress=lambda: done.append(1),
                                exact=exact, grid=grid) == 2
    assert len(done) == 2
    tables = [p for p in (tmp_path / "cache" / "faces").glob("table-*") if p.is_dir()]
    assert len(tables) == (0 if exact else 1)
    table = None if exact else FaceTable.load(tables[0])
    for directory in dirs:
        dialogue = read_session(directory)
        expected = render_face_streams(dialogue, size=24, table=table)
        for got, want in zip(dialogue.faces, expected, strict=True):
            np.testing.assert_array_equal(got.frames, want.frames)
            assert got.frames.shape == (12, 24, 24) and got.present.all()
