"""The model stage: the HUBO URDF, the robot loader, the modified D-H description, ``info``."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yourdfpy

from hubo_arm.dh import axes_at_zero, from_joint_axes, to_urdf
from hubo_arm.hubo.data import CHAIN, PALM_CENTER, PALM_MASS
from hubo_arm.hubo.dh_table import B1, B2, B3, dh_inertias, hubo_dh
from hubo_arm.robot import HUBO_URDF, load_robot
from identification.regressor.parameters import standard_parameters
from tests.conftest import ROOT, named_robot, run_cli
from tests.fuzz_cases import two_link_text

DATA_SHEET = ROOT.parent / "shared" / "reference" / "hubo_arm_data.md"


def _sheet_rows(header_start: str) -> list[list[str]]:
    """Rows of the data sheet's markdown table whose header starts with ``header_start``."""
    lines = DATA_SHEET.read_text().splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(header_start))
    rows = []
    for line in lines[start + 2 :]:
        if not line.startswith("|"):
            break
        rows.append([cell.strip() for cell in line.strip("|").split("|")])
    return rows


def _numbers(cell: str) -> list[float]:
    return [float(x) for x in re.findall(r"-?\d+(?:\.\d+)?(?:e-?\d+)?", cell)]


@pytest.fixture(scope="module")
def urdf() -> yourdfpy.URDF:
    return yourdfpy.URDF.load(str(HUBO_URDF), build_scene_graph=True, load_meshes=False)


def test_committed_urdf_equals_generator_output(tmp_path: Path) -> None:
    out = tmp_path / "hubo_arm.urdf"
    subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "build_hubo_urdf.py"), "--out", str(out)],
        check=True,
        capture_output=True,
    )
    assert out.read_text() == HUBO_URDF.read_text()


def test_urdf_loads_in_pinocchio_and_yourdfpy(hubo, urdf) -> None:
    assert hubo.joint_names == ["LSP", "LSR", "LSY", "LEP", "LWY", "LWP"]
    assert urdf.base_link == "torso"
    assert [j for j in urdf.actuated_joint_names] == hubo.joint_names
    assert urdf.joint_map["LWP_palm"].type == "fixed"
    assert len(hubo.visual_model.geometryObjects) >= 13


@pytest.mark.skipif(
    not DATA_SHEET.exists(), reason="shared/reference data sheet not beside the repo"
)
def test_urdf_matches_the_data_sheet(urdf) -> None:
    chain = _sheet_rows("| # | joint | axis")
    inertias = _sheet_rows("| # | Ixx")
    limits = _sheet_rows("| # | joint | CAD")
    assert len(chain) == len(inertias) == len(limits) == 6
    for row, inertia_row, limit_row, ours in zip(chain, inertias, limits, CHAIN, strict=True):
        joint = urdf.joint_map[ours.joint]
        axis = {"x": [1, 0, 0], "y": [0, 1, 0], "z": [0, 0, 1]}[row[2]]
        np.testing.assert_array_equal(joint.axis, axis)
        np.testing.assert_allclose(joint.origin[:3, 3], _numbers(row[3]), rtol=0, atol=1e-15)
        link = urdf.link_map[joint.child]
        assert link.inertial.mass == pytest.approx(_numbers(row[4])[0], rel=1e-15)
        np.testing.assert_allclose(link.inertial.origin[:3, 3], _numbers(row[5]), atol=1e-15)
        ixx, ixy, ixz, iyy, iyz, izz = (_numbers(c)[0] for c in inertia_row[1:])
        expected = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        np.testing.assert_allclose(link.inertial.inertia, expected, rtol=1e-12, atol=0)
        lower, upper = _numbers(limit_row[2])
        assert joint.limit.lower == pytest.approx(np.radians(lower), abs=1e-12)
        assert joint.limit.upper == pytest.approx(np.radians(upper), abs=1e-12)
        assert joint.limit.velocity == pytest.approx(_numbers(limit_row[4])[0])
        assert joint.limit.effort == pytest.approx(_numbers(limit_row[5])[0])
    palm = urdf.link_map["Body_palm"]
    assert palm.inertial.mass == PALM_MASS
    palm_in_link6 = urdf.get_transform("Body_palm", "Body_LWP") @ palm.inertial.origin
    np.testing.assert_allclose(palm_in_link6[:3, 3], PALM_CENTER, atol=1e-15)


