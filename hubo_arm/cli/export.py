"""``hubo-arm export``: write the robot's URDF with the identified parameters."""

from __future__ import annotations

import argparse

from hubo_arm.cli import common
from hubo_arm.cli.paths import Input, Output, Paths, beside, declare

# every path option of the subcommand, by role (hubo_arm.cli.paths)
PATHS = Paths(
    inputs=(Input("robot", "robot"), Input("params"), Input("payload")),
    outputs=(Output("out", suffixes=(".urdf",), also=beside(".dynamics.json")),),
)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``export`` subcommand."""
    parser = subparsers.add_parser(
        "export",
        help="write a URDF with the identified masses, CoMs, inertias, friction, armature",
        description="Read params.json (a physically consistent standard_estimate, e.g. from "
        "'identify --method physical') and write the robot's URDF with the identified inertial "
        "parameters of every moving link (inertia about the CoM), <dynamics damping friction> "
        "and the rotor inertia as <dynamics armature> (not standard URDF); what no URDF "
        "field holds (friction offsets f0, the Coulomb smoothing speed, the rotor inertia) goes "
        "into a sidecar JSON beside it. A physically inconsistent estimate is refused, naming "
        "the link and the violated condition; an implausible one (masses against the URDF's) "
        "is written and warned about.",
    )
    parser.add_argument("--params", required=True, help="parameters file (params.json)")
    parser.add_argument("--robot", default=None,
                        help="'hubo_arm', a URDF path or an example-robot-data name "
                        "(default: the params file's robot)")
    parser.add_argument("--payload", default=None, metavar="payload.json",
                        help="attach the payload of this file ('hubo-arm payload') to its "
                        "frame: the URDF of the loaded robot")
    parser.add_argument("--out", required=True, help="output URDF (identified.urdf; the sidecar "
                        "identified.urdf.dynamics.json is written beside it)")
    common.add_output_options(parser)
    parser.set_defaults(func=run)
    declare(parser, PATHS)


def run(args: argparse.Namespace) -> int:
    """Export and print a one-line summary (or JSON)."""
    from hubo_arm.stages.export import run_export

    summary = run_export(args.robot, args.params, args.out, progress=common.Progress(args),
                         payload_path=args.payload)
    if args.json:
        common.print_json(summary.summary())
    elif not args.quiet:
        masses = ", ".join(f"{m:.3g}" for m in summary.masses)
        payload = summary.payload
        print(f"wrote {summary.urdf}: {len(summary.joint_names)} links, masses (kg) "
              f"[{masses}], total {summary.total_mass:.3g} kg"
              + ("" if payload is None else
                 f" (with the payload of {payload['file']}, {payload['mass']:.4g} kg at "
                 f"{payload['frame']})"))
        print(f"in the URDF: {', '.join(summary.in_urdf)}; in the sidecar {summary.sidecar}: "
              f"{', '.join(summary.in_sidecar)}")
        flags = len((summary.plausibility or {}).get("flags", []))
        if flags:
            print(f"{flags} plausibility flag(s), warned above: the file is written as "
                  "identified")
    return 0
