"""``hubo-arm validate``: one or more models scored on the same samples of other logs."""

from __future__ import annotations

import argparse
from pathlib import Path

from hubo_arm.cli import common
from hubo_arm.cli.defaults import DEFAULT_CUTOFF, DEFAULT_MOVING_SPEED
from hubo_arm.cli.identify import DATA_INPUTS, add_data_options
from hubo_arm.cli.paths import Input, Output, Paths, declare


def plot_folder(args: argparse.Namespace) -> Path:
    """``--plots``, else 'validation_plots' beside the report, or beside the first
    parameters file ('nominal' names no file)."""
    from hubo_arm.stages.validate import is_nominal

    if args.plots is not None:
        return Path(args.plots)
    params = args.params if isinstance(args.params, list) else [args.params]
    files = [p for p in params if not is_nominal(p)]
    anchor = Path(args.out) if args.out else Path(files[0]) if files else Path("x")
    return anchor.parent / "validation_plots"


# every path option of the subcommand, by role (hubo_arm.cli.paths)
PATHS = Paths(
    inputs=(Input("params"), *DATA_INPUTS, Input("robot", "robot")),
    outputs=(Output("out"), Output("predictions", suffixes=(".csv", ".npz")),
             Output("plots", folder=True, writes=("*.png",), default=plot_folder)),
    values=("joints",),
)