def test_every_link_is_physically_consistent(hubo) -> None:
    for j in range(1, hubo.model.njoints):
        inertia = np.asarray(hubo.model.inertias[j].inertia)
        assert hubo.model.inertias[j].mass > 0
        moments = np.linalg.eigvalsh(inertia)
        assert moments.min() > 0
        a, b, c = moments
        assert a + b >= c and a + c >= b and b + c >= a
        pseudo = pin.PseudoInertia.FromInertia(hubo.model.inertias[j]).toMatrix()
        assert np.linalg.eigvalsh(pseudo).min() > 0


def test_pinocchio_merges_the_palm_into_link_6(hubo) -> None:
    row = CHAIN[5]
    merged = hubo.model.inertias[6]
    assert merged.mass == pytest.approx(row.mass + PALM_MASS, rel=1e-14)
    expected_com = (row.mass * np.array(row.com) + PALM_MASS * np.array(PALM_CENTER)) / merged.mass
    np.testing.assert_allclose(merged.lever, expected_com, atol=1e-15)


@pytest.mark.parametrize("robot_fixture", ["hubo", "panda"])
def test_regressor_times_parameters_equals_rnea(robot_fixture, request) -> None:
    robot = request.getfixturevalue(robot_fixture)
    rng = np.random.default_rng(1)
    theta = standard_parameters(robot.model)
    for _ in range(20):
        q = rng.uniform(robot.q_lower, robot.q_upper)
        v, a = rng.standard_normal((2, robot.nv))
        y = pin.computeJointTorqueRegressor(robot.model, robot.data, q, v, a)
        np.testing.assert_allclose(
            y @ theta, pin.rnea(robot.model, robot.data, q, v, a), rtol=0, atol=1e-10
        )


def test_dh_table_places_every_axis_and_the_palm_like_the_urdf(hubo) -> None:
    dh = hubo_dh()
    model, data = hubo.model, hubo.data
    palm = model.getFrameId("Body_palm")
    rng = np.random.default_rng(2)
    for _ in range(100):
        q = rng.uniform(hubo.q_lower, hubo.q_upper)
        frames = dh.frames(q)
        jac = pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        for j in range(1, 7):
            origin, z = frames[j][:3, 3], frames[j][:3, 2]
            point, direction = data.oMi[j].translation, jac[3:, j - 1]
            assert np.linalg.norm(np.cross(origin - point, direction)) < 1e-12
            assert np.linalg.norm(z - direction) < 1e-12
        np.testing.assert_allclose(frames[-1], data.oMf[palm].homogeneous, rtol=0, atol=1e-12)


def test_hubo_lengths_match_the_data_sheet_derived_values() -> None:
    assert B1 == pytest.approx(0.2135, abs=1e-12)
    assert B2 == pytest.approx(0.182, abs=1e-5)
    assert B3 == pytest.approx(0.164, abs=1e-4)


def test_derivation_from_axes_reproduces_the_hubo_table(hubo) -> None:
    points, directions = axes_at_zero(hubo.model)
    pin.framesForwardKinematics(hubo.model, hubo.data, np.zeros(6))
    tool = hubo.data.oMf[hubo.model.getFrameId("Body_palm")].homogeneous
    derived = from_joint_axes(points, directions, tool, base=np.eye(4), joints=hubo.joint_names)
    for ours, theirs in zip(hubo_dh().rows, derived.rows, strict=True):
        assert (ours.a, ours.alpha, ours.d, ours.theta_offset) == pytest.approx(
            (theirs.a, theirs.alpha, theirs.d, theirs.theta_offset), abs=1e-12
        )
    np.testing.assert_allclose(derived.tool, hubo_dh().tool, atol=1e-12)


