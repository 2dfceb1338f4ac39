"""``hubo-arm view``: animate the arm along a trajectory file or a control run in Meshcat."""

from __future__ import annotations

import argparse

from hubo_arm.cli import common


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
    common.add_robot_option(parser)
    parser.set_defaults(robot=None)  # default: the robot named in the input file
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
    common.add_output_options(parser)
    parser.set_defaults(func=run)


def robot_named_by(args: argparse.Namespace) -> str:
    """The robot of ``--robot``, else the one the input file names, else ``hubo_arm``."""
    import json
    from pathlib import Path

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
            data = json.loads(path.read_text(encoding="utf-8"))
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
    progress(f"view: {robot.name}, {len(t)} frames of {source}")
    if args.html:
        progress(f"view: writing {args.html} ({t[-1] - t[0]:.2f} s of motion at {args.speed:g}x)")
        path = viewer.export_html(robot, t, q, args.html, speed=args.speed,
                                  title=f"{robot.name}: {source}")
        summary = {"html": str(path), "robot": robot.name, "source": str(source),
                   "duration": float(t[-1] - t[0]), "speed": args.speed}
        if args.json:
            common.print_json(summary)
        elif not args.quiet:
            print(path)
        return 0
    try:
        viewer.serve(robot, t, q, speed=args.speed, duration=args.duration, host=args.host)
    except KeyboardInterrupt:
        progress("view: stopped")
    return 0
