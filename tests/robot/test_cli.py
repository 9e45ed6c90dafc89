"""The robot's command line: what a newcomer runs first."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from haru_sim.cli import main

pytestmark = pytest.mark.render


def test_robot_look_writes_a_png(tmp_path, capsys):
    out = tmp_path / "frame.png"
    assert main(["robot", "look", "--camera", "eye", "--target", "B", "--width", "160",
                 "--height", "120", "--out", str(out)]) == 0
    image = cv2.imread(str(out))
    assert image.shape == (120, 160, 3) and image.std() > 10


def test_robot_sweep_writes_video_and_prints_shift_times(tmp_path, capsys):
    out, shifts = tmp_path / "sweep.mp4", tmp_path / "shifts.json"
    assert main(["robot", "sweep", "--sequence", "A,B", "--dwell", "1.2", "--out", str(out),
                 "--width", "160", "--height", "96", "--fps", "25", "--json", str(shifts)]) == 0
    printed = capsys.readouterr().out
    assert "A -> B" in printed and "gaze arrives" in printed
    data = json.loads(shifts.read_text())
    assert [d["target"] for d in data] == ["A", "B"] and data[1]["arrival_s"] < 0.6
    cap = cv2.VideoCapture(str(out))
    frames = []
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        frames.append(frame)
    assert len(frames) == 60  # 2 targets x 1.2 s x 25 fps
    assert frames[0].shape == (96, 160, 3) and np.mean(frames[-1]) > 20


def test_bad_options_exit_with_a_one_line_error(tmp_path, capsys):
    assert main(["robot", "look", "--camera", "ceiling", "--out", str(tmp_path / "x.png")]) == 2
    assert "unknown camera 'ceiling'" in capsys.readouterr().err
    assert main(["robot", "sweep", "--sequence", "A,C"]) == 2
    assert "unknown gaze target 'C'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["robot", "dance"])