def test_derivation_from_axes_works_for_panda_and_ur5(panda) -> None:
    for robot in (panda, named_robot("ur5")):
        points, directions = axes_at_zero(robot.model)
        data = robot.model.createData()
        rng = np.random.default_rng(3)
        pin.framesForwardKinematics(robot.model, data, pin.neutral(robot.model))
        tool = data.oMf[robot.tool_frame_id()].homogeneous
        dh = from_joint_axes(points, directions, tool, joints=robot.joint_names)
        for _ in range(10):
            q = rng.uniform(robot.q_lower, robot.q_upper)
            pin.framesForwardKinematics(robot.model, data, q)
            tip = data.oMf[robot.tool_frame_id()].homogeneous
            np.testing.assert_allclose(dh.forward_kinematics(q), tip, atol=1e-12)


def test_a_prismatic_joint_gets_a_d_h_row_whose_variable_is_d(tmp_path: Path) -> None:
    from hubo_arm.model_info import describe, dh_description

    slide = two_link_text(type2="prismatic", limit2='<limit lower="-0.1" upper="0.2" '
                          'velocity="0.5" effort="100"/>')
    (tmp_path / "slide.urdf").write_text(slide)
    robot = load_robot(tmp_path / "slide.urdf")
    dh = dh_description(robot)
    assert [row.prismatic for row in dh.rows] == [False, True]
    assert [row["variable"] for row in describe(robot)["dh"]] == ["theta", "d"]
    assert_dh_has_the_urdf_dynamics(robot, dh, seed=5, count=10)


def assert_dh_has_the_urdf_dynamics(robot, dh, seed: int, count: int) -> None:
    """The D-H table's tool pose, and the rnea of its model and of its URDF, equal the
    robot's at ``count`` random states."""
    data = robot.model.createData()
    inertias = dh_inertias(robot.model, dh)
    dh_model = dh.build_model(inertias)
    reloaded = pin.buildModelFromXML(to_urdf(dh, inertias))
    rng = np.random.default_rng(seed)
    for _ in range(count):
        q = rng.uniform(robot.q_lower, robot.q_upper)
        v, a = rng.standard_normal((2, robot.nv))
        pin.framesForwardKinematics(robot.model, data, q)
        tip = data.oMf[robot.tool_frame_id()].homogeneous
        np.testing.assert_allclose(dh.forward_kinematics(q), tip, atol=1e-12)
        expected = pin.rnea(robot.model, data, q, v, a)
        for model in (dh_model, reloaded):
            np.testing.assert_allclose(
                pin.rnea(model, model.createData(), q, v, a), expected, atol=1e-12)


def test_dh_model_and_dh_urdf_have_the_urdf_dynamics(hubo) -> None:
    assert_dh_has_the_urdf_dynamics(hubo, hubo_dh(), seed=4, count=20)


def test_load_robot_variants(hubo, panda) -> None:
    assert hubo.nv == 6 and hubo.tool_frame == "Body_palm"
    np.testing.assert_allclose(hubo.q_exc_lower, np.radians([-170, 0, -90, -133, -120, -90]))
    np.testing.assert_allclose(hubo.q_exc_upper, np.radians([170, 150, 90, 0, 120, 90]))
    assert panda.nv == 7 and all("finger" not in n for n in panda.joint_names)
    ur5 = load_robot("ur5")
    assert ur5.nv == 6
    by_path = load_robot(str(HUBO_URDF))
    assert by_path.joint_names == hubo.joint_names
    kept = load_robot("panda", joints=["panda_joint1", "panda_joint2"])
    assert kept.joint_names == ["panda_joint1", "panda_joint2"]
    kinova = load_robot("kinova")
    assert kinova.model.nq == kinova.model.nv == 6
    np.testing.assert_allclose(hubo.model.gravity.linear, [0, 0, -9.81])


