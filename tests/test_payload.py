"""The payload a robot carries: its inertia at a frame, the model carrying it, its estimate
from loaded logs and the drive gains' scale from a known mass."""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest

from identification.errors import DataError, InputError
from identification.logs.log_import import import_logs
from identification.logs.measurement import JointFriction, simulate_log, write_columns
from identification.payload.fit import INERTIA_CHI2, estimate_payload
from identification.payload.gains import drive_gain_scale
from identification.payload.inertia import (
    PayloadInertia,
    attach_payload,
    frame_transform,
    loaded_parameters,
)
from identification.payload.system import reduce_loaded
from identification.regressor.observation import ColumnSet
from identification.regressor.parameters import standard_parameters
from identification.trajectories.fourier import (
    FourierTrajectory,
    coefficients_from_free,
    rest_basis,
)

COLUMNS = ColumnSet(friction_model="viscous-coulomb-offset", coulomb_speed=0.01)
BOX = PayloadInertia(2.0, np.array([0.03, -0.02, 0.06]),
                     np.array([[0.012, 0.001, 0.0], [0.001, 0.02, -0.002], [0.0, -0.002, 0.016]]))


def random_inertia(rng: np.random.Generator) -> pin.Inertia:
    """A physical body: random mass, centre and a random rotation of positive moments
    obeying the triangle inequality."""
    moments = rng.uniform(0.5, 1.0, 3) * 0.01
    rotation = pin.exp3(rng.standard_normal(3))
    return pin.Inertia(rng.uniform(0.2, 3.0), rng.standard_normal(3) * 0.1,
                       rotation @ np.diag(moments) @ rotation.T)


