"""``hubo-arm validate``: predicted against measured torque on another data file."""

from __future__ import annotations

import argparse
from pathlib import Path

from hubo_arm.cli import common
from hubo_arm.cli.defaults import DEFAULT_MOVING_SPEED
from hubo_arm.cli.identify import DATA_INPUTS, add_data_options
from hubo_arm.cli.paths import Input, Output, Paths, declare


def plot_folder(args: argparse.Namespace) -> Path:
    """``--plots``, else 'validation_plots' beside the report, or beside the parameters."""
    if args.plots is not None:
        return Path(args.plots)
    anchor = Path(args.out) if args.out else Path(args.params)
    return anchor.parent / "validation_plots"


# every path option of the subcommand, by role (hubo_arm.cli.paths)
PATHS = Paths(
    inputs=(Input("params"), *DATA_INPUTS, Input("robot", "robot")),
    outputs=(Output("out"), Output("plots", folder=True, writes=("*.png",), default=plot_folder)),
    values=("joints",),
)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``validate`` subcommand."""
    parser = subparsers.add_parser(
        "validate",
        help="check identified parameters on another data file: torque error metrics and plots",
        description="Predict the joint torques of a data file with the parameters of params.json "
        "and compare them with the measured torques: per-joint RMS and max error (N m), "
        "normalised RMS (error RMS / measured torque RMS) and relative error (max error / max "
        "|measured torque|); PNG plots of measured vs estimated torque and of the error.",
    )
    parser.add_argument("--params", required=True, help="parameters file (params.json)")
    add_data_options(parser)
    parser.add_argument("--moving-speed", type=float, default=DEFAULT_MOVING_SPEED, metavar="V",
                        help="the 'moving' metrics keep the samples where a joint moves faster "
                        f"than V rad/s (default {DEFAULT_MOVING_SPEED:g})")
    common.add_robot_option(parser)
    parser.set_defaults(robot=None)
    parser.add_argument("--out", default=None, help="report file (report.json); default: none")
    parser.add_argument("--plots", default=None,
                        help="folder of the PNG plots (default: 'validation_plots' beside the "
                        "report, or beside the parameters file)")
    common.add_output_options(parser)
    parser.set_defaults(func=run)
    declare(parser, PATHS)


def run(args: argparse.Namespace) -> int:
    """Validate and print the per-joint metrics."""
    from hubo_arm.stages.validate import run_validate

    robot = common.load_robot_from_args(args) if args.robot is not None else None
    plot_dir = plot_folder(args)
    report = run_validate(robot, args.params, args.data, out_path=args.out, plot_dir=plot_dir,
                          progress=common.Progress(args), rate=args.rate,
                          drive_gains=args.drive_gains, torque_source=args.torque_source,
                          gap_factor=args.gap_factor, moving_speed=args.moving_speed,
                          stamps=args.stamps, velocity_source=args.velocity_source,
                          columns=args.columns)
    if args.json:
        common.print_json(report.to_json())
    elif not args.quiet:
        print(f"{'joint':>14} {'RMS (N m)':>11} {'max (N m)':>11} {'norm. RMS':>10} "
              f"{'rel. err':>10} {'RMS moving':>11} {'norm. mov.':>10}")
        moving = report.moving
        rows = [(k, v, moving.joints[k]) for k, v in report.joints.items()]
        rows.append(("all", report.overall, moving.overall))
        for name, m, mv in rows:
            nrms = "-" if m.normalised_rms is None else f"{m.normalised_rms:.3g}"
            rel = "-" if m.relative_error is None else f"{m.relative_error:.3g}"
            mrms = "-" if mv is None else f"{mv.rms_error:.4g}"
            mnorm = "-" if mv is None or mv.normalised_rms is None else \
                f"{mv.normalised_rms:.3g}"
            print(f"{name:>14} {m.rms_error:11.4g} {m.max_error:11.4g} {nrms:>10} "
                  f"{rel:>10} {mrms:>11} {mnorm:>10}")
        print(f"moving: |dq| > {report.moving_speed:g} rad/s")
        print(f"plots: {', '.join(report.plots)}")
    return 0
