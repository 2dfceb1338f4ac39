"""Loading a URDF: what is locked and why, couplings, implausible sizes, meshes, limits."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from hubo_arm.robot import load_robot
from identification.urdf.checks import check_urdf
from tests.conftest import run_cli


def _link(name: str, mass: float = 1.0, length: float = 0.3) -> str:
    inertia = mass * length**2 / 12
    return (f'<link name="{name}"><inertial><origin xyz="0 0 {length / 2}"/>'
            f'<mass value="{mass}"/><inertia ixx="{inertia}" ixy="0" ixz="0" '
            f'iyy="{inertia}" iyz="0" izz="{mass * 0.05**2 / 2}"/></inertial>'
            f'<collision><origin xyz="0 0 {length / 2}"/><geometry><cylinder radius="0.04" '
            f'length="{0.8 * length}"/></geometry></collision></link>\n')


def _joint(name: str, parent: str, child: str, axis: str = "0 1 0", z: float = 0.3,
           kind: str = "revolute", extra: str = "", effort: str = "50") -> str:
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/>'
            f'<child link="{child}"/><origin xyz="0 0 {z}"/><axis xyz="{axis}"/>'
            f'<limit effort="{effort}" lower="-2" upper="2" velocity="2"/>{extra}</joint>\n')


def arm_text(mimic: bool = False, kind3: str = "revolute", effort1: str = "50") -> str:
    """A 3-joint arm j1 (z), j2, j3 (y); with ``mimic``, j3 follows j2 with multiplier -1."""
    extra = '<mimic joint="j2" multiplier="-1" offset="0"/>' if mimic else ""
    body = ('<link name="base"/>\n' + _link("l1") + _joint("j1", "base", "l1", "0 0 1", 0.1,
                                                           effort=effort1)
            + _link("l2") + _joint("j2", "l1", "l2")
            + _link("l3") + _joint("j3", "l2", "l3", kind=kind3, extra=extra))
    return f'<?xml version="1.0"?>\n<robot name="arm3">\n{body}</robot>\n'


@pytest.fixture
def mimic_urdf(tmp_path: Path) -> Path:
    path = tmp_path / "mimic.urdf"
    path.write_text(arm_text(mimic=True))
    return path


def _one_line_error(result) -> str:
    assert result.returncode == 2, result.stderr
    assert result.stderr.count("\n") == 1 and result.stderr.startswith("hubo-arm: error:")
    return result.stderr


def test_a_kept_master_whose_mimic_joint_is_locked_is_refused(mimic_urdf: Path) -> None:
    err = _one_line_error(run_cli("info", "--robot", str(mimic_urdf), "--joints", "j1,j2"))
    assert "joint 'j2' is kept but joint 'j3' mimics it" in err and "locked" in err
    assert "leave 'j2' out of the joints" in err
    # the follower kept: refused, and the advice now locks both (not the follower alone)
    err = _one_line_error(run_cli("info", "--robot", str(mimic_urdf), "--joints", "j1,j2,j3"))
    assert "joint 'j3' mimics joint 'j2'" in err and "leave 'j3' and 'j2' out" in err
    with pytest.raises(ValueError, match="joint 'j2' is kept but joint 'j3' mimics it"):
        check_urdf(arm_text(mimic=True), moving_joints=["j1", "j2"])
    assert check_urdf(arm_text(mimic=True), moving_joints=["j1"]).warnings == []
    # a follower the file declares fixed (TALOS's gripper) moves on the robot just the same
    with pytest.raises(ValueError, match="mimics it .* fixed in the file"):
        check_urdf(arm_text(mimic=True, kind3="fixed"), moving_joints=["j1", "j2"])


def test_the_refused_model_is_wrong_on_the_coupled_robot(mimic_urdf: Path) -> None:
    """The oracle behind the refusal: the robot's j2 torque (virtual work on the coupled
    coordinate, j3 = -j2) is not the torque of a model with j3 held at 0."""
    full = pin.buildModelFromXML(mimic_urdf.read_text())
    locked = pin.buildReducedModel(full, [full.getJointId("j3")], pin.neutral(full))
    rng = np.random.default_rng(0)
    q, v, a = (rng.uniform(-1, 1, 2) for _ in range(3))
    coupled = np.array([[1, 0], [0, 1], [0, -1]], dtype=float)  # (j1, j2) -> (j1, j2, j3)
    tau_full = pin.rnea(full, full.createData(), coupled @ q, coupled @ v, coupled @ a)
    robot_tau = coupled.T @ tau_full
    model_tau = pin.rnea(locked, locked.createData(), q, v, a)
    assert not np.allclose(robot_tau, model_tau, rtol=1e-3, atol=1e-3)


def test_every_locked_joint_is_warned_about_with_its_reason(mimic_urdf: Path) -> None:
    result = run_cli("info", "--robot", str(mimic_urdf), "--joints", "j1")
    assert result.returncode == 0, result.stderr
    (line,) = [w for w in result.stderr.splitlines() if "locked" in w]
    assert line.startswith("hubo-arm: warning:") and "2 joints locked" in line
    assert "j2, j3 (not in the joints kept)" in line
    assert "note: joint j3 is locked at 0 (not in the joints kept)" in result.stdout
    result = run_cli("info", "--robot", str(mimic_urdf))  # the coupling at the end: locked
    assert result.returncode == 0, result.stderr
    assert "j2, j3 (<mimic> coupling at the end of the arm)" in result.stderr
    robot = load_robot(mimic_urdf, joints=["j1"])
    assert robot.locked_reasons == {"j2": "not in the joints kept", "j3": "not in the joints kept"}
    plain = mimic_urdf.with_name("plain.urdf")
    plain.write_text(arm_text())
    result = run_cli("info", "--robot", str(plain))
    assert result.returncode == 0 and "locked" not in result.stderr, result.stderr


def test_known_robots_with_a_kept_finger_are_refused_and_their_grippers_named() -> None:
    panda = ",".join([f"panda_joint{k}" for k in range(1, 8)] + ["panda_finger_joint1"])
    err = _one_line_error(run_cli("info", "--robot", "panda", "--joints", panda))
    assert "'panda_finger_joint1' is kept but joint 'panda_finger_joint2' mimics it" in err
    talos = ",".join([f"arm_left_{k}_joint" for k in range(2, 8)] + ["gripper_left_joint"])
    err = _one_line_error(run_cli("info", "--robot", "talos_left_arm", "--joints", talos))
    assert "'gripper_left_joint' is kept but joints" in err and "fixed in the file" in err
    result = run_cli("info", "--robot", "panda")
    assert result.returncode == 0, result.stderr
    assert "panda_finger_joint1, panda_finger_joint2 (gripper, finger or hand joint by name)" \
        in result.stderr


# ------------------------------------------------------------------ implausible sizes


def scaled_urdf(text: str, lengths: float, inertias: float | None = None) -> str:
    """The URDF with every length times ``lengths`` (origins, shapes) and every inertia
    times ``inertias`` (default ``lengths**2``: the same robot in other length units)."""
    from lxml import etree

    root = etree.fromstring(text.encode("utf-8"))
    factor = lengths**2 if inertias is None else inertias
    for element in root.iter():
        for key in ("xyz", "size"):
            if element.tag in ("origin", "box") and element.get(key) is not None:
                element.set(key, " ".join(repr(float(v) * lengths)
                                          for v in element.get(key).split()))
        for key in ("radius", "length"):
            if element.tag in ("cylinder", "sphere") and element.get(key) is not None:
                element.set(key, repr(float(element.get(key)) * lengths))
        if element.tag == "inertia":
            for key, value in element.attrib.items():
                element.set(key, repr(float(value) * factor))
    return etree.tostring(root, encoding="unicode")


def test_a_urdf_in_mm_is_warned_about_at_load_time(hubo, tmp_path: Path, capsys) -> None:
    text = hubo.urdf_path.read_text()
    metres = tmp_path / "hubo_m.urdf"
    metres.write_text(scaled_urdf(text, 1.0))
    same = load_robot(metres)  # the rewriting itself changes nothing
    assert not any("implausible size" in w for w in same.urdf_warnings)
    q = np.random.default_rng(1).uniform(-1, 1, hubo.nv)
    np.testing.assert_allclose(pin.rnea(same.model, same.data, q, q, q),
                               pin.rnea(hubo.model, hubo.model.createData(), q, q, q))
    capsys.readouterr()
    mm = tmp_path / "hubo_mm.urdf"
    mm.write_text(scaled_urdf(text, 1000.0))
    robot = load_robot(mm)
    (line,) = [w for w in capsys.readouterr().err.splitlines() if "implausible size" in w]
    assert line.startswith(f"hubo-arm: warning: {mm}:") and "in mm (x 0.001)" in line
    assert "from its parent" in line and "from the base" in line
    assert "radius of gyration" in line
    assert any("implausible size" in w for w in robot.urdf_warnings)  # info lists it too
    inertia_only = tmp_path / "hubo_gmm2.urdf"  # lengths in m, inertias in g mm^2 read as SI
    inertia_only.write_text(scaled_urdf(text, 1.0, inertias=1e9))
    load_robot(inertia_only)
    (line,) = [w for w in capsys.readouterr().err.splitlines() if "implausible size" in w]
    assert "radius of gyration" in line and "from the base" not in line


def _placeholder_text(mass: float, inertia: float) -> str:
    """A 2-link arm (1 kg links) plus a placeholder link 'sensor' of ``mass`` (kg) and
    ``inertia`` (kg m^2) on a revolute joint."""
    sensor = (f'<link name="sensor"><inertial><mass value="{mass:g}"/><inertia '
              f'ixx="{inertia:g}" ixy="0" ixz="0" iyy="{inertia:g}" iyz="0" '
              f'izz="{inertia:g}"/></inertial></link>\n')
    body = ('<link name="base"/>\n' + _link("l1") + _joint("j1", "base", "l1", "0 0 1", 0.1)
            + _link("l2") + _joint("j2", "l1", "l2") + sensor
            + _joint("j3", "l2", "sensor", "1 0 0"))
    return f'<?xml version="1.0"?>\n<robot name="tiny">\n{body}</robot>\n'


def test_a_negligible_placeholder_link_says_nothing_about_units(tmp_path: Path) -> None:
    """1e-9 kg with 1e-6 kg m^2: a radius of gyration of 31.6 m, but a link of no mass
    against the robot's; the same file in mm is still found, and said once by info."""
    from identification.urdf.size import NEGLIGIBLE_MASS, size_warning

    tiny = tmp_path / "tiny.urdf"
    tiny.write_text(_placeholder_text(1e-9, 1e-6))
    model = pin.buildModelFromUrdf(str(tiny))
    sensor = model.inertias[model.getJointId("j3")]
    assert np.sqrt(1e-6 / sensor.mass) > 30  # the ratio the rule used to flag
    assert size_warning(model) is None
    result = run_cli("info", "--robot", str(tiny))
    assert result.returncode == 0 and "implausible" not in result.stderr + result.stdout
    # a link that weighs something is still judged: 1 % of the robot with 1e4 kg m^2
    heavy = pin.buildModelFromXML(_placeholder_text(0.02, 1e4))
    assert 0.02 > NEGLIGIBLE_MASS * 2.02 and "link 'sensor'" in size_warning(heavy)
    mm = tmp_path / "tiny_mm.urdf"
    mm.write_text(scaled_urdf(tiny.read_text(), 1000.0))
    result = run_cli("info", "--robot", str(mm))
    said = (result.stderr + result.stdout).count("implausible size")
    assert result.returncode == 0 and said == 1, (result.stderr, result.stdout)
    assert "hubo-arm: warning:" in result.stderr and "from the base" in result.stderr