def test_info_cli_text_and_json() -> None:
    result = run_cli("info")
    assert result.returncode == 0, result.stderr
    assert "LSP" in result.stdout and "38 base parameters" in result.stdout
    result = run_cli("info", "--robot", "panda", "--json")
    info = json.loads(result.stdout)
    assert info["n_joints"] == 7 and info["n_standard_parameters"] == 70
    assert len(info["dh"]) == 7


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--robot", "/no/such/arm.urdf"], "not found"),
        (["--robot", "no_such_robot"], "unknown robot 'no_such_robot'"),
        (["--robot", "panda", "--joints", "panda_joint1,elbow"], "unknown joint 'elbow'"),
    ],
)
def test_info_bad_input_gives_one_line(args, needle) -> None:
    result = run_cli("info", *args)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in result.stderr


def test_malformed_urdf_gives_one_line(tmp_path: Path) -> None:
    bad = tmp_path / "broken.urdf"
    bad.write_text('<robot name="x"><link name="a">')
    result = run_cli("info", "--robot", str(bad))
    assert result.returncode == 2
    assert result.stderr.count("\n") == 1 and "broken.urdf" in result.stderr
    not_urdf = tmp_path / "other.urdf"
    not_urdf.write_text("<sdf/>")
    result = run_cli("info", "--robot", str(not_urdf))
    assert result.returncode == 2 and "not a URDF" in result.stderr


def _box_stl(size: float) -> str:
    """A closed text STL: a cube of edge ``size`` m at the origin (12 facets)."""
    corners = np.array([[x, y, z] for x in (0, size) for y in (0, size) for z in (0, size)])
    faces = [(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1),
             (2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3)]
    facets = "".join(
        "facet normal 0 0 0\n outer loop\n"
        + "".join(f"  vertex {a:g} {b:g} {c:g}\n" for a, b, c in corners[list(f)])
        + " endloop\nendfacet\n" for f in faces)
    return f"solid box\n{facets}endsolid box\n"


def test_package_meshes_are_found_in_a_ros_workspace_layout(tmp_path: Path) -> None:
    # a description package (URDF in NAME/urdf/) naming its own meshes and a sibling
    # package's, as a real arm's URDF does: both found without ROS_PACKAGE_PATH
    src = tmp_path / "ws" / "src"
    (src / "arm_description" / "urdf").mkdir(parents=True)
    (src / "arm_description" / "meshes").mkdir()
    (src / "arm_meshes" / "collision").mkdir(parents=True)
    (src / "arm_description" / "meshes" / "l2.stl").write_text(_box_stl(0.05))
    (src / "arm_meshes" / "collision" / "l1.stl").write_text(_box_stl(0.04))
    text = two_link_text().replace(
        '<link name="l1">',
        '<link name="l1"><collision><geometry><mesh filename='
        '"package://arm_meshes/collision/l1.stl"/></geometry></collision>').replace(
        '<link name="l2">',
        '<link name="l2"><collision><geometry><mesh filename='
        '"package://arm_description/meshes/l2.stl"/></geometry></collision>')
    path = src / "arm_description" / "urdf" / "arm.urdf"
    path.write_text(text)
    robot = load_robot(path)
    meshes = sorted(Path(g.meshPath).name for g in robot.collision_model.geometryObjects)
    assert meshes == ["l1.stl", "l2.stl"]
    assert str(src) in robot.package_dirs
    # a package that is nowhere above the URDF stays missing (and is warned about)
    path.write_text(text.replace("arm_meshes", "not_installed"))
    robot = load_robot(path)
    meshes = [Path(g.meshPath).name for g in robot.collision_model.geometryObjects]
    assert meshes == ["l2.stl"]


