"""Issue 11 regressions: every input is checked against its robot, and no path or port reaches
further than it should. One test per item, each failing on the code before the fix."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from control.recursive_regressor import recursive_slotine_li_regressor
from control.regressor import slotine_li_regressor
from hubo_arm import meshcat_server, viewer
from hubo_arm.cli import main
from hubo_arm.params_file import read_params
from hubo_arm.robot import load_robot
from hubo_arm.truth_file import true_vector
from identification.logs.data import ExperimentData, read_data
from identification.logs.data_limits import limit_warnings
from identification.regressor.base_parameters import compute_base_parameters
from identification.regressor.observation import ColumnSet, observation_matrix
from identification.trajectories.fourier import (
    FourierTrajectory,
    check_trajectory_limits,
    load_trajectory,
)
from identification.urdf.checks import check_urdf
from tests.conftest import ROOT
from tests.fuzz_cases import two_link_text, valid_params


def rnea_of(robot):
    data = robot.model.createData()
    return lambda q, qd, qdd: np.array(
        [pin.rnea(robot.model, data, q[k], qd[k], qdd[k]) for k in range(len(q))])


def small_trajectory(robot, scale: float = 0.1, seed: int = 1) -> FourierTrajectory:
    rng = np.random.default_rng(seed)
    a = scale * rng.standard_normal((5, robot.nv))
    b = scale * rng.standard_normal((5, robot.nv))
    return FourierTrajectory(0.5 * (robot.q_exc_lower + robot.q_exc_upper), a, b, 2 * np.pi / 10)


# ----------------------------------------------------------------------------- item 14


def test_item14_library_entry_points_check_their_arguments(hubo):
    model, data, n = hubo.model, hubo.model.createData(), hubo.nv
    z = np.zeros(n)
    for regressor in (slotine_li_regressor, recursive_slotine_li_regressor):
        with pytest.raises(ValueError, match="'qd_r' must have 6 values .* got shape \\(5,\\)"):
            regressor(model, data, z, z, np.zeros(5), z)
        y = regressor(model, data, z, z, z, z)  # a right call still works
        assert y.shape == (n, 10 * n)
    with pytest.raises(ValueError, match="joint 'LSR' has its lower position limit"):
        compute_base_parameters(model, hubo.q_upper * 0 + [0, 1, 0, 0, 0, 0], np.zeros(n))
    with pytest.raises(ValueError, match="joint 'LSP' has non-finite position limits"):
        compute_base_parameters(model, np.full(n, np.nan), hubo.q_upper)
    t = np.arange(4.0)
    with pytest.raises(ValueError, match="tau has shape \\(4, 5\\), expected \\(4, 6\\)"):
        ExperimentData(t, np.zeros((4, n)), np.zeros((4, 5)), hubo.joint_names)
    with pytest.raises(ValueError, match="tau has shape \\(2, 6\\)"):
        ExperimentData(t, np.zeros((4, n)), np.zeros((2, n)), hubo.joint_names)
    q = np.zeros((3, n))
    q[1, 2] = np.nan
    with pytest.raises(ValueError, match="observation matrix: non-finite q .* sample 2, joint 3"):
        observation_matrix(model, data, q, np.zeros((3, n)), np.zeros((3, n)))


# ----------------------------------------------------------------------------- item 5


def test_item5_trajectory_is_checked_on_a_dense_grid_against_the_limits(hubo, tmp_path):
    trajectory = small_trajectory(hubo)
    args = (hubo.q_lower, hubo.q_upper, hubo.v_max, hubo.joint_names, hubo.tau_max,
            rnea_of(hubo))
    assert check_trajectory_limits(trajectory, "t.json", *args) == []
    content = trajectory.to_dict() | {"feasible": True, "margins": {"position": [1.0] * 6}}
    content["a"] = (20 * np.array(content["a"])).tolist()  # the stale 'feasible' is not believed
    content["b"] = (20 * np.array(content["b"])).tolist()
    (tmp_path / "big.json").write_text(json.dumps(content))
    big, _ = load_trajectory(tmp_path / "big.json")
    with pytest.raises(ValueError, match="big.json: the trajectory leaves the robot's limits: "
                                         "joint LSP: position"):
        check_trajectory_limits(big, str(tmp_path / "big.json"), *args)
    warnings: list[str] = []
    found = check_trajectory_limits(big, "big.json", *args, allow=True, warn=warnings.append)
    assert found and len(warnings) == len(found)
    weak = check_trajectory_limits(trajectory, "t.json", hubo.q_lower, hubo.q_upper, hubo.v_max,
                                   hubo.joint_names, hubo.tau_max / 100, rnea_of(hubo),
                                   allow=True)
    assert any(line.startswith("joint LSP: effort") for line in weak)  # torques by rnea
    shifted = FourierTrajectory(trajectory.q0 + 10.0, trajectory.a, trajectory.b,
                                trajectory.omega_f)
    with pytest.raises(ValueError, match="is above its upper limit"):
        check_trajectory_limits(shifted, "shifted", *args)
    content = trajectory.to_dict()
    content["period"] = 3.0  # omega_f says 10 s
    (tmp_path / "period.json").write_text(json.dumps(content))
    with pytest.raises(ValueError, match="'period' is 3.0 s but 'omega_f'"):
        load_trajectory(tmp_path / "period.json")


# ----------------------------------------------------------------------------- item 6


@pytest.fixture(scope="module")
def two_link(tmp_path_factory):
    path = tmp_path_factory.mktemp("two") / "two.urdf"
    path.write_text(two_link_text())
    return load_robot(path)


def test_item6_params_base_values_must_be_the_projection_of_the_standard_estimate(
        two_link, tmp_path):
    content = valid_params(two_link, seed=2)
    (tmp_path / "ok.json").write_text(json.dumps(content))
    read_params(tmp_path / "ok.json").check_robot(two_link)
    for entry in content["base_parameters"]:
        entry["value"] *= 100
    (tmp_path / "x100.json").write_text(json.dumps(content))
    params = read_params(tmp_path / "x100.json")
    with pytest.raises(ValueError, match="x100.json: 'base_parameters' entry 1 .* base "
                                         "projection of 'standard_estimate'"):
        params.check_robot(two_link)


# ----------------------------------------------------------------------------- item 7


def urdf(**fields) -> str:
    return two_link_text(**fields)


def test_item7_urdf_content_is_checked(hubo):
    assert check_urdf(hubo.urdf_path.read_text()).warnings == []
    mimic = urdf(mimic='<mimic joint="j2" multiplier="1"/>')
    with pytest.raises(ValueError, match="joint 'j1' mimics joint 'j2'"):
        check_urdf(mimic, "m.urdf")
    assert check_urdf(mimic, moving_joints=[]).warnings == []  # both locked: fine
    with pytest.raises(ValueError, match="link 'l1': mass is not finite"):
        check_urdf(urdf(mass="nan"))
    with pytest.raises(ValueError, match="link 'l1': inertia ixx is not finite"):
        check_urdf(urdf(ixx="inf"))
    (warning,) = check_urdf(urdf(ixx="-0.01"), "neg.urdf").warnings
    assert "neg.urdf: link 'l1'" in warning and "not positive semi-definite" in warning
    (warning,) = check_urdf(urdf(izz="0.05")).warnings  # 0.05 > 0.01 + 0.01
    assert "triangle inequality" in warning
    (warning,) = check_urdf(urdf(mass="-1")).warnings
    assert "negative mass" in warning


# ----------------------------------------------------------------------------- item 8


def test_item8_data_beyond_the_urdf_limits_are_warned_about(hubo, tmp_path):
    trajectory = small_trajectory(hubo)
    t = np.arange(0.0, 10.0, 0.02)
    q, dq, ddq = trajectory.evaluate(t)
    tau = rnea_of(hubo)(q, dq, ddq)
    limits = (hubo.q_lower, hubo.q_upper, hubo.v_max, hubo.tau_max)
    good = ExperimentData(t, q, tau, hubo.joint_names)
    assert limit_warnings(good, *limits) == []
    from identification.logs.data import write_data

    write_data(tmp_path / "deg.csv", ExperimentData(t, np.degrees(q), tau, hubo.joint_names))
    lines = limit_warnings(read_data(tmp_path / "deg.csv", hubo.joint_names), *limits)
    assert any("column q_LEP" in w and "at line 2" in w for w in lines)
    huge = tau.copy()
    huge[7:, 3] *= 1e30
    lines = limit_warnings(ExperimentData(t, q, huge, hubo.joint_names, source="x.csv"), *limits)
    assert len(lines) == 1 and "x.csv: column tau_LEP" in lines[0] and "sample 8" in lines[0]


# ----------------------------------------------------------------------------- item 9, 11


def listening_addresses(port: int) -> set[str]:
    """Local addresses (hex, as in /proc/net/tcp*) of the sockets listening on ``port``."""
    found = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        if not os.path.exists(table):
            continue
        for line in Path(table).read_text().splitlines()[1:]:
            fields = line.split()
            address, port_hex = fields[1].rsplit(":", 1)
            if int(port_hex, 16) == port and fields[3] == "0A":  # LISTEN
                found.add(address)
    return found


LOOPBACK = {"0100007F", "00000000000000000000000001000000"}  # 127.0.0.1, ::1


@pytest.mark.skipif(not os.path.exists("/proc/net/tcp"), reason="needs Linux /proc/net/tcp")
def test_item9_live_viewer_listens_on_localhost_only(hubo):
    proc, zmq_url, web_url = meshcat_server.start()
    try:
        port = int(web_url.rsplit(":", 1)[1].split("/")[0])
        assert web_url.startswith("http://127.0.0.1:")
        addresses = listening_addresses(port)
        assert addresses and addresses <= LOOPBACK, addresses
        zmq_port = int(zmq_url.rsplit(":", 1)[1])
        assert listening_addresses(zmq_port) <= LOOPBACK
        with urllib.request.urlopen(web_url, timeout=10) as page:
            assert page.status == 200
    finally:
        meshcat_server.stop(proc)
    assert proc.poll() is not None
    warnings: list[str] = []
    with pytest.raises(ValueError, match="no samples"):  # the warning comes before any work
        viewer.serve(hubo, np.zeros(0), np.zeros((0, 6)), host="0.0.0.0", warn=warnings.append)
    assert len(warnings) == 1 and "listens on 0.0.0.0" in warnings[0]
    assert meshcat_server.is_local("127.0.0.1") and meshcat_server.is_local("::1")


def _children(pid: int) -> list[int]:
    path = Path(f"/proc/{pid}/task/{pid}/children")
    return [int(p) for p in path.read_text().split()] if path.exists() else []


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.skipif(not os.path.exists("/proc/self/task"), reason="needs Linux /proc")
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT, signal.SIGKILL])
def test_item11_a_signal_stops_the_meshcat_server_child(hubo, tmp_path, signum):
    (tmp_path / "traj.json").write_text(json.dumps(small_trajectory(hubo).to_dict()))
    proc = subprocess.Popen(
        [sys.executable, "-m", "hubo_arm", "view", "--trajectory", str(tmp_path / "traj.json")],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
    try:
        deadline = time.monotonic() + 60
        line = ""
        while "Meshcat viewer of" not in line and time.monotonic() < deadline:
            line = proc.stdout.readline()
            assert line or proc.poll() is None, proc.stderr.read()
        assert "Meshcat viewer of" in line
        (child,) = _children(proc.pid)
        proc.send_signal(signum)
        proc.wait(timeout=20)
        deadline = time.monotonic() + 10
        while _alive(child) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not _alive(child), "the Meshcat server outlived hubo-arm view"
        # (its port is not probed: another viewer on this machine may take it at once)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


# ----------------------------------------------------------------------------- item 10


STL = """solid secretmarker
facet normal 0 0 1
 outer loop
  vertex 0 0 0
  vertex 0.1 0 0
  vertex 0 0.1 0
 endloop
