"""``hubo-arm identify``: estimate the base parameters from an experiment data file."""

from __future__ import annotations

import argparse

from hubo_arm.cli import common
from hubo_arm.cli.defaults import (
    COULOMB_SPEEDS,
    CUTOFF_CANDIDATES,
    DEFAULT_FRICTION_MODEL,
    DEFAULT_GAP_FACTOR,
    DEFAULT_MAX_CONDITION,
    FRICTION_MODELS,
)
from hubo_arm.cli.paths import Input, Output, Paths, declare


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
                        "joint (in the order of --joints as typed) or a JSON file "
                        "{\"joint\": gain}: turns current_<joint> columns into torques")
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
                        help=f"friction per joint ({DEFAULT_FRICTION_MODEL}: fv dq + fc "
                        "tanh(dq / v_s) + f0; default: chosen by cross-validation on the log "
                        "among them)")
    parser.add_argument("--friction", action="store_true",
                        help="older flag: viscous and Coulomb friction (--friction-model "
                        "viscous-coulomb)")
    parser.add_argument("--coulomb-speed", type=float, default=None, metavar="V_S",
                        help="rad/s of the smooth sign tanh(dq / v_s); 0: hard sign (default: "
                        "chosen by cross-validation on the log among "
                        f"{', '.join(f'{v:g}' for v in COULOMB_SPEEDS)})")
    parser.add_argument("--min-speed", type=float, default=None, metavar="V",
                        help="drop a joint's equations where it moves slower than V rad/s (and "
                        "one filter period around, and around every velocity reversal); 0 keeps "
                        "all (default: 5 x the velocity noise, at least 0.01)")


# the path options of add_data_options, shared with validate
DATA_INPUTS = (Input("data", "data"), Input("drive_gains", "file-or-value"),
               Input("columns", "file-or-value"))
# every path option of the subcommand, by role (hubo_arm.cli.paths)
PATHS = Paths(
    inputs=(*DATA_INPUTS, Input("robot", "robot")),
    outputs=(Output("out", suffixes=(".json",)),),
    values=("joints",),
)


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
        "params.json. With no options it does what the pipeline's identify step does. See "
        "docs/guide/real-robot.md.",
    )
    add_data_options(parser)
    common.add_robot_option(parser)
    parser.add_argument("--method", default="ridge",
                        choices=("ols", "wls", "ridge", "svd", "physical"),
                        help="estimator (default ridge, the paper's eq. 26 with its weight "
                        "chosen by generalised cross-validation, as in the pipeline)")
    add_friction_options(parser)
    parser.add_argument("--armature", action=argparse.BooleanOptionalAction, default=None,
                        help="identify rotor inertia per joint, Ia_j (default on, as in the "
                        "pipeline; --ideal off)")
    parser.add_argument("--ideal", action="store_true",
                        help="the paper's setting: rigid bodies only (friction model none, no "
                        "rotor inertia), for data of the URDF itself ('measure --ideal'); the "
                        "options above change it")
    parser.add_argument("--epsilon", type=float, default=None,
                        help="ridge parameter (units of W^T W); default: chosen by GCV")
    parser.add_argument("--rtol", type=float, default=None,
                        help="svd: drop singular values below RTOL x the largest (1e-8)")
    parser.add_argument("--prior-weight", type=_prior_weight, default=None,
                        help="physical: weight of the pull toward the nominal (URDF) parameters, "
                        "in noise variances per unit of symmetrised log-det divergence, or "
                        "'auto' (default: chosen by prediction of held-out blocks of the log, "
                        "the runs or, with one run, 5 time windows of it; reported in "
                        "params.json)")
    parser.add_argument("--cutoff", type=float, default=None,
                        help="low-pass cut-off when derivatives are estimated, Hz (default: "
                        "chosen by cross-validation on the log among "
                        f"{', '.join(f'{c:g}' for c in CUTOFF_CANDIDATES)} Hz, those "
                        "below a quarter of the sampling rate)")
    parser.add_argument("--decimate", type=int, default=None,
                        help="keep every DECIMATE-th sample (default: 10 samples per cut-off "
                        "period when derivatives are estimated, else 1)")
    parser.add_argument("--max-cond", type=float, default=DEFAULT_MAX_CONDITION,
                        help="refuse data whose base regressor has a larger condition number "
                        "both as it is and with every column scaled to unit norm (every "
                        "method; well-excited runs give 10-450; above it but not scaled: "
                        "accepted with a warning; 'inf' refuses only a rank-deficient "
                        f"regressor; default {DEFAULT_MAX_CONDITION:.0e})")
    common.add_seed_option(parser)
    parser.add_argument("--out", required=True, help="output parameters file (params.json)")
    common.add_output_options(parser)
    parser.set_defaults(func=run)
    declare(parser, PATHS)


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