def test_the_default_locking_is_a_note_and_a_chosen_one_a_warning() -> None:
    """panda's fingers locked by default: a note, silenced by --quiet and --json; the same
    joints locked by --joints: a warning, even with --quiet; the record is in the output."""
    result = run_cli("info", "--robot", "panda")
    (line,) = [x for x in result.stderr.splitlines() if "locked" in x]
    assert line.startswith("hubo-arm: note:") and "2 joints locked by default" in line
    assert "panda_finger_joint1, panda_finger_joint2" in line
    for flag in ("--quiet", "--json"):
        result = run_cli("info", "--robot", "panda", flag)
        assert result.returncode == 0 and "locked" not in result.stderr, flag
    info = json.loads(run_cli("info", "--robot", "panda", "--json").stdout)
    assert set(info["locked_joints"]) == {"panda_finger_joint1", "panda_finger_joint2"}
    arm = ",".join(f"panda_joint{k}" for k in range(1, 8))
    result = run_cli("info", "--robot", "panda", "--joints", arm, "--quiet")
    (line,) = [x for x in result.stderr.splitlines() if "locked" in x]
    assert line.startswith("hubo-arm: warning:") and "(not in the joints kept)" in line


def _scaled_model(model: pin.Model, factor: float) -> pin.Model:
    """The model with every length times ``factor`` (inertias times its square)."""
    model = model.copy()
    for j in range(1, model.njoints):
        model.jointPlacements[j] = pin.SE3(model.jointPlacements[j].rotation,
                                           model.jointPlacements[j].translation * factor)
        inertia = model.inertias[j]
        model.inertias[j] = pin.Inertia(inertia.mass, inertia.lever * factor,
                                        inertia.inertia * factor**2)
    for frame in model.frames:
        frame.placement = pin.SE3(frame.placement.rotation, frame.placement.translation * factor)
    return model


