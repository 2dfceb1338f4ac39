"""Stage outputs: all files or none, no output over an input, provenance, orphaned temporaries."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from identification.io.atomic import OutputSet, atomic_write_text, remove_orphans
from identification.io.json_file import dumps, to_jsonable
from identification.io.provenance import check_outputs, file_sha256, inputs_record, stale_inputs


def test_output_set_writes_all_files_at_the_end(tmp_path):
    with OutputSet() as out:
        out.json(tmp_path / "a.json", {"x": 1.0})
        out.text(tmp_path / "b.txt", "b")
        assert sorted(p.name for p in tmp_path.iterdir() if not p.name.startswith(".")) == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json", "b.txt"]


def test_output_set_writes_nothing_when_the_stage_fails(tmp_path):
    (tmp_path / "a.json").write_text("old")
    with pytest.raises(RuntimeError), OutputSet() as out:
        out.json(tmp_path / "a.json", {"x": 1})
        out.text(tmp_path / "b.txt", "b")
        raise RuntimeError("stage failed")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json"]
    assert (tmp_path / "a.json").read_text() == "old"


def test_output_set_refuses_the_same_target_twice(tmp_path):
    with pytest.raises(ValueError, match="written twice"), OutputSet() as out:
        out.text(tmp_path / "a.txt", "1")
        out.text(tmp_path / "a.txt", "2")
    assert list(tmp_path.iterdir()) == []


def test_orphans_of_dead_processes_are_removed_and_live_ones_kept(tmp_path):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)
    orphan = tmp_path / f".data.{int(dead.stdout)}.abc123.csv"
    live = tmp_path / f".data.{os.getpid()}.def456.csv"
    other = tmp_path / f".other.{int(dead.stdout)}.abc123.csv"
    for path in (orphan, live, other):
        path.write_text("partial")
    atomic_write_text(tmp_path / "data.csv", "t\n")
    assert not orphan.exists() and live.exists() and other.exists()
    assert remove_orphans(tmp_path / "other.csv") == [other]


def test_an_output_may_not_replace_an_input(tmp_path):
    data = tmp_path / "d.csv"
    data.write_text("t\n")
    link = tmp_path / "link.json"
    link.symlink_to(data)
    with pytest.raises(ValueError, match="would overwrite the input"):
        check_outputs({data: (".json",)}, inputs=[data])
    with pytest.raises(ValueError, match="would overwrite the input"):
        check_outputs({link: (".json",)}, inputs=[data])
    with pytest.raises(ValueError, match="would overwrite the input"):
        check_outputs({tmp_path / "sub" / ".." / "d.csv": None}, inputs=[data])
    with pytest.raises(ValueError, match="ending in .json"):
        check_outputs({tmp_path / "p.csv": (".json",)}, inputs=[data])
    check_outputs({tmp_path / "p.json": (".json",)}, inputs=[data, None])


def test_provenance_records_and_detects_changed_inputs(tmp_path):
    data = tmp_path / "d.csv"
    data.write_text("t\n0\n")
    record = inputs_record([data, None])
    assert record == [{"path": str(data), "sha256": file_sha256(data)}]
    assert stale_inputs(record) == []
    data.write_text("t\n1\n")
    assert stale_inputs(record) == [str(data)]
    data.unlink()
    assert stale_inputs(record) == [str(data)]
    assert stale_inputs("not a record") == []


def test_json_helper_never_emits_nan():
    import numpy as np

    value = {"a": np.array([1.0, np.nan]), "b": np.float64(np.inf), (1, 2): np.int64(3)}
    assert to_jsonable(value) == {"a": [1.0, None], "b": None, "(1, 2)": 3}
    assert "NaN" not in dumps(value) and "Infinity" not in dumps(value)


def test_provenance_finds_inputs_of_a_moved_folder_or_another_working_directory(tmp_path):
    run = tmp_path / "runs" / "q"
    (run / "measure").mkdir(parents=True)
    data = run / "measure" / "d.csv"
    data.write_text("t\n0\n")
    record = [{"path": "runs/q/measure/d.csv", "sha256": file_sha256(data)}]  # written from tmp
    assert stale_inputs(record, base=run) == []  # read from elsewhere: found below the run
    moved = tmp_path / "moved"
    run.rename(moved)
    assert stale_inputs(record, base=moved) == []
    (moved / "measure" / "d.csv").write_text("t\n1\n")
    assert stale_inputs(record, base=moved) == ["runs/q/measure/d.csv"]
