"""``hubo-arm payload``: the payload a robot carries, from loaded logs and its unloaded model."""

from __future__ import annotations

import argparse

from hubo_arm.cli import common
from hubo_arm.cli.identify import DATA_INPUTS, add_data_options
from hubo_arm.cli.paths import Input, Output, Paths, declare

# every path option of the subcommand, by role (hubo_arm.cli.paths)
PATHS = Paths(
    inputs=(*DATA_INPUTS, Input("params"), Input("robot", "robot")),
    outputs=(Output("out", suffixes=(".json",)),),
    values=("link",),
)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``payload`` subcommand."""
    parser = subparsers.add_parser(
        "payload",
        help="estimate the payload at a frame from loaded logs and the unloaded params.json",
        description="Read the logs of the loaded robot (every log option of identify), fold "
        "them into one small system over every column of the unloaded model (params.json), "
        "and estimate the payload at FRAME: mass, centre of mass in FRAME and inertia about "
        "it, physically consistent, with standard deviations (the unloaded model's own "
        "uncertainty counted); a point mass when the logs do not see the inertia. Write "
        "payload.json (for 'export --payload' and 'control --payload'). With --known-mass: "
        "the common scale of the drive gains. See docs/guide/real-robot.md.",
    )
    parser.add_argument("--params", required=True,
                        help="the unloaded robot's parameters (params.json of 'hubo-arm identify')")
    add_data_options(parser)
    parser.add_argument("--link", default=None, metavar="FRAME",
                        help="the frame the payload is fixed to (a link or a tool frame of the "
                        "URDF; default: the robot's tool frame)")
    parser.add_argument("--robot", default=None,
                        help="'hubo_arm', a URDF path or an example-robot-data name (default: "
                        "the params file's robot)")
    parser.add_argument("--cutoff", type=float, default=None,
                        help="low-pass cut-off when derivatives are estimated, Hz (default: the "
                        "one params.json was identified with)")
    parser.add_argument("--decimate", type=int, default=None,
                        help="keep every DECIMATE-th sample (default: 10 samples per cut-off "
                        "period when derivatives are estimated, else 1)")
    parser.add_argument("--min-speed", type=float, default=None, metavar="V",
                        help="drop a joint's equations where it moves slower than V rad/s "
                        "(default: as identify, 5 x the velocity noise, at least 0.01)")
    parser.add_argument("--refit-friction", action="store_true",
                        help="fit the friction (fv, fc, f0) again on the loaded logs (a load "
                        "changes friction) and say how much it changed")
    parser.add_argument("--known-mass", type=float, default=None, metavar="KG",
                        help="the payload's known mass: estimate the common scale of the drive "
                        "gains (current to torque) and say how far the given gains are off")
    parser.add_argument("--out", required=True, help="output payload file (payload.json)")
    common.add_output_options(parser)
    parser.set_defaults(func=run)
    declare(parser, PATHS)


# options that change a setting of PayloadSettings (or its LogSettings)
SETTINGS = ("rate", "drive_gains", "torque_source", "gap_factor", "stamps", "velocity_source",
            "columns", "cutoff", "decimate", "min_speed", "known_mass")


def run(args: argparse.Namespace) -> int:
    """Estimate the payload and write payload.json."""
    from hubo_arm.stages.payload import is_warning, run_payload

    given = {name: getattr(args, name) for name in SETTINGS if getattr(args, name) is not None}
    result = run_payload(args.robot, args.params, args.data, args.out, frame=args.link,
                         progress=common.Progress(args), refit_friction=args.refit_friction,
                         **given)
    if args.json:
        common.print_json(result.summary())
    elif not args.quiet:
        com = ", ".join(f"{v:.4g}" for v in result.com)
        if not result.payload_detectable:  # the reason was a warning on stderr already
            print(f"wrote {result.path}: no payload detectable at {result.frame} (fit "
                  f"{result.mass:.3g} +- {result.mass_std:.2g} kg, centre of mass ({com}) m)")
        else:
            print(f"wrote {result.path}: payload at {result.frame} {result.mass:.4g} +- "
                  f"{result.mass_std:.2g} kg, centre of mass ({com}) m, "
                  + ("point mass" if result.point_mass else "inertia identified"))
        for line in result.messages[1:]:
            if not is_warning(line):  # those were warnings on stderr already
                print(line)
    return 0
