"""``hubo-arm`` command line: one subcommand per pipeline stage.

Each module in this package that defines ``register(subparsers)`` adds its
subcommand; the parser it adds sets ``func`` (called with the parsed args,
returns an exit code) and declares its path options (``paths.declare``), which are
checked together before it runs. Library errors (``ValueError``, ``OSError``) become one
line on stderr and exit code 2, never a traceback. SIGTERM, like Ctrl-C, interrupts the
command as an exception (``Interrupted``), so every file being written is discarded and
nothing is left half-written; the exit code is 128 + the signal number.
"""

from __future__ import annotations

import os

# The command line's process: small dense problems (38-column regressors, 6x6 solves) run
# fastest on one BLAS thread; set before anything imports numpy (hubo_arm/__init__.py).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import importlib  # noqa: E402
import pkgutil  # noqa: E402
import re  # noqa: E402
import signal  # noqa: E402
import sys  # noqa: E402
from collections.abc import Sequence  # noqa: E402
from typing import NoReturn  # noqa: E402

from hubo_arm.cli import common, paths  # noqa: E402
from hubo_arm.notes import say_notes  # noqa: E402
from hubo_arm.signals import Interrupted, stop_on_signals  # noqa: E402

# A value that starts with a minus sign and is a number or a list of numbers
# (``--drive-gains -10,-12.5,3e1``) is a value, not an option.
_NUMBER = r"-?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
NEGATIVE_NUMBERS = re.compile(rf"^-(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?(?:\s*,\s*{_NUMBER})*,?$")


class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line: ``hubo-arm: error: ...``, and
    which reads negative numbers and lists of numbers as values."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = NEGATIVE_NUMBERS

    def error(self, message: str) -> NoReturn:
        stage = self.prog.removeprefix("hubo-arm").strip()
        where = f"{stage}: " if stage else ""
        print(f"hubo-arm: error: {where}{message} (see '{self.prog} --help')", file=sys.stderr)
        raise SystemExit(2)


def _versions() -> str:
    """``hubo-arm X (pinocchio Y, numpy Z)``: the installed versions."""
    from importlib import metadata

    def version(name: str) -> str:
        try:
            return metadata.version(name)
        except metadata.PackageNotFoundError:
            return "not installed"

    return (f"hubo-arm {version('hubo-arm')} (pin {version('pin')}, numpy {version('numpy')}, "
            f"scipy {version('scipy')})")


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every stage's subcommand."""
    parser = OneLineParser(
        prog="hubo-arm",
        description="Identify the dynamic model of a robot arm and use it for adaptive control.",
    )
    parser.add_argument("--version", action="version", version=_versions())
    subparsers = parser.add_subparsers(dest="command", metavar="<stage>")
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        if info.name in ("common", "defaults", "paths"):
            continue
        module = importlib.import_module(f"{__name__}.{info.name}")
        register = getattr(module, "register", None)
        if register is not None:
            register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``hubo-arm`` console command."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        quiet = getattr(args, "quiet", False) or getattr(args, "json", False)
        with stop_on_signals(), paths.guard(args), say_notes(not quiet):
            return int(args.func(args) or 0)
    except KeyboardInterrupt as exc:
        signum = exc.signum if isinstance(exc, Interrupted) else signal.SIGINT
        print(f"hubo-arm: interrupted ({signal.Signals(signum).name})", file=sys.stderr)
        return 128 + int(signum)
    except BrokenPipeError:
        # The reader of stdout went away (``hubo-arm info | head``): stop quietly.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0
    except (ValueError, OSError, KeyError) as exc:  # HuboArmError is a ValueError
        common.fail(exc)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