def test_a_xacro_file_gets_one_line_and_an_expanded_one_loads(tmp_path: Path) -> None:
    namespace = 'xmlns:xacro="http://www.ros.org/wiki/xacro"'
    expanded = two_link_text().replace("<robot ", f"<robot {namespace} ", 1)
    assert namespace in expanded
    (tmp_path / "expanded.urdf").write_text(expanded)  # xacro's output keeps the namespace
    assert load_robot(tmp_path / "expanded.urdf").nv == 2
    macro = expanded.replace('<link name="l1">', '<xacro:property name="l" value="0.3"/>'
                             '<link name="l1">', 1)
    (tmp_path / "arm.urdf.xacro").write_text(macro)
    result = run_cli("info", "--robot", str(tmp_path / "arm.urdf.xacro"))
    assert result.returncode == 2 and result.stderr.count("\n") == 1
    assert "a xacro file, not a URDF" in result.stderr
    assert "xacro arm.urdf.xacro > arm.urdf" in result.stderr
    substituted = expanded.replace('value="', 'value="${', 1)
    (tmp_path / "sub.urdf").write_text(substituted)
    result = run_cli("info", "--robot", str(tmp_path / "sub.urdf"))
    assert result.returncode == 2 and "a xacro file" in result.stderr


def test_a_tree_names_its_branch_and_a_chosen_chain_ends_at_its_own_tool(tmp_path: Path) -> None:
    branch = ('<link name="knuckle"><inertial><mass value="0.1"/><inertia ixx="1e-4" ixy="0" '
              'ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial></link><joint '
              'name="knuckle_joint" type="revolute"><parent link="l1"/><child link="knuckle"/>'
              '<origin xyz="0.2 0 0"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" '
              'effort="5" velocity="1"/></joint></robot>')
    path = tmp_path / "tree.urdf"
    path.write_text(two_link_text().replace("</robot>", branch))
    result = run_cli("info", "--robot", str(path))
    assert result.returncode == 2 and result.stderr.count("\n") == 1
    assert "both hang from joint 'j1'" in result.stderr and "--joints" in result.stderr
    robot = load_robot(path, joints=["j1", "j2"])
    frame = robot.model.frames[robot.tool_frame_id()]
    assert frame.parentJoint == robot.model.njoints - 1  # not the locked knuckle


GRIPPER = """
  <joint name="flange_joint" type="fixed"><parent link="l2"/><child link="gripper_base"/>
    <origin xyz="0.2 0 0"/></joint>
  <link name="gripper_base"><inertial><mass value="0.3"/>
    <inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial></link>
  <joint name="drive" type="revolute"><parent link="gripper_base"/><child link="knuckle_a"/>
    <origin xyz="0.05 0.02 0"/><axis xyz="0 0 1"/>
    <limit lower="0" upper="0.8" effort="5" velocity="1"/></joint>
  <link name="knuckle_a"><inertial><origin xyz="0.02 0 0"/><mass value="0.05"/>
    <inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/></inertial></link>
  <joint name="knuckle_b_joint" type="revolute"><parent link="gripper_base"/>
    <child link="knuckle_b"/><origin xyz="0.05 -0.02 0"/><axis xyz="0 0 -1"/>
    <limit lower="0" upper="0.8" effort="5" velocity="1"/><mimic joint="drive"/></joint>
  <link name="knuckle_b"><inertial><origin xyz="0.02 0 0"/><mass value="0.05"/>
    <inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/></inertial></link>"""