def test_frame_transform_is_pinocchios_action_on_an_inertia():
    rng = np.random.default_rng(0)
    for _ in range(5):
        body = random_inertia(rng)
        placement = pin.SE3(pin.exp3(rng.standard_normal(3)), rng.standard_normal(3))
        expected = placement.act(body).toDynamicParameters()
        got = frame_transform(placement) @ body.toDynamicParameters()
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)
        payload = PayloadInertia.from_parameters(body.toDynamicParameters())
        np.testing.assert_allclose(payload.parameters(), body.toDynamicParameters(),
                                   rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(payload.com, body.lever, atol=1e-12)


def urdf_with(text: str, parent: str, extra: str) -> str:
    """``text`` (a URDF) with ``extra`` links and joints; ``parent``: the tool's link."""
    return text.replace("</robot>", extra.replace("PARENT", parent) + "</robot>")


TOOL = ('<joint name="tool_joint" type="fixed"><parent link="PARENT"/><child link="tool"/>'
        '<origin xyz="0.01 0.02 0.09" rpy="0.3 -0.4 1.1"/></joint><link name="tool"/>')
LOAD = ('<joint name="load_joint" type="fixed"><parent link="tool"/><child link="load"/>'
        '<origin xyz="{x} {y} {z}" rpy="0 0 0"/></joint><link name="load"><inertial>'
        '<origin xyz="0 0 0" rpy="0 0 0"/><mass value="{m}"/><inertia ixx="{ixx}" '
        'ixy="{ixy}" ixz="{ixz}" iyy="{iyy}" iyz="{iyz}" izz="{izz}"/></inertial></link>')


@pytest.mark.parametrize("name, link", [("hubo_arm", "Body_palm"), ("ur5", "tool0")])
def test_the_model_with_the_payload_gives_the_loaded_robots_torques(name, link):
    """Against Pinocchio's own URDF parser, which folds a fixed child link into its joint:
    the robot with a 'load' link at a rotated tool frame gives the torques (rnea) of the
    robot without it plus ``attach_payload`` at that frame."""
    from hubo_arm.robot import load_robot

    text = load_robot(name).urdf_path.read_text()
    i = BOX.inertia
    load = LOAD.format(x=BOX.com[0], y=BOX.com[1], z=BOX.com[2], m=BOX.mass, ixx=i[0, 0],
                       ixy=i[0, 1], ixz=i[0, 2], iyy=i[1, 1], iyz=i[1, 2], izz=i[2, 2])
    plain = pin.buildModelFromXML(urdf_with(text, link, TOOL))
    loaded = pin.buildModelFromXML(urdf_with(text, link, TOOL + load))
    carried = attach_payload(plain, "tool", BOX)
    rng = np.random.default_rng(1)
    data_a, data_b = loaded.createData(), carried.createData()
    for _ in range(5):
        q = pin.randomConfiguration(plain, -np.ones(plain.nq), np.ones(plain.nq))
        dq, ddq = rng.standard_normal(plain.nv), rng.standard_normal(plain.nv)
        expected = pin.rnea(loaded, data_a, q, dq, ddq)
        np.testing.assert_allclose(pin.rnea(carried, data_b, q, dq, ddq), expected,
                                   rtol=1e-10, atol=1e-10)
        assert not np.allclose(pin.rnea(plain, plain.createData(), q, dq, ddq), expected)
    # the parameter vector export and control use is that model's
    theta = np.concatenate([standard_parameters(plain), np.ones(3)])
    np.testing.assert_allclose(loaded_parameters(plain, "tool", BOX, theta)[:-3],
                               standard_parameters(carried), rtol=1e-12, atol=1e-12)


def test_bad_payload_frames_and_bodies_get_one_line(hubo):
    with pytest.raises(InputError, match="the model has no frame 'flange'"):
        attach_payload(hubo.model, "flange", BOX)
    with pytest.raises(InputError, match="frame 'universe' is fixed to the world"):
        attach_payload(hubo.model, "universe", BOX)
    thin = PayloadInertia(1.0, np.zeros(3), np.diag([0.01, 0.01, 0.05]))  # 0.01+0.01 < 0.05
    with pytest.raises(InputError, match="not a physical body .triangle inequality"):
        attach_payload(hubo.model, hubo.tool_frame, thin)


# ---------------------------------------------------------------- estimate


@pytest.fixture(scope="module")
def excitation(hubo) -> FourierTrajectory:
    rng = np.random.default_rng(4)
    a, b = coefficients_from_free(0.3 * rng.standard_normal(hubo.nv * 8), rest_basis(5),
                                  hubo.nv)
    return FourierTrajectory(0.5 * (hubo.q_exc_lower + hubo.q_exc_upper), a, b,
                             2 * np.pi / 8.0)


FRICTION = JointFriction(np.linspace(1.0, 0.5, 6), np.linspace(0.8, 0.3, 6), np.zeros(6),
                         offset=np.linspace(-0.2, 0.2, 6), coulomb_speed=0.01)
NOISE = 0.05  # N m


def loaded_system(hubo, trajectory, payload: PayloadInertia | None, folder, seed: int,
                  friction: JointFriction = FRICTION, gains: np.ndarray | None = None,
                  given_gains: np.ndarray | None = None):
    """A loaded log of the HUBO arm (currents when ``gains``), read with ``given_gains``,
    folded into the payload's system."""
    model = hubo.model if payload is None else attach_payload(hubo.model, hubo.tool_frame,
                                                              payload)
    columns = simulate_log(model, trajectory, hubo.joint_names, rate=200.0, periods=2,
                           torque_noise=NOISE, position_noise=1e-4, friction=friction,
                           jitter=0.001, drive_gains=gains, rng=np.random.default_rng(seed))
    path = folder / f"loaded_{seed}.csv"
    write_columns(path, columns)
    logs = import_logs([path], hubo.joint_names, drive_gains=given_gains)
    return reduce_loaded(hubo.model, logs.segments, COLUMNS)


def true_theta(hubo, friction: JointFriction = FRICTION) -> np.ndarray:
    return np.concatenate([standard_parameters(hubo.model), friction.column_values(COLUMNS)])


def test_a_point_mass_of_1_kg_is_recovered_within_its_noise(hubo, excitation, tmp_path):
    point = PayloadInertia.point_mass(1.0, [0.02, -0.01, 0.05])
    system = loaded_system(hubo, excitation, point, tmp_path, seed=7)
    found = estimate_payload(hubo.model, system, hubo.tool_frame, true_theta(hubo))
    assert found.mass_seen and found.consistent
    assert abs(found.payload.mass - 1.0) < 4 * found.mass_std < 0.02
    assert np.all(np.abs(found.payload.com - point.com) < 4 * found.com_std)
    assert np.all(found.com_std < 2e-3)  # m
    # no inertia about the centre: the test says so and a point mass is fitted
    assert not found.inertia_identified and found.inertia_wald < INERTIA_CHI2
    assert "a point mass is used" in found.inertia_note and found.inertia_std is None
    assert not np.any(found.payload.inertia)
    # the payload explains the loaded torques down to the noise
    assert found.residual_rms.max() < 1.3 * NOISE < found.residual_rms_unloaded.max()
    record = json.loads(json.dumps(found.to_dict()))
    assert record["point_mass"] and record["frame"] == hubo.tool_frame
    assert record["joint"] == hubo.joint_names[-1] and len(record["parameters"]) == 10


def test_a_box_with_inertia_and_more_friction_is_recovered(hubo, excitation, tmp_path):
    """A 2 kg box on a robot whose friction rose 20 % under the load: with the friction
    re-fitted, mass, centre and inertia are found within their noise, and the friction
    change is measured; without the re-fit the mass is biased beyond its std."""
    heavier = JointFriction(1.2 * FRICTION.viscous, 1.2 * FRICTION.coulomb, FRICTION.armature,
                            offset=FRICTION.offset, coulomb_speed=FRICTION.coulomb_speed)
    system = loaded_system(hubo, excitation, BOX, tmp_path, seed=8, friction=heavier)
    found = estimate_payload(hubo.model, system, hubo.tool_frame, true_theta(hubo),
                             refit_friction=True)
    assert found.inertia_identified and found.inertia_wald > INERTIA_CHI2 and found.consistent
    assert abs(found.payload.mass - BOX.mass) < 4 * found.mass_std
    assert np.all(np.abs(found.payload.com - BOX.com) < 4 * found.com_std + 1e-9)
    assert np.all(np.abs(found.payload.inertia - BOX.inertia) < 4 * found.inertia_std + 1e-9)
    assert np.abs(found.payload.inertia - BOX.inertia).max() < 0.1 * BOX.inertia.max()
    friction = found.friction
    k = friction["names"].index("fv_1")
    assert friction["change_percent"][k] == pytest.approx(20.0, abs=2.0)
    assert friction["after"][k] == pytest.approx(heavier.viscous[0], abs=4 * friction["std"][k])
    assert any(line.startswith("friction re-fitted: largest change") for line in found.lines())
    stale = estimate_payload(hubo.model, system, hubo.tool_frame, true_theta(hubo),
                             unloaded_rms=np.full(6, NOISE))
    assert abs(stale.payload.mass - BOX.mass) > 4 * stale.mass_std
    assert any("more changed than the payload (friction under the load?)" in line
               for line in stale.lines())
    # the biased least-squares values are no physical body: fitted again as one, which
    # fits worse than them (they are the unconstrained optimum) but is consistent
    assert stale.projected and stale.consistent and stale.payload.consistent()[0]
    assert stale.residual_rms.max() >= 0.999 * found.residual_rms.max()


def test_the_drive_gains_scale_is_recovered_from_a_known_mass(hubo, excitation, tmp_path):
    """Gains given 5 % low: the unloaded model identified with them is the true one over
    1.05; a 1.5 kg payload of known mass gives the scale back."""
    gains = np.linspace(14.5, 10.0, 6)
    given = gains / 1.05
    payload = PayloadInertia.point_mass(1.5, [0.0, 0.01, 0.04])
    system = loaded_system(hubo, excitation, payload, tmp_path, seed=9, gains=gains,
                           given_gains=given)
    found = estimate_payload(hubo.model, system, hubo.tool_frame, true_theta(hubo) / 1.05)
    scale = drive_gain_scale(found, 1.5)
    assert abs(scale.scale - 1.05) < 4 * scale.std < 0.01
    assert scale.percent_off == pytest.approx(100 * (1 / 1.05 - 1), abs=0.5)
    assert "they are 4.7" in scale.line() or "they are 4.8" in scale.line()
    assert "too low; multiply them by 1.05" in scale.line()
    sensed = scale.line(from_currents=False)  # torques logged by sensors: no drive gains
    assert sensed.startswith("torque scale:") and "torque sensors' scale" in sensed
    assert "drive gains" not in sensed
    with pytest.raises(InputError, match="known payload mass must be a positive number"):
        drive_gain_scale(found, -1.0)


def test_a_payload_the_logs_cannot_see_is_one_clear_error(hubo, excitation, tmp_path):
    """On the first link (one joint turns it about one axis) the mass and centre of mass
    are not determined: the error names the frame."""
    first = hubo.joint_names[0]
    system = loaded_system(hubo, excitation, None, tmp_path, seed=10)
    with pytest.raises(DataError, match=f"do not determine the mass and centre of mass at "
                                        f"{first}"):
        estimate_payload(hubo.model, system, first, true_theta(hubo))
    with pytest.raises(InputError, match="the unloaded model has 3 parameters"):
        estimate_payload(hubo.model, system, hubo.tool_frame, np.zeros(3))
    # no payload at all: a mass within its noise of zero, said in one line
    found = estimate_payload(hubo.model, system, hubo.tool_frame, true_theta(hubo))
    assert not found.mass_seen and found.payload.mass < 4 * found.mass_std
    assert any("no payload detectable" in line for line in found.lines())
    with pytest.raises(DataError, match="not seen in the loaded logs"):
        drive_gain_scale(found, 1.0)


def test_payload_from_an_identified_unloaded_model(hubo, excitation, tmp_path):
    """The road a user takes: identify the unloaded robot from its log, then the payload from
    the loaded log on the same motion; the identified model's own errors stay within a few
    per cent of the mass."""
    from hubo_arm.stages.identify import run_identify

    unloaded = simulate_log(hubo.model, excitation, hubo.joint_names, rate=200.0, periods=2,
                            torque_noise=NOISE, position_noise=1e-4, friction=FRICTION,
                            jitter=0.001, rng=np.random.default_rng(11))
    write_columns(tmp_path / "unloaded.csv", unloaded)
    run_identify(hubo, str(tmp_path / "unloaded.csv"), tmp_path / "params.json", method="ols",
                 coulomb_speed=0.01, armature=False)  # the simulated drives have none
    params = json.loads((tmp_path / "params.json").read_text())
    point = PayloadInertia.point_mass(1.0, [0.02, -0.01, 0.05])
    system = loaded_system(hubo, excitation, point, tmp_path, seed=12)
    theta = np.array(params["standard_estimate"])
    alone = estimate_payload(hubo.model, system, hubo.tool_frame, theta)
    std = (params["base_indices"], [p["std"] for p in params["base_parameters"]])
    found = estimate_payload(hubo.model, system, hubo.tool_frame, theta, unloaded_std=std,
                             unloaded_rms=params["residual_rms"])
    assert abs(found.payload.mass - 1.0) < 0.03
    assert np.linalg.norm(found.payload.com - point.com) < 0.005
    # the unloaded model's uncertainty (from a log as noisy as the loaded one) is added:
    # about sqrt(2) the loaded noise's alone, and the errors are within it
    assert 1.2 * alone.mass_std < found.mass_std < 2.0 * alone.mass_std
    assert abs(found.payload.mass - 1.0) < 4 * found.mass_std
    assert np.all(np.abs(found.payload.com - point.com) < 4 * found.com_std)
    assert found.extras["uncertainty_from"].endswith("the unloaded model's standard deviations")
    assert not any("more changed than the payload" in line for line in found.lines())
