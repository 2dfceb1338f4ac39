"""``hubo-arm view``: animate the arm along a trajectory file or a control run in Meshcat."""

from __future__ import annotations

import argparse

from hubo_arm.cli import common
from hubo_arm.cli.paths import Input, Output, Paths, declare

# every path option of the subcommand, by role (hubo_arm.cli.paths)
PATHS = Paths(
    inputs=(Input("trajectory"), Input("run", "run"), Input("robot", "robot"),
            Input("obstacles")),
    outputs=(Output("html", suffixes=(".html", ".htm")),),
    values=("joints", "host"),
)


def register(subparsers) -> None:
    """Add the ``view`` subcommand."""
    parser = subparsers.add_parser(
        "view",
        help="animate the arm in Meshcat (browser) or write a self-contained HTML animation",
        description=(
            "Animate the arm along a Fourier trajectory (traj.json, one period) or the joint "
            "positions of a control run (control.npz). Without --html: start a Meshcat server, "
            "print its URL and play in a loop until Ctrl-C. With --html: write one HTML file "
            "that plays the animation in any browser without a server or network."
        ),
    )
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--trajectory", metavar="TRAJ_JSON",
                        help="excitation trajectory file written by 'hubo-arm excite'")
    source.add_argument("--run", metavar="DIR",
                        help="a control run: control.npz, its folder, or a pipeline output "
                        "folder (uses control/identified/control.npz)")
    common.add_robot_option(parser, from_file="the robot the input file names")
    parser.add_argument("--html", metavar="OUT_HTML", default=None,
                        help="write a self-contained HTML animation here instead of serving "
                        "(default: serve in the browser)")
    parser.add_argument("--speed", type=float, default=1.0,
                        help="playback speed, multiple of real time (default 1.0)")
    parser.add_argument("--duration", type=float, default=None,
                        help="stop serving after this many seconds (default: until Ctrl-C)")
    parser.add_argument("--host", default="127.0.0.1",
                        help="interface the live viewer listens on (default 127.0.0.1, this "
                        "machine only; another host is warned about)")
    parser.add_argument("--collision", action="store_true",
                        help="also draw the collision shapes and mark the closest approach "
                        "(self and obstacles) along the motion in red")
    parser.add_argument("--obstacles", metavar="FILE", default=None,
                        help="draw the obstacles of this JSON file (as for 'excite'); with "
                        "--collision and no --obstacles, those recorded in the trajectory "
                        "file")
    common.add_output_options(parser)
    parser.set_defaults(func=run)
    declare(parser, PATHS)


def robot_named_by(args: argparse.Namespace) -> str:
    """The robot of ``--robot``, else the one the input file names, else ``hubo_arm``."""
    from pathlib import Path

    from identification.io.json_file import read_json

    if args.robot:
        return args.robot
    if args.trajectory:
        candidates = [Path(args.trajectory)]
    else:
        root = Path(args.run)
        folder = root.parent if root.is_file() else root
        candidates = [folder / "summary.json", folder / "control" / "summary.json",
                      folder / "control" / "identified" / "summary.json"]
    for path in candidates:
        try:
            data = read_json(path)
        except (OSError, ValueError):
            continue
        if not isinstance(data, dict):
            continue  # not a file we wrote; the reader of the samples says what is wrong
        settings = data.get("settings")
        name = data.get("robot") or (settings.get("robot") if isinstance(settings, dict) else None)
        if isinstance(name, str) and name:
            return name
    return "hubo_arm"


def run(args: argparse.Namespace) -> int:
    """Load the robot and the joint trajectory, then serve it or write the HTML file."""
    from hubo_arm import viewer
    from hubo_arm.robot import load_robot

    if not args.speed > 0:
        raise ValueError(f"--speed must be positive, got {args.speed}")
    progress = common.Progress(args)
    robot = load_robot(robot_named_by(args), joints=common.joints_arg(args))
    if args.trajectory:
        t, q = viewer.trajectory_samples(args.trajectory, robot)
        source = args.trajectory
    else:
        t, q = viewer.run_samples(args.run, robot)
        source = args.run
    extras = scene_extras(args, robot, t, q)
    progress(f"view: {robot.name}, {len(t)} frames of {source}")
    if args.html:
        progress(f"view: writing {args.html} ({t[-1] - t[0]:.2f} s of motion at {args.speed:g}x)")
        path = viewer.export_html(robot, t, q, args.html, speed=args.speed,
                                  title=viewer.motion_title(robot, source), extras=extras)
        summary = {"html": str(path), "robot": robot.name, "source": str(source),
                   "duration": float(t[-1] - t[0]), "speed": args.speed}
        if extras is not None:
            summary["obstacles"] = [o.name for o in extras.obstacles]
            summary["closest_approach"] = extras.closest
        if args.json:
            common.print_json(summary)
        elif not args.quiet:
            print(path)
        return 0
    if extras is not None and extras.closest is not None:
        c = extras.closest
        progress(f"view: closest approach {c['distance']:.4g} m ({c['pair'][0]} / "
                 f"{c['pair'][1]} at t = {c['time']:.2f} s)")
    try:
        viewer.serve(robot, t, q, speed=args.speed, duration=args.duration, host=args.host,
                     extras=extras)
    except KeyboardInterrupt:
        progress("view: stopped")
    return 0


def scene_extras(args: argparse.Namespace, robot, t, q):
    """The collision shapes, obstacles and closest approach asked for (None: none)."""
    import numpy as np

    from hubo_arm import viewer
    from identification.excitation.collision import load_obstacles, parse_obstacles
    from identification.io.json_file import read_json

    obstacles = []
    if args.obstacles:
        obstacles = load_obstacles(args.obstacles)
    elif args.collision and args.trajectory:
        try:
            record = read_json(args.trajectory).get("collision")
        except (OSError, ValueError, AttributeError):
            record = None
        if isinstance(record, dict) and record.get("obstacles"):
            obstacles = parse_obstacles({"obstacles": record["obstacles"]}, args.trajectory)
    if not args.collision and not obstacles:
        return None
    closest = None
    if args.collision:
        step = max(1, len(t) // 2000)
        checker = robot.collision_checker(obstacles=obstacles)
        closest = viewer.closest_approach(robot, checker, np.asarray(t)[::step],
                                          np.asarray(q)[::step])
    return viewer.SceneExtras(show_collision=args.collision, obstacles=obstacles,
                              closest=closest)
