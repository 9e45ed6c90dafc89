"""The simulated Haru-like robot: MuJoCo scene, look-at control, gaze geometry, rendering."""

from haru_sim.robot.config import JOINTS, MOTORS, PUPILS, RobotConfig
from haru_sim.robot.gaze import face_angles, face_in_eye_view, gaze_ray, is_looking_at, looked_at
from haru_sim.robot.lookat import LookAtConfig, LookAtController
from haru_sim.robot.people import Person
from haru_sim.robot.robot import GAZE_TARGETS, HaruRobot
from haru_sim.robot.scene import CAMERAS, PEOPLE, HaruScene

__all__ = [
    "CAMERAS", "GAZE_TARGETS", "JOINTS", "MOTORS", "PEOPLE", "PUPILS",
    "HaruRobot", "HaruScene", "LookAtConfig", "LookAtController", "Person", "RobotConfig",
    "face_angles", "face_in_eye_view", "gaze_ray", "is_looking_at", "looked_at",
]
