"""Edges of a log's table: units in the header (``t [s]``), a last line cut mid-write, and
a header with an unnamed column (a pandas index, trailing separators)."""

from __future__ import annotations

import numpy as np
import pytest

from identification.errors import DataError, InputError
from identification.io.table_reader import read_csv
from identification.logs.column_map import parse_column_map
from identification.logs.log_import import import_log

JOINTS = ["a", "b"]


def _columns(n: int = 200) -> dict[str, np.ndarray]:
    """A 100 Hz log of two joints: t, q_, dq_, tau_ (SI)."""
    t = np.arange(n) / 100.0
    out = {"t": t}
    for k, joint in enumerate(JOINTS):
        out[f"q_{joint}"] = 0.3 * np.sin((k + 1) * t)
        out[f"dq_{joint}"] = 0.3 * (k + 1) * np.cos((k + 1) * t)
        out[f"tau_{joint}"] = 2.0 * np.cos(t + k)
    return out


def _csv(path, names: list[str], columns: dict[str, np.ndarray], end: str = "\n") -> str:
    """``columns`` written under the header ``names`` (in their order); the text."""
    rows = np.column_stack(list(columns.values()))
    text = ",".join(names) + "\n" + "\n".join(",".join(repr(float(v)) for v in row)
                                            for row in rows) + end
    path.write_text(text)
    return text


UNITS = {"t": "s", "q": "rad", "dq": "rad/s", "tau": "N m"}


def _unit_names(columns, brackets: str = "[]") -> list[str]:
    return [f"{name} {brackets[0]}{UNITS[name.split('_')[0] if name != 't' else 't']}"
            f"{brackets[1]}" for name in columns]


@pytest.mark.parametrize("brackets", ["[]", "()"])
def test_units_in_the_header_read_as_the_plain_names(tmp_path, brackets):
    columns = _columns()
    _csv(tmp_path / "plain.csv", list(columns), columns)
    _csv(tmp_path / "units.csv", _unit_names(columns, brackets), columns)
    plain, _ = import_log(tmp_path / "plain.csv", JOINTS)
    units, _ = import_log(tmp_path / "units.csv", JOINTS)
    for name in ("t", "q", "dq", "tau"):
        assert np.array_equal(getattr(plain[0], name), getattr(units[0], name))


def test_a_map_names_a_bracketed_column_literally(tmp_path):
    columns = _columns()
    _csv(tmp_path / "units.csv", _unit_names(columns), columns)
    mapping = parse_column_map("t=t [s]*1.0,q_{joint}=q_{joint} [rad],"
                               "dq_{joint}=dq_{joint} [rad/s],tau_{joint}=tau_{joint} [N m]*2")
    (segment,), summary = import_log(tmp_path / "units.csv", JOINTS, column_map=mapping)
    assert np.array_equal(segment.q[:, 1], columns["q_b"])
    assert np.allclose(segment.tau[:, 0], 2 * columns["tau_a"], rtol=0, atol=1e-15)
    assert summary["column_map"]["t"] == "t [s]"
    # brackets that hold a number, a field or a slice still address a 2-D array's columns
    for bad in ("t=times[x{index}]", "q_{joint}=positions[{joint}]"):
        with pytest.raises((InputError, ValueError), match="not a column of a 2-D array"):
            parse_column_map(bad)


def test_a_toolkit_column_in_another_unit_is_refused_with_its_factor(tmp_path):
    columns = _columns()
    names = ["t [s]", "q_a [deg]", "q_b [rad]", "dq_a", "dq_b", "tau_a", "tau_b"]
    ordered = {k: columns[k] for k in ("t", "q_a", "q_b", "dq_a", "dq_b", "tau_a", "tau_b")}
    _csv(tmp_path / "deg.csv", names, ordered)
    with pytest.raises(DataError) as caught:
        import_log(tmp_path / "deg.csv", JOINTS)
    text = str(caught.value)
    assert "'q_a [deg]'" in text and "q_{joint}=q_{joint} [deg]*0.017453292519943295" in text


def test_a_last_line_cut_mid_write_is_left_out_and_counted(tmp_path, capfd):
    columns = _columns()
    text = _csv(tmp_path / "whole.csv", list(columns), columns)
    cut = text[: text.rindex("\n", 0, len(text) - 1) + 1] + "1.99,0.1,0.2"  # 3 of 7 values
    (tmp_path / "cut.csv").write_text(cut)
    whole, whole_summary = import_log(tmp_path / "whole.csv", JOINTS)
    capfd.readouterr()
    part, summary = import_log(tmp_path / "cut.csv", JOINTS)
    err = capfd.readouterr().err
    assert err.count("last line") == 1 and "3 of 7 values" in err
    assert summary["incomplete_rows_dropped"] == 1 == whole_summary["incomplete_rows_dropped"] + 1
    assert summary["rows_read"] == whole_summary["rows_read"] - 1
    assert np.array_equal(part[0].q, whole[0].q[:-1])
    # a last number cut to "-0." is a cut line too, whatever its count of values
    numbers = text.rstrip("\n").rsplit("\n", 1)[1].split(",")
    (tmp_path / "cutnum.csv").write_text(text.rstrip("\n").rsplit("\n", 1)[0] + "\n"
                                         + ",".join(numbers[:-1] + ["-0."]))
    _, summary = import_log(tmp_path / "cutnum.csv", JOINTS)
    assert summary["incomplete_rows_dropped"] == 1
    assert "cut number '-0.'" in capfd.readouterr().err
    # the same on the text path (a comment line: not the block reader's plain CSV)
    (tmp_path / "commented.csv").write_text("# logger v2\n" + cut)
    _, summary = import_log(tmp_path / "commented.csv", JOINTS)
    assert summary["incomplete_rows_dropped"] == 1
    # a whole last line without a line end is read
    (tmp_path / "noend.csv").write_text(text.rstrip("\n"))
    _, summary = import_log(tmp_path / "noend.csv", JOINTS)
    assert summary["incomplete_rows_dropped"] == 0
    assert summary["rows_read"] == whole_summary["rows_read"]


def test_a_short_line_in_the_middle_stays_an_error(tmp_path):
    columns = _columns()
    lines = _csv(tmp_path / "whole.csv", list(columns), columns).split("\n")
    lines[50] = ",".join(lines[50].split(",")[:3])
    (tmp_path / "mid.csv").write_text("\n".join(lines))
    with pytest.raises((DataError, ValueError), match="line 51 has 3 values"):
        import_log(tmp_path / "mid.csv", JOINTS)


def test_an_unnamed_first_column_says_pandas_index(tmp_path):
    columns = _columns()
    indexed = {"": np.arange(200.0), **columns}
    _csv(tmp_path / "index.csv", list(indexed), indexed)
    for read in (lambda p: import_log(p, JOINTS), read_csv):
        with pytest.raises((DataError, ValueError)) as caught:
            read(tmp_path / "index.csv")
        assert "pandas index" in str(caught.value) and "index=False" in str(caught.value)


def test_trailing_separators_are_named(tmp_path):
    columns = _columns()
    text = _csv(tmp_path / "plain.csv", list(columns), columns)
    (tmp_path / "trail.csv").write_text("\n".join(line + "," for line in text.split("\n")
                                                  if line) + "\n")
    with pytest.raises((DataError, ValueError), match="trailing separators"):
        import_log(tmp_path / "trail.csv", JOINTS)
