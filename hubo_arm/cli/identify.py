"""``hubo-arm identify``: estimate the base parameters from an experiment data file."""

from __future__ import annotations

import argparse

from hubo_arm.cli import common
from hubo_arm.cli.defaults import (
    DEFAULT_CUTOFF,
    DEFAULT_FRICTION_MODEL,
    DEFAULT_GAP_FACTOR,
    DEFAULT_MAX_CONDITION,
    FRICTION_MODELS,
)


def add_data_options(parser: argparse.ArgumentParser) -> None:
    """``--data`` (repeatable, with @T0:T1 windows), ``--rate``, ``--drive-gains``,
    ``--torque-source``, ``--gap-factor``: shared by identify and validate."""
    parser.add_argument("--data", required=True, action="append", metavar="FILE[@T0:T1]",
                        help="robot log (.csv or .npz); repeat for several runs, each filtered "
                        "on its own; @T0:T1 keeps only T0 <= t <= T1 s (either side may be "
                        "omitted; seconds after the first stamp when the stamps are dates); "
                        "q.csv+tau.csv: one run in several files, joined by their stamps")
    parser.add_argument("--rate", type=float, default=None, metavar="HZ",
                        help="resample the logs at this rate (default: 1 / the median time step); "
                        "for a log without a time column: its sampling rate (stamps k / HZ)")
    parser.add_argument("--drive-gains", default=None, metavar="G1,...,Gn",
                        help="N m per A on the joint side (torque constant x gear ratio), one per "
                        "joint or a JSON file {\"joint\": gain}: turns current_<joint> columns "
                        "into torques")
    parser.add_argument("--torque-source", default="auto", choices=("auto", "tau", "current"),
                        help="with both tau_ and current_ columns: which to use (auto: tau_)")
    parser.add_argument("--stamps", default="auto", choices=("auto", "measured", "clock"),
                        help="time stamps: measured (samples taken at the stamped times), clock "
                        "(taken on a regular clock, stamped with noise: the fitted clock is used) "
                        "or auto (clock when the stamps fit one; default)")
    parser.add_argument("--velocity-source", default="auto",
                        choices=("auto", "measured", "positions"),
                        help="with measured dq_ columns: take each joint's velocity and "
                        "acceleration from them (measured), from the positions, or from "
                        "whichever leaves less noise, measured in the log (auto; default)")
    parser.add_argument("--columns", default=None, metavar="MAP",
                        help="the log's own column names and units: "
                        "'t=timestamp*1e-9,q_{joint}=actual_q_{index},current_{joint}="
                        "actual_current_{index}*-1' ({joint}: URDF joint name, {index} from 0, "
                        "{number} from 1; *factor converts units or signs) or a JSON file of "
                        "the same pairs")
    parser.add_argument("--gap-factor", type=float, default=DEFAULT_GAP_FACTOR,
                        help="a time step longer than this many median steps splits a log into "
                        f"segments (default {DEFAULT_GAP_FACTOR:g})")


