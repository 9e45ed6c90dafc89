"""The physics of the mediation scene, with named access to its parts (dm_control style: this
module knows MuJoCo, not the task).

>>> scene = HaruScene()
>>> scene.reset()
>>> scene.joint_range("base_yaw")        # radians
>>> scene.people["A"].set_pose(jaw=0.5)
>>> scene.step(10)                       # ten physics steps
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from haru_sim.errors import ConfigError, HaruSimError
from haru_sim.robot.config import JOINTS, RobotConfig
from haru_sim.robot.people import Person

PEOPLE: tuple[str, str] = ("A", "B")
CAMERAS: tuple[str, ...] = ("eye", "scene", "person_a/front", "person_b/front", "robot")


@dataclass(frozen=True)
class JointInfo:
    """One robot joint and the position actuator that drives it (the same name)."""

    name: str
    joint_id: int
    qpos_adr: int
    dof_adr: int
    actuator_id: int
    low: float
    high: float
    max_speed: float


def load_model(config: RobotConfig) -> mujoco.MjModel:
    """Compile the scene and apply the config's overrides to the compiled model."""
    path = Path(config.scene_xml)
    if not path.is_file():
        raise HaruSimError(f"{path}: scene file not found")
    try:
        model = mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:  # MuJoCo reports XML and compile errors as ValueError
        raise HaruSimError(f"{path}: cannot compile the MJCF: {exc}") from exc
    if config.timestep is not None:
        model.opt.timestep = config.timestep
    for name, (low, high) in config.joint_ranges.items():
        model.jnt_range[model.joint(name).id] = (low, high)
        # Keep the invariant the tests check: a position actuator's ctrlrange is its joint range.
        model.actuator_ctrlrange[model.actuator(name).id] = (low, high)
    return model


class HaruScene:
    """MuJoCo model and data of the scene, the robot's joints by name, and the two people.

    Args:
        config: overrides of ranges, speeds and rates (see :class:`RobotConfig`).
    """

    def __init__(self, config: RobotConfig | None = None):
        self.config = config or RobotConfig()
        self.model = load_model(self.config)
        self.data = mujoco.MjData(self.model)
        self.timestep = float(self.model.opt.timestep)
        steps = 1.0 / (self.config.motor_rate_hz * self.timestep)
        if abs(steps - round(steps)) > 1e-6 or round(steps) < 1:
            raise ConfigError(
                f"motor_rate_hz={self.config.motor_rate_hz} does not divide the physics rate "
                f"{1.0 / self.timestep:g} Hz into whole steps"
            )
        self.steps_per_motor_tick = int(round(steps))
        self.joints: dict[str, JointInfo] = {}
        for name in JOINTS:
            j = self.model.joint(name)
            speed = self.config.max_speeds.get(name)
            if speed is None:
                speed = float(self.model.numeric(f"max_speed:{name}").data[0])
            self.joints[name] = JointInfo(
                name=name,
                joint_id=j.id,
                qpos_adr=int(j.qposadr[0]),
                dof_adr=int(j.dofadr[0]),
                actuator_id=self.model.actuator(name).id,
                low=float(self.model.jnt_range[j.id, 0]),
                high=float(self.model.jnt_range[j.id, 1]),
                max_speed=speed * self.config.speed_scale,
            )
        self.qpos_adr = np.array([j.qpos_adr for j in self.joints.values()])
        self.dof_adr = np.array([j.dof_adr for j in self.joints.values()])
        self.actuator_ids = np.array([j.actuator_id for j in self.joints.values()])
        self.lows = np.array([j.low for j in self.joints.values()])
        self.highs = np.array([j.high for j in self.joints.values()])
        self.max_speeds = np.array([j.max_speed for j in self.joints.values()])
        self.pupil_depth = float(self.model.numeric("pupil_depth").data[0])
        self.gaze_origin_site = self.model.site("gaze_origin").id
        self.pupil_site = self.model.site("pupil_centre").id
        self.eye_body = self.model.body("eye_unit").id
        self.root_body = self.model.body("haru").id
        self.eye_camera = self.model.camera("eye").id
        self.people = {key: Person(self.model, self.data, key) for key in PEOPLE}
        for key, other in zip(PEOPLE, PEOPLE[::-1], strict=True):
            self.people[key].partner_yaw = self.people[key].yaw_towards(
                self.people[other].face_position())
        self.home_key = self.model.key("home").id
        self.reset()

    # -- state -------------------------------------------------------------------------------
    def reset(self) -> None:
        """Home keyframe, people at rest, kinematics up to date."""
        mujoco.mj_resetDataKeyframe(self.model, self.data, self.home_key)
        for person in self.people.values():
            person.reset()
        mujoco.mj_forward(self.model, self.data)

    @property
    def time(self) -> float:
        return float(self.data.time)

    def qpos(self) -> np.ndarray:
        """Robot joint positions in ``JOINTS`` order."""
        return self.data.qpos[self.qpos_adr].copy()

    def qvel(self) -> np.ndarray:
        return self.data.qvel[self.dof_adr].copy()

    def joint_range(self, name: str) -> tuple[float, float]:
        info = self._joint(name)
        return info.low, info.high

    def set_ctrl(self, setpoints: np.ndarray) -> None:
        """Position setpoints in ``JOINTS`` order, clipped to the control ranges."""
        self.data.ctrl[self.actuator_ids] = np.clip(setpoints, self.lows, self.highs)

    def step(self, nstep: int = 1) -> None:
        mujoco.mj_step(self.model, self.data, nstep)

    def forward(self) -> None:
        mujoco.mj_forward(self.model, self.data)

    def warnings(self) -> dict[str, int]:
        """MuJoCo warnings raised since the last reset, by name (empty when there are none)."""
        out = {}
        for i, w in enumerate(self.data.warning):
            if w.number:
                out[mujoco.mjtWarning(i).name] = int(w.number)
        return out

    def site_position(self, name: str) -> np.ndarray:
        return self.data.site(name).xpos.copy()

    def _joint(self, name: str) -> JointInfo:
        try:
            return self.joints[name]
        except KeyError:
            raise ConfigError(f"unknown joint {name!r}; the joints are {', '.join(JOINTS)}") from None
