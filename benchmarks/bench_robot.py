"""Robot benchmark: physics steps per second, the cost of a look-at update, and rendering speed.

    .venv/bin/python benchmarks/bench_robot.py [--seconds 2]

Prints, measured in this one run on this machine:
- physics steps per second of the scene (mj_step, 2 ms steps), and of the robot alone;
- the cost of one look-at controller update, and of one motor tick (update + 5 physics steps);
- frames per second for the eye and scene cameras at 320x240 and 640x480.
Shared machines are noisy: compare figures within one run, not across runs.
"""

from __future__ import annotations

import argparse
import time

import mujoco

from haru_sim.paths import ROBOT_XML
from haru_sim.robot.render import SceneRenderer
from haru_sim.robot.robot import HaruRobot


def rate(fn, seconds: float) -> tuple[float, int]:
    """Calls per second of ``fn`` over about ``seconds`` (after one warm-up call)."""
    fn()
    n, start = 0, time.perf_counter()
    while (elapsed := time.perf_counter() - start) < seconds:
        fn()
        n += 1
    return n / elapsed, n


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=2.0, help="time per measurement")
    args = parser.parse_args()

    robot = HaruRobot()
    robot.look_at("A")
    robot.advance(1.0)
    model, data = robot.scene.model, robot.scene.data
    batch = 1000
    scene_rate, _ = rate(lambda: mujoco.mj_step(model, data, batch), args.seconds)
    robot_model = mujoco.MjModel.from_xml_path(str(ROBOT_XML))
    robot_data = mujoco.MjData(robot_model)
    robot_rate, _ = rate(lambda: mujoco.mj_step(robot_model, robot_data, batch), args.seconds)

    targets = [robot.target_point("A"), robot.target_point("B")]
    state = {"i": 0}

    def update() -> None:
        state["i"] ^= 1
        robot.controller.set_target(targets[state["i"]])
        robot.controller.update(robot.tick)

    update_rate, _ = rate(update, args.seconds)
    tick_rate, _ = rate(lambda: robot.advance(robot.tick), args.seconds)

    print("## Physics and control")
    print("| what | figure |")
    print("|---|---|")
    print(f"| scene physics (mj_step, {model.opt.timestep * 1e3:g} ms) | {scene_rate * batch:,.0f} steps/s "
          f"({scene_rate * batch * model.opt.timestep:,.0f}x real time) |")
    print(f"| robot alone (haru.xml) | {robot_rate * batch:,.0f} steps/s |")
    print(f"| one look-at update | {1e6 / update_rate:.1f} us |")
    print(f"| one motor tick (update + {robot.scene.steps_per_motor_tick} physics steps) | "
          f"{1e6 / tick_rate:.1f} us ({tick_rate * robot.tick:,.0f}x real time) |")

    print("\n## Rendering (software OpenGL where no GPU)")
    print("| camera | size | frames/s |")
    print("|---|---|---|")
    with SceneRenderer(robot.scene) as renderer:
        for camera in ("eye", "scene"):
            for width, height in ((320, 240), (640, 480)):
                fps, _ = rate(lambda c=camera, w=width, h=height: renderer.render(c, width=w, height=h),
                              args.seconds)
                print(f"| {camera} | {width}x{height} | {fps:,.0f} |")


if __name__ == "__main__":
    main()