endfacet
endsolid secretmarker
"""


def test_item10_meshes_outside_the_robot_folders_are_not_embedded(tmp_path):
    (tmp_path / "private").mkdir()
    (tmp_path / "private" / "secret.stl").write_text(STL)
    (tmp_path / "robot").mkdir()
    (tmp_path / "robot" / "inside.stl").write_text(STL.replace("secretmarker", "insidemarker"))
    visuals = ('<visual><geometry><mesh filename="package://../private/secret.stl"/></geometry>'
               '</visual><visual><geometry><mesh filename="inside.stl"/></geometry></visual>')
    text = urdf().replace('<link name="l2">', f'<link name="l2">{visuals}')
    (tmp_path / "robot" / "arm.urdf").write_text(text)
    robot = load_robot(tmp_path / "robot" / "arm.urdf")
    assert any("secret.stl" in g.meshPath for g in robot.visual_model.geometryObjects)
    warnings: list[str] = []
    contained = viewer.with_contained_meshes(robot, warnings.append)
    assert len(warnings) == 1 and "secret.stl" in warnings[0] and "not shown" in warnings[0]
    assert contained.visual_model.ngeoms == robot.visual_model.ngeoms - 1
    t = np.linspace(0, 1, 5)
    page = viewer.render_html(robot, t, np.zeros((5, 2)))
    drawn = [c["path"] for c in viewer.unpack_commands(page) if c["type"] == "set_object"]
    secret = next(g.name for g in robot.visual_model.geometryObjects if "secret" in g.meshPath)
    inside = next(g.name for g in robot.visual_model.geometryObjects if "inside" in g.meshPath)
    assert any(p.endswith(inside) for p in drawn) and not any(p.endswith(secret) for p in drawn)


# ----------------------------------------------------------------------------- item 12, 13


def test_item12_view_inputs_of_the_wrong_json_type_give_one_line(tmp_path, capsys):
    (tmp_path / "l.json").write_text("[1]")
    for bad in ("[]", '{"settings": "x"}'):
        run = tmp_path / f"run{len(bad)}"
        run.mkdir()
        (run / "summary.json").write_text(bad)
        np.savez(run / "control.npz", t=np.arange(3.0), q=np.zeros((3, 6)))
        assert main(["view", "--run", str(run), "--html", str(tmp_path / "v.html")]) == 0
    capsys.readouterr()
    assert main(["view", "--trajectory", str(tmp_path / "l.json"), "--html",
                 str(tmp_path / "v.html")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "l.json: expected a JSON object" in err
    (tmp_path / "notzip.npz").write_text("not a zip")
    assert main(["view", "--run", str(tmp_path / "notzip.npz"), "--html",
                 str(tmp_path / "v.html")]) == 2
    err = capsys.readouterr().err
    assert "not a zip archive" in err and "allow_pickle" not in err


def test_item12_13_malformed_truth_sidecar_warns_naming_the_file(hubo):
    warnings: list[str] = []
    truth = {"joint_names": hubo.joint_names, "standard_parameters": [0.0] * 60,
             "friction": [1, 2]}
    found = true_vector("d.csv", hubo, ColumnSet(friction=True), warnings.append,
                        lambda _p: truth, sidecar="d.csv.truth.json")
    assert found is None
    assert len(warnings) == 1 and warnings[0].startswith("d.csv.truth.json: 'friction'")
    truth["friction"] = {"fv": [0.1] * 6, "fc": [0.2] * 6}
    found = true_vector("d.csv", hubo, ColumnSet(friction=True), warnings.append,
                        lambda _p: truth, sidecar="d.csv.truth.json")
    assert found.shape == (72,) and found[60] == 0.1 and found[66] == 0.2


def test_item13_csv_header_problems_are_named(hubo, tmp_path):
    rows = "\n".join(f"{k},{0.1 * k},{0.2 * k}" for k in range(3))
    (tmp_path / "bom.csv").write_text("\ufefft,q_a,tau_a\n" + rows, encoding="utf-8")
    assert read_data(tmp_path / "bom.csv").joint_names == ["a"]
    (tmp_path / "quoted.csv").write_text('"t","q_a","tau_a"\n' + rows)
    assert read_data(tmp_path / "quoted.csv").joint_names == ["a"]
    for separator, label in ((";", "';'"), ("\t", "tabs")):
        (tmp_path / "sep.csv").write_text(separator.join(["t", "q_a", "tau_a"]) + "\n"
                                          + rows.replace(",", separator))
        with pytest.raises(ValueError, match=f"sep.csv: the header's columns are separated by "
                                             f"{label}; use commas"):
            read_data(tmp_path / "sep.csv")
