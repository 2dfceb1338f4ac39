"""``hubo-arm point-to-point``: a validation motion of smooth moves between random poses."""

from __future__ import annotations

import argparse

from hubo_arm.cli import common
from hubo_arm.cli.paths import Input, Output, Paths, declare

# every path option of the subcommand, by role (hubo_arm.cli.paths)
PATHS = Paths(
    inputs=(Input("robot", "robot"), Input("obstacles")),
    outputs=(Output("out", suffixes=(".json",)),),
    values=("joints",),
)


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
    parser.add_argument("--obstacles", default=None, metavar="FILE",
                        help="JSON file of obstacles in the base frame (as for 'excite'): the "
                        "poses and moves keep --min-distance from them")
    parser.add_argument("--min-distance", type=float, default=0.02, metavar="M",
                        help="distance kept between non-adjacent bodies and to every obstacle, "
                        "m (0.02)")
    parser.add_argument("--no-collision", action="store_true",
                        help="no clearance check while planning (the written file is still "
                        "checked against contact)")
    parser.add_argument("--allow-limit-violation", action="store_true",
                        help="write a motion that leaves the robot's limits or clearances with "
                        "a warning (written into the file too) instead of an error")
    common.add_seed_option(parser)
    parser.add_argument("--out", required=True, help="output trajectory file (.json)")
    common.add_output_options(parser)
    parser.set_defaults(func=run)
    declare(parser, PATHS)


def run(args: argparse.Namespace) -> int:
    """Plan and write the motion."""
    from hubo_arm.stages.point_to_point import run_point_to_point

    robot = common.load_robot_from_args(args)
    summary = run_point_to_point(robot, args.out, points=args.points, rest=args.rest,
                                 speed=args.speed, accel_limit=args.accel_limit, seed=args.seed,
                                 obstacles=args.obstacles, min_distance=args.min_distance,
                                 collision=not args.no_collision,
                                 allow_limit_violation=args.allow_limit_violation,
                                 progress=common.Progress(args))
    if args.json:
        common.print_json(summary.summary())
    elif not args.quiet:
        print(f"wrote {summary.path}: {summary.points} poses over "
              f"{summary.period:.4g} s, within every limit: {summary.feasible}")
    return 0
