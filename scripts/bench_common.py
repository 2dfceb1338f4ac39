"""What every benchmark shares: one BLAS thread and this worktree's packages on the path
(import this module first), the machine it ran on, ``--quiet`` / ``--json`` and progress."""

from __future__ import annotations

import os

# one BLAS thread unless asked (HUBO_BENCH_BLAS_THREADS): timings comparable from run to
# run; set before numpy is imported, so a benchmark imports this module first
os.environ["OPENBLAS_NUM_THREADS"] = os.environ.get("HUBO_BENCH_BLAS_THREADS", "1")
os.environ["OMP_NUM_THREADS"] = os.environ["OPENBLAS_NUM_THREADS"]

import argparse  # noqa: E402
import datetime  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402
import pinocchio as pin  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]  # the worktree whose packages a benchmark runs
sys.path.insert(0, str(ROOT / "scripts"))
sys.path.insert(0, str(ROOT))  # this worktree's packages, not an installed copy


def machine_info() -> dict[str, Any]:
    """CPU model, cores, load average at start, versions and the date (UTC)."""
    cpu = platform.processor() or "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "load_average_at_start": list(os.getloadavg()),
        "python": platform.python_version(),
        "pinocchio": pin.__version__,
        "numpy": np.__version__,
        "date_utc": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC"),
    }


def add_output_options(parser: argparse.ArgumentParser) -> None:
    """``--quiet`` (no progress lines) and ``--json`` (the results JSON on stdout)."""
    parser.add_argument("--quiet", action="store_true", help="print no progress lines")
    parser.add_argument("--json", action="store_true",
                        help="print the results JSON on stdout instead of the human summary")


def progress(args: argparse.Namespace) -> Callable[[str], None]:
    """A function printing progress lines on stderr, silent with ``--quiet``."""
    if getattr(args, "quiet", False):
        return lambda _message: None
    return lambda message: print(message, file=sys.stderr, flush=True)


def report_results(args: argparse.Namespace, results: Any, summary: list[str]) -> None:
    """On stdout: with ``--json`` the results (JSON-able, as written to the .json file),
    else the human summary lines."""
    if getattr(args, "json", False):
        print(json.dumps(results, indent=2, allow_nan=False))
    else:
        print("\n".join(summary))


def machine_text(machine: dict[str, Any]) -> str:
    """``<date> on <cpu> (<cores> cores, load average at start a, b, c`` for a report's first
    line (the caller closes the bracket, after what it adds)."""
    load = ", ".join(f"{v:.2f}" for v in machine["load_average_at_start"])
    return (f"{machine['date_utc']} on {machine['cpu']} ({machine['cores']} cores, load average "
            f"at start {load}")


def write_results(args: argparse.Namespace, path_stem: Path, results: Any,
                  markdown: Callable[[Any], str], summary: list[str],
                  write_json: bool = True) -> None:
    """Write ``<stem>.json`` (``results``, unless ``write_json`` is off) and ``<stem>.md``
    (``markdown(results)``) atomically, then report (``report_results``) the summary lines
    and where they went."""
    from identification.io.atomic import atomic_write_json, atomic_write_text

    json_path, md_path = path_stem.with_suffix(".json"), path_stem.with_suffix(".md")
    if write_json:
        atomic_write_json(json_path, results)
    atomic_write_text(md_path, markdown(results))
    wrote = f"{md_path} and {json_path}" if write_json else f"{md_path}"
    report_results(args, results, summary + [f"wrote {wrote}"])
