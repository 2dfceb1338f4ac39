"""The payload stage and its road through the command line: ``hubo-arm payload`` on a
simulated loaded log, ``export --payload`` (the URDF of the loaded robot) and
``control --payload`` (the loaded plant), against independent oracles."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pinocchio as pin
import pytest

from hubo_arm.cli import main
from hubo_arm.results.payload import PayloadResult
from identification.io.json_file import dumps
from identification.logs.measurement import JointFriction, simulate_log, write_columns
from identification.payload.inertia import PayloadInertia, attach_payload
from identification.trajectories.fourier import (
    FourierTrajectory,
    coefficients_from_free,
    rest_basis,
)

NOISE = 0.05  # N m
POINT = PayloadInertia.point_mass(1.0, [0.02, -0.01, 0.05])  # kg, m in the tool frame
GAINS = np.linspace(14.5, 10.0, 6)  # N m per A, the drives' true gains
GIVEN = GAINS / 1.05  # the gains the user gives: 5 % low
FRICTION = JointFriction(np.linspace(1.0, 0.5, 6), np.linspace(0.8, 0.3, 6), np.zeros(6),
                         offset=np.linspace(-0.2, 0.2, 6), coulomb_speed=0.01)


def gains_text(gains: np.ndarray) -> str:
    return ",".join(repr(float(g)) for g in gains)


@pytest.fixture(scope="module")
def road(hubo, tmp_path_factory):
    """Logs of the HUBO arm unloaded and carrying 1 kg at its tool frame (the same
    excitation, torques and currents), the unloaded robot identified from them (least
    squares, and physically consistent), and the payload stage run as a library call."""
    from hubo_arm.stages.identify import run_identify
    from hubo_arm.stages.payload import run_payload

    folder = tmp_path_factory.mktemp("payload_road")
    rng = np.random.default_rng(4)
    a, b = coefficients_from_free(0.3 * rng.standard_normal(hubo.nv * 8), rest_basis(5),
                                  hubo.nv)
    trajectory = FourierTrajectory(0.5 * (hubo.q_exc_lower + hubo.q_exc_upper), a, b,
                                   2 * np.pi / 8.0)
    loaded_model = attach_payload(hubo.model, hubo.tool_frame, POINT)
    for name, model, seed, gains in (("unloaded", hubo.model, 11, None),
                                     ("loaded", loaded_model, 12, None),
                                     ("unloaded_current", hubo.model, 13, GAINS),
                                     ("loaded_current", loaded_model, 14, GAINS)):
        columns = simulate_log(model, trajectory, hubo.joint_names, rate=200.0, periods=2,
                               torque_noise=NOISE, position_noise=1e-4, friction=FRICTION,
                               jitter=0.001, drive_gains=gains, rng=np.random.default_rng(seed))
        write_columns(folder / f"{name}.csv", columns)
    # the simulated drives have no rotor inertia; the Coulomb speed is the simulation's
    options = {"coulomb_speed": 0.01, "armature": False, "warn": lambda _m: None}
    run_identify(hubo, folder / "unloaded.csv", folder / "params.json", method="ols", **options)
    run_identify(hubo, folder / "unloaded.csv", folder / "physical.json", method="physical",
                 **options)
    run_identify(hubo, folder / "unloaded_current.csv", folder / "params_current.json",
                 method="ols", drive_gains=gains_text(GIVEN), **options)
    result = run_payload(None, folder / "params.json", folder / "loaded.csv",
                         folder / "payload.json")
    return folder, result


def cli(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_the_payload_subcommand_recovers_a_1_kg_point_mass(road, hubo, capsys):
    folder, _ = road
    out = folder / "cli_payload.json"
    code, stdout, stderr = cli(capsys, "payload", "--params", str(folder / "params.json"),
                               "--data", str(folder / "loaded.csv"), "--out", str(out))
    assert code == 0, stderr
    found = PayloadResult.read(out)
    assert found.frame == hubo.tool_frame and found.joint == hubo.joint_names[-1]
    assert abs(found.mass - 1.0) < 4 * found.mass_std < 0.02
    assert np.all(np.abs(np.array(found.com) - POINT.com) < 4 * np.array(found.com_std))
    assert np.linalg.norm(np.array(found.com) - POINT.com) < 0.003  # m
    assert found.mass_seen and found.point_mass and found.consistent
    # the unloaded model's own uncertainty is part of the payload's
    assert found.uncertainty_from.endswith("the unloaded model's standard deviations")
    assert max(found.residual_rms) < NOISE < max(found.residual_rms_unloaded)
    assert stdout.startswith(f"wrote {out}: payload at {hubo.tool_frame} ")
    assert "a point mass is used" in stdout
    # provenance: the unloaded parameters, the log and the robot's URDF, with their SHA-256
    assert [entry["path"] for entry in found.inputs] == [str(folder / "params.json"),
                                                         str(folder / "loaded.csv"),
                                                         str(hubo.urdf_path)]
    assert all(len(entry["sha256"]) == 64 for entry in found.inputs)
    from hubo_arm.software import software_versions

    assert found.software == software_versions()


def test_the_result_round_trips_through_payload_json(road):
    folder, result = road
    document = json.loads((folder / "payload.json").read_text())
    assert result.to_json() == document
    again = PayloadResult.read(folder / "payload.json")
    assert again == result and again.path == folder / "payload.json"
    assert again.inertia_values()[0] == result.mass
    json.dumps(result.summary())
    broken = folder / "broken.json"
    broken.write_text(json.dumps({**document, "mass": "heavy"}))
    with pytest.raises(ValueError, match="'mass' must be a number, got 'heavy'"):
        PayloadResult.read(broken)


def test_a_known_mass_gives_the_drive_gains_scale(road, capsys):
    """Currents read with gains 5 % low: the unloaded model and the payload found with them
    are 1 / 1.05 of the truth; the known 1 kg gives the scale back."""
    folder, _ = road
    out = folder / "gains.json"
    code, stdout, stderr = cli(
        capsys, "payload", "--params", str(folder / "params_current.json"), "--data",
        str(folder / "loaded_current.csv"), "--drive-gains", gains_text(GIVEN),
        "--known-mass", "1.0", "--out", str(out), "--quiet")
    assert code == 0, stderr
    assert stdout == "" and stderr == ""  # --quiet: nothing to warn about
    scale = PayloadResult.read(out).drive_gain_scale
    assert abs(scale["scale"] - 1.05) < 4 * scale["std"] < 0.01
    assert scale["known_mass"] == 1.0
    assert scale["percent_off"] == pytest.approx(100 * (1 / 1.05 - 1), abs=0.5)
    assert PayloadResult.read(out).known_mass == 1.0


def test_export_with_the_payload_reloads_to_the_loaded_robots_torques(road, hubo, capsys,
                                                                      tmp_path):
    """A 2 kg box with inertia at the tool frame: the exported URDF + sidecar give the
    torques of an independently built loaded robot: the plain export with the box as a
    fixed child link of the tool frame, folded by Pinocchio's own URDF parser."""
    from identification.urdf.export import load_identified_dynamics, load_identified_model

    folder, result = road
    box = dataclasses.replace(result, mass=2.0, com=(0.03, -0.02, 0.06), inertia=(
        (0.012, 0.001, 0.0), (0.001, 0.02, -0.002), (0.0, -0.002, 0.016)), point_mass=False)
    (tmp_path / "box.json").write_text(dumps(box.to_json()))
    params = str(folder / "physical.json")
    code, stdout, stderr = cli(capsys, "export", "--params", params, "--payload",
                               str(tmp_path / "box.json"), "--out", str(tmp_path / "loaded.urdf"))
    assert code == 0, stderr
    assert "with the payload of" in stdout and "2 kg at" in stdout
    assert f"in the sidecar {tmp_path / 'loaded.urdf.dynamics.json'}: " in stdout
    code, _, stderr = cli(capsys, "export", "--params", params, "--out",
                          str(tmp_path / "plain.urdf"), "--quiet")
    assert code == 0, stderr
    loaded = load_identified_dynamics(tmp_path / "loaded.urdf")
    plain = load_identified_dynamics(tmp_path / "plain.urdf")
    i = np.array(box.inertia)
    load = (f'<joint name="load_joint" type="fixed"><parent link="{hubo.tool_frame}"/>'
            f'<child link="load"/><origin xyz="{box.com[0]} {box.com[1]} {box.com[2]}" '
            f'rpy="0 0 0"/></joint><link name="load"><inertial><origin xyz="0 0 0" '
            f'rpy="0 0 0"/><mass value="{box.mass}"/><inertia ixx="{i[0, 0]}" ixy="{i[0, 1]}" '
            f'ixz="{i[0, 2]}" iyy="{i[1, 1]}" iyz="{i[1, 2]}" izz="{i[2, 2]}"/></inertial>'
            '</link></robot>')
    text = (tmp_path / "plain.urdf").read_text().replace("</robot>", load)
    oracle = load_identified_model(text, hubo.joint_names)
    oracle.armature = plain.model.armature.copy()
    rng = np.random.default_rng(3)
    q = rng.uniform(hubo.q_lower, hubo.q_upper, (20, hubo.nv))
    dq, ddq = rng.normal(0, 1, (20, hubo.nv)), rng.normal(0, 3, (20, hubo.nv))
    data, plain_data = oracle.createData(), plain.model.createData()
    joint_terms = plain.torques(q, dq, ddq) - np.array(
        [pin.rnea(plain.model, plain_data, *x) for x in zip(q, dq, ddq, strict=True)])
    expected = np.array([pin.rnea(oracle, data, *x) for x in zip(q, dq, ddq, strict=True)]
                        ) + joint_terms
    got = loaded.torques(q, dq, ddq)
    assert np.max(np.abs(got - expected)) < 1e-10 * np.max(np.abs(expected))
    assert np.max(np.abs(got - plain.torques(q, dq, ddq))) > 0.1  # the box weighs
    assert json.loads((tmp_path / "loaded.urdf.dynamics.json").read_text())["source"][
        "payload"]["mass"] == 2.0


