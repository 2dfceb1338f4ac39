"""``hubo-arm sample``: the trajectory as the robot's controller plays it."""

from __future__ import annotations

import argparse

from hubo_arm.cli import common
from hubo_arm.cli.paths import Input, Output, Paths, beside, declare

# every path option of the subcommand, by role (hubo_arm.cli.paths)
PATHS = Paths(
    inputs=(Input("robot", "robot"), Input("trajectory"), Input("columns", "file-or-value")),
    outputs=(Output("out", suffixes=(".csv", ".npz", ".json", ".yaml", ".yml"),
                    also=beside(".json")),),
    values=("joints",),
)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``sample`` subcommand."""
    parser = subparsers.add_parser(
        "sample",
        help="write a trajectory at the controller's rate (CSV or a ROS JointTrajectory JSON)",
        description="Evaluate a trajectory file (Fourier excitation or point-to-point) at the "
        "controller's rate for K periods: CSV t, q_<joint>, dq_<joint>, ddq_<joint>, "
        "tau_<joint> (nominal model torque), or with --format joint-trajectory a JSON (and "
        "YAML) file shaped like trajectory_msgs/JointTrajectory. The first row is the rest pose "
        "the robot must be in before it starts. Beside the file, <out>.json records its "
        "inputs (trajectory, URDF: SHA-256), settings, robot and software.",
    )
    parser.add_argument("--trajectory", required=True, help="trajectory file (traj.json)")
    common.add_robot_option(parser, from_file="the robot (and joints) the trajectory file "
                            "names, else 'hubo_arm'")
    parser.add_argument("--rate", type=float, default=500.0, metavar="HZ",
                        help="controller rate, Hz (500)")
    parser.add_argument("--periods", type=int, default=1, metavar="K",
                        help="trajectory periods (1)")
    parser.add_argument("--format", default="csv", choices=("csv", "joint-trajectory"),
                        help="csv (default) or joint-trajectory (JSON)")
    parser.add_argument("--columns", default=None, metavar="MAP",
                        help="write the CSV in the robot's own column names and units: the "
                        "map that reads its logs back (identify --columns), e.g. "
                        "'q_{joint}=A{number}*0.017453292519943295' writes degrees as A1..An")
    parser.add_argument("--accel-limit", type=float, default=None, metavar="RAD_S2",
                        help="joint acceleration limit the trajectory is checked against "
                        "(default: the robot's, 10 rad/s^2: no URDF gives one)")
    parser.add_argument("--allow-limit-violation", action="store_true",
                        help="write a trajectory that leaves the robot's position, velocity, "
                        "acceleration or effort limits or its clearances, with a warning "
                        "(written into the file too), instead of an error")
    parser.add_argument("--out", required=True,
                        help="output file: .csv or .npz (--format csv), .json, .yaml or .yml "
                        "(--format joint-trajectory); its provenance goes to <out>.json")
    common.add_output_options(parser)
    parser.set_defaults(func=run)
    declare(parser, PATHS)


def trajectory_robot(args: argparse.Namespace):
    """The robot of ``--robot`` (and ``--joints``), else the one the trajectory file names
    (its ``robot`` and ``joint_names``, as excite and point-to-point write them), else
    ``hubo_arm``."""
    from hubo_arm.robot import load_robot
    from identification.io.json_file import read_json

    if args.robot:
        return common.load_robot_from_args(args)
    try:
        data = read_json(args.trajectory)
    except (OSError, ValueError):
        data = None  # the stage's reader says what is wrong with the file
    name = data.get("robot") if isinstance(data, dict) else None
    if not (isinstance(name, str) and name):
        return load_robot("hubo_arm", joints=common.joints_arg(args))
    names = data.get("joint_names")
    joints = common.joints_arg(args) or (
        list(names) if isinstance(names, list) and all(isinstance(n, str) for n in names)
        else None)
    return load_robot(name, joints=joints)


def run(args: argparse.Namespace) -> int:
    """Sample and write."""
    from hubo_arm.stages.sample import run_sample

    robot = trajectory_robot(args)
    summary = run_sample(robot, args.trajectory, args.out, rate=args.rate, periods=args.periods,
                         format=args.format, columns=args.columns,
                         allow_limit_violation=args.allow_limit_violation,
                         accel_limit=args.accel_limit, progress=common.Progress(args))
    if args.json:
        common.print_json(summary.summary())
    elif not args.quiet:
        print(f"wrote {summary.out}: {summary.rows} rows at {summary.rate:g} Hz over "
              f"{summary.duration:.6g} s; start at rest at "
              f"[{', '.join(f'{v:.4g}' for v in summary.rest_pose)}] rad")
    return 0