def test_no_bundled_or_example_robot_data_robot_is_warned_about_its_size(hubo) -> None:
    from hubo_arm.robot import KNOWN_ROBOTS, example_robot_data_dir
    from identification.urdf.size import size_warning

    robots = {"hubo_arm": hubo.urdf_path} | {
        name: example_robot_data_dir() / known.urdf for name, known in KNOWN_ROBOTS.items()}
    for name, path in robots.items():
        model = pin.buildModelFromUrdf(str(path))
        assert size_warning(model, name) is None, name
        assert size_warning(_scaled_model(model, 5.0)) is None, name  # far from the edge
        assert "implausible size" in size_warning(_scaled_model(model, 1000.0)), name


# ------------------------------------------------------------------ missing meshes

KUKA_URDF = Path("/work/shared/data/kuka_lwr4/kuka_lwr4.urdf")


def _with_meshes(visual: bool, collision: bool, keep_shape: bool = False) -> str:
    """The 3-joint arm with a missing mesh on l2's visual and/or collision geometry."""
    text = arm_text()
    mesh = '<geometry><mesh filename="package://nowhere/part.stl"/></geometry>'
    add = (f"<visual>{mesh}</visual>" if visual else "") + (
        f"<collision>{mesh}</collision>" if collision else "")
    head, rest = text.split('<link name="l2">', 1)
    if collision and not keep_shape:  # l2's cylinder goes: the mesh was its only collision
        start = rest.index("<collision>")
        rest = rest[:start] + rest[rest.index("</collision>") + len("</collision>"):]
    return head + '<link name="l2">' + add + rest


