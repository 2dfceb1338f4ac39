"""validate's sample set, states and outputs: every logged row but the stale ones, the same
states for every model, the raw torque as reference, predictions out, models side by side.

The oracles: the log's own rows and values (written here), Pinocchio's ``rnea`` and
regressor, the metrics' formulas in plain numpy, and validate run on a cut log."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from hubo_arm.cli import main
from hubo_arm.stages.identify import run_identify
from hubo_arm.stages.validate import model_names, run_validate
from identification.estimation.estimators import POORLY_IDENTIFIED_PERCENT
from identification.logs.measurement import JointFriction, simulate_log, write_columns
from tests.test_identify import fourier_trajectory

ROOT = Path(__file__).resolve().parents[1]
RATE = 100.0  # Hz
GAP_AFTER, GAP = 420, 0.3  # a 0.3 s logger pause after this row
LONE_ROW = 700  # a single row between two pauses
STALE_AFTER = (100, 101, 350, 812)  # the logger writes these rows twice (at a later stamp)


def real_like_log(robot, seed: int, path: Path, gains: np.ndarray) -> dict[str, np.ndarray]:
    """A 100 Hz log with jitter, motor currents, measured velocities, a pause, a lone row
    between two pauses and stale rows; returns the columns written."""
    n = robot.nv
    friction = JointFriction(np.full(n, 0.5), np.full(n, 0.4), np.zeros(n),
                             offset=np.full(n, 0.1))
    columns = simulate_log(robot.model, fourier_trajectory(robot, seed=seed), robot.joint_names,
                           rate=RATE, torque_noise=0.02, position_noise=1e-4,
                           velocity_noise=0.01, friction=friction, jitter=0.002,
                           drive_gains=gains, rng=np.random.default_rng(seed))
    t = columns["t"]
    t[GAP_AFTER + 1:] += GAP
    t[LONE_ROW:] += GAP
    t[LONE_ROW + 1:] += GAP
    for row in sorted(STALE_AFTER, reverse=True):  # the row again, between it and the next
        stamp = 0.5 * (t[row] + t[row + 1])
        columns = {k: np.insert(v, row + 1, stamp if k == "t" else v[row])
                   for k, v in columns.items()}
        t = columns["t"]
    write_columns(path, columns)
    return columns


@pytest.fixture(scope="module")
def logs(hubo, tmp_path_factory):
    """A fit log, a check log, two models identified with different filters and Coulomb
    speeds, and the drive gains."""
    folder = tmp_path_factory.mktemp("validation_samples")
    gains = np.linspace(14.5, 10.0, hubo.nv)
    (folder / "gains.json").write_text(json.dumps(dict(zip(hubo.joint_names, gains.tolist(),
                                                           strict=True))))
    real_like_log(hubo, 11, folder / "fit.csv", gains)
    check = real_like_log(hubo, 12, folder / "check.csv", gains)
    run_identify(hubo, folder / "fit.csv", folder / "soft.json", drive_gains=gains, cutoff=4.0)
    run_identify(hubo, folder / "fit.csv", folder / "sharp.json", drive_gains=gains,
                 cutoff=12.0, coulomb_speed=0.05)
    return folder, check, gains


def predictions(path: Path) -> dict[str, np.ndarray]:
    """The columns of a predictions file (CSV or NPZ)."""
    if path.suffix == ".npz":
        with np.load(path) as table:
            return {k: table[k] for k in table.files}
    header = path.read_text().splitlines()[0].split(",")
    values = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {name: values[:, k] for k, name in enumerate(header)}


def stack(table: dict[str, np.ndarray], prefix: str, joints: list[str]) -> np.ndarray:
    return np.column_stack([table[f"{prefix}_{j}"] for j in joints])


def test_every_row_but_the_stale_ones_is_scored_on_the_same_states(hubo, logs, tmp_path):
    """Two models identified with different filters and Coulomb speeds are scored on the
    same samples (every row of the log but the stale repeats, both sides of each pause and
    the lone row between two included) and the same states, together or each alone."""
    folder, check, gains = logs
    both = run_validate(hubo, [folder / "soft.json", folder / "sharp.json"], folder /
                        "check.csv", drive_gains=gains, predictions_path=tmp_path / "both.npz")
    rows = len(check["t"])
    assert both.n_samples == rows - len(STALE_AFTER)
    entry = both.samples["files"][0]
    assert entry["stale_rows_dropped"] == len(STALE_AFTER) and entry["rows_scored"] == rows - 4
    assert entry["segments"] == 4 and both.states["segments_of_one_row"] == 1
    assert [m.overall.n_samples for m in both.models] == [both.n_samples * hubo.nv] * 2
    assert both.models[0].overall.rms_error != both.models[1].overall.rms_error
    table = predictions(tmp_path / "both.npz")
    q = stack(check, "q", hubo.joint_names)
    stale = {check["t"][r + 1] for r in np.flatnonzero(np.all(q[1:] == q[:-1], axis=1))}
    assert len(stale) == len(STALE_AFTER) and not set(table["t"]) & stale
    kept = np.array([t not in stale for t in check["t"]])
    np.testing.assert_array_equal(table["t"], check["t"][kept])
    for name in ("soft", "sharp"):
        alone = run_validate(hubo, folder / f"{name}.json", folder / "check.csv",
                             drive_gains=gains, predictions_path=tmp_path / f"{name}.npz")
        assert alone.n_samples == both.n_samples
        mine = predictions(tmp_path / f"{name}.npz")
        for prefix in ("q", "dq", "ddq", "tau"):  # the same states, bit for bit
            np.testing.assert_array_equal(stack(mine, prefix, hubo.joint_names),
                                          stack(table, prefix, hubo.joint_names))
        np.testing.assert_array_equal(stack(mine, f"pred_{name}", hubo.joint_names),
                                      stack(table, f"pred_{name}", hubo.joint_names))
    # a window leaves its rows out, and nothing else
    window = run_validate(hubo, folder / "soft.json", f"{folder / 'check.csv'}@2:7",
                          drive_gains=gains)
    inside = (check["t"] >= 2) & (check["t"] <= 7) & kept
    assert window.n_samples == int(inside.sum())
    assert window.samples["files"][0]["rows_outside_window"] == int((~inside & kept).sum())


def test_a_pause_splits_the_states_not_the_scoring(hubo, logs, tmp_path):
    """The rows before a pause are scored with states from the rows before it only: the
    same as validate on the log cut at the pause (nothing filtered across it; the grid's
    rate given, as the cut log's median step differs)."""
    folder, check, gains = logs
    whole = run_validate(hubo, folder / "soft.json", folder / "check.csv", drive_gains=gains,
                         predictions_path=tmp_path / "whole.npz", cutoff=3.0, rate=RATE)
    pause = check["t"][GAP_AFTER + len([r for r in STALE_AFTER if r < GAP_AFTER])]
    cut = run_validate(hubo, folder / "soft.json", f"{folder / 'check.csv'}@:{pause + 0.1:.6f}",
                       drive_gains=gains, predictions_path=tmp_path / "cut.npz", cutoff=3.0,
                       rate=RATE)
    a, b = predictions(tmp_path / "whole.npz"), predictions(tmp_path / "cut.npz")
    n = len(b["t"])
    assert n == cut.n_samples == GAP_AFTER + 1  # the rows before the pause, stale ones out
    assert n < whole.n_samples and a["t"][n] - a["t"][n - 1] > GAP
    for prefix in ("q", "dq", "ddq"):
        np.testing.assert_allclose(stack(a, prefix, hubo.joint_names)[:n],
                                   stack(b, prefix, hubo.joint_names), rtol=0, atol=1e-9)
    assert whole.states["cutoff_hz"] == 3.0 and whole.states["derivatives"] == "estimated"


@pytest.mark.parametrize("options", [["--rate", "50"], ["--rate", "200"],
                                     ["--stamps", "measured"]])
def test_the_measured_torque_is_the_raw_one_whatever_the_reading(logs, tmp_path, options):
    """--rate (a lower rate low-passes the estimator's input first) and the stamp mode
    change the state estimate, never the scored torque: each row's own current x gain."""
    folder, check, gains = logs
    out = tmp_path / "p.csv"
    assert main(["validate", "--params", str(folder / "soft.json"), "--data",
                 str(folder / "check.csv"), "--drive-gains", str(folder / "gains.json"),
                 "--predictions", str(out), "--out", str(tmp_path / "r.json"), "--quiet",
                 *options]) == 0
    table = predictions(out)
    joints = [k[4:] for k in table if k.startswith("tau_")]
    kept = np.concatenate([[True], ~np.all(np.column_stack(
        [check[f"current_{j}"] for j in joints])[1:] == np.column_stack(
        [check[f"current_{j}"] for j in joints])[:-1], axis=1)])
    raw = np.column_stack([check[f"current_{j}"] for j in joints])[kept] * gains
    np.testing.assert_allclose(stack(table, "tau", joints), raw, rtol=1e-15, atol=0)
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["n_samples"] == len(raw)


@pytest.mark.parametrize("suffix", [".npz", ".csv"])
def test_predictions_rescored_by_hand_give_the_report(hubo, logs, tmp_path, suffix):
    """The predictions file re-scored in plain numpy gives report.json's numbers: per
    joint and pooled, over all samples and over the moving samples."""
    folder, _, _ = logs
    out, report_path = tmp_path / f"pred{suffix}", tmp_path / "report.json"
    assert main(["validate", "--params", str(folder / "soft.json"), "--params",
                 str(folder / "sharp.json"), "--params", "nominal", "--data",
                 str(folder / "check.csv"), "--drive-gains", str(folder / "gains.json"),
                 "--predictions", str(out), "--out", str(report_path), "--quiet"]) == 0
    report = json.loads(report_path.read_text())
    table = predictions(out)
    joints = report["joint_names"]
    assert list(table)[:1 + len(joints)] == ["t", *[f"tau_{j}" for j in joints]]
    tau = stack(table, "tau", joints)
    moving = np.abs(stack(table, "dq", joints)) > report["moving_speed"]
    assert [m["name"] for m in report["models"]] == ["soft", "sharp", "nominal"]
    for model in report["models"]:
        error = stack(table, f"pred_{model['name']}", joints) - tau
        for key, mask in (("all", np.ones_like(moving)), ("moving", moving)):
            metrics = model if key == "all" else model["moving"]
            for j, name in enumerate(joints):
                e, m = error[mask[:, j], j], tau[mask[:, j], j]
                want = {"rms_error": np.sqrt(np.mean(e**2)), "max_error": np.max(np.abs(e)),
                        "normalised_rms": np.sqrt(np.sum(e**2) / np.sum(m**2)),
                        "variance_explained": 1 - np.sum(e**2) / np.sum((m - m.mean())**2),
                        "n_samples": e.size}
                for k, value in want.items():
                    assert metrics["joints"][name][k] == pytest.approx(value, rel=1e-10)
            e, m = error[mask], tau[mask]
            centred = sum(np.sum((tau[mask[:, j], j] - tau[mask[:, j], j].mean()) ** 2)
                          for j in range(len(joints)))
            pooled = metrics["overall"]
            assert pooled["rms_error"] == pytest.approx(np.sqrt(np.mean(e**2)), rel=1e-10)
            assert pooled["normalised_rms"] == pytest.approx(
                np.sqrt(np.sum(e**2) / np.sum(m**2)), rel=1e-10)
            assert pooled["variance_explained"] == pytest.approx(
                1 - np.sum(e**2) / centred, rel=1e-10)


def test_nominal_is_pinocchios_rnea_on_the_urdf(hubo, logs, tmp_path):
    """``--params nominal``: the URDF's own model, no friction, on the states used."""
    folder, _, gains = logs
    result = run_validate(hubo, "nominal", folder / "check.csv", drive_gains=gains,
                          predictions_path=tmp_path / "p.npz")
    assert [m.name for m in result.models] == ["nominal"] and result.model.params == "nominal"
    table = predictions(tmp_path / "p.npz")
    q, dq, ddq = (stack(table, p, hubo.joint_names) for p in ("q", "dq", "ddq"))
    data = hubo.model.createData()
    rnea = np.array([pin.rnea(hubo.model, data, q[k], dq[k], ddq[k]) for k in range(len(q))])
    np.testing.assert_allclose(stack(table, "pred_nominal", hubo.joint_names), rnea,
                               rtol=1e-10, atol=1e-10)
    with pytest.raises(ValueError, match="nominal needs the robot"):
        run_validate(None, "nominal", folder / "check.csv", drive_gains=gains)


def test_outputs_are_checked_before_any_work(logs, tmp_path):
    folder, _, _ = logs
    for bad, message in ((folder / "check.csv", "would overwrite the input"),
                         (tmp_path / "p.txt", "ending in .csv or .npz"),
                         (tmp_path / "r.json", "would overwrite another output")):
        with pytest.raises(ValueError, match=message):
            run_validate(None, folder / "soft.json", folder / "check.csv",
                         out_path=tmp_path / "r.json", predictions_path=bad)
    assert list(tmp_path.iterdir()) == []


def test_model_names_are_short_and_distinct():
    assert model_names(["a/params.json", "b/params.json", "nominal", "c/x y.json"]) == [
        "a_params", "b_params", "nominal", "x_y"]
    twice = model_names(["p.json", "p.json", "nominal", "nominal"])
    assert len(set(twice)) == 4 and twice[2] == "nominal"


def test_poorly_identified_has_one_definition(logs):
    """One rule, one constant: params.json lists exactly the base parameters whose relative
    std is above it (or unknown); no other threshold on a relative std in the code; the
    guide and the design note quote the constant's value."""
    folder, _, _ = logs
    params = json.loads((folder / "soft.json").read_text())
    want = [p["name"] for p in params["base_parameters"]
            if p["relative_std_percent"] is None
            or p["relative_std_percent"] > POORLY_IDENTIFIED_PERCENT]
    assert params["poorly_identified"] == want
    pattern = re.compile(r"relative_std[a-z_]*\s*(\)\s*)?[<>]=?|[<>]=?\s*POORLY")
    for package in ("hubo_arm", "identification"):
        for path in (ROOT / package).rglob("*.py"):
            text = path.read_text(encoding="utf-8")
            own = path == ROOT / "identification" / "estimation" / "estimators.py"
            assert len(pattern.findall(text)) == (1 if own else 0), path
            assert text.count("POORLY_IDENTIFIED_PERCENT =") == (1 if own else 0), path
    quoted = f"{POORLY_IDENTIFIED_PERCENT:g} %"
    for doc in ("docs/guide/real-robot.md", "docs/design/identification.md"):
        text = (ROOT / doc).read_text(encoding="utf-8")
        assert re.search(rf"poorly identified[^.]*{quoted}|{quoted}[^.]*poorly", text,
                         re.IGNORECASE | re.DOTALL), doc


def test_a_log_of_one_repeated_row_names_the_stale_rows_not_the_clock(hubo, tmp_path):
    """Every row equal but the stamps (which advance): not 'no time stamps' (the clock is
    fine), but every row stale and nothing to score, in one line."""
    from identification.errors import DataError

    n = 200
    columns = {"t": np.arange(n) * 0.01,
               **{f"q_{j}": np.full(n, 0.1) for j in hubo.joint_names},
               **{f"tau_{j}": np.full(n, 1.5) for j in hubo.joint_names}}
    path = write_columns(tmp_path / "still.csv", columns)
    with pytest.raises(DataError, match=rf"every row repeats .*\({n - 1} of {n} rows dropped "
                                        r"as stale") as caught:
        run_validate(hubo, "nominal", path)
    assert "time stamps" not in str(caught.value) and "\n" not in str(caught.value)
