"""``hubo-arm point-to-point``: a validation motion of smooth moves between random poses."""

from __future__ import annotations

import argparse

from hubo_arm.cli import common


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``point-to-point`` subcommand."""
    parser = subparsers.add_parser(
        "point-to-point",
        help="write a validation trajectory: smooth moves between N random poses, with rests",
        description="Minimum-jerk moves from the middle of the excitation limits through N "
        "random poses and back, resting at every pose, within the position, velocity, "
        "acceleration and nominal-model torque limits. The file (JSON, kind point-to-point) is "
        "read by measure, view and sample; validate on the data measured with it.",
    )
    common.add_robot_option(parser)
    parser.add_argument("--points", type=int, default=8, metavar="N",
                        help="number of random poses (8)")
    parser.add_argument("--rest", type=float, default=1.0, metavar="S",
                        help="rest at every pose, s (1)")
    parser.add_argument("--speed", type=float, default=0.5,
                        help="fraction of the velocity and acceleration limits a move may use "
                        "(0.5)")
    parser.add_argument("--accel-limit", type=float, default=3.0,
                        help="joint acceleration limit, rad/s^2 (3)")
    common.add_seed_option(parser)
    parser.add_argument("--out", required=True, help="output trajectory file (.json)")
    common.add_output_options(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Plan and write the motion."""
    from hubo_arm.stages.point_to_point import run_point_to_point

    robot = common.load_robot_from_args(args)
    summary = run_point_to_point(robot, args.out, points=args.points, rest=args.rest,
                                 speed=args.speed, accel_limit=args.accel_limit, seed=args.seed,
                                 progress=common.Progress(args))
    if args.json:
        common.print_json(summary.summary())
    elif not args.quiet:
        print(f"wrote {summary.path}: {summary.points} poses over "
              f"{summary.period:.4g} s, within every limit: {summary.feasible}")
    return 0
