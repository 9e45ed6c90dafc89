"""Robot configuration: the one documented place where joint ranges and speeds can be changed.

The defaults live in the MJCF (``assets/haru/haru.xml``: joint ranges, and the custom numerics
``max_speed:<joint>``), documented with their rationale in ``assets/haru/README.md``. A
:class:`RobotConfig` overrides any of them when the scene is loaded, without editing the file.
Units are SI: radians and rad/s for hinges, metres and m/s for slides.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from haru_sim.errors import ConfigError
from haru_sim.paths import SCENE_XML

#: Haru's five motors, then the two pupil degrees of freedom. Actuators carry the same names.
JOINTS: tuple[str, ...] = (
    "base_yaw",
    "neck_tilt",
    "eyes_tilt",
    "eyes_roll",
    "eyes_stroke",
    "pupil_horizontal",
    "pupil_vertical",
)
MOTORS: tuple[str, ...] = JOINTS[:5]
PUPILS: tuple[str, ...] = JOINTS[5:]


@dataclass(frozen=True)
class RobotConfig:
    """Overrides applied to the scene's model when it is loaded.

    Attributes:
        scene_xml: the MJCF scene to load.
        joint_ranges: ``{joint: (low, high)}``; the actuator's control range follows the joint.
        max_speeds: ``{joint: speed}``, replacing the MJCF's ``max_speed:<joint>``.
        speed_scale: multiplies every maximum speed (0.5 = motors at half speed).
        motor_rate_hz: how often the motor layer updates its setpoints (a real servo's profile
            generator); must divide the physics rate into whole steps.
        timestep: physics timestep override in seconds (the MJCF's is 2 ms).
    """

    scene_xml: Path = SCENE_XML
    joint_ranges: dict[str, tuple[float, float]] = field(default_factory=dict)
    max_speeds: dict[str, float] = field(default_factory=dict)
    speed_scale: float = 1.0
    motor_rate_hz: float = 100.0
    timestep: float | None = None

    def __post_init__(self) -> None:
        for name in (*self.joint_ranges, *self.max_speeds):
            if name not in JOINTS:
                raise ConfigError(f"unknown joint {name!r}; the joints are {', '.join(JOINTS)}")
        for name, (low, high) in self.joint_ranges.items():
            if not low < high:
                raise ConfigError(f"joint range of {name!r} must have low < high, got ({low}, {high})")
        for name, speed in self.max_speeds.items():
            if not speed > 0:
                raise ConfigError(f"max speed of {name!r} must be positive, got {speed}")
        if not self.speed_scale > 0:
            raise ConfigError(f"speed_scale must be positive, got {self.speed_scale}")
        if not self.motor_rate_hz > 0:
            raise ConfigError(f"motor_rate_hz must be positive, got {self.motor_rate_hz}")

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> RobotConfig:
        """Build from a plain mapping (for example a YAML preset); unknown keys are an error."""
        known = {f for f in cls.__dataclass_fields__}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ConfigError(
                f"unknown robot option(s) {', '.join(unknown)}; valid: {', '.join(sorted(known))}"
            )
        values = dict(values)
        if "joint_ranges" in values:
            values["joint_ranges"] = {k: tuple(v) for k, v in values["joint_ranges"].items()}
        if "scene_xml" in values:
            values["scene_xml"] = Path(values["scene_xml"])
        return cls(**values)
