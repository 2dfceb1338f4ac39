"""Options and output helpers shared by every subcommand."""

from __future__ import annotations

import argparse
import sys
from typing import Any


def add_robot_option(parser: argparse.ArgumentParser, from_file: str | None = None) -> None:
    """``--robot``: ``hubo_arm``, a URDF path or an example-robot-data name; ``from_file``
    names the input whose robot is the default instead (``--robot`` then defaults to
    None)."""
    default = "'hubo_arm' (default)" if from_file is None else "'hubo_arm'"
    parser.add_argument(
        "--robot",
        default="hubo_arm" if from_file is None else None,
        help=f"{default}, a URDF path, or an example-robot-data robot such as panda, ur5, "
        "talos_left_arm, kinova" + ("" if from_file is None else
                                    f"; default: {from_file}"),
    )
    parser.add_argument(
        "--joints",
        default=None,
        help="comma-separated joint names to keep (others locked); default: the arm joints",
    )


def seed_value(text: str) -> int:
    """A ``--seed`` value: a non-negative integer (numpy's Generator takes no other)."""
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError(f"seed must be a non-negative integer, got {text}")
    return value


def add_seed_option(parser: argparse.ArgumentParser, default: int = 0) -> None:
    """``--seed``: the seed of every random choice of the stage."""
    parser.add_argument(
        "--seed", type=seed_value, default=default,
        help="seed of every random choice (a non-negative integer)"
    )


def add_output_options(parser: argparse.ArgumentParser) -> None:
    """``--quiet`` (no progress) and ``--json`` (machine-readable summary on stdout)."""
    parser.add_argument("--quiet", action="store_true", help="print no progress")
    parser.add_argument("--json", action="store_true", help="print a JSON summary on stdout")


def joints_arg(args: argparse.Namespace) -> list[str] | None:
    """The ``--joints`` option as a list, or None."""
    value = getattr(args, "joints", None)
    if not value:
        return None
    return [name.strip() for name in value.split(",") if name.strip()]


def load_robot_from_args(args: argparse.Namespace):
    """The robot named by ``--robot`` and ``--joints``."""
    from hubo_arm.robot import load_robot

    return load_robot(args.robot, joints=joints_arg(args))


class Progress:
    """Progress lines on stderr, silenced by ``--quiet`` or ``--json``."""

    def __init__(self, args: argparse.Namespace | None = None, enabled: bool | None = None):
        if enabled is None:
            enabled = not (getattr(args, "quiet", False) or getattr(args, "json", False))
        self.enabled = enabled

    def __call__(self, message: str) -> None:
        if self.enabled:
            print(message, file=sys.stderr, flush=True)


def print_json(obj: Any) -> None:
    """Print ``obj`` as JSON on stdout."""
    from identification.io.json_file import dumps

    print(dumps(obj))


def fail(exc: BaseException) -> None:
    """Print an exception as one line: ``hubo-arm: error: <message>``."""
    if isinstance(exc, OSError) and exc.strerror and exc.filename:
        # "[Errno 17] File exists: 'x'" -> "x: file exists"
        text = f"{exc.filename}: {exc.strerror[0].lower()}{exc.strerror[1:]}"
        print(f"hubo-arm: error: {text}", file=sys.stderr)
        return
    message = str(exc).strip().splitlines()
    text = " ".join(line.strip() for line in message) if message else type(exc).__name__
    if isinstance(exc, FileNotFoundError) and exc.filename and str(exc.filename) not in text:
        text = f"{text}: {exc.filename}"
    if isinstance(exc, KeyError):
        text = f"missing key {text}"
    print(f"hubo-arm: error: {text}", file=sys.stderr)
