"""Face crops: Haar on a real portrait (matplotlib's sample image), tracking with an injected detector."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from haru_sim.dialogue.faces import FaceTracker, crop_square, extract_faces
from haru_sim.errors import RecordingError

W, H = 320, 240


def write_video(path: Path, frames, fps: float) -> Path:
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (W, H))
    assert vw.isOpened()
    for f in frames:
        vw.write(f)
    vw.release()
    return path


def portrait() -> np.ndarray | None:
    import matplotlib

    p = Path(matplotlib.get_data_path()) / "sample_data" / "grace_hopper.jpg"
    img = cv2.imread(str(p)) if p.is_file() else None
    return None if img is None else cv2.resize(img, (150, 176))


def test_haar_finds_and_tracks_a_real_face(tmp_path):
    face = portrait()
    if face is None:
        pytest.skip("matplotlib's sample portrait (grace_hopper.jpg) is not installed")
    frames = []
    for i in range(60):  # 2 s at 30 fps; the face drifts right; frames 30-44 show no one
        f = np.full((H, W, 3), 90, np.uint8)
        if not 30 <= i < 45:
            x = 20 + i
            f[30:30 + 176, x:x + 150] = face
        frames.append(f)
    video = write_video(tmp_path / "expert.video.mp4", frames, 30)
    fs = extract_faces(video, duration=2.0)
    assert fs.fps == 25 and fs.frames.shape == (50, 64, 64, 3) and fs.frames.dtype == np.uint8
    vidx = np.floor(np.arange(50) * 30 / 25).astype(int)
    empty = (vidx >= 30) & (vidx < 45)
    assert not fs.present[empty].any()
    assert fs.present[~empty].mean() > 0.9
    assert (fs.frames[~fs.present] == 0).all()
    # The crop is a face, not background: it has the portrait's contrast.
    assert fs.frames[fs.present].std() > 20


def test_haar_on_a_video_with_no_face_marks_every_frame_missing(tmp_path):
    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 255, (H, W, 3), dtype=np.uint8) // 8 + 100 for _ in range(10)]
    fs = extract_faces(write_video(tmp_path / "v.mp4", frames, 25))
    assert len(fs.present) == 10 and not fs.present.any()


def coded_video(tmp_path, n, fps):
    """Frame i is uniformly grey at level 10 * i, so a detector can tell which frame it sees."""
    return write_video(tmp_path / "coded.mp4", [np.full((H, W, 3), 10 * i, np.uint8) for i in range(n)], fps)


def scripted(script):
    def detector(gray):
        return script.get(int(round(float(gray.mean()) / 10)), [])
    return detector


def test_tracking_resampling_and_missing_frames(tmp_path):
    box = (100.0, 80.0, 40.0, 40.0)
    script = {i: [box] for i in range(20)}
    script[3] = [box, (250.0, 150.0, 60.0, 60.0)]  # a bigger face elsewhere: the track stays
    for i in (8, 9):
        script[i] = []                                # no face: missing
    script[12] = [(260.0, 180.0, 40.0, 40.0)]        # a jump of many face sizes: missing
    video = coded_video(tmp_path, 20, 10)
    seen = []

    def spy(gray):
        seen.append(int(round(float(gray.mean()) / 10)))
        return scripted(script)(gray)

    fs = extract_faces(video, duration=2.0, detector=spy, size=32)
    assert fs.frames.shape == (50, 32, 32, 3)
    vidx = np.floor(np.arange(50) * 10 / 25).astype(int)
    assert seen == sorted(set(vidx))  # 10 fps shown at 25 fps: each frame detected once, in order
    expect = ~np.isin(vidx, [8, 9, 12])
    np.testing.assert_array_equal(fs.present, expect)
    # The crop follows the tracked box: uniform grey of that frame's level.
    k = 10  # video frame 4
    assert abs(int(fs.frames[k].mean()) - 10 * vidx[k]) <= 3


def test_tracker_smooths_and_reacquires():
    tr = FaceTracker(smooth=0.5, max_jump=1.0, reacquire=2)
    np.testing.assert_allclose(tr.update([(0, 0, 10, 10)]), [5, 5, 10])
    np.testing.assert_allclose(tr.update([(4, 0, 10, 10), (200, 200, 50, 50)]), [7, 5, 10])
    assert tr.update([(300, 300, 10, 10)]) is None      # too far
    assert tr.update([]) is None and tr.update([]) is None
    np.testing.assert_allclose(tr.update([(300, 300, 10, 10)]), [305, 305, 10])  # reacquired


def test_crop_square_pads_outside_the_picture():
    img = np.full((20, 20, 3), 200, np.uint8)
    c = crop_square(img, 0, 0, 20, 8)
    assert c.shape == (8, 8, 3)
    assert c[0, 0].max() == 0 and c[-1, -1].min() == 200


def test_video_length_must_match_the_recording(tmp_path):
    video = coded_video(tmp_path, 20, 10)  # 2 s
    det = scripted({})
    with pytest.raises(RecordingError, match=r"coded.mp4.*lengths disagree.*2.00 s.*5.00 s"):
        extract_faces(video, duration=5.0, detector=det)
    with pytest.raises(RecordingError, match="lengths disagree"):
        extract_faces(video, duration=0.5, detector=det)
    fs = extract_faces(video, duration=2.6, detector=det)  # a little short: missing tail
    assert len(fs.present) == 65 and not fs.present[-10:].any()


def test_crops_can_go_to_a_memory_map(tmp_path):
    video = coded_video(tmp_path, 20, 10)
    det = scripted({i: [(100.0, 80.0, 40.0, 40.0)] for i in range(0, 20, 2)})
    mem = extract_faces(video, duration=2.3, detector=det, size=16)
    mm = extract_faces(video, duration=2.3, detector=det, size=16, memmap=tmp_path / "f.npy")
    assert isinstance(mm.frames, np.memmap)
    np.testing.assert_array_equal(mm.present, mem.present)
    np.testing.assert_array_equal(np.asarray(mm.frames), mem.frames)
    np.testing.assert_array_equal(np.load(tmp_path / "f.npy"), mem.frames)