# options that change a setting of IdentifySettings (or its LogSettings) when given
SETTINGS = ("method", "friction", "friction_model", "coulomb_speed", "min_speed", "rate",
            "drive_gains", "torque_source", "gap_factor", "stamps", "velocity_source",
            "columns", "armature", "cutoff", "decimate", "seed", "max_cond")


def run(args: argparse.Namespace) -> int:
    """Identify and write params.json."""
    from hubo_arm.stages.identify import run_identify

    # the settings given (None: the default's, or --ideal's); the method options too: the
    # settings refuse one that does not apply to the method (estimators.method_options)
    given = {name: getattr(args, name) for name in SETTINGS if getattr(args, name) is not None}
    options = {"epsilon": args.epsilon, "rtol": args.rtol, "prior_weight": args.prior_weight}
    robot = common.load_robot_from_args(args)
    summary = run_identify(robot, args.data, args.out, ideal=args.ideal,
                           progress=common.Progress(args), **given, **options)
    if args.json:
        common.print_json(summary.summary())
    elif not args.quiet:
        from hubo_arm.input_checks import units_of

        print_summary(summary, dict(zip(robot.joint_names, units_of(robot), strict=True)))
    return 0


def unit_words(units: dict[str, dict[str, str]] | None, kind: str) -> str:
    """The unit of ``kind`` (``velocity``, ``effort``) for the joints ``units`` (joint ->
    units): the one unit they share, else the revolute one with the prismatic joints'
    named (``rad/s (m/s for j2)``); revolute units when unknown."""
    from identification.urdf.checks import joint_units

    units = units or {}
    common_unit = joint_units("revolute")[kind]
    others: dict[str, list[str]] = {}
    for name, unit in units.items():
        if unit[kind] != common_unit:
            others.setdefault(unit[kind], []).append(name)
    if others and len(others[next(iter(others))]) == len(units):
        return next(iter(others))  # every joint prismatic
    return common_unit + "".join(f" ({unit} for {', '.join(names)})"
                                 for unit, names in others.items())


def print_summary(result, units: dict[str, dict[str, str]] | None = None) -> None:
    """The identification in a few lines (``result``: an ``IdentifyResult``; ``units``:
    joint -> its units, revolute ones when not given); one line per setting chosen by
    cross-validation."""
    from hubo_arm.stages.settings_choice import choice_line
    from identification.estimation.estimators import POORLY_IDENTIFIED_PERCENT

    kinds = list((units or {}).values())
    mixed = len({u["effort"] for u in kinds}) > 1
    rms = ", ".join(("-" if v is None else f"{v:.3g}")
                    + (f" {kinds[k]['effort']}" if mixed and k < len(kinds) else "")
                    for k, v in enumerate(result.residual_rms))
    print(f"wrote {result.path}: {result.n_base} base parameters by "
          f"{result.method} from {result.n_samples} samples, condition number "
          f"{result.condition_number:.4g}, residual RMS"
          + ("" if mixed else f" ({unit_words(units, 'effort')})") + f" [{rms}]")
    estimator = result.estimator
    if result.method == "physical":
        check = result.plausibility
        flags = len(check["flags"])
        print(f"physical: prior weight {estimator['prior_weight']:.4g} ({estimator['weight_rule']}"
              + (f", {estimator['heldout_from']}" if estimator.get("heldout_blocks") else "")
              + f"), solver {estimator['solver_status']}; total moving mass "
              f"{check['total_mass']:.4g} kg (prior {check['prior_total_mass']:.4g} kg), "
              + (f"{flags} plausibility flag(s) (warnings above)" if flags else "plausible"))
    if result.settings_selection is not None:
        for choice in result.settings_selection.choices:
            print(choice_line(choice))
    speed = unit_words(units, "velocity")
    print(f"friction {result.friction_model}, Coulomb speed "
          f"{result.coulomb_speed:.3g} {speed}, min speed {result.min_speed:.3g} {speed}; "
          + "; ".join(f"{f['file']}: {f['rows']} samples" for f in result.files))
    poorly = result.poorly_identified
    if poorly:
        print(f"{len(poorly)} base parameters poorly identified (relative std above "
              f"{POORLY_IDENTIFIED_PERCENT:g} %): {', '.join(poorly[:8])}"
              + (" ..." if len(poorly) > 8 else ""))
    if estimator.get("dropped"):
        print(f"svd kept rank {estimator['rank']} of {result.n_base} (truncated condition "
              f"number {estimator['truncated_condition_number']:.4g})")
