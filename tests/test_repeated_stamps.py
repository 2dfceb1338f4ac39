"""Rows that repeat the stamp of the row before with other values are dropped (the first
row of a stamp kept) with one warning per file naming the count and the first line; exact
repeats (stale rows) are dropped without one."""

from __future__ import annotations

import numpy as np

from hubo_arm.stages.log_reading import (
    LogSettings,
    data_specs,
    import_for_identify,
    warn_repeated_stamps,
)
from identification.logs.log_import import import_log
from tests.test_joint_lists import current_log


def with_repeats(source, target, shift: float, every: int = 10) -> int:
    """``source`` with every ``every``-th data row written twice, the copy's values moved by
    ``shift`` (0: an exact repeat); returns the file line of the first copy."""
    lines = source.read_text().splitlines()
    out = [lines[0]]
    for k, line in enumerate(lines[1:]):
        out.append(line)
        if k % every == 3:
            fields = line.split(",")
            out.append(",".join([fields[0]] + [repr(float(v) + shift) for v in fields[1:]]))
    target.write_text("\n".join(out) + "\n")
    return 2 + 3 + 1  # header, rows 0..3, then the copy of row 3


def test_repeats_with_other_values_are_warned_once_per_file(hubo, tmp_path, capsys):
    def read(path):
        return import_log(str(path), hubo.joint_names, drive_gains=np.ones(hubo.nv))

    plain = tmp_path / "plain.csv"
    current_log(hubo, plain)
    first = with_repeats(plain, tmp_path / "other.csv", 0.01)
    with_repeats(plain, tmp_path / "same.csv", 0.0)
    _, summary = read(tmp_path / "other.csv")
    n_copies = len(range(3, 500, 10))
    assert summary["repeated_stamps_other_values"] == {
        "count": n_copies, "first": first, "time": summary["repeated_stamps_other_values"]["time"],
        "line_kind": "line"}
    assert summary["repeated_stamps_dropped"] == n_copies
    _, same = read(tmp_path / "same.csv")
    assert same["repeated_stamps_other_values"] is None and same["repeated_stamps_dropped"]
    gains = ",".join(["1"] * hubo.nv)
    logs = import_for_identify(hubo, data_specs(str(tmp_path / "other.csv")),
                               LogSettings(drive_gains=gains))
    import_for_identify(hubo, data_specs(str(tmp_path / "same.csv")),
                        LogSettings(drive_gains=gains))  # no warning
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if "repeat the time stamp" in line]
    assert len(lines) == 1 and "other.csv" in lines[0]
    assert f"{n_copies} rows repeat" in lines[0] and f"line {first}," in lines[0]
    # the first row of each stamp is kept: the segment equals the file without the copies
    segments, clean = read(plain)
    np.testing.assert_array_equal(logs.segments[0].q, segments[0].q)
    np.testing.assert_array_equal(logs.segments[0].tau, segments[0].tau)
    assert clean["repeated_stamps_other_values"] is None
    assert warn_repeated_stamps([clean]) == []
