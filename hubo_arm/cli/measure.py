"""``hubo-arm measure``: simulate the true robot running a trajectory; write the data file."""

from __future__ import annotations

import argparse

from hubo_arm.cli import common
from hubo_arm.cli.defaults import FRICTION_OFFSET, MEASURE_RATE, POSITION_NOISE, TORQUE_NOISE
from hubo_arm.cli.paths import Input, Output, Paths, beside, declare

# every path option of the subcommand, by role (hubo_arm.cli.paths)
PATHS = Paths(
    inputs=(Input("robot", "robot"), Input("trajectory"), Input("drive_gains", "file-or-value")),
    outputs=(Output("out", suffixes=(".csv", ".npz"), also=beside(".truth.json")),),
    values=("joints", "friction_offset"),
)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``measure`` subcommand."""
    parser = subparsers.add_parser(
        "measure",
        help="simulate the experiment: torques and positions of the true robot on a trajectory",
        description="Run the true robot model along a trajectory file (traj.json) and write what "
        "its sensors would give: t (s), q_<joint> (rad) and tau_<joint> (N m). By default the "
        "true robot is the pipeline's: the URDF plus the robot's simulated hand (0.25 kg on "
        "HUBO), joint friction, a friction offset and rotor inertia, with sensor noise; "
        "--ideal gives the paper's setting (the URDF itself, exact torques, exact dq_ and "
        "ddq_). The output is CSV or NPZ by suffix; the truth (true parameters, friction) goes "
        "to <out>.truth.json beside it.",
    )
    parser.add_argument("--trajectory", required=True, help="trajectory file (traj.json)")
    common.add_robot_option(parser, from_file="the robot (and joints) the trajectory file "
                            "names, else 'hubo_arm'")
    parser.add_argument("--ideal", action="store_true",
                        help="the paper's setting: the URDF's own dynamics (no hand, friction, "
                        "offset or rotor inertia), no noise, exact derivatives; the options "
                        "below change it")
    parser.add_argument("--rate", type=float, default=None,
                        help=f"sampling rate, Hz (default {MEASURE_RATE:g}); at most 3e6 "
                        "samples x joints in all")
    parser.add_argument("--periods", type=int, default=None,
                        help="trajectory periods to run (default 1)")
    parser.add_argument("--torque-noise", type=float, default=None,
                        help=f"torque noise standard deviation, N m (default {TORQUE_NOISE:g}, "
                        "--ideal 0)")
    parser.add_argument("--position-noise", type=float, default=None,
                        help=f"position noise standard deviation, rad (default "
                        f"{POSITION_NOISE:g}, --ideal 0)")
    parser.add_argument("--friction", action=argparse.BooleanOptionalAction, default=None,
                        help="the true viscous and Coulomb joint friction (default on, --ideal "
                        "off)")
    parser.add_argument("--armature", action=argparse.BooleanOptionalAction, default=None,
                        help="the true rotor inertia, gear ratio^2 x rotor inertia (default "
                        "on, --ideal off)")
    parser.add_argument("--hand-mass", type=float, default=None, metavar="KG",
                        help="the true robot carries this point mass at the tool frame (a hand "
                        "the URDF lacks), kg (default: the robot's simulated hand, 0.25 on "
                        "HUBO, 0 elsewhere; --ideal 0)")
    parser.add_argument("--with-derivatives", action=argparse.BooleanOptionalAction,
                        default=None, help="also write the exact velocities and accelerations "
                        "(default off, --ideal on)")
    parser.add_argument("--allow-limit-violation", action="store_true",
                        help="run a trajectory that leaves the robot's position, velocity, "
                        "acceleration or effort limits or its clearances (checked on a 1 kHz "
                        "grid, the efforts on the URDF's model) with a warning (recorded in the "
                        "truth sidecar), not an error; efforts that only the simulated robot's "
                        "hand, friction and rotor inertia exceed are always warned and recorded")
    parser.add_argument("--accel-limit", type=float, default=None, metavar="RAD_S2",
                        help="also check the trajectory against this joint acceleration limit "
                        "(default: not checked: a simulation; sample, point-to-point and "
                        "excite check the robot's, 10 rad/s^2)")
    real = parser.add_argument_group("a log as a real robot records it")
    real.add_argument("--jitter", type=float, default=None, metavar="S",
                      help="random time-stamp error: each step is 1/rate +- up to S s (0)")
    real.add_argument("--stamp-noise", type=float, default=None, metavar="S",
                      help="samples on a regular clock, stamped with +- up to S s of noise (0)")
    real.add_argument("--drive-gains", default=None, metavar="G1,...,Gn",
                      help="write motor currents current_<joint> = tau / gain (A) instead of "
                      "tau_ columns; gains in N m per A (joint side), one per joint in the "
                      "order of --joints as typed, or a JSON file {\"joint\": gain}")
    real.add_argument("--friction-offset", default=None, metavar="F0",
                      help="constant friction torque f0 per joint, N m: one value or "
                      "F1,...,Fn in the order of --joints as typed (default "
                      f"{FRICTION_OFFSET:g}, --ideal 0)")
    real.add_argument("--velocity-noise", type=float, default=None, metavar="RAD_S",
                      help="write measured velocities dq_<joint> with this noise (rad/s, "
                      "1 sigma) and no accelerations")
    real.add_argument("--idle", type=float, default=None, metavar="S",
                      help="rest S seconds before and after the motion (0)")
    common.add_seed_option(parser)
    parser.add_argument("--out", required=True, help="output data file (.csv or .npz)")
    common.add_output_options(parser)
    parser.set_defaults(func=run)
    declare(parser, PATHS)


# options that change a setting of MeasureSettings when given (None: the default's)
SETTINGS = ("rate", "periods", "torque_noise", "position_noise", "friction", "armature",
            "hand_mass", "with_derivatives", "jitter", "drive_gains", "friction_offset",
            "velocity_noise", "idle", "stamp_noise", "accel_limit")


def run(args: argparse.Namespace) -> int:
    """Simulate and write the data file."""
    from hubo_arm.cli.sample import trajectory_robot
    from hubo_arm.stages.log_reading import in_robot_order
    from hubo_arm.stages.measure import run_measure

    robot = trajectory_robot(args)
    changes = {name: getattr(args, name) for name in SETTINGS if getattr(args, name) is not None}
    for name in ("drive_gains", "friction_offset"):  # F1,...,Fn follow --joints as typed
        if name in changes:
            changes[name] = in_robot_order(changes[name], robot)
    summary = run_measure(robot, args.trajectory, args.out, ideal=args.ideal, seed=args.seed,
                          allow_limit_violation=args.allow_limit_violation,
                          progress=common.Progress(args), **changes)
    if args.json:
        common.print_json(summary.summary())
    elif not args.quiet:
        print(f"wrote {summary.data}: {summary.n_samples} samples over "
              f"{summary.duration:.6g} s (truth in {summary.truth})")
    return 0
