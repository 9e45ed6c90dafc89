"""Physics, control and gaze geometry of the Haru-like robot (no rendering)."""

from __future__ import annotations

import math
import re

import mujoco
import numpy as np
import pytest

from haru_sim.errors import ConfigError
from haru_sim.paths import HARU_DIR
from haru_sim.robot.config import JOINTS, RobotConfig
from haru_sim.robot.gaze import face_angles, face_in_eye_view, is_looking_at, looked_at
from haru_sim.robot.lookat import LookAtConfig
from haru_sim.robot.robot import HaruRobot
from haru_sim.robot.scene import HaruScene
from haru_sim.robot.sweep import gaze_sweep

# Documented in assets/haru/README.md ("Look-at timing"): for the A <-> B shift the gaze arrives
# within 0.6 s and the robot has settled on the new person within 1.2 s.
ARRIVAL_LIMIT_S = 0.6
SETTLE_LIMIT_S = 1.2


def _random_control(scene: HaruScene, seed: int, seconds: float = 2.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    traj = []
    steps_per_ctrl = 10
    for _ in range(int(seconds / (scene.timestep * steps_per_ctrl))):
        scene.set_ctrl(rng.uniform(scene.lows, scene.highs))
        scene.step(steps_per_ctrl)
        traj.append(scene.qpos())
    return np.array(traj)


def test_scene_compiles_and_survives_random_control_without_warnings():
    scene = HaruScene()
    traj = _random_control(scene, seed=0)
    assert scene.warnings() == {}
    assert np.all(np.isfinite(traj))
    # Joints stay inside their ranges (small servo overshoot allowed).
    slack = 0.02 * (scene.highs - scene.lows)
    assert np.all(traj >= scene.lows - slack) and np.all(traj <= scene.highs + slack)


def test_same_seed_gives_the_same_trajectory():
    a = _random_control(HaruScene(), seed=7)
    b = _random_control(HaruScene(), seed=7)
    c = _random_control(HaruScene(), seed=8)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


def test_joint_ranges_equal_actuator_control_ranges():
    scene = HaruScene()
    m = scene.model
    assert m.nu == len(JOINTS)
    for name in JOINTS:
        np.testing.assert_allclose(
            m.jnt_range[m.joint(name).id], m.actuator_ctrlrange[m.actuator(name).id]
        )
        assert m.actuator_ctrllimited[m.actuator(name).id]
        assert m.jnt_limited[m.joint(name).id]


def test_overrides_keep_ranges_and_control_ranges_equal():
    scene = HaruScene(RobotConfig(joint_ranges={"base_yaw": (-0.5, 0.5)},
                                  max_speeds={"neck_tilt": 0.3}, speed_scale=0.5))
    m = scene.model
    np.testing.assert_allclose(m.jnt_range[m.joint("base_yaw").id], (-0.5, 0.5))
    np.testing.assert_allclose(m.actuator_ctrlrange[m.actuator("base_yaw").id], (-0.5, 0.5))
    assert scene.joints["neck_tilt"].max_speed == pytest.approx(0.15)
    default = HaruScene()
    assert scene.joints["base_yaw"].max_speed == pytest.approx(0.5 * default.joints["base_yaw"].max_speed)


def test_home_keyframe_looks_straight_ahead():
    scene = HaruScene()
    np.testing.assert_allclose(scene.qpos(), 0.0, atol=1e-9)
    assert mujoco.mj_name2id(scene.model, mujoco.mjtObj.mjOBJ_KEY, "home") >= 0


def test_readme_table_matches_the_mjcf():
    """The joint table in assets/haru/README.md is the documentation of the MJCF's values."""
    text = (HARU_DIR / "README.md").read_text()
    scene = HaruScene()
    rows = re.findall(r"^\| `(\w+)` \| (hinge|slide) \| ([-\d.]+) to ([-\d.]+) (deg|cm) \| ([\d.]+) (deg/s|cm/s) \|",
                      text, flags=re.M)
    assert {r[0] for r in rows} == set(JOINTS)
    for name, _kind, low, high, unit, speed, _ in rows:
        j = scene.joints[name]
        scale = math.degrees(1.0) if unit == "deg" else 100.0
        assert float(low) == pytest.approx(j.low * scale, abs=0.05), name
        assert float(high) == pytest.approx(j.high * scale, abs=0.05), name
        assert float(speed) == pytest.approx(j.max_speed * scale, rel=0.01), name


@pytest.mark.parametrize("first,second", [("A", "B"), ("B", "A")])
def test_lookat_settles_on_each_person_within_documented_time(first, second):
    robot = HaruRobot()
    shifts = gaze_sweep(robot, [first, second], dwell=1.6)
    shift = shifts[1]
    assert shift.arrival_s is not None and shift.arrival_s <= ARRIVAL_LIMIT_S
    assert shift.settle_s is not None and shift.settle_s <= SETTLE_LIMIT_S
    assert shift.final_error_deg < 1.0
    assert is_looking_at(robot.scene, second)
    assert not is_looking_at(robot.scene, first)
    assert looked_at(robot.scene) == second


def test_controller_respects_speed_limits():
    robot = HaruRobot()
    peak = np.zeros(len(JOINTS))

    def record(r):
        np.maximum(peak, np.abs(r.scene.qvel()), out=peak)

    gaze_sweep(robot, ["A", "B", "A", "group"], dwell=1.2, on_tick=record)
    assert np.all(peak <= 1.1 * robot.scene.max_speeds), peak / robot.scene.max_speeds
    # The base really is the limiting motor of an A <-> B shift.
    assert peak[JOINTS.index("base_yaw")] >= 0.9 * robot.scene.max_speeds[0]


def test_slow_motors_slow_the_gaze_shift():
    fast = gaze_sweep(HaruRobot(), ["A", "B"], dwell=2.5)[1]
    slow = gaze_sweep(HaruRobot(RobotConfig(speed_scale=0.5)), ["A", "B"], dwell=2.5)[1]
    assert slow.arrival_s > fast.arrival_s + 0.2


def test_small_shift_moves_the_pupils_not_the_base():
    robot = HaruRobot()
    robot.look_at("A")
    robot.advance(1.5)
    base_before = robot.scene.qpos()[0]
    point = robot.target_point("A") + np.array([0.0, 0.0, 0.04])  # ~2.5 deg higher
    robot.look_at(point)
    robot.advance(0.5)
    q = robot.scene.qpos()
    assert abs(q[0] - base_before) < math.radians(0.5)
    assert abs(q[JOINTS.index("pupil_vertical")]) > 1e-3


def test_gaze_follows_a_nodding_person():
    robot = HaruRobot()
    robot.look_at("A")
    robot.advance(1.5)
    person = robot.scene.people["A"]
    for k in range(45):
        person.set_pose(pitch=person.nod_pitch(k * 0.01))
        robot.advance(0.01)
        assert math.degrees(face_angles(robot.scene)["A"]) < 5.0


def test_face_in_eye_view_only_for_the_looked_at_person():
    robot = HaruRobot()
    robot.look_at("A")
    robot.advance(1.5)
    assert face_in_eye_view(robot.scene, "A")
    assert not face_in_eye_view(robot.scene, "B")
    robot.look_at("group")
    robot.advance(1.5)
    assert face_in_eye_view(robot.scene, "A") and face_in_eye_view(robot.scene, "B")


def test_bad_options_get_clear_errors():
    with pytest.raises(ConfigError, match="unknown joint 'elbow'"):
        RobotConfig(max_speeds={"elbow": 1.0})
    with pytest.raises(ConfigError, match="whole steps"):
        HaruScene(RobotConfig(motor_rate_hz=300.0))
    with pytest.raises(ConfigError, match="unknown gaze target"):
        HaruRobot().look_at("C")
    with pytest.raises(ConfigError, match="unknown robot option"):
        RobotConfig.from_dict({"speed": 2})
    with pytest.raises(ConfigError, match="whole number of motor ticks"):
        HaruRobot().advance(0.015)


def test_person_pose_moves_face_and_jaw():
    scene = HaruScene()
    person = scene.people["B"]
    rest = person.face_position()
    person.set_pose(yaw=person.yaw_towards(np.zeros(3)))
    scene.forward()
    turned = scene.data.site_xpos[person.face_site].copy()
    np.testing.assert_allclose(turned, person.face_position(), atol=1e-9)
    # Turning towards the robot brings the face closer to it.
    assert np.linalg.norm(turned) < np.linalg.norm(rest)
    jaw_id = scene.model.body("person_b/jaw").id
    before = scene.data.xquat[jaw_id].copy()
    person.set_pose(jaw=1.0)
    scene.forward()
    assert not np.allclose(before, scene.data.xquat[jaw_id])


@pytest.mark.parametrize("lookat", [LookAtConfig(), LookAtConfig(use_neck=False, roll_deg=5.0,
                                                                  stroke=0.01)])
def test_fused_motor_loop_equals_the_per_tick_controller_bit_for_bit(lookat):
    """``HaruRobot.advance`` runs the controller's ticks in one loop (``LookAtController.drive``);
    it gives exactly the trajectory of ``set_target`` / ``update`` / ``scene.step`` per tick,
    for people, the group, points and no target, with the faces moving."""
    fused, ticked = HaruRobot(lookat=lookat), HaruRobot(lookat=lookat)
    rng = np.random.default_rng(0)
    for robot in (fused, ticked):
        robot.reset()
    for k in range(300):
        if k % 13 == 0:
            target = ["A", "B", "group", rng.uniform(-1, 1, 3) + [1.0, 0.0, 0.3],
                      None][int(rng.integers(5))]
            for robot in (fused, ticked):
                robot.look_at(target)
        pose = rng.normal(0.0, 0.2, 3)
        for robot in (fused, ticked):
            robot.scene.people["A"].set_pose(yaw=pose[0], pitch=pose[1])
            robot.scene.people["B"].set_pose(roll=pose[2])
        fused.advance(0.05)
        for _ in range(ticked.ticks_for(0.05)):
            if ticked._target_name is not None:
                ticked.controller.set_target(ticked.target_point(ticked._target_name))
            ticked.controller.update(ticked.tick)
            ticked.scene.step(ticked.scene.steps_per_motor_tick)
        assert np.array_equal(fused.scene.data.qpos, ticked.scene.data.qpos), k
        assert np.array_equal(fused.scene.data.qvel, ticked.scene.data.qvel), k
        assert np.array_equal(fused.controller.setpoint, ticked.controller.setpoint), k
        assert np.array_equal(fused.controller.goal, ticked.controller.goal), k
