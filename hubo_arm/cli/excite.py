"""``hubo-arm excite``: optimise an excitation trajectory (or write the paper's) to traj.json."""

from __future__ import annotations

import argparse

from hubo_arm.cli import common
from hubo_arm.cli.defaults import (
    CRITERIA,
    DEFAULT_ACCEL_LIMIT,
    DEFAULT_FRICTION_MODEL,
    DEFAULT_ITERATIONS,
    DEFAULT_MAX_COND,
    DEFAULT_MIN_DISTANCE,
    DEFAULT_RESTARTS,
    DEFAULT_SAMPLES,
    FRICTION_MODELS,
    PAPER_TARGET_COND,
)
from hubo_arm.cli.paths import Input, Output, Paths, declare, with_suffix


class _DefaultsHelp(argparse.ArgumentDefaultsHelpFormatter):
    """Shows "(default: ...)" only for options with a value default not already in the help."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if action.default in (None, False, argparse.SUPPRESS) or "default" in text:
            return text
        return super()._get_help_string(action)


# every path option of the subcommand, by role (hubo_arm.cli.paths)
PATHS = Paths(
    inputs=(Input("robot", "robot"), Input("obstacles")),
    outputs=(Output("out", suffixes=(".json",), also=with_suffix(".png", unless="no_plot")),),
    values=("joints", "criterion", "preset", "allow_pair", "friction_model"),
)


def register(subparsers) -> None:
    """Add the ``excite`` subcommand."""
    parser = subparsers.add_parser(
        "excite",
        help="optimise a rest-to-rest Fourier excitation trajectory (particle swarm)",
        description="Optimise a finite Fourier series excitation trajectory (eq. 18) that "
        "starts and ends at rest, with the particle swarm (eq. 1-2), minimising the "
        "condition number of the base regressor (eq. 19) under position, velocity, "
        "acceleration and torque limits, clear of the robot's own body and of the "
        "obstacles of --obstacles; writes traj.json and a PNG next to it.",
        formatter_class=_DefaultsHelp,
    )
    common.add_robot_option(parser)
    parser.add_argument("--harmonics", type=int, default=5, help="number of harmonics N")
    parser.add_argument("--period", type=float, default=10.0,
                        help="period T = 2 pi / omega_f (s)")
    parser.add_argument("--particles", type=int, default=50, help="swarm size")
    parser.add_argument("--iterations", type=int, default=DEFAULT_ITERATIONS,
                        help="swarm iterations (the swarm also stops on stagnation; the "
                        "pipeline's budget)")
    parser.add_argument("--restarts", type=int, default=DEFAULT_RESTARTS,
                        help="independent swarms sharing the first 30 %% of the iterations; "
                        "the best points of the best two start a CMA-ES polish each, and "
                        "the better one takes the rest (docs/benchmarks/excitation.md)")
    parser.add_argument("--no-scale-to-limits", action="store_true",
                        help="evaluate the candidates as the swarm moves them, instead of "
                        "scaling each joint's motion to its position, velocity and "
                        "acceleration limits first")
    parser.add_argument("--target-cond", type=float, default=0.0,
                        help="stop once the criterion is below this (cond, cond-scaled; the "
                        f"paper's is {PAPER_TARGET_COND:g}); default 0: no target, run to "
                        "--iterations or stagnation, as the pipeline does")
    parser.add_argument("--max-cond", type=float, default=DEFAULT_MAX_COND,
                        help="refuse a result whose base regressor (sampled at the "
                        "identification rate) has a larger condition number (inf: never)")
    parser.add_argument("--criterion", default="cond", metavar="{" + ",".join(CRITERIA) + "}",
                        help="cond: condition number of the base regressor (eq. 19); "
                        "cond-scaled: with unit-norm columns; logdet: -log det(Wb^T Wb / n)")
    parser.add_argument("--accel-limit", type=float, default=DEFAULT_ACCEL_LIMIT,
                        help="joint acceleration limit |qdd| (rad/s^2), every joint")
    parser.add_argument("--samples", type=int, default=DEFAULT_SAMPLES,
                        help="samples per period of the optimisation grid")
    parser.add_argument("--preset", default=None, metavar="{paper-table3}",
                        help="write a built-in trajectory instead of optimising "
                        "(paper-table3: the paper's Table III, HUBO only)")
    parser.add_argument("--obstacles", default=None, metavar="FILE",
                        help="JSON file of obstacles in the base frame (m): {'obstacles': "
                        "[{'type': 'box', 'size': [x, y, z], 'position': [x, y, z]}, "
                        "{'type': 'sphere', 'radius': r, 'position': [x, y, z]}, "
                        "{'type': 'halfspace', 'normal': [0, 0, 1], 'offset': z}]} "
                        "(a half-space is the solid normal . p <= offset, e.g. the floor)")
    parser.add_argument("--min-distance", type=float, default=DEFAULT_MIN_DISTANCE,
                        help="smallest distance (m) kept between non-adjacent bodies and to "
                        "every obstacle, at every sample")
    parser.add_argument("--friction-model", default=DEFAULT_FRICTION_MODEL,
                        choices=FRICTION_MODELS,
                        help="friction columns the criterion covers beyond the rigid body "
                        "(identify's; none: the rigid body's only, the paper's)")
    parser.add_argument("--armature", action=argparse.BooleanOptionalAction, default=True,
                        help="the criterion covers the rotor-inertia columns too (identify's "
                        "default)")
    parser.add_argument("--allow-pair", action="append", default=[], metavar="LINK_A,LINK_B",
                        help="let two links (or geometries, or an obstacle) come closer than "
                        "--min-distance: the pair is not checked (repeatable; also the "
                        "obstacle file's 'allowed_pairs': [[LINK_A, LINK_B], ...])")
    parser.add_argument("--no-collision", action="store_true",
                        help="no distance constraint (the robot's own body and obstacles "
                        "are not checked)")
    parser.add_argument("--jobs", type=int, default=None,
                        help="processes evaluating the swarm (default: all cores; the result "
                        "does not depend on it)")
    parser.add_argument("--no-plot", action="store_true", help="do not write the PNG")
    parser.add_argument("--allow-limit-violation", action="store_true",
                        help="write a trajectory (e.g. a preset) that leaves the robot's "
                        "position, velocity, acceleration or effort limits or its clearances, "
                        "with a warning (written into the file too), instead of an error")
    common.add_seed_option(parser)
    common.add_output_options(parser)
    parser.add_argument("--out", required=True,
                        help="output trajectory file, ending in .json (e.g. traj.json); the "
                        "plot goes next to it as <name>.png")
    parser.set_defaults(func=run)
    declare(parser, PATHS)


def run(args: argparse.Namespace) -> int:
    """Run the stage; exit code 0."""
    from hubo_arm.stages.excite import run_excite
    from identification.excitation.collision import parse_pair

    robot = common.load_robot_from_args(args)
    allow_pairs = tuple(parse_pair(text) for text in args.allow_pair)
    summary = run_excite(
        robot,
        args.out,
        harmonics=args.harmonics,
        period=args.period,
        particles=args.particles,
        iterations=args.iterations,
        target_cond=args.target_cond or None,
        criterion=args.criterion,
        seed=args.seed,
        preset=args.preset,
        progress=common.Progress(args),
        accel_limit=args.accel_limit,
        n_samples=args.samples,
        plot=not args.no_plot,
        max_cond=args.max_cond,
        collision=not args.no_collision,
        min_distance=args.min_distance,
        obstacles=args.obstacles,
        jobs=args.jobs,
        restarts=args.restarts,
        scale_to_limits=not args.no_scale_to_limits,
        allow_pairs=allow_pairs,
        friction_model=args.friction_model,
        armature=args.armature,
        allow_limit_violation=args.allow_limit_violation,
    )
    if args.json:
        common.print_json(summary.summary())
    return 0
