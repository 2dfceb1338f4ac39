"""Export of the identified model to URDF: reload, torque parity, refusal of bad estimates."""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest
from lxml import etree

from hubo_arm.robot import load_robot
from hubo_arm.stages.export import run_export
from identification.errors import DataError, InputError
from identification.physical import log_cholesky as lc
from identification.physical.estimate import physical_estimate
from identification.regressor.base_parameters import compute_base_parameters, random_states
from identification.regressor.observation import ColumnSet, observation_matrix
from identification.urdf.export import (
    export_identified_urdf,
    load_identified_dynamics,
    load_identified_model,
    model_torques,
)
from identification.urdf.reader import read_armature
from identification.urdf.sidecar import sidecar_path
from tests.conftest import run_cli

PARITY = 1e-9


def identified(robot, columns: ColumnSet, seed: int) -> dict:
    """A physical estimate of ``robot`` from noisy torques of a perturbed true robot."""
    rng = np.random.default_rng(seed)
    n = robot.nv
    base = compute_base_parameters(robot.model, robot.q_lower, robot.q_upper, columns)
    n_extra = len(base.column_names) - 10 * n
    true = np.concatenate([
        robot.parameters() * rng.uniform(0.9, 1.1, 10 * n),  # only generates the data
        rng.uniform(0.2, 1.0, n_extra),
    ])
    q, dq, ddq = random_states(rng, robot.q_lower, robot.q_upper, 200)
    w = observation_matrix(robot.model, robot.data, q, dq, ddq, columns)
    tau = w @ true + 0.05 * rng.standard_normal(w.shape[0])
    prior = np.concatenate([robot.parameters(), np.zeros(n_extra)])
    est = physical_estimate(w, tau, base, prior, n)
    assert est.success, est.message
    return {"robot": robot, "base": base, "est": est, "columns": columns, "rng": rng}


@pytest.fixture(scope="module")
def hubo_identified(hubo):
    return identified(hubo, ColumnSet(friction=True, armature=True), seed=1)


def relative_parity(case: dict, model) -> float:
    """max |reloaded torque - base regressor x base estimate| / max |torque| on new states."""
    robot, base, est = case["robot"], case["base"], case["est"]
    q, dq, ddq = random_states(case["rng"], robot.q_lower, robot.q_upper, 100)
    w = observation_matrix(robot.model, robot.data, q, dq, ddq, case["columns"])
    predicted = (base.base_regressor(w) @ est.base_values).reshape(-1, robot.nv)
    reloaded = model_torques(model, q, dq, ddq)
    return float(np.max(np.abs(reloaded - predicted)) / np.max(np.abs(predicted)))


def export(case: dict, path, theta=None) -> dict:
    robot = case["robot"]
    return export_identified_urdf(
        robot.urdf_path, path, robot.joint_names,
        case["est"].theta if theta is None else theta, case["base"].column_names,
        package_dirs=robot.package_dirs,
    )