def test_control_with_the_payload_runs_the_loaded_plant(road, hubo, capsys, tmp_path):
    """A payload.json of 1 kg at the tool frame's origin: the plant the controller runs is
    the one the control library builds for a point mass grasped at t = 0 (another code
    path), and differs from the unloaded run."""
    folder, result = road
    point = dataclasses.replace(result, mass=1.0, com=(0.0, 0.0, 0.0))
    (tmp_path / "point.json").write_text(dumps(point.to_json()))
    common = ("control", "--params", str(folder / "params.json"), "--init", "cad",
              "--plant", "nominal", "--duration", "0.2", "--no-plots", "--quiet")
    runs = {}
    for name, extra in (("file", ("--payload", str(tmp_path / "point.json"))),
                        ("grasp", ("--payload", "1.0@0")), ("none", ())):
        code, _, stderr = cli(capsys, *common, *extra, "--out", str(tmp_path / name))
        assert code == 0, stderr
        runs[name] = np.load(tmp_path / name / "control.npz")["q"]
    np.testing.assert_allclose(runs["file"], runs["grasp"], rtol=0, atol=1e-9)
    assert np.max(np.abs(runs["file"] - runs["none"])) > 1e-5
    summary = json.loads((tmp_path / "file" / "summary.json").read_text())
    plant = summary["settings"]["plant"]
    assert plant["payload"]["file"] == str(tmp_path / "point.json")
    assert plant["payload"]["frame"] == hubo.tool_frame and plant["payload"]["mass"] == 1.0
    assert "carrying the payload of" in plant["description"]
    assert str(tmp_path / "point.json") in [entry["path"] for entry in summary["inputs"]]


