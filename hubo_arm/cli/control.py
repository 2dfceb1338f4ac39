"""``hubo-arm control``: Slotine-Li adaptive control of the simulated robot."""

from __future__ import annotations

import argparse
import sys

from hubo_arm.cli import common
from hubo_arm.cli.defaults import (
    ADAPTATIONS,
    DEFAULT_ADAPTATION,
    DEFAULT_DURATION,
    DEFAULT_GAINS,
    DEFAULT_PLANT,
    DEFAULT_RATE,
    GAIN_SOURCES,
    PLANTS,
)
from hubo_arm.cli.paths import Input, Output, Paths, declare


def _pair(text: str, option: str) -> tuple[float, float]:
    parts = text.split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        return float(parts[0]), float(parts[1])
    except ValueError as exc:
        raise ValueError(f"{option} '{text}': expected two numbers A,B") from exc


def is_payload_file(text: str | None) -> bool:
    """Whether ``--payload`` names a payload.json (else it is KG@SECONDS)."""
    return text is not None and text.strip().lower().endswith(".json")


# every path option of the subcommand, by role (hubo_arm.cli.paths)
PATHS = Paths(
    inputs=(Input("robot", "robot"), Input("params"), Input("trajectory"), Input("truth", "data"),
            Input("payload", "file-or-value")),
    outputs=(Output("out", folder=True, writes=("control.npz", "summary.json", "*.png")),),
    values=("joints", "noise", "friction"),
)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``control`` subcommand."""
    parser = subparsers.add_parser(
        "control",
        help="adaptive control (Slotine-Li) of the simulated robot",
        description="Simulate the Slotine-Li adaptive controller on Pinocchio forward "
        "dynamics of the robot, started from identified, zero or CAD parameters; write "
        "control.npz, summary.json and plots into --out.",
    )
    common.add_robot_option(parser, from_file="the params file's robot, else hubo_arm")
    parser.add_argument("--params", default=None, help="params.json from 'hubo-arm identify'")
    parser.add_argument("--init", default="identified", choices=["identified", "zero", "cad"],
                        help="initial parameter estimate (default identified: needs --params)")
    parser.add_argument("--duration", type=float, default=DEFAULT_DURATION,
                        help=f"simulated time, s (default {DEFAULT_DURATION:g}, as in the "
                        "pipeline)")
    parser.add_argument("--payload", default=None, metavar="KG@SECONDS|payload.json",
                        help="KG@SECONDS: a point mass grasped at the tool frame at that time "
                        "(before the end of the run), e.g. 0.5@5; payload.json (of 'hubo-arm "
                        "payload'): the plant carries that payload at its frame from the "
                        "start; default: none")
    parser.add_argument("--trajectory", default=None, metavar="traj.json",
                        help="desired trajectory: excite's Fourier file (repeated past its "
                        "period) or a point-to-point file (at rest at its last pose after "
                        "it); default: the paper's eq. 62 on HUBO, a sinusoid inside the "
                        "limits otherwise")
    parser.add_argument("--no-adapt", action="store_true",
                        help="keep the initial parameters fixed (computed-torque-like)")
    parser.add_argument("--rate", type=float, default=DEFAULT_RATE,
                        help=f"controller rate, Hz (default {DEFAULT_RATE:g}; the RK4 plant "
                        "runs at the smallest multiple of it >= 1 kHz)")
    parser.add_argument("--coordinates", default="standard", choices=["standard", "base"],
                        help="adapt the standard or the base parameters (default standard)")
    parser.add_argument("--adaptation", default=DEFAULT_ADAPTATION, choices=list(ADAPTATIONS),
                        help="parameter update: composite (tracking and torque prediction "
                        "error, least-squares gain) or gradient (the paper's law); default "
                        f"{DEFAULT_ADAPTATION}, chosen from docs/benchmarks/control.md")
    parser.add_argument("--gains", default=DEFAULT_GAINS, choices=list(GAIN_SOURCES),
                        help="rule: K_D and Lambda from the model's inertia at the control "
                        "rate (stable sampled loop, gain margin 4); preset: the robot's "
                        f"preset (the paper's on HUBO); default {DEFAULT_GAINS}")
    parser.add_argument("--gamma", type=float, default=None,
                        help="adaptation gain P (composite: its start; default the paper's "
                        "1e-6)")
    parser.add_argument("--no-gain-cap", action="store_true",
                        help="with --gains preset: use K_D as given, with a warning when the "
                        "sampled loop is unstable with it (the run then likely diverges and "
                        "ends in an error)")
    parser.add_argument("--plant", default=DEFAULT_PLANT, choices=list(PLANTS),
                        help="measured: the robot 'hubo-arm measure' simulated (hand, friction, "
                        "rotor inertia, encoder noise), found from --params or --truth; "
                        f"nominal: the bare URDF; default {DEFAULT_PLANT}")
    parser.add_argument("--truth", default=None, metavar="DATA.csv",
                        help="the measure data file (or its .truth.json) whose simulated robot "
                        "is the plant (default: the data --params was identified from, when "
                        "it can be found)")
    parser.add_argument("--no-joint-terms", action="store_true",
                        help="ignore the friction and rotor-inertia columns of --params (by "
                        "default the controller compensates and adapts them)")
    parser.add_argument("--stop-at-limit", action="store_true",
                        help="end the run at the first joint position or speed limit "
                        "violation (the files then cover the run up to there)")
    parser.add_argument("--start", default=None, choices=["zero", "desired"],
                        help="initial state: at rest on the desired trajectory (default) or "
                        "zero, the paper's q = 0 start (on HUBO its large initial error "
                        "breaks the speed limits at once; the summary counts it)")
    parser.add_argument("--noise", default=None, metavar="Q_STD,QD_STD",
                        help="measurement noise std, rad and rad/s (default: the measured "
                        "robot's encoder noise on q, else 0,0)")
    parser.add_argument("--friction", default=None, metavar="FV,FC",
                        help="plant friction, N m s/rad and N m, replacing the measured "
                        "robot's (default: the measured robot's, none on the URDF)")
    parser.add_argument("--dead-zone", type=float, default=0.0,
                        help="no adaptation while ||s|| is below this, rad/s (default 0)")
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    common.add_seed_option(parser)
    common.add_output_options(parser)
    parser.add_argument("--out", required=True, help="output folder")
    parser.set_defaults(func=run)
    declare(parser, PATHS)


def _robot(args: argparse.Namespace):
    """``--robot`` (with ``--joints``), else the params file's robot, else the HUBO arm."""
    if args.robot is None and args.params is not None:
        from hubo_arm.params_file import read_params

        return read_params(args.params).load_robot(None)
    if args.robot is None:
        args.robot = "hubo_arm"
    return common.load_robot_from_args(args)