def test_missing_meshes_claim_no_clearance_only_for_links_without_collision_geometry(
        tmp_path: Path) -> None:
    path = tmp_path / "meshes.urdf"
    path.write_text(_with_meshes(visual=True, collision=False))
    result = run_cli("info", "--robot", str(path))
    assert result.returncode == 0, result.stderr
    (line,) = [w for w in result.stderr.splitlines() if "meshes" in w]
    assert line.startswith("hubo-arm: note:") and "1 of 1 visual meshes not found" in line
    assert "clearance" not in line
    assert load_robot(path).collision_model.ngeoms == 3  # every cylinder kept
    path.write_text(_with_meshes(visual=True, collision=True))
    result = run_cli("info", "--robot", str(path))
    (line,) = [w for w in result.stderr.splitlines() if "meshes" in w]
    assert line.startswith("hubo-arm: warning:") and "1 of 1 collision meshes" in line
    assert "link l2 has no collision geometry left: no clearance is checked" in line
    assert "also 1 of 1 visual meshes" in line
    robot = load_robot(path)
    owners = {robot.model.frames[g.parentFrame].name for g in robot.collision_model.geometryObjects}
    assert owners == {"l1", "l3"}  # the oracle: what the collision model holds
    path.write_text(_with_meshes(visual=False, collision=True, keep_shape=True))
    result = run_cli("info", "--robot", str(path))
    (line,) = [w for w in result.stderr.splitlines() if "meshes" in w]
    assert "every link keeps other collision shapes" in line and "l2" not in line


@pytest.mark.skipif(not KUKA_URDF.is_file(), reason="KUKA LWR4+ data not present")
def test_the_kuka_urdf_names_its_one_link_without_collision_geometry() -> None:
    result = run_cli("info", "--robot", str(KUKA_URDF))
    assert result.returncode == 0, result.stderr
    (line,) = [w for w in result.stderr.splitlines() if "meshes" in w]
    assert "1 of 1 collision meshes" in line and "link lwr_6_link has no collision" in line
    assert "8 of 8 visual meshes" in line


