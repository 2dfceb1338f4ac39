"""Real logs in other shapes: NPZ files of 2-D arrays, one run in several files, logs
without time stamps and logs stamped with dates (Unix epoch)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from identification.errors import DataError, InputError
from identification.logs.column_map import parse_column_map
from identification.logs.log_import import (
    import_log,
    import_logs,
    parse_data_spec,
    read_table,
    window_text,
)
from identification.logs.measurement import JointFriction, simulate_log, write_columns
from identification.trajectories.fourier import FourierTrajectory
from tests.helpers import kuka_flat_columns

ROOT = Path(__file__).resolve().parents[1]
KUKA = next((folder / "shared" / "data" / "kuka_lwr4" for folder in ROOT.parents
             if (folder / "shared" / "data" / "kuka_lwr4").is_dir()), ROOT / "missing")
KUKA_MAP = ("t=times,q_{joint}=positions[{index}],dq_{joint}=velocities[{index}],"
            "ddq_{joint}=accelerations[{index}],tau_{joint}=torques[{index}]")
EPOCH = 1.7e9  # s: a date (2023-11-14)


@pytest.fixture(scope="module")
def log(hubo) -> dict[str, np.ndarray]:
    """A jittered 100 Hz log of the HUBO arm with measured velocities and torques."""
    return make_log(hubo, 1.5)


def make_log(hubo, idle: float) -> dict[str, np.ndarray]:
    """The log of ``log``, resting ``idle`` s before and after the motion."""
    rng = np.random.default_rng(5)
    from identification.trajectories.fourier import coefficients_from_free, rest_basis

    basis = rest_basis(5)
    a, b = coefficients_from_free(0.25 * rng.standard_normal(hubo.nv * 8), basis, hubo.nv)
    q0 = 0.5 * (hubo.q_exc_lower + hubo.q_exc_upper)
    trajectory = FourierTrajectory(q0, a, b, 2 * np.pi / 6.0)
    n = hubo.nv
    friction = JointFriction(np.full(n, 0.5), np.full(n, 0.3), np.zeros(n))
    return simulate_log(hubo.model, trajectory, hubo.joint_names, rate=100.0, periods=1,
                        torque_noise=0.02, position_noise=1e-4, velocity_noise=0.01,
                        friction=friction, jitter=0.003, idle_before=idle, idle_after=idle,
                        rng=np.random.default_rng(6))


def as_arrays(columns: dict[str, np.ndarray], joints: list[str]) -> dict[str, np.ndarray]:
    """The log as one N x n array per quantity, as another toolkit writes it."""
    return {"times": columns["t"],
            "positions": np.column_stack([columns[f"q_{j}"] for j in joints]),
            "velocities": np.column_stack([columns[f"dq_{j}"] for j in joints]),
            "torques": np.column_stack([columns[f"tau_{j}"] for j in joints])}


def assert_same_import(a, b) -> None:
    """Two imports give the same segments, bit for bit."""
    (segments_a, summary_a), (segments_b, summary_b) = a, b
    assert len(segments_a) == len(segments_b)
    for x, y in zip(segments_a, segments_b, strict=True):
        for name in ("t", "q", "dq", "tau"):
            assert np.array_equal(getattr(x, name), getattr(y, name)), name
    for key in ("rows_read", "original_steps_s", "stamps", "segments"):
        assert summary_a[key] == summary_b[key], key
    assert summary_a["rate_hz"] == pytest.approx(summary_b["rate_hz"], rel=1e-12)


# ---------------------------------------------------------------- 2-D arrays


def test_npz_of_2d_arrays_equals_the_1d_columns_to_the_last_bit(hubo, log, tmp_path):
    joints = hubo.joint_names
    write_columns(tmp_path / "flat.npz", log)
    np.savez(tmp_path / "arrays.npz", **as_arrays(log, joints), names=np.array(joints),
             gains=np.eye(3)[:, :2])
    mapping = parse_column_map("t=times, q_{joint}=positions[{index}], "
                               "dq_{joint}=velocities[:, {index}], tau_{joint}=torques[{index}]")
    flat = import_log(tmp_path / "flat.npz", joints)
    assert_same_import(import_log(tmp_path / "arrays.npz", joints, column_map=mapping), flat)
    # the same map written out per joint, longer than a file name may be, is still a map
    long = ",".join(["t=times"] + [f"{q}_{j}={a}[{k}]" for k, j in enumerate(joints)
                                   for q, a in (("q", "positions"), ("dq", "velocities"),
                                                ("tau", "torques"))])
    assert len(long) > 255
    assert_same_import(import_log(tmp_path / "arrays.npz", joints,
                                  column_map=parse_column_map(long)), flat)
    # one array holding everything, time in its first column: [{number}] counts from 1
    table = np.column_stack([log["t"], as_arrays(log, joints)["positions"],
                             as_arrays(log, joints)["velocities"],
                             as_arrays(log, joints)["torques"]])
    np.savez(tmp_path / "one.npz", data=table.astype(np.float32))
    np.savez(tmp_path / "one_exact.npz", data=table)
    one = parse_column_map({"t": "data[0]", "q_{joint}": "data[{number}]",
                            "dq_{joint}": "data[{number}+6]", "tau_{joint}": "data[{index}+13]"})
    assert_same_import(import_log(tmp_path / "one_exact.npz", joints, column_map=one), flat)
    # the read columns are the arrays' values as stored (float32 widened, no rounding)
    columns, _ = read_table(tmp_path / "one.npz", lambda name: name.startswith("data"))
    assert np.array_equal(columns["data[3]"], table[:, 3].astype(np.float32).astype(float))


@pytest.mark.parametrize("mapping, message", [
    ("t=times,q_{joint}=positions[{index}+1],tau_{joint}=torques[{index}]",
     "array 'positions' has 6 columns (0 to 5), no column 6 for q_LWP"),
    ("t=times[0],q_{joint}=positions[{index}],tau_{joint}=torques[{index}]",
     "array 'times' is 1-D: name it without [0] for t"),
    ("t=times,q_{joint}=positions[{joint}],tau_{joint}=torques[{index}]",
     "'[{joint}]' is not a column of a 2-D array"),
    ("t=times,q_{joint}=positions[{index}-1],tau_{joint}=torques[{index}]",
     "column -1 of array 'positions' (columns count from 0)"),
])
def test_bad_array_columns_get_one_line(hubo, log, tmp_path, mapping, message):
    np.savez(tmp_path / "arrays.npz", **as_arrays(log, hubo.joint_names))
    with pytest.raises(InputError, match=re.escape(message)):
        import_log(tmp_path / "arrays.npz", hubo.joint_names,
                   column_map=parse_column_map(mapping))


def test_npz_of_arrays_without_a_map_says_how_to_map_it(hubo, log, tmp_path):
    np.savez(tmp_path / "arrays.npz", **as_arrays(log, hubo.joint_names))
    with pytest.raises(DataError) as caught:
        import_log(tmp_path / "arrays.npz", hubo.joint_names)
    text = str(caught.value)
    n = len(log["t"])
    assert "no time column t" in text and f"are {n} x 6 (samples x columns)" in text
    assert "--columns 't=times,q_{joint}=positions[{index}]" in text
    assert "\n" not in text and caught.value.file == str(tmp_path / "arrays.npz")


@pytest.mark.skipif(not (KUKA / "measurements_1.npz").is_file(),
                    reason="the shared KUKA LWR4+ recordings are not here")
def test_the_kuka_recordings_load_with_one_map_and_equal_their_columns(tmp_path):
    """The real recordings (N x 7 arrays, Unix-epoch stamps) through one map equal the
    same numbers written as 1-D columns by hand, bit for bit; their times start at 0."""
    joints = [f"lwr_{k}_joint" for k in range(7)]
    path = KUKA / "measurements_1.npz"
    flat = kuka_flat_columns(path, joints)
    np.savez(tmp_path / "flat.npz", **flat)
    mapped = import_log(path, joints, column_map=parse_column_map(KUKA_MAP))
    assert_same_import(mapped, import_log(tmp_path / "flat.npz", joints))
    segments, summary = mapped
    assert summary["time_origin_s"] == float(flat["t"][0]) > 1e9
    assert abs(segments[0].t[0]) < 0.01 and 24 < segments[-1].t[-1] < 26
    window = import_log(f"{path}@2:10", joints, column_map=parse_column_map(KUKA_MAP))
    assert 2 <= window[0][0].t[0] < 2.01 and 9.99 < window[0][-1].t[-1] <= 10


# ---------------------------------------------------------------- several files


def split_run(log: dict[str, np.ndarray], joints: list[str], folder: Path, stamps: str
              ) -> tuple[Path, Path]:
    """The log as a positions file (``q0..``) and a torques file (``tau1..``): with the same
    stamps (``same``), none (``none``), or stamps only in the first (``first``)."""
    q = {f"q{k}": log[f"q_{j}"] for k, j in enumerate(joints)}
    q.update({f"v{k}": log[f"dq_{j}"] for k, j in enumerate(joints)})
    tau = {f"tau{k + 1}": log[f"tau_{j}"] for k, j in enumerate(joints)}
    if stamps in ("same", "first"):
        q = {"time": log["t"], **q}
    if stamps == "same":
        tau = {"time": log["t"], **tau}
    write_columns(folder / "q.csv", q)
    write_columns(folder / "tau.csv", tau)
    return folder / "q.csv", folder / "tau.csv"


SPLIT_MAP = "t=time,q_{joint}=q{index},dq_{joint}=v{index},tau_{joint}=tau{number}"


@pytest.mark.parametrize("stamps", ["same", "first", "none"])
def test_a_run_in_two_files_equals_the_joined_file(hubo, log, tmp_path, stamps):
    joints = hubo.joint_names
    q_path, tau_path = split_run(log, joints, tmp_path, stamps)
    joined = dict(log)
    if stamps == "none":  # a controller's 100 Hz without stamps: the rate gives them
        joined["t"] = np.arange(len(log["t"])) / 100.0
    write_columns(tmp_path / "joined.csv", joined)
    rate = 100.0 if stamps == "none" else None
    mapping = parse_column_map(SPLIT_MAP if stamps != "none" else SPLIT_MAP[7:])
    both = import_log(f"{q_path}+{tau_path}", joints, rate=rate, column_map=mapping)
    assert_same_import(both, import_log(tmp_path / "joined.csv", joints))
    summary = both[1]
    assert summary["file"] == f"{q_path}+{tau_path}"
    assert summary["files"] == [str(q_path), str(tau_path)]
    assert summary["joined"]["by"].startswith("row")
    if stamps == "none":
        assert summary["time_source"].startswith("rate 100 Hz")


def test_files_with_their_own_stamps_are_interpolated_at_the_fastest(hubo, tmp_path):
    """ROS-style: positions at 200 Hz and efforts at 100 Hz, each with its own jittered
    stamps: the efforts are interpolated at the position stamps (cubic spline), within
    the spline's error of the true signal; rows beyond the efforts' span are dropped."""
    rng = np.random.default_rng(0)
    joints = ["a", "b"]

    def signal(t: np.ndarray) -> np.ndarray:
        return np.column_stack([np.sin(2 * np.pi * 0.5 * t), np.cos(2 * np.pi * 0.3 * t)])

    t_q = np.cumsum(np.full(2001, 0.005) + rng.uniform(-1e-3, 1e-3, 2001))
    t_tau = 0.05 + np.cumsum(np.full(900, 0.01) + rng.uniform(-2e-3, 2e-3, 900))
    write_columns(tmp_path / "tau.csv", {"t": t_tau, **{f"tau_{j}": signal(t_tau)[:, k]
                                                       for k, j in enumerate(joints)}})
    write_columns(tmp_path / "q.csv", {"t": t_q, **{f"q_{j}": signal(t_q)[:, k]
                                                   for k, j in enumerate(joints)}})
    segments, summary = import_log(f"{tmp_path / 'tau.csv'}+{tmp_path / 'q.csv'}", joints,
                                   stamps="measured")
    joined = summary["joined"]
    assert joined["by"] == "time stamps" and joined["reference"] == str(tmp_path / "q.csv")
    inside = (t_q >= t_tau[0]) & (t_q <= t_tau[-1])
    assert joined["rows_outside_other_files"] == np.count_nonzero(~inside)
    assert summary["incomplete_rows_dropped"] == np.count_nonzero(~inside)
    (segment,) = segments
    assert segment.t[0] >= t_tau[0] and segment.t[-1] <= t_tau[-1]
    error = np.abs(segment.tau - signal(segment.t)).max()
    # a cubic spline at 100 Hz of a 0.5 Hz sine: error ~ (2 pi f h)^4 / 384, far below noise
    assert error < 1e-6
    assert np.abs(segment.q - signal(segment.t)).max() < 1e-6


def test_a_gap_in_one_file_is_not_interpolated_across(tmp_path):
    t = np.arange(1000) * 0.01
    write_columns(tmp_path / "q.csv", {"t": t, "q_a": np.sin(t)})
    keep = (t < 3.0) | (t > 4.0)  # the torque logger stopped for a second
    write_columns(tmp_path / "tau.csv", {"t": t[keep] + 0.002, "tau_a": np.cos(t[keep])})
    segments, summary = import_log(f"{tmp_path / 'q.csv'}+{tmp_path / 'tau.csv'}", ["a"])
    assert len(segments) == 2 and len(summary["gaps"]) == 1
    assert segments[0].t[-1] < 3.0 and segments[1].t[0] > 4.0


def test_files_without_stamps_of_different_lengths_name_both(hubo, log, tmp_path):
    joints = hubo.joint_names
    q_path, tau_path = split_run(log, joints, tmp_path, "none")
    short = tmp_path / "short.csv"
    short.write_text("\n".join(tau_path.read_text().splitlines()[:-3]) + "\n")
    with pytest.raises(DataError) as caught:
        import_log(f"{q_path}+{short}", joints, rate=100.0,
                   column_map=parse_column_map(SPLIT_MAP[7:]))
    n = len(log["t"])
    assert str(caught.value) == (
        f"{q_path}+{short}: {q_path} has {n} rows and {short} {n - 3}: files without time "
        f"stamps ({q_path}, {short}) are joined row by row and must have as many rows; give "
        "each its time column (--columns 't=<column>')")


def test_a_column_in_two_files_and_a_file_of_nothing_are_errors(tmp_path):
    write_columns(tmp_path / "a.csv", {"t": np.arange(5.0), "q_x": np.zeros(5),
                                       "tau_x": np.zeros(5)})
    write_columns(tmp_path / "q.csv", {"t": np.arange(5.0) * 0.5, "q_x": np.zeros(5)})
    write_columns(tmp_path / "b.csv", {"t": np.arange(5.0), "tau_x": np.ones(5)})
    write_columns(tmp_path / "c.csv", {"t": np.arange(5.0), "seq": np.ones(5)})
    with pytest.raises(DataError, match="column tau_x is in both .*a.csv and .*b.csv"):
        import_log(f"{tmp_path / 'a.csv'}+{tmp_path / 'b.csv'}", ["x"])
    with pytest.raises(DataError, match="c.csv: none of its columns is read"):
        import_log(f"{tmp_path / 'a.csv'}+{tmp_path / 'c.csv'}", ["x"])
    write_columns(tmp_path / "late.csv", {"t": np.arange(5.0) + 100, "tau_x": np.ones(5)})
    with pytest.raises(DataError, match="the stamps of .*late.csv .100 to 104 s. do not overlap"):
        import_log(f"{tmp_path / 'q.csv'}+{tmp_path / 'late.csv'}", ["x"])
    with pytest.raises(ValueError, match="nope.csv: data file not found"):
        import_log(f"{tmp_path / 'a.csv'}+{tmp_path / 'nope.csv'}", ["x"])


def test_data_specs_of_several_files_and_windows(tmp_path):
    spec = parse_data_spec("q.csv+tau.csv@2:30.5")
    assert spec.paths == (Path("q.csv"), Path("tau.csv")) and spec.path == Path("q.csv")
    assert (spec.t_start, spec.t_end) == (2.0, 30.5)
    assert spec.text == "q.csv+tau.csv@2:30.5"
    plus = tmp_path / "a+b.csv"  # an existing file whose name holds '+' is that file
    plus.write_text("t\n")
    assert parse_data_spec(str(plus)).paths == (plus,)
    with pytest.raises(InputError, match="a file name on each side of every"):
        parse_data_spec("q.csv+")


# ---------------------------------------------------------------- stamps


def test_missing_stamps_without_rate_is_one_clear_error(hubo, log, tmp_path):
    joints = hubo.joint_names
    write_columns(tmp_path / "nostamp.csv", {k: v for k, v in log.items() if k != "t"})
    with pytest.raises(DataError) as caught:
        import_log(tmp_path / "nostamp.csv", joints)
    assert str(caught.value) == (
        f"{tmp_path / 'nostamp.csv'}: no time column t: give the log's sampling rate (--rate "
        "HZ: stamps k / rate) or map its time column (--columns 't=<column>')")
    segments, summary = import_log(tmp_path / "nostamp.csv", joints, rate=250.0)
    assert np.array_equal(segments[0].t, np.arange(len(log["t"])) / 250.0)
    assert summary["time_source"].startswith("rate 250 Hz") and not summary["resampled"]
    assert np.array_equal(segments[0].q[:, 2], log[f"q_{joints[2]}"])


def test_epoch_stamps_give_windows_and_times_from_the_first_stamp(hubo, log, tmp_path):
    joints = hubo.joint_names
    relative = import_log(_write_epoch(log, tmp_path, 0.0), joints)
    absolute = import_log(_write_epoch(log, tmp_path, EPOCH), joints)
    assert absolute[1]["time_origin_s"] == EPOCH + log["t"][0]
    assert relative[1]["time_origin_s"] is None
    # seconds from the first stamp: a window typed in them, or as dates, keeps the same rows
    cut = import_log(f"{tmp_path / 'epoch.csv'}@2:5", joints)
    dated = import_log(f"{tmp_path / 'epoch.csv'}@{EPOCH + 2!r}:{EPOCH + 5!r}", joints)
    assert cut[1]["rows_in_window"] == dated[1]["rows_in_window"] > 250
    assert 2 <= cut[0][0].t[0] < 2.02 and 4.98 < cut[0][0].t[-1] <= 5
    with pytest.raises(DataError, match=r"t from 0 to [\d.]+ s after the first stamp"):
        import_log(f"{tmp_path / 'epoch.csv'}@100:200", joints)


def _write_epoch(log: dict[str, np.ndarray], folder: Path, offset: float) -> Path:
    path = folder / ("epoch.csv" if offset else "plain.csv")
    write_columns(path, {**log, "t": log["t"] + offset})
    return path


def test_window_text_is_what_the_user_types_back():
    assert window_text("run.csv", 1.2344, 30.0001) == "run.csv@1.234:30.001"
    assert window_text("a.csv+b.csv", None, 2.5) == "a.csv+b.csv@:2.5"
    assert window_text("run.csv", 1700000002.1234, None) == "run.csv@1700000002.123:"
    spec = parse_data_spec(window_text("run.csv", 0.0004, 12.0))
    assert (spec.t_start, spec.t_end) == (0.0, 12.0)


def test_identify_hint_on_an_epoch_log_is_a_window_that_works(hubo, tmp_path):
    """The idle-part hint of identify, on a log stamped with dates, is a window in seconds
    from the first stamp that, typed back, cuts the rests."""
    from hubo_arm.stages.identify import run_identify

    log = make_log(hubo, 2.5)
    path = _write_epoch(log, tmp_path, EPOCH)
    said: list[str] = []
    run_identify(hubo, str(path), tmp_path / "params.json", method="ols",
                 max_cond=float("inf"), progress=said.append)
    (hint,) = [m for m in said if "a time window can cut them" in m]
    window = hint.split("(e.g. ")[1].rstrip(")")
    spec = parse_data_spec(window)
    assert spec.path == path and 2.0 < spec.t_start < 3.0 and spec.t_end < log["t"][-1] - 2.0
    said.clear()
    run_identify(hubo, window, tmp_path / "cut.json", method="ols", max_cond=float("inf"),
                 progress=said.append)
    assert not any("a time window can cut them" in m for m in said)
    params = json.loads((tmp_path / "cut.json").read_text())
    assert params["import"]["files"][0]["time_origin_s"] == EPOCH + log["t"][0]


def test_cli_identify_a_run_in_two_files_without_stamps(hubo, log, tmp_path):
    from tests.conftest import run_cli

    q_path, tau_path = split_run(log, hubo.joint_names, tmp_path, "none")
    out = tmp_path / "params.json"
    args = ["identify", "--data", f"{q_path}+{tau_path}", "--columns", SPLIT_MAP[7:],
            "--method", "ols", "--max-cond", "inf", "--out", str(out), "--quiet"]
    result = run_cli(*args)
    assert result.returncode == 2
    assert result.stderr.strip().startswith("hubo-arm: error: ")
    assert "no time column t: give the log's sampling rate (--rate HZ" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    result = run_cli(*args, "--rate", "100")
    assert result.returncode == 0, result.stderr
    params = json.loads(out.read_text())
    entry = params["import"]["files"][0]
    assert entry["file"] == f"{q_path}+{tau_path}" and entry["joined"]["by"] == "row"
    assert entry["time_source"].startswith("rate 100 Hz")
    assert [i["path"] for i in params["inputs"]] == [str(q_path), str(tau_path),
                                                     str(hubo.urdf_path)]
    many = import_logs([f"{q_path}+{tau_path}"], hubo.joint_names, rate=100.0,
                       column_map=parse_column_map(SPLIT_MAP[7:]))
    assert many.summary["n_files"] == 1


def _rostopic_csv(path: Path, log: dict[str, np.ndarray], order: list[str],
                  names_per_row=None) -> None:
    """The log as ``rostopic echo -p /joint_states`` writes it: ns stamps, name columns,
    the joints in ``order`` (``names_per_row(k)``: that row's order instead)."""
    k_joints = range(len(order))
    header = (["%time", "field.header.seq", "field.header.stamp", "field.header.frame_id"]
              + [f"field.name{k}" for k in k_joints] + [f"field.position{k}" for k in k_joints]
              + [f"field.effort{k}" for k in k_joints])
    rows = [",".join(header)]
    for i, t in enumerate(log["t"]):
        joints = order if names_per_row is None else names_per_row(i)
        stamp = f"{int(round(t * 1e9)) + 1_700_000_000_000_000_000}"
        rows.append(",".join([stamp, str(i), stamp, ""] + joints
                             + [repr(float(log[f"q_{j}"][i])) for j in joints]
                             + [repr(float(log[f"tau_{j}"][i])) for j in joints]))
    path.write_text("\n".join(rows) + "\n")


def test_a_ros_log_in_its_own_joint_order_is_refused_and_mapped_by_name(hubo, log, tmp_path):
    joints = hubo.joint_names
    order = sorted(joints)  # the publisher's order: alphabetical, not the URDF's
    assert order != joints
    path = tmp_path / "joint_states.csv"
    _rostopic_csv(path, log, order)
    by_index = parse_column_map("t=field.header.stamp*1e-9,q_{joint}=field.position{index},"
                                "tau_{joint}=field.effort{index}")
    with pytest.raises(DataError, match=r"the map reads q_\w+ from field.position0, but "
                                        rf"column field.name0 says that is joint '{order[0]}'"):
        import_log(path, joints, column_map=by_index)
    by_name = {"t": "field.header.stamp*1e-9"}
    for k, j in enumerate(order):
        by_name.update({f"q_{j}": f"field.position{k}", f"tau_{j}": f"field.effort{k}"})
    (segments, _) = import_log(path, joints, column_map=parse_column_map(by_name))
    stamps = np.array([int(round(t * 1e9)) + 1_700_000_000_000_000_000 for t in log["t"]])
    plain = {"t": stamps * 1e-9, **{f"q_{j}": log[f"q_{j}"] for j in joints},
             **{f"tau_{j}": log[f"tau_{j}"] for j in joints}}
    write_columns(tmp_path / "plain.csv", plain)
    (expected, _) = import_log(tmp_path / "plain.csv", joints)
    for got, want in zip(segments, expected, strict=True):
        np.testing.assert_allclose(got.q, want.q, rtol=0, atol=1e-12)
        np.testing.assert_allclose(got.tau, want.tau, rtol=0, atol=1e-12)
    # rows from two publishers in two orders: refused, never mixed
    _rostopic_csv(path, log, order, lambda i: order if i % 2 else joints)
    with pytest.raises(DataError, match="changes between rows"):
        import_log(path, joints, column_map=parse_column_map(by_name))