def run(args: argparse.Namespace) -> int:
    """Run the stage from parsed arguments; exit code 0."""
    from hubo_arm.stages.control import parse_payload, run_control

    payload_file = args.payload if is_payload_file(args.payload) else None
    payload = (parse_payload(args.payload) if args.payload is not None and payload_file is None
               else None)
    noise = _pair(args.noise, "--noise") if args.noise else None
    friction = _pair(args.friction, "--friction") if args.friction else None
    robot = _robot(args)
    summary = run_control(
        robot, params_path=args.params, init=args.init, duration=args.duration,
        payload=payload, trajectory_path=args.trajectory, truth_path=args.truth,
        seed=args.seed, out_dir=args.out,
        progress=common.Progress(args), adapt=not args.no_adapt, rate=args.rate,
        coordinates=args.coordinates, gamma=args.gamma, cap_gains=not args.no_gain_cap,
        gains=args.gains, adaptation=args.adaptation, plant=args.plant,
        joint_terms=not args.no_joint_terms, stop_at_limit=args.stop_at_limit,
        start=args.start, noise_std=noise, friction=friction, dead_zone=args.dead_zone,
        plots=not args.no_plots, payload_path=payload_file,
    )
    limits = summary.limit_violations
    if limits.stopped:  # one line on stderr, also with --json and --quiet
        print(f"hubo-arm: control stopped at the first limit violation: {limits.message}",
              file=sys.stderr)
    if args.json:
        common.print_json(summary.summary())
    elif not args.quiet:
        from hubo_arm.cli.identify import unit_words
        from hubo_arm.input_checks import units_of

        units = dict(zip(robot.joint_names, units_of(robot), strict=True))
        first, last = summary.tracking_rms_first_s, summary.tracking_rms_last_s
        converged = summary.convergence_time
        converged = "never" if converged is None else f"{converged:.2f} s"
        settings = summary.settings
        print(f"control: {settings.robot}, init={args.init}, {args.duration:g} s, "
              f"adaptation {settings.adaptation if settings.adapt else 'off'}, gains "
              f"{settings.gains}, convergence time {converged} "
              f"(||q - q_d|| < {summary.convergence_tolerance} "
              f"{unit_words(units, 'position')})")
        print(f"plant: {settings.plant.description}")
        if limits.total:
            print(f"joint limits: {limits.total} joint-steps outside; first: "
                  f"{limits.message}" + (" (run stopped there)" if limits.stopped else ""))
        # tracking errors in the joint's position unit, peak torque in its effort unit
        print(f"{'joint':>14} {'rms 1st s':>10} {'rms last s':>10} {'':<4}{'peak tau':>9} "
              f"{'':<4}{'sat':>6} {'q lim':>6} {'v lim':>6}")
        for name in settings.joint_names:
            unit = units.get(name, units_of_revolute())
            print(f"{name:>14} {first[name]:10.4g} {last[name]:10.4g} {unit['position']:<4}"
                  f"{summary.peak_torque[name]:9.3g} {unit['effort']:<4}"
                  f"{summary.saturation_count[name]:6d} "
                  f"{limits.position[name]:6d} {limits.velocity[name]:6d}")
    return 0


def units_of_revolute() -> dict[str, str]:
    """A revolute joint's units (rad, rad/s, N m)."""
    from identification.urdf.checks import joint_units

    return joint_units("revolute")
