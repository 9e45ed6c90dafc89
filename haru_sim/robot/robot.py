"""The simulated robot: scene physics, the look-at controller and the motor-rate loop.

``HaruRobot.advance(duration)`` runs motor ticks (``RobotConfig.motor_rate_hz``, 100 Hz by
default): each tick updates the controller's setpoints, then steps the physics for the tick.
Gaze targets are the people ("A", "B"), the group (the midpoint between their faces) or any
3-D point. Nothing here is random: the same commands give the same trajectory.
"""

from __future__ import annotations

import mujoco
import numpy as np

from haru_sim.errors import ConfigError
from haru_sim.robot.config import RobotConfig
from haru_sim.robot.gaze import looked_at
from haru_sim.robot.lookat import LookAtConfig, LookAtController
from haru_sim.robot.scene import PEOPLE, HaruScene

GAZE_TARGETS: tuple[str, ...] = ("A", "B", "group")


class HaruRobot:
    """Scene + controller. ``robot.look_at("B"); robot.advance(1.0)``."""

    def __init__(self, config: RobotConfig | None = None, lookat: LookAtConfig | None = None):
        self.scene = HaruScene(config)
        self.controller = LookAtController(self.scene, lookat)
        self.tick = 1.0 / self.scene.config.motor_rate_hz
        self._target_name: str | None = None

    def reset(self) -> None:
        self.scene.reset()
        self.controller.reset()
        self._target_name = None

    @property
    def time(self) -> float:
        return self.scene.time

    def target_point(self, target: str) -> np.ndarray:
        """World point of a named gaze target ("A", "B" or "group")."""
        # Face sites from the last kinematics pass (at most one physics step old): cheaper than
        # recomputing the head pose, and it is where the face was drawn.
        xpos, people = self.scene.data.site_xpos, self.scene.people
        if target in PEOPLE:
            return xpos[people[target].face_site].copy()
        if target == "group":
            return 0.5 * (xpos[people["A"].face_site] + xpos[people["B"].face_site])
        raise ConfigError(f"unknown gaze target {target!r}; valid: {', '.join(GAZE_TARGETS)}")

    def look_at(self, target: str | np.ndarray | None) -> None:
        """Gaze at a person, the group, a point, or (None) hold the current goal."""
        if target is None or not isinstance(target, str):
            self._target_name = None
            self.controller.set_target(target)
        else:
            self._target_name = target
            self.controller.set_target(self.target_point(target))

    def ticks_for(self, duration: float) -> int:
        ticks = duration / self.tick
        if abs(ticks - round(ticks)) > 1e-6:
            raise ConfigError(
                f"duration {duration} s is not a whole number of motor ticks of {self.tick} s"
            )
        return int(round(ticks))

    def advance(self, duration: float) -> None:
        """Run the controller and physics for ``duration`` seconds (whole motor ticks)."""
        m, d, steps = self.scene.model, self.scene.data, self.scene.steps_per_motor_tick
        # People move (nods, head turns): a named target tracks the face where it is now.
        self.controller.drive(self.ticks_for(duration), self.tick,
                              lambda: mujoco.mj_step(m, d, steps), track=self.tracked_sites())

    def tracked_sites(self) -> tuple[int, ...]:
        """The face sites a named target follows every tick (both for the group; none for a
        point or no target): what :meth:`target_point` reads."""
        name, people = self._target_name, self.scene.people
        if name is None:
            return ()
        if name in PEOPLE:
            return (people[name].face_site,)
        return (people["A"].face_site, people["B"].face_site)

    def looked_at(self, tolerance_deg: float = 5.0) -> str | None:
        return looked_at(self.scene, tolerance_deg)
