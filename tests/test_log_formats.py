"""Log files read as they come: gzip-compressed CSV read like the CSV; an NPZ array of
another shape or length named in the error."""

from __future__ import annotations

import gzip

import numpy as np
import pytest

from identification.errors import DataError
from identification.logs.column_map import parse_column_map
from identification.logs.log_files import read_table
from identification.logs.log_import import import_log

JOINTS = ["a", "b"]


def write_csv(path, n: int = 200, opener=open) -> np.ndarray:
    """A small log (t, q_a, q_b, tau_a, tau_b) written with full precision."""
    t = np.arange(n) * 0.01
    table = np.column_stack([t, np.sin(t), np.cos(2 * t), 1 + np.sin(3 * t), np.cos(t)])
    text = "t,q_a,q_b,tau_a,tau_b\n" + "".join(
        ",".join(f"{v:.17g}" for v in row) + "\n" for row in table)
    with opener(path, "wt") as handle:
        handle.write(text)
    return table


def test_gzipped_csv_reads_as_the_csv(tmp_path):
    table = write_csv(tmp_path / "run.csv")
    write_csv(tmp_path / "run.csv.gz", opener=gzip.open)
    plain, plain_rows = read_table(tmp_path / "run.csv")
    packed, packed_rows = read_table(tmp_path / "run.csv.gz")
    assert list(packed) == list(plain)
    for name in plain:
        np.testing.assert_array_equal(packed[name], plain[name])
    np.testing.assert_array_equal(packed_rows, plain_rows)  # file lines, as in the CSV
    np.testing.assert_array_equal(packed["tau_a"], table[:, 3])
    segments, summary = import_log(str(tmp_path / "run.csv.gz"), JOINTS)
    np.testing.assert_array_equal(segments[0].q, table[:, 1:3])
    assert summary["rows_read"] == 200


def test_a_gz_that_is_not_gzip_and_other_suffixes(tmp_path):
    (tmp_path / "bad.csv.gz").write_text("t,q_a\n0,1\n")
    with pytest.raises(ValueError, match="bad.csv.gz: not a readable gzip file"):
        read_table(tmp_path / "bad.csv.gz")
    (tmp_path / "x.bin.gz").write_bytes(gzip.compress(b"t\n0\n"))
    with pytest.raises(ValueError, match=r"unknown data format '\.gz'"):
        read_table(tmp_path / "x.bin.gz")


def npz_log(path, **changes) -> None:
    n = 100
    arrays = {"times": np.arange(n) * 0.01, "positions": np.ones((n, 2)),
              "torques": np.zeros((n, 2))}
    np.savez(path, **(arrays | changes))


MAP = "t=times,q_{joint}=positions[{index}],tau_{joint}=torques[{index}]"


def test_a_3d_array_named_in_the_map_says_its_shape(tmp_path):
    npz_log(tmp_path / "3d.npz", positions=np.ones((100, 2, 1)))
    with pytest.raises(DataError, match=r"array 'positions' has shape 100 x 2 x 1 \(3-D\).*"
                                        r"save it as 100 x 2"):
        import_log(str(tmp_path / "3d.npz"), JOINTS, column_map=parse_column_map(MAP))
    npz_log(tmp_path / "ok.npz", extra=np.ones((100, 2, 3)))  # a 3-D array not read: fine
    segments, _ = import_log(str(tmp_path / "ok.npz"), JOINTS, column_map=parse_column_map(MAP))
    assert segments[0].q.shape == (100, 2)


def test_arrays_of_another_length_are_named(tmp_path):
    npz_log(tmp_path / "short.npz", torques=np.zeros((99, 2)))
    with pytest.raises(DataError, match=r"'torques' has 99 rows, the others \('times', "
                                        r"'positions'\) 100"):
        import_log(str(tmp_path / "short.npz"), JOINTS, column_map=parse_column_map(MAP))
