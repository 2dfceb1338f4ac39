"""The states an estimate was identified on (``identification.estimation.state_range``):
identify records them, validate counts and warns about the rows outside them."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from hubo_arm.robot import load_robot
from hubo_arm.stages.identify import run_identify
from hubo_arm.stages.measure import run_measure
from hubo_arm.stages.validate import run_validate
from identification.errors import InputError
from identification.estimation.state_range import (
    ABSOLUTE_MARGIN,
    RangeExcess,
    StateRange,
)
from identification.trajectories.fourier import FourierTrajectory
from tests.helpers import kuka_flat_columns


def test_outside_follows_the_margins():
    """Joint 0 identified on q in [0, 1] rad, dq in [-0.5, 0.5] rad/s (margins 0.05 rad and
    0.05 rad/s); joint 1 never moved (the absolute margin alone)."""
    covered = StateRange.empty(2)
    covered.update(np.array([[0.0, 0.3], [1.0, 0.3]]), np.array([[-0.5, 0.0], [0.5, 0.0]]))
    q = np.array([[1.04, 0.3], [1.06, 0.3], [0.5, 0.3], [0.5, 0.3],
                  [0.5, 0.3 + 0.9 * ABSOLUTE_MARGIN], [0.5, 0.3 + 1.1 * ABSOLUTE_MARGIN]])
    dq = np.array([[0.0, 0.0], [0.0, 0.0], [0.54, 0.0], [-0.56, 0.0], [0.0, 0.0], [0.0, 0.0]])
    want = np.array([[False, False], [True, False], [False, False], [True, False],
                     [False, False], [False, True]])
    np.testing.assert_array_equal(covered.outside(q, dq), want)
    excess = RangeExcess(covered)
    excess.add(q[:3], dq[:3])
    excess.add(q[3:], dq[3:])
    assert excess.rows == 6 and excess.rows_outside == 3 and excess.share == pytest.approx(0.5)
    np.testing.assert_array_equal(excess.joint_outside, [2, 1])
    assert excess.worst(["a", "b"]).startswith("a: velocities -0.56 to 0.54 rad/s against -0.5")


def test_continuous_joints_count_modulo_a_turn():
    """A continuous joint a turn away is the same pose; a revolute joint is not."""
    covered = StateRange.empty(2)
    covered.update(np.array([[-0.2, -0.2], [0.2, 0.2]]), np.zeros((2, 2)))
    turning = StateRange(covered.q_min, covered.q_max, covered.dq_min, covered.dq_max,
                         np.array([True, False]))
    q = np.array([[0.1 + 2 * np.pi, 0.1], [1.0 + 2 * np.pi, 0.1], [0.1 - 4 * np.pi, 0.1],
                  [0.1, 0.1 + 2 * np.pi]])
    want = [[False, False], [True, False], [False, False], [False, True]]
    np.testing.assert_array_equal(turning.outside(q, np.zeros((4, 2))), want)
    assert covered.outside(q[:1], np.zeros((1, 2)))[0, 0]  # not periodic: a turn is outside


def test_record_round_trip_and_refusals():
    covered = StateRange.empty(2)
    covered.update(np.array([[0.0, -1.0], [2.0, 1.0]]), np.array([[0.1, -0.2], [0.3, 0.4]]))
    record = json.loads(json.dumps(covered.to_json(["a", "b"])))
    back = StateRange.from_json(record, ["b", "a"], "p.json")  # in the order asked for
    np.testing.assert_array_equal(back.q_min, [-1.0, 0.0])
    np.testing.assert_array_equal(back.dq_max, [0.4, 0.3])
    assert StateRange.from_json(record, ["a", "c"], "p.json") is None  # another joint
    assert StateRange.from_json(None, ["a"], "p.json") is None
    record["joints"]["a"]["dq"] = [0.1, None]
    with pytest.raises(InputError, match="p.json: state_range is malformed"):
        StateRange.from_json(record, ["a", "b"], "p.json")
    # rows with NaN do not widen the range
    covered.update(np.array([[np.nan, 5.0]]), np.array([[0.0, 0.0]]))
    assert covered.q_max[1] == 1.0


def _trajectory(robot, path, seed: int, amplitude: float) -> None:
    rng = np.random.default_rng(seed)
    a, b = (amplitude * rng.standard_normal((5, robot.nv)) for _ in range(2))
    q0 = 0.5 * (robot.q_exc_lower + robot.q_exc_upper)
    content = FourierTrajectory(q0, a, b, 2 * np.pi / 10.0).to_dict()
    path.write_text(json.dumps(content | {"joint_names": robot.joint_names}))


def _columns(path, prefix: str, names: list[str]) -> np.ndarray:
    with open(path, newline="") as handle:
        rows = list(csv.DictReader(handle))
    return np.array([[float(row[f"{prefix}{n}"]) for n in names] for row in rows])


@pytest.fixture(scope="module")
def runs(hubo, tmp_path_factory):
    """Identified on a motion; validated on the same motion at 0.7 of its size (inside the
    identified states: the motion oscillates about q0 at zero mean velocity) and on a wider
    one."""
    folder = tmp_path_factory.mktemp("state_range")
    for name, seed, amplitude in (("fit", 1, 0.1), ("near", 1, 0.07), ("wide", 3, 0.2)):
        _trajectory(hubo, folder / f"{name}.json", seed, amplitude)
        run_measure(hubo, folder / f"{name}.json", folder / f"{name}.csv", ideal=True,
                    rate=40.0, with_derivatives=True)
    run_identify(hubo, folder / "fit.csv", folder / "params.json", method="ridge",
                 armature=False)
    return folder


def test_identify_records_the_logged_interval(hubo, runs):
    """With measured derivatives the fitted states are the logged ones: the record is their
    minimum and maximum per joint."""
    record = json.loads((runs / "params.json").read_text())["state_range"]
    names = hubo.joint_names
    for prefix, key in (("q_", "q"), ("dq_", "dq")):
        logged = _columns(runs / "fit.csv", prefix, names)
        got = np.array([record["joints"][n][key] for n in names])
        np.testing.assert_allclose(got[:, 0], logged.min(axis=0), rtol=0, atol=1e-12)
        np.testing.assert_allclose(got[:, 1], logged.max(axis=0), rtol=0, atol=1e-12)


def test_positions_only_the_interval_is_every_row_read(hubo, runs, tmp_path):
    """From positions alone identify drops each segment's filter edges (three cut-off
    periods) from the fit; the positions there are still the log's: the record holds every
    row, and validate on the very log finds nothing outside."""
    run_measure(hubo, runs / "fit.json", tmp_path / "full.csv", ideal=True, rate=100.0)
    with open(tmp_path / "full.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    keep = [k for k in rows[0] if not k.startswith(("dq_", "ddq_"))]  # t, q_, tau_
    with open(tmp_path / "q.csv", "w", newline="") as handle:
        writer = csv.DictWriter(handle, keep, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    window = f"{tmp_path / 'q.csv'}@0:7"  # not a whole period: the filter's edges are cut
    params = tmp_path / "q.json"
    run_identify(hubo, window, params, method="ridge", armature=False, cutoff=5.0,
                 warn=lambda _m: None)
    fitted = json.loads(params.read_text())
    logged = _columns(tmp_path / "q.csv", "q_", hubo.joint_names)[:701]  # t = 0 to 7 s
    assert fitted["derivatives"] == "estimated"
    assert fitted["n_samples"] < 701 - 100  # at least half a second cut at each end
    got = np.array([fitted["state_range"]["joints"][n]["q"] for n in hubo.joint_names])
    np.testing.assert_allclose(got, np.column_stack([logged.min(0), logged.max(0)]),
                               rtol=0, atol=1e-9)
    report = run_validate(hubo, params, window, warn=lambda _m: None)
    assert report.n_samples == 701 and report.model.state_range["rows_outside"] == 0


def test_validate_warns_on_a_log_outside_the_identified_states(hubo, runs, tmp_path):
    warnings: list[str] = []
    near = run_validate(hubo, runs / "params.json", runs / "near.csv", warn=warnings.append)
    assert near.model.state_range["share_outside"] == 0.0 and warnings == []
    report = tmp_path / "report.json"
    wide = run_validate(hubo, runs / "params.json", runs / "wide.csv", out_path=report,
                        warn=warnings.append)
    share = wide.model.state_range["share_outside"]
    assert share > 0.1
    assert len(warnings) == 1 and "leave the states its identification logs covered" in warnings[0]
    assert f"{100 * share:.1f} %" in warnings[0]
    assert json.loads(report.read_text())["state_range"]["rows_outside"] == round(
        share * wide.n_samples)
    # the oracle: count the rows outside from the CSV columns and the record directly
    record = json.loads((runs / "params.json").read_text())["state_range"]["joints"]
    names = hubo.joint_names
    q, dq = (_columns(runs / "wide.csv", p, names) for p in ("q_", "dq_"))
    lo, hi = (np.array([record[n]["q"][k] for n in names]) for k in (0, 1))
    dlo, dhi = (np.array([record[n]["dq"][k] for n in names]) for k in (0, 1))
    qm = np.maximum(0.05 * (hi - lo), ABSOLUTE_MARGIN)
    dm = np.maximum(0.1 * np.maximum(abs(dlo), abs(dhi)), ABSOLUTE_MARGIN)
    out = (q < lo - qm) | (q > hi + qm) | (dq < dlo - dm) | (dq > dhi + dm)
    assert wide.model.state_range["rows_outside"] == int(np.count_nonzero(out.any(axis=1)))


def test_each_log_file_is_counted_and_warned_about_on_its_own(hubo, runs):
    """A wide log beside a covered one: the wide one's share, not the pooled one, decides,
    and the warning names it."""
    warnings: list[str] = []
    both = run_validate(hubo, runs / "params.json", [runs / "near.csv", runs / "wide.csv"],
                        warn=warnings.append)
    record = both.model.state_range
    near, wide = record["files"]
    assert near["rows_outside"] == 0 and wide["rows_outside"] > 0
    assert record["rows_outside"] == wide["rows_outside"]
    assert record["rows"] == near["rows"] + wide["rows"] == both.n_samples
    assert len(warnings) == 1 and f"of {runs / 'wide.csv'}" in warnings[0]
    assert f"{100 * wide['share_outside']:.1f} %" in warnings[0]


def test_a_params_file_without_the_record_is_scored_without_it(hubo, runs, tmp_path):
    params = json.loads((runs / "params.json").read_text())
    del params["state_range"]
    older = tmp_path / "older.json"
    older.write_text(json.dumps(params))
    warnings: list[str] = []
    report = run_validate(hubo, older, runs / "wide.csv", warn=warnings.append)
    assert report.model.state_range is None and warnings == []


ROOT = Path(__file__).resolve().parents[1]
KUKA = next((folder / "shared" / "data" / "kuka_lwr4" for folder in ROOT.parents
             if (folder / "shared" / "data" / "kuka_lwr4").is_dir()), ROOT / "missing")


@pytest.mark.skipif(not (KUKA / "measurements_3.npz").is_file(),
                    reason="the KUKA LWR4+ logs (shared/data/kuka_lwr4) are absent")
def test_real_runs_held_out_inside_and_outside(tmp_path):
    """KUKA LWR4+: run 1 moves within what runs 2 + 3 cover, run 3 faster than runs 1 + 2
    (up to 1.7 rad/s on lwr_2_joint against 0.85): only the second is warned about."""
    robot = load_robot(str(KUKA / "kuka_lwr4.urdf"))
    for k in (1, 2, 3):
        np.savez(tmp_path / f"m{k}.npz",
                 **kuka_flat_columns(KUKA / f"measurements_{k}.npz", robot.joint_names))
    shares = {}
    for held, fitted in ((1, (2, 3)), (3, (1, 2))):
        params = tmp_path / f"p{held}.json"
        run_identify(robot, [tmp_path / f"m{k}.npz" for k in fitted], params,
                     warn=lambda _m: None)
        warnings: list[str] = []
        report = run_validate(robot, params, tmp_path / f"m{held}.npz", warn=warnings.append)
        shares[held] = (report.model.state_range["share_outside"], warnings)
    assert shares[1] == (0.0, [])
    share, warnings = shares[3]
    assert share > 0.5 and len(warnings) == 1


def test_an_exported_model_keeps_both_checks(hubo, runs, tmp_path):
    """Scored through its exported URDF (``--params nominal``), a model keeps its state
    range and its fit logs (the sidecar's ``source``): the same warnings as its params file."""
    from hubo_arm.stages.export import run_export

    params = tmp_path / "physical.json"
    run_identify(hubo, runs / "fit.csv", params, method="physical", armature=False,
                 warn=lambda _m: None)
    urdf = tmp_path / "identified.urdf"
    run_export(hubo, params, urdf)
    exported = load_robot(str(urdf))
    for log, key in ((runs / "wide.csv", "leave the states"),
                     (runs / "fit.csv", "was identified on")):
        said: dict[str, list[str]] = {}
        for source, robot in ((params, hubo), ("nominal", exported)):
            warnings: list[str] = []
            run_validate(robot, source, log, warn=warnings.append)
            # the text from the key on (the share, the joint, the intervals), the model's
            # name before it differs
            said[str(source)] = [w[w.index(key):] for w in warnings if key in w]
        assert len(said["nominal"]) == 1 and said["nominal"] == said[str(params)]


def test_a_locked_joint_held_elsewhere_is_warned_about(tmp_path):
    """Identified with the wrist locked (--joints); validated on logs holding the wrist at
    rest at the identified lock pose (no word) and 0.5 rad from it (warned, recorded)."""
    joints = ["LSP", "LSR", "LSY", "LEP"]
    arm = load_robot("hubo_arm", joints=joints)
    _trajectory(arm, tmp_path / "t.json", 4, 0.1)
    run_measure(arm, tmp_path / "t.json", tmp_path / "m.csv", ideal=True, rate=40.0,
                with_derivatives=True)
    params = tmp_path / "p.json"
    run_identify(arm, tmp_path / "m.csv", params, armature=False, warn=lambda _m: None)
    locks = json.loads(params.read_text())["import"]["locked_joints"]
    with open(tmp_path / "m.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    said = {}
    for shift in (0.0, 0.5):
        log = tmp_path / f"held_{shift:g}.csv"
        with open(log, "w", newline="") as handle:
            names = [*rows[0], *(f"q_{j}" for j in locks)]
            writer = csv.DictWriter(handle, names)
            writer.writeheader()
            writer.writerows({**row, **{f"q_{j}": repr(lock["position"] + shift)
                                        for j, lock in locks.items()}} for row in rows)
        warnings: list[str] = []
        report = run_validate(load_robot("hubo_arm", joints=joints), params, log,
                              warn=warnings.append)
        said[shift] = ([w for w in warnings if "locked joint" in w],
                       (report.model.state_range or {}).get("locked_joints_moved"))
    assert said[0.0] == ([], None)
    lines, moved = said[0.5]
    assert len(lines) == 1 and set(moved) == set(locks)
    for j, lock in locks.items():
        assert moved[j]["identified"] == pytest.approx(lock["position"])
        assert moved[j]["logged"] == pytest.approx(lock["position"] + 0.5)


def test_payload_says_when_its_loaded_logs_leave_the_unloaded_states(hubo, runs, tmp_path):
    from hubo_arm.stages.payload import run_payload

    said = {}
    for name in ("near", "wide"):
        warnings: list[str] = []
        result = run_payload(hubo, runs / "params.json", runs / f"{name}.csv",
                             tmp_path / f"{name}.json", warn=warnings.append)
        said[name] = ([w for w in warnings if "leave the states" in w],
                      result.state_range["share_outside"])
    assert said["near"] == ([], 0.0)
    lines, share = said["wide"]
    assert share > 0.1 and len(lines) == 1 and f"{100 * share:.1f} %" in lines[0]