METRICS_HELP = ("RMS error (N m), normalised RMS (error RMS / measured torque RMS), max error "
                "(N m) and the fraction of the measured torque's variance explained")


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``validate`` subcommand."""
    parser = subparsers.add_parser(
        "validate",
        help="score identified parameters on other logs: torque error metrics and plots",
        description="Predict the joint torques of logs with the parameters of params.json (or "
        "several, side by side, on the same samples) and compare them with the raw measured "
        f"torques of every logged row (stale repeats of a row dropped): {METRICS_HELP}, per "
        "joint and pooled, over all samples and over the samples where a joint moves; PNG "
        "plots of measured vs predicted torque and of the error; the predictions in a file.",
    )
    parser.add_argument("--params", required=True, action="append", metavar="FILE",
                        help="parameters file (params.json), or 'nominal' (the URDF's own "
                        "inertials, rotor inertia and <dynamics damping friction>, with an "
                        "exported URDF's sidecar beside it: what export wrote); repeat to "
                        "compare models on the same samples")
    add_data_options(parser)
    parser.add_argument("--cutoff", type=float, default=DEFAULT_CUTOFF, metavar="HZ",
                        help="low-pass of validate's own state estimate (velocities and "
                        "accelerations from the positions or measured velocities; the same "
                        "for every model, whatever cut-off it was identified with; default "
                        f"{DEFAULT_CUTOFF:g} Hz); measured dq_ and ddq_ are used as logged")
    parser.add_argument("--moving-speed", type=float, default=DEFAULT_MOVING_SPEED, metavar="V",
                        help="the 'moving' metrics keep the samples where a joint moves faster "
                        f"than V rad/s (default {DEFAULT_MOVING_SPEED:g})")
    common.add_robot_option(parser, from_file="the (first) params file's robot")
    parser.add_argument("--out", default=None, help="report file (report.json); default: none")
    parser.add_argument("--plots", default=None,
                        help="folder of the PNG plots (default: 'validation_plots' beside the "
                        "report, or beside the first parameters file)")
    parser.add_argument("--predictions", default=None, metavar="FILE",
                        help="write t, the measured tau_<joint>, the states used (q_, dq_, "
                        "ddq_) and pred_<model>_<joint> per model, one row per scored "
                        "sample (.csv or .npz); default: none")
    common.add_output_options(parser)
    parser.set_defaults(func=run)
    declare(parser, PATHS)


def _cell(value: float | None, digits: int = 4) -> str:
    return "-" if value is None else f"{value:.{digits}g}"


def _pooled_rows(name: str, model) -> list[tuple]:
    """A model's pooled rows: one, or with joints in N m and in N one per unit, then the
    unit-free one (RMS and max '-')."""
    if model.overall_by_unit is None:
        return [(name, "N m", model.overall, model.moving.overall)]
    moving = model.moving.overall_by_unit or {}
    return [*[(name, unit, m, moving.get(unit))
              for unit, m in model.overall_by_unit.items()],
            (name, "-", model.overall, model.moving.overall)]


def print_table(report) -> None:
    """One row per joint (one model) or per model (several): the metrics over all samples
    and over the moving samples. On an arm with joints in N m and in N a unit column, and
    the pooled RMS and max per unit (``overall_by_unit``)."""
    several = len(report.models) > 1
    label = "model" if several else "joint"
    units = (report.effort_units or {}).get("joints")
    if units is None:
        print(f"{label:>14} {'RMS (N m)':>10} {'norm. RMS':>9} {'max (N m)':>10} "
              f"{'var. expl.':>10} {'RMS mov.':>10} {'norm. mov.':>10} {'var. mov.':>10}")
    else:
        print(f"{label:>14} {'unit':>4} {'RMS':>10} {'norm. RMS':>9} {'max':>10} "
              f"{'var. expl.':>10} {'RMS mov.':>10} {'norm. mov.':>10} {'var. mov.':>10}")
    if several:
        rows = [row for m in report.models for row in _pooled_rows(m.name, m)]
    else:
        model = report.model
        rows = [(k, (units or {}).get(k, "N m"), v, model.moving.joints[k])
                for k, v in model.joints.items()]
        rows += _pooled_rows("all", model)
    for name, unit, m, mv in rows:
        print(f"{name:>14} " + ("" if units is None else f"{unit:>4} ")
              + f"{_cell(m.rms_error):>10} {_cell(m.normalised_rms, 3):>9} "
              f"{_cell(m.max_error):>10} {_cell(m.variance_explained, 4):>10} "
              f"{_cell(None if mv is None else mv.rms_error):>10} "
              f"{_cell(None if mv is None else mv.normalised_rms, 3):>10} "
              f"{_cell(None if mv is None else mv.variance_explained, 4):>10}")
    samples = report.samples
    stale = sum(f["stale_rows_dropped"] for f in samples["files"])
    states = report.states
    how = (f"estimated, low-pass {states['cutoff_hz']:g} Hz" if states["derivatives"] ==
           "estimated" else f"{states['derivatives']} (dq_, ddq_ as logged)")
    print(f"{report.n_samples} samples (every logged row; {stale} stale rows dropped); "
          f"states {how}; moving: |dq| > {report.moving_speed:g} rad/s")
    if several:
        print("pooled over the joints; per joint: report.json (--out) or --json")
    if units is not None:
        print("joints in N m and in N: RMS and max pooled per unit; the unit-free row pools "
              "the normalised RMS and the variance explained only")
    if report.plots:
        print(f"plots: {', '.join(report.plots)}")
    if report.predictions:
        print(f"predictions: {report.predictions}")


def run(args: argparse.Namespace) -> int:
    """Validate and print the metrics."""
    from hubo_arm.stages.validate import run_validate

    robot = common.load_robot_from_args(args) if args.robot is not None else None
    plot_dir = plot_folder(args)
    report = run_validate(robot, args.params, args.data, out_path=args.out, plot_dir=plot_dir,
                          predictions_path=args.predictions,
                          progress=common.Progress(args), rate=args.rate,
                          drive_gains=args.drive_gains, torque_source=args.torque_source,
                          gap_factor=args.gap_factor, moving_speed=args.moving_speed,
                          cutoff=args.cutoff, stamps=args.stamps,
                          velocity_source=args.velocity_source, columns=args.columns)
    if args.json:
        common.print_json(report.to_json())
    elif not args.quiet:
        print_table(report)
    return 0