def test_hubo_export_reloads_to_the_predicted_torques(hubo_identified, tmp_path):
    out = tmp_path / "identified.urdf"
    summary = export(hubo_identified, out)
    robot, est = hubo_identified["robot"], hubo_identified["est"]
    model = load_identified_model(out, robot.joint_names)
    assert relative_parity(hubo_identified, model) < PARITY
    n = robot.nv
    np.testing.assert_allclose(model.damping, est.theta[10 * n : 11 * n], rtol=1e-15)
    np.testing.assert_allclose(model.friction, est.theta[11 * n : 12 * n], rtol=1e-15)
    np.testing.assert_allclose(model.armature, est.theta[12 * n : 13 * n], rtol=1e-15)
    assert summary["reload_relative_difference"] < 1e-12
    # the project's robot loader gives the same inertias (armature is applied separately)
    again = load_robot(out)
    assert again.joint_names == robot.joint_names
    np.testing.assert_allclose(again.parameters(), est.theta[: 10 * n], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(read_armature(out, robot.joint_names), model.armature)


def test_exported_model_can_be_simulated(hubo_identified, tmp_path):
    out = tmp_path / "identified.urdf"
    export(hubo_identified, out)
    robot = hubo_identified["robot"]
    model = load_identified_model(out, robot.joint_names)
    data = model.createData()
    q, dq, ddq = random_states(np.random.default_rng(4), robot.q_lower, robot.q_upper, 20)
    for k in range(q.shape[0]):
        upper = np.triu(pin.crba(model, data, q[k]))  # Pinocchio fills the upper triangle
        assert np.linalg.eigvalsh(upper + np.triu(upper, 1).T)[0] > 0
        tau = pin.rnea(model, data, q[k], dq[k], ddq[k])
        np.testing.assert_allclose(pin.aba(model, data, q[k], dq[k], tau), ddq[k],
                                   rtol=1e-9, atol=1e-9)


def test_fixed_palm_is_merged_into_the_last_link(hubo_identified, tmp_path):
    out = tmp_path / "identified.urdf"
    export(hubo_identified, out)
    root = etree.parse(str(out)).getroot()
    links = {link.get("name"): link for link in root.findall("link")}
    assert links["Body_palm"].find("inertial") is None  # merged: counted once, in link 6
    mass = float(links["Body_LWP"].find("inertial/mass").get("value"))
    assert mass == hubo_identified["est"].theta[50]
    # the original palm geometry is kept
    assert links["Body_palm"].find("visual") is not None
    origin = links["Body_LWP"].find("inertial/origin")
    assert origin.get("rpy") == "0 0 0"
    com = np.array([float(v) for v in origin.get("xyz").split()])
    np.testing.assert_allclose(com, hubo_identified["est"].theta[51:54] / mass, rtol=1e-15)


def test_panda_export_with_locked_fingers_and_meshes(panda, tmp_path):
    case = identified(panda, ColumnSet(friction=True), seed=2)
    out = tmp_path / "elsewhere" / "panda_identified.urdf"
    export(case, out)
    model = load_identified_model(out, panda.joint_names)
    assert relative_parity(case, model) < PARITY
    # loads with its meshes from another folder (mesh paths were made absolute)
    again = load_robot(out)
    assert again.visual_model.ngeoms == panda.visual_model.ngeoms
    np.testing.assert_allclose(again.parameters(), case["est"].theta[:70], rtol=1e-12,
                               atol=1e-15)
    assert np.all(again.model.armature == 0)


def test_export_without_friction_clears_the_original_dynamics(panda, tmp_path):
    case = identified(panda, ColumnSet(), seed=3)
    assert np.all(panda.model.damping > 0)  # the original URDF has damping
    out = tmp_path / "panda.urdf"
    export(case, out)
    model = load_identified_model(out, panda.joint_names)
    assert np.all(model.damping == 0) and np.all(model.friction == 0)
    assert relative_parity(case, model) < PARITY


def test_inconsistent_estimates_are_refused_naming_the_link(hubo_identified, tmp_path):
    base, est = hubo_identified["base"], hubo_identified["est"]
    out = tmp_path / "refused.urdf"
    zeros_elsewhere = base.standard_from_base(est.base_values)  # OLS's convention
    with pytest.raises(ValueError, match=r"link 1 \(Body_LSP\): mass not positive"):
        export(hubo_identified, out, zeros_elsewhere)
    assert not out.exists()

    theta = est.theta.copy()
    theta[20:30] = [1.0, 0, 0, 0, 1e-4, 0, 1.0, 0, 0, 0.5]  # link 3 breaks the triangle
    with pytest.raises(ValueError, match=r"link 3 \(Body_LSY\): triangle inequality"):
        export(hubo_identified, out, theta)

    theta = est.theta.copy()
    theta[base.column_names.index("fv_2")] = -0.1
    with pytest.raises(ValueError, match=r"joint LSR: negative viscous friction fv_2"):
        export(hubo_identified, out, theta)
    assert not out.exists()
    assert lc.inconsistent_links(zeros_elsewhere, 6)


def _params_file(path, case: dict, theta: np.ndarray, method: str) -> None:
    robot, base = case["robot"], case["base"]
    path.write_text(json.dumps({
        "robot": robot.name,
        "joint_names": robot.joint_names,
        "method": method,
        "column_names": base.column_names,
        "base_indices": [int(i) for i in base.base_indices],
        "base_parameters": [{"name": name, "value": float(value)}
                            for name, value in zip(base.names, base.project(theta), strict=True)],
        "standard_estimate": [float(v) for v in theta],
    }))


def test_stage_writes_the_urdf(hubo_identified, tmp_path):
    params = tmp_path / "params.json"
    _params_file(params, hubo_identified, hubo_identified["est"].theta, "physical")
    messages: list[str] = []
    summary = run_export(None, params, tmp_path / "id.urdf", progress=messages.append)
    assert summary.robot == "hubo_arm" and summary.method == "physical"
    assert summary.masses == tuple(hubo_identified["est"].theta[0:60:10])
    assert messages and all(m.startswith("export:") for m in messages)
    model = load_identified_model(tmp_path / "id.urdf", hubo_identified["robot"].joint_names)
    assert relative_parity(hubo_identified, model) < PARITY


def test_cli_exports_and_refuses_in_one_line(hubo_identified, tmp_path):
    good = tmp_path / "params.json"
    _params_file(good, hubo_identified, hubo_identified["est"].theta, "physical")
    out = tmp_path / "identified.urdf"
    done = run_cli("export", "--params", str(good), "--out", str(out), "--json")
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["urdf"] == str(out) and out.exists()

    bad = tmp_path / "ols.json"
    base, est = hubo_identified["base"], hubo_identified["est"]
    _params_file(bad, hubo_identified, base.standard_from_base(est.base_values), "ols")
    refused = run_cli("export", "--params", str(bad), "--out", str(tmp_path / "no.urdf"))
    assert refused.returncode == 2
    lines = refused.stderr.strip().splitlines()
    assert lines[-1].startswith("hubo-arm: error:") and "Traceback" not in refused.stderr
    assert "link 1 (Body_LSP): mass not positive" in lines[-1] and str(bad) in lines[-1]
    assert not (tmp_path / "no.urdf").exists()

    broken = tmp_path / "broken.json"
    broken.write_text(json.dumps({"joint_names": ["LSP"], "column_names": []}))
    missing = run_cli("export", "--params", str(broken), "--out", str(tmp_path / "x.urdf"))
    assert missing.returncode == 2
    assert "missing key 'base_indices'" in missing.stderr.strip().splitlines()[-1]


def test_export_of_a_robot_identified_on_some_joints(tmp_path):
    """params.json of ``--joints LSP,LSR,LEP``: the export reloads that sub-robot (other
    joints locked) from the file and its URDF gives the same torques as the estimate."""
    arm = load_robot("hubo_arm", joints=["LSP", "LSR", "LEP"])
    case = identified(arm, ColumnSet(), seed=5)
    params = tmp_path / "params.json"
    _params_file(params, case, case["est"].theta, "physical")
    assert json.loads(params.read_text())["robot"] == "hubo_arm"  # the joints say the rest
    summary = run_export(None, params, tmp_path / "id.urdf")
    assert summary.joint_names == ("LSP", "LSR", "LEP") and summary.nv == 3
    model = load_identified_model(tmp_path / "id.urdf", arm.joint_names)
    assert relative_parity(case, model) < PARITY
    with pytest.raises(ValueError, match="parameters are for joints LSP, LSR, LEP"):
        run_export(load_robot("hubo_arm"), params, tmp_path / "full.urdf")
    assert not (tmp_path / "full.urdf").exists()


# ---------------------------------------------------------------- the sidecar (issue 25)

OFFSET_COLUMNS = ColumnSet(friction_model="viscous-coulomb-offset", coulomb_speed=0.02,
                           armature=True)


@pytest.fixture(scope="module")
def hubo_offsets(hubo):
    """A physical estimate with offsets f0 (either sign), a smooth Coulomb sign and Ia."""
    case = identified(hubo, OFFSET_COLUMNS, seed=6)
    n = hubo.nv
    theta = case["est"].theta.copy()
    f0 = [case["base"].column_names.index(f"f0_{j}") for j in range(1, n + 1)]
    assert np.any(theta[f0] < 0) or np.any(theta[f0] > 0)
    return case


def test_urdf_and_sidecar_reload_to_the_estimate_torques(hubo_offsets, tmp_path):
    case = hubo_offsets
    robot, base, est = case["robot"], case["base"], case["est"]
    out = tmp_path / "identified.urdf"
    summary = export_identified_urdf(robot.urdf_path, out, robot.joint_names, est.theta,
                                     base.column_names, package_dirs=robot.package_dirs,
                                     coulomb_speed=0.02)
    side = sidecar_path(out)
    assert summary["sidecar"] == str(side) and side.name == "identified.urdf.dynamics.json"
    assert summary["in_sidecar"] == ["Ia", "coulomb_speed", "f0"]
    assert {"inertials", "fv", "fc"} <= set(summary["in_urdf"])
    assert summary["torque_relative_difference"] <= 1e-12
    dynamics = load_identified_dynamics(out)
    assert dynamics.joint_names == robot.joint_names and dynamics.coulomb_speed == 0.02
    n = robot.nv
    index = {name: i for i, name in enumerate(base.column_names)}
    np.testing.assert_array_equal(dynamics.offset, [est.theta[index[f"f0_{j}"]]
                                                    for j in range(1, n + 1)])
    # the oracle: the estimate's own prediction, base regressor x base values, new states
    q, dq, ddq = random_states(np.random.default_rng(61), robot.q_lower, robot.q_upper, 100)
    w = observation_matrix(robot.model, robot.data, q, dq, ddq, OFFSET_COLUMNS)
    predicted = (base.base_regressor(w) @ est.base_values).reshape(-1, n)
    reloaded = dynamics.torques(q, dq, ddq)
    assert np.max(np.abs(reloaded - predicted)) <= 1e-12 * np.max(np.abs(predicted))
    # the URDF alone misses what only the sidecar holds
    alone = model_torques(load_identified_model(out, robot.joint_names), q, dq, ddq)
    assert np.max(np.abs(alone - predicted)) > 1e-3 * np.max(np.abs(predicted))
    record = json.loads(side.read_text())
    assert record["coulomb_sign"] == "tanh(dq / coulomb_speed)"
    assert record["urdf"] == "identified.urdf" and len(record["urdf_sha256"]) == 64


def test_a_sidecar_that_does_not_belong_to_the_urdf_is_refused(hubo_offsets, tmp_path):
    case = hubo_offsets
    robot, base, est = case["robot"], case["base"], case["est"]
    out = tmp_path / "identified.urdf"
    export_identified_urdf(robot.urdf_path, out, robot.joint_names, est.theta,
                           base.column_names, coulomb_speed=0.02)
    other = tmp_path / "other.urdf"
    export_identified_urdf(robot.urdf_path, other, robot.joint_names, 1.01 * est.theta,
                           base.column_names, coulomb_speed=0.02)
    with pytest.raises(DataError, match="written for another URDF"):
        load_identified_dynamics(out, sidecar=sidecar_path(other))
    with pytest.raises(InputError, match="no sidecar beside"):
        load_identified_dynamics(out, sidecar=tmp_path / "missing.json")
    found = load_identified_dynamics(out, joint_names=robot.joint_names)
    assert found.sidecar == str(sidecar_path(out))
    broken = json.loads(sidecar_path(out).read_text())
    broken["offset"] = broken["offset"][:-1]
    sidecar_path(out).write_text(json.dumps(broken))
    with pytest.raises(DataError, match="'offset' must be a list of 6 numbers"):
        load_identified_dynamics(out)
    export_identified_urdf(robot.urdf_path, out, robot.joint_names, est.theta,
                           base.column_names, coulomb_speed=0.02)  # a matching pair again
    with pytest.raises(DataError, match="joints .* differ"):
        load_identified_dynamics(out, joint_names=robot.joint_names[::-1])


def test_a_refused_export_writes_neither_file(hubo_offsets, tmp_path):
    case = hubo_offsets
    robot, base, est = case["robot"], case["base"], case["est"]
    out = tmp_path / "refused.urdf"
    theta = est.theta.copy()
    theta[base.column_names.index("fc_3")] = -0.2
    with pytest.raises(ValueError, match="negative Coulomb friction fc_3"):
        export_identified_urdf(robot.urdf_path, out, robot.joint_names, theta,
                               base.column_names, coulomb_speed=0.02)
    assert not out.exists() and not sidecar_path(out).exists()
    with pytest.raises(InputError, match="Coulomb speed must be finite"):
        export_identified_urdf(robot.urdf_path, out, robot.joint_names, est.theta,
                               base.column_names, coulomb_speed=-1.0)
    assert not out.exists() and not sidecar_path(out).exists()


def test_stage_export_names_the_sidecar_and_keeps_the_coulomb_speed(hubo_offsets, tmp_path):
    case = hubo_offsets
    params = tmp_path / "params.json"
    _params_file(params, case, case["est"].theta, "physical")
    record = json.loads(params.read_text())
    record |= {"friction_model": "viscous-coulomb-offset", "coulomb_speed": 0.02}
    params.write_text(json.dumps(record))
    messages: list[str] = []
    summary = run_export(None, params, tmp_path / "id.urdf", progress=messages.append)
    side = tmp_path / "id.urdf.dynamics.json"
    assert summary.sidecar == str(side) and side.is_file()
    assert any(str(side) in m and "f0" in m for m in messages)
    assert load_identified_dynamics(tmp_path / "id.urdf").coulomb_speed == 0.02


def test_a_joint_named_like_a_link_exports_and_reloads(tmp_path):
    """SO-100's 'gripper' names both a joint (locked) and a link: the export reloads with
    the gripper locked, to the loader's own rigid-body torques (Pinocchio's rnea)."""
    arm = load_robot("so100")
    assert "gripper" not in arm.joint_names
    theta = arm.parameters()
    names = [f"{p}_{j + 1}" for j in range(arm.nv) for p in
             ("m", "mx", "my", "mz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")]
    out = tmp_path / "so100_identified.urdf"
    export_identified_urdf(arm.urdf_path, out, arm.joint_names, theta, names)
    model = load_identified_model(out, arm.joint_names)
    rng = np.random.default_rng(0)
    q = rng.uniform(arm.q_lower, arm.q_upper)
    dq, ddq = rng.standard_normal((2, arm.nv))
    expected = pin.rnea(arm.model, arm.data, q, dq, ddq)
    got = pin.rnea(model, model.createData(), q, dq, ddq)
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-12)