# ------------------------------------------------------------------ effort="0"


def test_an_effort_of_zero_is_read_as_not_given_and_said_naming_the_joint(
        tmp_path: Path, capsys) -> None:
    from hubo_arm.robot import DEFAULT_EFFORT_LIMIT

    path = tmp_path / "effort0.urdf"
    path.write_text(arm_text(effort1="0").replace('effort="50"', 'effort="20"'))
    robot = load_robot(path)
    (line,) = [w for w in capsys.readouterr().err.splitlines() if "effort" in w]
    assert line.startswith(f"hubo-arm: warning: {path}:") and 'effort="0"' in line
    assert f"joint j1: {DEFAULT_EFFORT_LIMIT:g} N m used" in line
    assert "above every effort limit the URDF gives its other joints (largest 20 N m)" in line
    assert "beside it: j2 20 N m" in line and "read as not given" in line
    assert robot.tau_max.tolist() == [DEFAULT_EFFORT_LIMIT, 20.0, 20.0]  # the oracle: the file
    assert robot.defaulted_limits == {"effort": ["j1"]}
    other = tmp_path / "effort0_50.urdf"  # the others at 50: the default is not above them
    other.write_text(arm_text(effort1="0"))
    load_robot(other)
    (line,) = [w for w in capsys.readouterr().err.splitlines() if "effort" in w]
    assert "above every" not in line and "joint j1: 50 N m used" in line


# ------------------------------------------------------------------ prismatic units


@pytest.fixture
def prism_urdf(tmp_path: Path) -> Path:
    path = tmp_path / "prism.urdf"
    path.write_text(arm_text().replace(
        '<joint name="j2" type="revolute">', '<joint name="j2" type="prismatic">').replace(
        '<child link="l2"/><origin xyz="0 0 0.3"/><axis xyz="0 1 0"/>'
        '<limit effort="50" lower="-2" upper="2"',
        '<child link="l2"/><origin xyz="0 0 0.3"/><axis xyz="0 0 1"/>'
        '<limit effort="50" lower="0" upper="0.2"'))
    return path


def test_identify_prints_a_prismatic_joints_residual_in_n_and_speeds_in_m_per_s(
        prism_urdf: Path, capsys) -> None:
    from types import SimpleNamespace

    from hubo_arm.cli.identify import print_summary, unit_words
    from hubo_arm.input_checks import units_of

    robot = load_robot(prism_urdf)
    units = dict(zip(robot.joint_names, units_of(robot), strict=True))
    assert units["j2"]["effort"] == "N" and units["j1"]["effort"] == "N m"  # the robot's own
    result = SimpleNamespace(
        path="p.json", n_base=18, method="ridge", n_samples=100, condition_number=5.0,
        residual_rms=[0.011, 0.015, None], estimator={}, settings_selection=None,
        friction_model="viscous-coulomb", coulomb_speed=0.0011, min_speed=0.01,
        files=[{"file": "m.csv", "rows": 100}], poorly_identified=[])
    print_summary(result, units)
    out = capsys.readouterr().out
    assert "residual RMS [0.011 N m, 0.015 N, - N m]" in out
    assert "Coulomb speed 0.0011 rad/s (m/s for j2), min speed 0.01 rad/s (m/s for j2)" in out
    revolute = {name: units["j1"] for name in units}
    print_summary(result, revolute)
    out = capsys.readouterr().out
    assert "residual RMS (N m) [0.011, 0.015, -]" in out and "m/s" not in out
    assert unit_words({"a": units["j2"]}, "velocity") == "m/s"


def test_control_prints_a_prismatic_joints_errors_in_m(prism_urdf: Path, tmp_path) -> None:
    result = run_cli("control", "--robot", str(prism_urdf), "--init", "cad", "--duration",
                     "0.1", "--no-plots", "--out", str(tmp_path / "ctl"))
    assert result.returncode == 0, result.stderr
    assert "(||q - q_d|| < 0.1 rad (m for j2))" in result.stdout
    rows = {line.split()[0]: line.split() for line in result.stdout.splitlines()
            if line.split() and line.split()[0] in ("j1", "j2", "j3")}
    assert rows["j2"][3] == "m" and rows["j2"][5] == "N"
    assert rows["j1"][3] == "rad" and rows["j1"][5:7] == ["N", "m"]
