"""Fuzz every input class of issue 22 and write the outcome table.

Runs the generators and judges of ``tests/fuzz_cases.py`` (the ones ``tests/test_fuzz.py``
runs in CI, derandomized) with a seed and a count per class, and counts the outcomes: clear
error, accepted valid, unclear error, traceback, silently wrong, hang. Writes the table into
``docs/design/reliability.md`` between its ``fuzz-table`` markers (with the CPU, the date,
the seed and the count), and prints it (``--json``: the counts and the first bad inputs of
each class as JSON).

    python scripts/fuzz_report.py                # the CI counts, seed 0
    python scripts/fuzz_report.py --count 1000 --seed 7 --only logs
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import collections  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

from bench_common import add_output_options, machine_info, progress, report_results  # noqa: E402, I001

from hypothesis import HealthCheck, given, seed, settings  # noqa: E402

from identification.io.atomic import atomic_write_text  # noqa: E402
from tests.fuzz_cases import CASE_CLASSES, OUTCOMES, CaseClass, Workspace  # noqa: E402

DOC = ROOT / "docs" / "design" / "reliability.md"
START, END = "<!-- fuzz-table: scripts/fuzz_report.py -->", "<!-- /fuzz-table -->"
SHOWN = 3  # bad inputs kept per class


def run_class(case_class: CaseClass, ws: Workspace, count: int, seed_value: int
              ) -> dict[str, Any]:
    """Counts of each outcome over ``count`` generated inputs of the class, and the first
    bad ones."""
    counts: collections.Counter[str] = collections.Counter()
    bad: list[dict[str, str]] = []

    @seed(seed_value)
    @settings(max_examples=count, deadline=None, database=None, derandomize=False,
              suppress_health_check=list(HealthCheck))
    @given(case=case_class.strategy(ws))
    def one(case: Any) -> None:
        outcome = case_class.run(case, ws)
        counts[outcome.kind] += 1
        if not outcome.good and len(bad) < SHOWN:
            bad.append({"outcome": outcome.kind, "detail": outcome.detail,
                        "input": repr(case)[:300]})

    started = time.perf_counter()
    one()
    return {"class": case_class.name, "tried": sum(counts.values()),
            "counts": {kind: counts.get(kind, 0) for kind in OUTCOMES}, "bad": bad,
            "seconds": round(time.perf_counter() - started, 2)}


def table(rows: list[dict[str, Any]]) -> list[str]:
    """The Markdown table of the outcomes, with a total row."""
    head = ["Case class", "Inputs tried", *[k.capitalize() for k in OUTCOMES]]
    lines = ["| " + " | ".join(head) + " |", "|---|" + "---:|" * (len(head) - 1)]
    for row in rows:
        lines.append(f"| {row['class']} | {row['tried']} | "
                     + " | ".join(str(row["counts"][k]) for k in OUTCOMES) + " |")
    total = {k: sum(r["counts"][k] for r in rows) for k in OUTCOMES}
    lines.append(f"| **all** | **{sum(r['tried'] for r in rows)}** | "
                 + " | ".join(f"**{total[k]}**" for k in OUTCOMES) + " |")
    return lines


def write_doc(doc: Path, lines: list[str]) -> None:
    """Replace the text between the markers of ``doc`` (appended at the end if absent)."""
    text = doc.read_text(encoding="utf-8")
    block = "\n".join([START, *lines, END])
    if START in text and END in text:
        before, rest = text.split(START, 1)
        text = before + block + rest.split(END, 1)[1]
    else:
        text = text.rstrip("\n") + "\n\n" + block + "\n"
    atomic_write_text(doc, text)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seed", type=int, default=0, help="hypothesis seed (0)")
    parser.add_argument("--count", type=int, default=None,
                        help="inputs per class (default: each class's CI count)")
    parser.add_argument("--only", default=None, metavar="TEXT",
                        help="only the classes whose name contains TEXT")
    parser.add_argument("--doc", type=Path, default=DOC,
                        help="the note whose fuzz table is replaced (docs/design/reliability.md)")
    parser.add_argument("--no-doc", action="store_true", help="write no table into the note")
    add_output_options(parser)
    args = parser.parse_args(argv)
    say = progress(args)
    info = machine_info()
    classes = [c for c in CASE_CLASSES if args.only is None or args.only in c.name]
    rows = []
    with tempfile.TemporaryDirectory(prefix="hubo-fuzz-report-") as folder:
        ws = Workspace(Path(folder))
        for case_class in classes:
            count = args.count if args.count is not None else case_class.count
            row = run_class(case_class, ws, count, args.seed)
            rows.append(row)
            bad = sum(row["counts"][k] for k in OUTCOMES[2:])
            say(f"{case_class.name}: {row['tried']} inputs, {bad} bad, {row['seconds']} s")
            for example in row["bad"]:
                say(f"  {example['outcome']}: {example['detail']} <- {example['input']}")
    lines = table(rows)
    count_text = (f"{args.count} inputs per class" if args.count is not None
                  else "the CI count of each class")
    note = (f"Seed {args.seed}, {count_text}; {info['cpu']}, {info['cores']} cores, "
            f"{info['date_utc']}; {sum(r['seconds'] for r in rows):.0f} s.")
    if not args.no_doc and args.only is None:
        write_doc(args.doc, [note, "", *lines])
    results = {"machine": info, "seed": args.seed, "count": args.count, "classes": rows}
    report_results(args, results, [note, *lines])
    return 0


if __name__ == "__main__":
    sys.exit(main())