@pytest.mark.parametrize("case", ["frame", "robot", "still", "overwrite", "frame of file"])
def test_bad_payload_input_gets_one_line(road, hubo, capsys, tmp_path, case):
    folder, result = road
    out = tmp_path / "payload.json"
    params, loaded = str(folder / "params.json"), str(folder / "loaded.csv")
    argv = ["payload", "--params", params, "--data", loaded, "--out", str(out)]
    if case == "frame":
        argv += ["--link", "flange"]
        expected = "payload: the model has no frame 'flange'"
    elif case == "robot":
        argv += ["--robot", "ur5"]
        expected = f"{params}: its joints do not fit robot 'ur5'"
    elif case == "still":  # the robot at rest: no loaded motion to see the payload in
        still = FourierTrajectory(0.5 * (hubo.q_exc_lower + hubo.q_exc_upper),
                                  np.zeros((2, hubo.nv)), np.zeros((2, hubo.nv)), 2 * np.pi / 8)
        columns = simulate_log(attach_payload(hubo.model, hubo.tool_frame, POINT), still,
                               hubo.joint_names, rate=200.0, periods=1, torque_noise=NOISE,
                               position_noise=1e-4, rng=np.random.default_rng(5))
        write_columns(tmp_path / "still.csv", columns)
        argv[4] = str(tmp_path / "still.csv")
        expected = "the loaded logs barely move"
    elif case == "overwrite":
        argv[-1] = params
        expected = f"{params}: the output would overwrite the input"
    else:  # export with a payload at a frame this robot lacks
        other = dataclasses.replace(result, frame="flange")
        (tmp_path / "other.json").write_text(dumps(other.to_json()))
        argv = ["export", "--params", str(folder / "physical.json"), "--payload",
                str(tmp_path / "other.json"), "--out", str(tmp_path / "x.urdf")]
        expected = f"{tmp_path / 'other.json'}: payload: the model has no frame 'flange'"
    code, stdout, stderr = cli(capsys, *argv)
    assert code == 2 and stdout == ""
    lines = [line for line in stderr.splitlines() if line.startswith("hubo-arm: error:")]
    assert len(lines) == 1 and expected in lines[0], stderr
    assert not out.exists() and not (tmp_path / "x.urdf").exists()
