"""``hubo-arm pipeline``: every stage in order into one folder, then the run report."""

from __future__ import annotations

import argparse
import sys

from hubo_arm.cli import common
from hubo_arm.cli.paths import Input, Output, Paths, declare


def _written() -> tuple[str, ...]:
    """What the pipeline writes in its folder: the files of the layout, all of its folders."""
    from hubo_arm.layout import LAYOUT

    return tuple(path if "." in path.rsplit("/", 1)[-1] else f"{path}/**"
                 for path in LAYOUT.values())


# every path option of the subcommand, by role (hubo_arm.cli.paths)
PATHS = Paths(
    inputs=(Input("robot", "robot"),),
    outputs=(Output("out", folder=True, writes=_written),),
    values=("joints",),
)


def register(subparsers) -> None:
    """Add the ``pipeline`` subcommand."""
    parser = subparsers.add_parser(
        "pipeline",
        help="run excite, measure, identify, validate, control, view and the report",
        description=(
            "Run the whole method on one robot into one folder: optimise the excitation "
            "trajectory (and evaluate the paper's Table III one), simulate the measurements "
            "on it and on a random test trajectory, identify the base parameters, validate "
            "them on both data sets, run the adaptive controller from the identified and "
            "from zero parameters, write the 3-D animations (view/*.html) and the report "
            "(report.md, report.html with the figures embedded). Each stage's files keep "
            "stable names, so any stage can be re-run alone with its own subcommand."
        ),
    )
    common.add_robot_option(parser)
    parser.add_argument("--out", default="hubo_arm_run", metavar="DIR",
                        help="output folder, created if missing; its stage files are overwritten "
                        "(default: hubo_arm_run)")
    parser.add_argument("--quick", action="store_true",
                        help="a much smaller run (3 harmonics over 4 s, 8 particles, at "
                        "most 25 swarm iterations (fewer once the trajectory is 10 times "
                        "better conditioned than identify accepts), 50 Hz or faster so that "
                        "every base parameter gets 5 samples, 0.5 s of control) for tests and "
                        "a first look: every stage and every file of a default run, in a "
                        "fraction of its time")
    parser.add_argument("--ideal", "--noise-free", dest="ideal", action="store_true",
                        help="the paper's simulation, as 'measure --ideal' and 'identify "
                        "--ideal' give it: the URDF's own dynamics, no friction, exact "
                        "torques, velocities and accelerations (default: the stages' "
                        "defaults, 0.05 N m torque noise, 1e-4 rad position noise, "
                        "derivatives estimated from the positions, the robot's simulated "
                        "hand, 0.25 kg on HUBO, and joint friction, a 0.25 N m offset and "
                        "rotor inertia, which the URDF lacks)")
    common.add_seed_option(parser)
    common.add_output_options(parser)
    parser.set_defaults(func=run)
    declare(parser, PATHS)


def run(args: argparse.Namespace) -> int:
    """Run the pipeline; print where the report is (or the manifest as JSON). Exit code 1
    (one line on stderr naming them) when an optional stage failed: the report and the
    other stages' files are written, but the run is not complete."""
    from hubo_arm.pipeline import run_pipeline

    robot = common.load_robot_from_args(args)
    manifest = run_pipeline(robot, args.out, quick=args.quick, seed=args.seed,
                            progress=common.Progress(args), ideal=args.ideal)
    if args.json:
        common.print_json(manifest)
    elif not args.quiet:
        for name, entry in manifest["stages"].items():
            print(f"{name:>22}  {entry['seconds']:7.2f} s  {entry['status']}")
        print(f"total {manifest['seconds']:.1f} s; report: {manifest['report']['markdown']} "
              f"and {manifest['report']['html']}")
    failed = [f"{name} ({entry['status'][len('failed: '):]})"
              for name, entry in manifest["stages"].items()
              if str(entry["status"]).startswith("failed")]
    if failed:
        print(f"hubo-arm: error: pipeline: {len(failed)} stage(s) failed: {'; '.join(failed)}; "
              f"the report has the rest ({manifest['report']['markdown']})", file=sys.stderr)
        return 1
    return 0