def add_friction_options(parser: argparse.ArgumentParser) -> None:
    """``--friction-model``, ``--friction`` (old), ``--coulomb-speed``, ``--min-speed``."""
    parser.add_argument("--friction-model", default=None, choices=FRICTION_MODELS,
                        help=f"friction per joint (default {DEFAULT_FRICTION_MODEL}: fv dq + fc "
                        "tanh(dq / v_s) + f0)")
    parser.add_argument("--friction", action="store_true",
                        help="older flag: viscous and Coulomb friction (--friction-model "
                        "viscous-coulomb)")
    parser.add_argument("--coulomb-speed", type=float, default=None, metavar="V_S",
                        help="rad/s of the smooth sign tanh(dq / v_s); 0: hard sign (default: 3 x "
                        "the velocity noise measured in the data)")
    parser.add_argument("--min-speed", type=float, default=None, metavar="V",
                        help="drop a joint's equations where it moves slower than V rad/s (and "
                        "one filter period around, and around every velocity reversal); 0 keeps "
                        "all (default: 5 x the velocity noise, at least 0.01)")


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``identify`` subcommand."""
    parser = subparsers.add_parser(
        "identify",
        help="estimate the base inertial parameters and friction from robot logs",
        description="Read one or more logs (CSV or NPZ: t, q_<joint>, optional dq_/ddq_, "
        "tau_<joint> or current_<joint> with --drive-gains), resample jittery stamps onto a "
        "uniform grid, split at gaps, estimate missing velocities and accelerations "
        "(zero-phase low-pass then central differences), build the observation matrix with "
        "the friction model, compute the base parameters and estimate them; write "
        "params.json. See docs/guide/real-robot.md.",
    )
    add_data_options(parser)
    common.add_robot_option(parser)
    parser.add_argument("--method", default="ridge",
                        choices=("ols", "wls", "ridge", "svd", "physical"),
                        help="estimator (default ridge, the paper's eq. 26 with its weight "
                        "chosen by generalised cross-validation, as in the pipeline)")
    add_friction_options(parser)
    parser.add_argument("--armature", action="store_true",
                        help="identify rotor inertia per joint (Ia_j)")
    parser.add_argument("--epsilon", type=float, default=None,
                        help="ridge parameter (units of W^T W); default: chosen by GCV")
    parser.add_argument("--rtol", type=float, default=None,
                        help="svd: drop singular values below RTOL x the largest (1e-8)")
    parser.add_argument("--prior-weight", type=_prior_weight, default=None,
                        help="physical: weight of the pull toward the nominal (URDF) parameters, "
                        "in noise variances per unit of log-det divergence, or 'auto' (default: "
                        "the largest weight whose fit stays within one noise variance of the "
                        "best physically consistent fit; reported in params.json)")
    parser.add_argument("--cutoff", type=float, default=DEFAULT_CUTOFF,
                        help=f"low-pass cut-off when derivatives are estimated, Hz "
                        f"(default {DEFAULT_CUTOFF:g})")
    parser.add_argument("--decimate", type=int, default=None,
                        help="keep every DECIMATE-th sample (default: 10 samples per cut-off "
                        "period when derivatives are estimated, else 1)")
    parser.add_argument("--max-cond", type=float, default=DEFAULT_MAX_CONDITION,
                        help="refuse data whose base regressor has a larger condition number "
                        "(every method; well-excited runs give 10-450; 'inf' refuses only a "
                        f"rank-deficient regressor; default {DEFAULT_MAX_CONDITION:.0e})")
    common.add_seed_option(parser)
    parser.add_argument("--out", required=True, help="output parameters file (params.json)")
    common.add_output_options(parser)
    parser.set_defaults(func=run)


def _prior_weight(text: str) -> float | None:
    """``--prior-weight``: 'auto' (None) or a positive finite number."""
    if text.strip().lower() == "auto":
        return None
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number or 'auto', got '{text}'") from None
    if not (value > 0 and value != float("inf")):
        raise argparse.ArgumentTypeError(f"must be a positive number or 'auto', got {text}")
    return value


def run(args: argparse.Namespace) -> int:
    """Identify and write params.json."""
    from hubo_arm.errors import HuboArmError
    from hubo_arm.stages.identify import run_identify

    options = {}
    if args.epsilon is not None:
        if args.method != "ridge":
            raise HuboArmError("--epsilon applies to --method ridge only")
        options["epsilon"] = args.epsilon
    if args.rtol is not None:
        if args.method != "svd":
            raise HuboArmError("--rtol applies to --method svd only")
        options["rtol"] = args.rtol
    if args.prior_weight is not None:
        if args.method != "physical":
            raise HuboArmError("--prior-weight applies to --method physical only")
        options["prior_weight"] = args.prior_weight
    if args.friction and args.friction_model not in (None, "viscous-coulomb"):
        raise HuboArmError(f"--friction means --friction-model viscous-coulomb; it contradicts "
                           f"--friction-model {args.friction_model}")
    robot = common.load_robot_from_args(args)
    summary = run_identify(
        robot,
        args.data,
        args.out,
        method=args.method,
        friction=args.friction,
        friction_model=args.friction_model,
        coulomb_speed=args.coulomb_speed,
        min_speed=args.min_speed,
        rate=args.rate,
        drive_gains=args.drive_gains,
        torque_source=args.torque_source,
        gap_factor=args.gap_factor,
        stamps=args.stamps,
        velocity_source=args.velocity_source,
        columns=args.columns,
        armature=args.armature,
        cutoff=args.cutoff,
        decimate=args.decimate,
        seed=args.seed,
        max_cond=args.max_cond,
        progress=common.Progress(args),
        **options,
    )
    if args.json:
        common.print_json(summary)
    elif not args.quiet:
        rms = ", ".join(f"{v:.3g}" for v in summary["residual_rms"])
        print(f"wrote {summary['params']}: {summary['n_base']} base parameters by "
              f"{summary['method']} from {summary['n_samples']} samples, condition number "
              f"{summary['condition_number']:.4g}, residual RMS (N m) [{rms}]")
        if args.method == "physical":
            how = "automatic" if summary["prior_weight_automatic"] else "given"
            print(f"prior weight {summary['prior_weight']:.4g} ({how}), fit "
                  f"{summary['fit_excess']:.3g} noise variances above least squares")
        print(f"friction {summary['friction_model']}, Coulomb speed "
              f"{summary['coulomb_speed']:.3g} rad/s, min speed {summary['min_speed']:.3g} rad/s; "
              + "; ".join(f"{f['file']}: {f['rows']} samples" for f in summary["files"]))
        if summary["poorly_identified"]:
            print(f"{len(summary['poorly_identified'])} base parameters have a relative std above "
                  f"20 %: {', '.join(summary['poorly_identified'][:8])}"
                  + (" ..." if len(summary["poorly_identified"]) > 8 else ""))
        if summary.get("dropped"):
            print(f"svd kept rank {summary['rank']} of {summary['n_base']} (truncated condition "
                  f"number {summary['truncated_condition_number']:.4g})")
    return 0
