"""``hubo-arm measure``: simulate the true robot running a trajectory; write the data file."""

from __future__ import annotations

import argparse

from hubo_arm.cli import common


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``measure`` subcommand."""
    parser = subparsers.add_parser(
        "measure",
        help="simulate the experiment: torques and positions of the true robot on a trajectory",
        description="Run the true robot model along a trajectory file (traj.json) and write what "
        "its sensors would give: t (s), q_<joint> (rad) and tau_<joint> (N m), with Gaussian "
        "sensor noise; --with-derivatives adds the exact dq_ (rad/s) and ddq_ (rad/s^2). The "
        "output is CSV or NPZ by suffix; the truth (true parameters, friction) goes to "
        "<out>.truth.json beside it.",
    )
    parser.add_argument("--trajectory", required=True, help="trajectory file (traj.json)")
    common.add_robot_option(parser)
    parser.add_argument("--rate", type=float, default=100.0,
                        help="sampling rate, Hz (100); at most 3e6 samples x joints in all")
    parser.add_argument("--periods", type=int, default=1, help="trajectory periods to run (1)")
    parser.add_argument("--torque-noise", type=float, default=0.0,
                        help="torque noise standard deviation, N m (0)")
    parser.add_argument("--position-noise", type=float, default=0.0,
                        help="position noise standard deviation, rad (0)")
    parser.add_argument("--friction", action="store_true",
                        help="add the true viscous and Coulomb joint friction")
    parser.add_argument("--armature", action="store_true",
                        help="add the true rotor inertia (gear ratio^2 x rotor inertia)")
    parser.add_argument("--hand-mass", type=float, default=0.0, metavar="KG",
                        help="the true robot carries this point mass at the tool frame (a hand "
                        "the URDF lacks), kg (0)")
    parser.add_argument("--with-derivatives", action="store_true",
                        help="also write the exact velocities and accelerations")
    parser.add_argument("--allow-limit-violation", action="store_true",
                        help="run a trajectory that leaves the robot's position, velocity or "
                        "effort limits (checked on a 1 kHz grid) with a warning, not an error")
    real = parser.add_argument_group("a log as a real robot records it")
    real.add_argument("--jitter", type=float, default=0.0, metavar="S",
                      help="random time-stamp error: each step is 1/rate +- up to S s (0)")
    real.add_argument("--stamp-noise", type=float, default=0.0, metavar="S",
                      help="samples on a regular clock, stamped with +- up to S s of noise (0)")
    real.add_argument("--drive-gains", default=None, metavar="G1,...,Gn",
                      help="write motor currents current_<joint> = tau / gain (A) instead of "
                      "tau_ columns; gains in N m per A (joint side), or a JSON file "
                      "{\"joint\": gain}")
    real.add_argument("--friction-offset", default="0", metavar="F0",
                      help="constant friction torque f0 per joint, N m: one value or "
                      "F1,...,Fn (0)")
    real.add_argument("--velocity-noise", type=float, default=None, metavar="RAD_S",
                      help="write measured velocities dq_<joint> with this noise (rad/s, "
                      "1 sigma) and no accelerations")
    real.add_argument("--idle", type=float, default=0.0, metavar="S",
                      help="rest S seconds before and after the motion (0)")
    common.add_seed_option(parser)
    parser.add_argument("--out", required=True, help="output data file (.csv or .npz)")
    common.add_output_options(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Simulate and write the data file."""
    from hubo_arm.stages.measure import run_measure

    robot = common.load_robot_from_args(args)
    summary = run_measure(
        robot,
        args.trajectory,
        args.out,
        rate=args.rate,
        periods=args.periods,
        torque_noise=args.torque_noise,
        position_noise=args.position_noise,
        friction=args.friction,
        armature=args.armature,
        hand_mass=args.hand_mass,
        with_derivatives=args.with_derivatives,
        jitter=args.jitter,
        drive_gains=args.drive_gains,
        friction_offset=args.friction_offset,
        velocity_noise=args.velocity_noise,
        idle=args.idle,
        stamp_noise=args.stamp_noise,
        seed=args.seed,
        allow_limit_violation=args.allow_limit_violation,
        progress=common.Progress(args),
    )
    ideal = not (args.torque_noise or args.position_noise or args.hand_mass or args.friction
                 or args.armature)
    if ideal:  # said once, after the work: the stand-alone default is not the pipeline's
        common.Progress(args)(
            "measure: note: by default the simulated robot is the URDF itself, without sensor "
            "noise, hand or friction (the paper's setting); the pipeline's has --torque-noise "
            "0.05 --position-noise 1e-4 --hand-mass 0.25 --friction --friction-offset 0.25 "
            "--armature, as a real arm differs from its URDF")
    if args.json:
        common.print_json(summary.summary())
    elif not args.quiet:
        print(f"wrote {summary.data}: {summary.n_samples} samples over "
              f"{summary.duration:.6g} s (truth in {summary.truth})")
    return 0
