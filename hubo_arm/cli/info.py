"""``hubo-arm info`` (alias ``model``): the robot's joints, limits, inertias and D-H table."""

from __future__ import annotations

import argparse

from hubo_arm.cli import common
from hubo_arm.cli.paths import Input, Paths, declare

# every path option of the subcommand, by role (hubo_arm.cli.paths)
PATHS = Paths(inputs=(Input("robot", "robot"),), values=("joints",))


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``info`` subcommand."""
    parser = subparsers.add_parser(
        "info",
        aliases=["model"],
        help="describe a robot: joints, axes, limits, inertias, D-H table",
        description="Describe a robot: joint axes, position (rad shown in deg), velocity (rad/s), "
        "effort (N m) and excitation limits, link masses (kg) and inertias (kg m^2), the "
        "modified D-H table and the number of standard and base parameters.",
    )
    common.add_robot_option(parser)
    parser.add_argument("--json", action="store_true", help="print JSON (SI units, rad)")
    parser.add_argument("--quiet", action="store_true",
                        help="print no notes (such as the joints locked by default); "
                        "info prints no progress")
    parser.set_defaults(func=run)
    declare(parser, PATHS)


def run(args: argparse.Namespace) -> int:
    """Print the description."""
    from hubo_arm.model_info import describe, format_text

    robot = common.load_robot_from_args(args)
    info = describe(robot)
    if args.json:
        common.print_json(info)
    else:
        print(format_text(info))
    return 0
