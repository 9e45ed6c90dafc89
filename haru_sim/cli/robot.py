"""``haru-sim robot``: look at the robot, sweep its gaze, list its joints."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from haru_sim.errors import ConfigError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("robot", help="the simulated robot: render a frame, sweep the gaze, list joints")
    rsub = p.add_subparsers(dest="robot_command", required=True, metavar="ACTION")

    look = rsub.add_parser("look", help="render one frame after looking at a target")
    look.add_argument("--camera", default="scene", help="eye, scene, person_a/front, person_b/front")
    look.add_argument("--target", default="A", help="A, B, group or home (default: A)")
    look.add_argument("--settle", type=float, default=1.5, help="seconds to move before the frame")
    look.add_argument("--width", type=int, default=640)
    look.add_argument("--height", type=int, default=480)
    look.add_argument("--out", type=Path, required=True, help="PNG file to write")
    look.add_argument("--multisamples", type=int, default=4,
                      help="anti-aliasing samples per pixel (default 4; 0 is fastest)")
    look.set_defaults(func=_look)

    sweep = rsub.add_parser("sweep", help="gaze A -> B -> A; print shift times; optional video")
    add_sweep_arguments(sweep)
    sweep.set_defaults(func=_sweep)

    info = rsub.add_parser("info", help="list joints, ranges and speed limits")
    info.set_defaults(func=_info)


def add_sweep_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--sequence", default="A,B,A", help="comma-separated targets (default A,B,A)")
    p.add_argument("--dwell", type=float, default=1.6, help="seconds per target (default 1.6)")
    p.add_argument("--speed-scale", type=float, default=1.0, help="multiply all motor speeds")
    p.add_argument("--out", type=Path, default=None, help="video file (.mp4 or .webm)")
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--height", type=int, default=360)
    p.add_argument("--fps", type=int, default=25)
    p.add_argument("--json", type=Path, default=None, help="write the measured shifts as JSON")


def _look(args: argparse.Namespace) -> int:
    import cv2

    from haru_sim.robot.render import SceneRenderer
    from haru_sim.robot.robot import HaruRobot

    robot = HaruRobot()
    if args.target != "home":
        robot.look_at(args.target)
        robot.advance(round(args.settle / robot.tick) * robot.tick)
    with SceneRenderer(robot.scene, multisamples=args.multisamples) as renderer:
        image = renderer.render(args.camera, width=args.width, height=args.height)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(args.out), image[:, :, ::-1]):
        raise ConfigError(f"{args.out}: cannot write an image there (is the suffix .png?)")
    print(f"wrote {args.out} ({args.width}x{args.height}, camera {args.camera}, looking at {args.target})")
    return 0


def run_sweep(args: argparse.Namespace) -> list:
    from tqdm import tqdm

    from haru_sim.robot.composite import scene_with_eye_inset
    from haru_sim.robot.config import RobotConfig
    from haru_sim.robot.render import SceneRenderer
    from haru_sim.robot.robot import HaruRobot
    from haru_sim.robot.sweep import format_shifts, gaze_sweep
    from haru_sim.video.encoder import VideoWriter

    sequence = [s.strip() for s in args.sequence.split(",") if s.strip()]
    robot = HaruRobot(RobotConfig(speed_scale=args.speed_scale))
    for target in sequence:
        robot.target_point(target)  # validates the name before anything runs
    writer = renderer = bar = None
    on_tick = None
    if args.out is not None:
        ticks_per_frame = robot.scene.config.motor_rate_hz / args.fps
        if abs(ticks_per_frame - round(ticks_per_frame)) > 1e-9:
            raise ConfigError(f"--fps {args.fps} must divide the motor rate {robot.scene.config.motor_rate_hz:g} Hz")
        every = int(round(ticks_per_frame))
        renderer = SceneRenderer(robot.scene)
        writer = VideoWriter(args.out, fps=args.fps, size=(args.width, args.height))
        total = len(sequence) * robot.ticks_for(args.dwell)
        bar = tqdm(total=total, desc="gaze sweep", unit="tick", leave=False)
        count = {"ticks": 0}

        def on_tick(r) -> None:
            count["ticks"] += 1
            bar.update(1)
            if count["ticks"] % every == 0:
                name = r.looked_at() or "-"
                writer.write(scene_with_eye_inset(
                    renderer, width=args.width, height=args.height,
                    label=f"t={r.time:4.2f}s  looking at: {name}"))
    try:
        shifts = gaze_sweep(robot, sequence, dwell=args.dwell, on_tick=on_tick)
    finally:
        if writer is not None:
            writer.close()
            renderer.close()
            bar.close()
    print(format_shifts(shifts))
    if args.out is not None:
        print(f"wrote {args.out} ({writer.frames} frames at {args.fps} fps)")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps([s.as_dict() for s in shifts], indent=2))
    return shifts


def _sweep(args: argparse.Namespace) -> int:
    run_sweep(args)
    return 0


def _info(args: argparse.Namespace) -> int:
    from haru_sim.robot.scene import HaruScene

    scene = HaruScene()
    print("| joint | kind | range | max speed |")
    print("|---|---|---|---|")
    for j in scene.joints.values():
        hinge = scene.model.jnt_type[j.joint_id] == 3  # mjJNT_HINGE
        if hinge:
            rng = f"{math.degrees(j.low):.0f} .. {math.degrees(j.high):.0f} deg"
            spd = f"{math.degrees(j.max_speed):.0f} deg/s"
        else:
            rng = f"{j.low * 100:.1f} .. {j.high * 100:.1f} cm"
            spd = f"{j.max_speed * 100:.0f} cm/s"
        print(f"| {j.name} | {'hinge' if hinge else 'slide'} | {rng} | {spd} |")
    return 0
