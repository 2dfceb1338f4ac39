"""``hubo-arm identify``: estimate the base parameters from an experiment data file."""

from __future__ import annotations

import argparse

from hubo_arm.cli import common
from hubo_arm.cli.defaults import DEFAULT_CUTOFF, DEFAULT_MAX_CONDITION


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``identify`` subcommand."""
    parser = subparsers.add_parser(
        "identify",
        help="estimate the base inertial parameters (and friction) from a data file",
        description="Read a data file (CSV or NPZ: t, q_<joint>, optional dq_/ddq_, tau_<joint>), "
        "estimate missing velocities and accelerations (zero-phase low-pass then central "
        "differences), build the observation matrix, compute the base parameters and estimate "
        "them; write params.json.",
    )
    parser.add_argument("--data", required=True, help="experiment data file (.csv or .npz)")
    common.add_robot_option(parser)
    parser.add_argument("--method", default="ols",
                        choices=("ols", "wls", "ridge", "svd", "physical"),
                        help="estimator (default ols)")
    parser.add_argument("--friction", action="store_true",
                        help="identify viscous and Coulomb friction per joint (fv_j, fc_j)")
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
    robot = common.load_robot_from_args(args)
    summary = run_identify(
        robot,
        args.data,
        args.out,
        method=args.method,
        friction=args.friction,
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
        if summary.get("dropped"):
            print(f"svd kept rank {summary['rank']} of {summary['n_base']} (truncated condition "
                  f"number {summary['truncated_condition_number']:.4g})")
    return 0
