"""Offscreen rendering: shapes, content, what the eye camera sees, and worker processes."""

from __future__ import annotations

import multiprocessing as mp

import numpy as np
import pytest

from haru_sim.errors import ConfigError
from haru_sim.robot.faces import FaceRenderer
from haru_sim.robot.gaze import is_looking_at
from haru_sim.robot.render import SceneRenderer, geom_mask
from haru_sim.robot.robot import HaruRobot
from haru_sim.robot.scene import CAMERAS, HaruScene

pytestmark = pytest.mark.render


@pytest.fixture(scope="module")
def looking_at_a():
    robot = HaruRobot()
    robot.look_at("A")
    robot.advance(1.5)
    renderer = SceneRenderer(robot.scene)
    yield robot, renderer
    renderer.close()


@pytest.mark.parametrize("camera", CAMERAS)
@pytest.mark.parametrize("size", [(320, 240), (96, 64)])
def test_rendering_gives_non_blank_images_of_the_requested_shape(looking_at_a, camera, size):
    _, renderer = looking_at_a
    width, height = size
    image = renderer.render(camera, width=width, height=height)
    assert image.shape == (height, width, 3) and image.dtype == np.uint8
    assert image.std() > 10  # not one flat colour
    assert image.max() > 50


def test_is_looking_at_agrees_with_the_eye_camera_image(looking_at_a):
    robot, renderer = looking_at_a
    assert is_looking_at(robot.scene, "A") and not is_looking_at(robot.scene, "B")
    width, height = 320, 240
    seg = renderer.render("eye", width=width, height=height, segmentation=True)
    face_a = geom_mask(seg, robot.scene, "person_a/skull")
    face_b = geom_mask(seg, robot.scene, "person_b/skull")
    assert face_a.sum() > 100
    ys, xs = np.nonzero(face_a)
    # The looked-at face is near the image centre...
    assert abs(xs.mean() - width / 2) < 0.1 * width
    assert abs(ys.mean() - height / 2) < 0.15 * height
    # ...and the other face is not (it is outside the view altogether).
    if face_b.any():
        ys_b, xs_b = np.nonzero(face_b)
        assert abs(xs_b.mean() - width / 2) > 0.35 * width


def test_depth_rendering(looking_at_a):
    robot, renderer = looking_at_a
    depth = renderer.render("eye", width=160, height=120, depth=True)
    assert depth.shape == (120, 160) and depth.dtype == np.float32
    # The face straight ahead is about 0.9 m away.
    assert 0.6 < float(depth[60, 80]) < 1.1


def test_moving_a_jaw_changes_the_pixels_of_that_face_only():
    faces = FaceRenderer(size=64)
    closed_a = faces.render("A", jaw=0.0).astype(int)
    open_a = faces.render("A", jaw=1.0).astype(int)
    # Person B's camera sees B, whose jaw did not move.
    b_before = faces.render("B", jaw=0.0).astype(int)
    faces.scene.people["A"].set_pose(jaw=1.0)
    b_after = faces.render("B", jaw=0.0).astype(int)
    changed = np.abs(open_a - closed_a) > 20
    assert changed.sum() > 30
    # The change is in the lower half of the crop, where the mouth is.
    rows = np.nonzero(changed)[0]
    assert rows.mean() > 32
    assert np.abs(b_after - b_before).max() == 0
    faces.close()


def test_face_renderer_track_and_rgb():
    faces = FaceRenderer(size=48, grayscale=False)
    track = faces.render_track("B", np.zeros((3, 3)), np.array([0.0, 0.5, 1.0]))
    assert track.shape == (3, 48, 48, 3)
    assert not np.array_equal(track[0], track[2])
    with pytest.raises(ValueError, match="frames"):
        faces.render_track("B", np.zeros((2, 3)), np.zeros(3))
    faces.close()


def test_bad_render_requests_get_clear_errors(looking_at_a):
    _, renderer = looking_at_a
    with pytest.raises(ConfigError, match="unknown camera 'ceiling'"):
        renderer.render("ceiling")
    with pytest.raises(ConfigError, match="outside"):
        renderer.render("scene", width=4000, height=100)


def _render_in_worker(camera: str) -> tuple[tuple[int, ...], float]:
    scene = HaruScene()
    with SceneRenderer(scene) as renderer:
        image = renderer.render(camera, width=64, height=48)
    return image.shape, float(image.std())


def test_rendering_works_in_spawned_worker_processes():
    ctx = mp.get_context("spawn")
    with ctx.Pool(2) as pool:
        results = pool.map(_render_in_worker, ["scene", "eye"])
    for shape, std in results:
        assert shape == (48, 64, 3) and std > 5


def test_renderer_refuses_to_be_pickled(looking_at_a):
    import pickle

    _, renderer = looking_at_a
    with pytest.raises(TypeError, match="each process"):
        pickle.dumps(renderer)


def test_rendering_is_headless_even_when_mujoco_was_imported_first():
    import os
    import subprocess
    import sys

    code = (
        "import mujoco\n"
        "from haru_sim.robot.render import SceneRenderer\n"
        "from haru_sim.robot.scene import HaruScene\n"
        "print(SceneRenderer(HaruScene()).render('scene', width=32, height=24).shape)\n"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM", "DISPLAY")}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "(24, 32, 3)" in out.stdout


def test_face_streams_follow_the_dialogues_cue_tracks():
    from haru_sim.dialogue.model import CueTrack, Dialogue, DialogueMeta
    from haru_sim.robot.faces import render_face_streams

    n = 10  # 0.4 s at 25 fps
    mouth_a = np.zeros(n)
    mouth_a[5:] = 1.0
    dialogue = Dialogue(
        meta=DialogueMeta(id="faces"), duration=n / 25, va=([], []),
        cues=({"mouth_open": CueTrack("mouth_open", 25, mouth_a)},
              {"head_pose": CueTrack("head_pose", 25, np.tile([0.3, 0.0, 0.0], (n, 1)),
                                     ("yaw", "pitch", "roll"))}),
    )
    face_a, face_b = render_face_streams(dialogue, size=32)
    assert face_a.frames.shape == (n, 32, 32) and face_a.present.all()
    assert np.array_equal(face_a.frames[0], face_a.frames[4])       # mouth closed, still
    assert not np.array_equal(face_a.frames[4], face_a.frames[5])   # the mouth opens
    rest = FaceRenderer(size=32).render("B")
    assert not np.array_equal(face_b.frames[0], rest)               # B's head is turned