def test_a_coupled_gripper_at_the_end_is_locked_and_the_tool_is_its_base(
        tmp_path: Path) -> None:
    path = tmp_path / "gripper.urdf"
    path.write_text(two_link_text(extra=GRIPPER))
    robot = load_robot(path)  # 'drive' and 'knuckle_b_joint': no gripper, finger, hand name
    assert [robot.model.names[j] for j in range(1, robot.model.njoints)] == ["j1", "j2"]
    assert robot.tool_frame == "gripper_base"  # where the locked knuckles branch
    chosen = load_robot(path, joints=["j1", "j2"])
    q, v, a = np.array([0.4, -0.7]), np.array([0.3, 0.2]), np.array([-1.0, 0.5])
    np.testing.assert_allclose(  # the gripper's mass is carried by link 2
        pin.rnea(robot.model, robot.model.createData(), q, v, a),
        pin.rnea(chosen.model, chosen.model.createData(), q, v, a), rtol=1e-12)
    assert sum(i.mass for i in robot.model.inertias) == pytest.approx(1.0 + 0.5 + 0.4)
    tcp = ('<joint name="tcp_joint" type="fixed"><parent link="l2"/><child link="tcp"/>'
           '<origin xyz="0.2 0 0"/></joint><link name="tcp"/>')
    path.write_text(two_link_text(extra=tcp))
    assert load_robot(path).tool_frame == "tcp"  # the end of the fixed joints
    inside = two_link_text(mimic='<mimic joint="j2"/>', extra=GRIPPER.replace(
        '<mimic joint="drive"/>', ""))  # a coupling inside the arm stays refused
    path.write_text(inside)
    with pytest.raises(ValueError, match="joint 'j1' mimics joint 'j2'"):
        load_robot(path)


def test_a_massless_link_round_trips_through_its_parameters(hubo, tmp_path: Path) -> None:
    from identification.regressor.parameters import (
        inertia_from_parameters,
        set_standard_parameters,
    )

    text = re.sub(r'(<link name="Body_LWY">.*?)<inertial>.*?</inertial>', r"\1",
                  hubo.urdf_path.read_text(), count=1, flags=re.S)
    (tmp_path / "dummy.urdf").write_text(text)
    robot = load_robot(tmp_path / "dummy.urdf")
    theta = standard_parameters(robot.model)
    assert theta[40] == 0.0  # link 5 has no mass
    rebuilt = set_standard_parameters(robot.model, theta)  # FromDynamicParameters: nan
    q = np.array([0.3, 0.5, -0.2, -0.8, 0.4, 0.1])
    expected = pin.crba(robot.model, robot.model.createData(), q)
    got = pin.crba(rebuilt, rebuilt.createData(), q)
    assert np.all(np.isfinite(got))
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-15)
    rng = np.random.default_rng(0)
    block = pin.Inertia.Random().toDynamicParameters()
    np.testing.assert_allclose(inertia_from_parameters(block).toDynamicParameters(), block,
                               rtol=1e-12)
    with pytest.raises(ValueError, match="massless link cannot have a first moment"):
        inertia_from_parameters(np.r_[0.0, rng.uniform(size=9)])


def test_limits_in_degrees_are_warned_about_and_a_fixed_root_link_is_not(tmp_path, capfd):
    degrees = two_link_text(lower="-170", upper="170")  # j1 in degrees by mistake
    (tmp_path / "deg.urdf").write_text(degrees)
    load_robot(tmp_path / "deg.urdf")
    err = capfd.readouterr().err
    assert "j1 -170 .. 170 rad" in err and "are these degrees?" in err and "j2" not in err
    for fine in (two_link_text(lower="-6.3", upper="6.3"),  # one turn each way: radians
                 two_link_text(type1="prismatic", lower="-170", upper="170"),  # metres
                 two_link_text(lower="-1e16", upper="1e16")):  # a way to say unbounded
        (tmp_path / "fine.urdf").write_text(fine)
        load_robot(tmp_path / "fine.urdf")
        assert "degrees" not in capfd.readouterr().err
    # the base link's inertial never enters the dynamics: no consistency warning for it
    base = ('<link name="base"><inertial><mass value="0"/><inertia ixx="1" ixy="0" ixz="0" '
            'iyy="1" iyz="0" izz="1"/></inertial></link>')
    (tmp_path / "base.urdf").write_text(two_link_text().replace('<link name="base"/>', base))
    load_robot(tmp_path / "base.urdf")
    assert "link 'base'" not in capfd.readouterr().err
    moving = two_link_text(mass="0")  # l1 moves: its zero mass with an inertia is warned
    (tmp_path / "moving.urdf").write_text(moving)
    load_robot(tmp_path / "moving.urdf")
    assert "link 'l1': nominal inertial is not physically consistent" in capfd.readouterr().err
