"""Load a robot arm as a Pinocchio model with its limits: HUBO, a URDF file, or a known robot.

``load_robot("hubo_arm")`` gives the bundled HUBO2+ left arm; a path loads any
serial-arm URDF; a name such as ``"panda"`` or ``"ur5"`` loads that robot from
the installed example-robot-data package with its gripper joints locked.
Units: rad, rad/s, N m.
"""

from __future__ import annotations

import contextlib
import importlib.metadata
import math
import os
import re
import sys
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin
from lxml import etree

from hubo_arm.errors import HuboArmError
from hubo_arm.notes import notes_enabled
from hubo_arm.profile import GENERIC, RobotProfile
from hubo_arm.profiles import profile_for
from identification.regressor.parameters import standard_parameter_names, standard_parameters
from identification.urdf.checks import (
    UrdfReport,
    check_urdf,
    end_couplings,
    joint_kinds,
    link_parents,
    zero_limits,
)
from identification.urdf.reader import (
    read_armature,
    rename_links_named_like_joints,
    revolute_urdf_text,
)
from identification.urdf.size import size_warning

ROOT = Path(__file__).resolve().parents[1]


def bundled_urdf(name: str = "hubo_arm.urdf") -> Path:
    """A URDF shipped with the package: ``hubo_arm.urdf`` package data in an installed wheel,
    the repository's ``urdf/`` folder in a source checkout."""
    try:
        from importlib.resources import files

        candidate = Path(str(files("hubo_arm.urdf") / name))
        if candidate.is_file():
            return candidate
    except (ModuleNotFoundError, TypeError, OSError):
        pass
    return ROOT / "urdf" / name


HUBO_URDF = bundled_urdf()

LOCKED_BY_DEFAULT = re.compile(r"finger|gripper|hand", re.IGNORECASE)
# Used where a URDF gives no limit (position: +-pi). Reported in Robot.defaulted_limits.
DEFAULT_VELOCITY_LIMIT = 2.0  # rad/s
DEFAULT_EFFORT_LIMIT = 50.0  # N m
# No URDF gives an acceleration limit: files meant for the robot are checked against this
# (excite's default acceleration limit) unless a stage is given the robot's own.
DEFAULT_ACCELERATION_LIMIT = 10.0  # rad/s^2


@dataclass(frozen=True)
class KnownRobot:
    """Where an example-robot-data robot lives inside the package, its tool frame and, for
    a robot with more than one arm (or a torso, head, wheels), the joints of the arm kept
    (None: every joint but the gripper's)."""

    urdf: str
    tool_frame: str
    joints: tuple[str, ...] | None = None


KNOWN_ROBOTS: dict[str, KnownRobot] = {
    "panda": KnownRobot("panda_description/urdf/panda.urdf", "panda_hand_tcp"),
    "ur3": KnownRobot("ur_description/urdf/ur3_robot.urdf", "tool0"),
    "ur5": KnownRobot("ur_description/urdf/ur5_robot.urdf", "tool0"),
    "ur5_limited": KnownRobot("ur_description/urdf/ur5_joint_limited_robot.urdf", "tool0"),
    "ur10": KnownRobot("ur_description/urdf/ur10_robot.urdf", "tool0"),
    "talos_left_arm": KnownRobot("talos_data/robots/talos_left_arm.urdf", "arm_left_7_link"),
    "kinova": KnownRobot("kinova_description/robots/kinova.urdf", "j2s6s200_end_effector"),
    "xarm7": KnownRobot("xarm_description/urdf/xarm7.urdf", "link7"),
    "z1": KnownRobot("z1_description/urdf/z1.urdf", "gripperStator"),
    "so100": KnownRobot("so_arm_description/urdf/so100.urdf", "gripper_link"),
    "so101": KnownRobot("so_arm_description/urdf/so101.urdf", "gripper_link"),
    "baxter_left_arm": KnownRobot(
        "baxter_description/urdf/baxter.urdf", "left_gripper",
        ("left_s0", "left_s1", "left_e0", "left_e1", "left_w0", "left_w1", "left_w2")),
    "tiago_arm": KnownRobot(
        "tiago_description/robots/tiago_no_hand.urdf", "arm_tool_link",
        tuple(f"arm_{k}_joint" for k in range(1, 8))),
}


@dataclass
class Robot:
    """A fixed-base serial arm: Pinocchio model and data, geometry, and limits (SI)."""

    name: str
    urdf_path: Path
    model: pin.Model
    visual_model: pin.GeometryModel
    collision_model: pin.GeometryModel
    q_lower: np.ndarray  # rad
    q_upper: np.ndarray  # rad
    v_max: np.ndarray  # rad/s
    tau_max: np.ndarray  # N m
    q_exc_lower: np.ndarray  # rad, the excitation (identification) limits
    q_exc_upper: np.ndarray  # rad
    tool_frame: str
    package_dirs: list[str] = field(default_factory=list)
    joints: list[str] | None = None  # the joints= given to load_robot (None: the default set)
    # Limits the URDF lacks, filled with defaults: {"velocity": [joint, ...], ...}
    defaulted_limits: dict[str, list[str]] = field(default_factory=dict)
    # Joints whose URDF position limits are equal, locked there (joint -> position)
    fixed_by_limits: dict[str, float] = field(default_factory=dict)
    # Every 1-DOF joint of the URDF in its (Pinocchio's depth-first) order when ``joints=``
    # was given, else None: a log's arrays follow this order whatever the joints kept, so a
    # column map's {index} counts it (``column_order``)
    urdf_joints: list[str] | None = None
    # Where each locked joint is held (joint -> rad or m): its neutral value clipped to the
    # limits, or the pose a log holds it at (``load_robot(lock_pose=...)``)
    locked_at: dict[str, float] = field(default_factory=dict)
    # What is known beyond the URDF (excitation limits, gains, presets): hubo_arm.profile
    profile: RobotProfile = GENERIC
    # Nominal inertials that no rigid body has, one line each (naming the link).
    urdf_warnings: list[str] = field(default_factory=list)
    # Why each locked joint is locked (joint -> reason, in words), warned about at load
    locked_reasons: dict[str, str] = field(default_factory=dict)
    data: pin.Data = field(init=False)

    def __post_init__(self) -> None:
        self.data = self.model.createData()

    @property
    def column_order(self) -> list[str]:
        """The joints a column map's ``{index}`` counts: the URDF's own order of all its
        1-DOF joints when ``joints=`` was given (``urdf_joints``), else the kept joints."""
        return list(self.urdf_joints) if self.urdf_joints is not None else self.joint_names

    @property
    def nv(self) -> int:
        """Number of joints (one velocity each)."""
        return self.model.nv

    @property
    def a_max(self) -> np.ndarray:
        """Acceleration limit per joint (rad/s^2): ``DEFAULT_ACCELERATION_LIMIT`` (no URDF
        has one)."""
        return np.full(self.nv, DEFAULT_ACCELERATION_LIMIT)

    @property
    def joint_names(self) -> list[str]:
        """Joint names in chain order."""
        return [self.model.names[j] for j in range(1, self.model.njoints)]

    @property
    def parameter_names(self) -> list[str]:
        """Names of the 10 n standard parameters (``m_1 ... Izz_n``)."""
        return standard_parameter_names(self.nv)

    def parameters(self) -> np.ndarray:
        """The model's standard parameters (inertia about each joint frame origin)."""
        return standard_parameters(self.model)

    def tool_frame_id(self) -> int:
        """Pinocchio frame id of the tool (palm, flange)."""
        return self.model.getFrameId(self.tool_frame)

    def collision_checker(self, min_distance: float | None = None, obstacles=(),
                          grid_margin: float | None = None, allowed_pairs=()):
        """Self-collision and workspace distances of this arm
        (an ``excitation.collision.CollisionChecker``): its own collision geometry, meshes
        as convex hulls, non-adjacent pairs, and ``obstacles`` (base frame), less the
        ``allowed_pairs`` (link, geometry or obstacle names) the user lets come closer.
        ``min_distance`` in m (None: the library default); ``grid_margin`` (m, None: the
        library default) is added to every threshold by the optimiser's coarse check."""
        from identification.excitation.collision import (
            DEFAULT_GRID_MARGIN,
            DEFAULT_MIN_DISTANCE,
            build_collision_checker,
            convex_collision_model,
        )

        try:
            checker = build_collision_checker(
                self.model, convex_collision_model(self.collision_model),
                min_distance=DEFAULT_MIN_DISTANCE if min_distance is None else min_distance,
                obstacles=obstacles, allowed_pairs=allowed_pairs,
                grid_margin=DEFAULT_GRID_MARGIN if grid_margin is None else grid_margin)
        except ValueError as exc:
            raise HuboArmError(f"{self.name}: {exc}") from exc
        for contact in checker.obstacle_contacts:  # kept in the check; said, even with --quiet
            body, obstacle = contact["pair"]
            key = f"{self.name}|{body}|{obstacle}|{contact['min_distance']}"
            if key not in _WARNED:
                _WARNED.add(key)
                where = ("overlaps" if contact["distance"] < 0 else "touches" if
                         contact["distance"] == 0 else "is closer than the minimum distance to")
                print(f"hubo-arm: warning: obstacle '{obstacle}' {where} {body} at the "
                      f"neutral pose (distance {contact['distance']:.4g} m, minimum "
                      f"{contact['min_distance']:.4g} m): it stays in the check, so every "
                      "trajectory must keep clear of it", file=sys.stderr, flush=True)
        return checker

    def model_with_tool_mass(self, mass: float) -> pin.Model:
        """A copy of the model carrying a point mass (kg) at the tool frame, e.g. a hand."""
        if not (np.isfinite(mass) and mass >= 0):
            raise HuboArmError(f"tool mass must be a finite value >= 0 kg, got {mass}")
        model = self.model.copy()
        frame = model.frames[self.tool_frame_id()]
        point = pin.Inertia(float(mass), frame.placement.translation.copy(), np.zeros((3, 3)))
        model.inertias[frame.parentJoint] = model.inertias[frame.parentJoint] + point
        return model


def example_robot_data_dir() -> Path:
    """The ``robots`` folder of the installed example-robot-data package."""
    try:
        import example_robot_data  # older releases ship a Python module

        return Path(example_robot_data.getModelPath("panda_description/urdf/panda.urdf")) / "robots"
    except (ImportError, AttributeError, OSError, ValueError):
        pass
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError as exc:
        raise HuboArmError("example-robot-data is not installed") from exc
    for entry in dist.files or []:
        text = str(entry).replace("\\", "/")
        marker = "share/example-robot-data/robots/"
        if marker in text:
            prefix = text[: text.index(marker) + len(marker)]
            return Path(dist.locate_file(prefix))
    raise HuboArmError("cannot find the robots folder of example-robot-data")


def _uses_xacro(root: etree._Element) -> bool:
    """True if the document has xacro elements (``<xacro:macro>``, ...) or ``${...}`` /
    ``$(...)`` substitutions left (a bare ``xmlns:xacro`` declaration, which expanded
    URDFs keep, does not count)."""
    for element in root.iter():
        if isinstance(element.tag, str) and element.tag.startswith("{") and \
                "xacro" in element.tag:
            return True
        if any("${" in value or "$(" in value for value in element.attrib.values()):
            return True
    return False


def _urdf_text(path: Path) -> str:
    """The URDF text, continuous joints made revolute (limits +-2 pi) so that nq == nv."""
    try:
        root = etree.parse(str(path)).getroot()
    except (etree.XMLSyntaxError, OSError) as exc:
        raise HuboArmError(f"{path}: malformed URDF: {exc}") from exc
    if root.tag != "robot":
        raise HuboArmError(f"{path}: not a URDF (root element is <{root.tag}>, not <robot>)")
    if _uses_xacro(root):
        raise HuboArmError(f"{path}: a xacro file, not a URDF: expand it first (ROS: "
                           f"'xacro {path.name} > {path.name.removesuffix('.xacro')}"
                           f"{'' if path.name.endswith('.urdf.xacro') else '.urdf'}')")
    rename_links_named_like_joints(root)
    return revolute_urdf_text(root)


def _resolve(name_or_path: str | Path) -> tuple[str, Path, str | None, list[str]]:
    """Robot name, URDF path, tool frame (or None) and package folders."""
    text = str(name_or_path)
    if text == "hubo_arm":
        if not HUBO_URDF.is_file():
            raise HuboArmError(f"{HUBO_URDF}: the bundled HUBO URDF is missing from the "
                               "installation (reinstall hubo-arm)")
        return "hubo_arm", HUBO_URDF, "Body_palm", [str(HUBO_URDF.parent)]
    if text in KNOWN_ROBOTS:
        robots = example_robot_data_dir()
        known = KNOWN_ROBOTS[text]
        return text, robots / known.urdf, known.tool_frame, [str(robots.parents[1])]
    path = Path(text)
    if path.suffix.lower() == ".urdf" or path.exists() or "/" in text:
        if not path.is_file():
            raise HuboArmError(f"{path}: URDF file not found")
        resolved = path.resolve()
        if resolved == HUBO_URDF.resolve():
            return "hubo_arm", HUBO_URDF, "Body_palm", [str(HUBO_URDF.parent)]
        # A user's file is named by its path: later stages reload it from there, and a file
        # that happens to be called panda.urdf is not mistaken for the bundled robot.
        return str(resolved), resolved, None, [str(resolved.parent)]
    known_names = ", ".join(["hubo_arm", *KNOWN_ROBOTS])
    raise HuboArmError(f"unknown robot '{text}' (known: {known_names}; or give a URDF path)")


_WARNED_MESHES: set[str] = set()


def ros_package_dirs(text: str, urdf_path: Path) -> list[str]:
    """Folders that hold the ROS packages the URDF's ``package://NAME/...`` names refer to,
    found the way a ROS description package is laid out: the URDF inside the package
    (``NAME/urdf/arm.urdf``: the folder above ``NAME``) or beside it (a folder above the
    URDF's that contains ``NAME``). Each is the folder *containing* ``NAME``, as Pinocchio's
    ``package_dirs`` expect; none for a package found nowhere above the URDF."""
    names = sorted(set(re.findall(r"package://([^/\"'\s]+)/", text)))
    found: list[str] = []
    for name in names:
        if name in (".", ".."):
            continue
        for folder in urdf_path.resolve().parents:
            if folder.name == name:
                found.append(str(folder.parent))
                break
            if (folder / name).is_dir():
                found.append(str(folder))
                break
    return list(dict.fromkeys(found))


def _mesh_file(filename: str, urdf_path: Path, package_dirs: list[str]) -> Path | None:
    """Where a URDF mesh reference points to, if that file exists."""
    if filename.startswith("package://"):
        rest = filename[len("package://"):]
        roots = [Path(d) for d in package_dirs]
        roots += [Path(d) for d in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if d]
        for root in roots:
            for candidate in (root / rest, root.parent / rest):
                if candidate.is_file():
                    return candidate
            package, _, inside = rest.partition("/")
            if (root / inside).is_file() and root.name == package:
                return root / inside
        return None
    path = Path(filename[len("file://"):] if filename.startswith("file://") else filename)
    if not path.is_absolute():
        path = urdf_path.parent / path
    return path if path.is_file() else None


MESH_SUFFIXES = (".stl", ".dae", ".obj", ".ply", ".3ds", ".fbx", ".glb", ".gltf", ".off")


def mesh_problem(path: Path) -> str | None:
    """Why ``path`` is not a mesh file Pinocchio (assimp) reads, or None: an unknown suffix,
    or content that does not look like its format (binary or text STL, COLLADA, OBJ, PLY)."""
    suffix = path.suffix.lower()
    if suffix not in MESH_SUFFIXES:
        return f"not a mesh file ('{path.suffix}': use {', '.join(MESH_SUFFIXES)})"
    try:
        size = path.stat().st_size
        with open(path, "rb") as handle:
            head = handle.read(1 << 16)
    except OSError as exc:
        return f"cannot be read ({exc.strerror or exc})"
    if size == 0:
        return "is empty"
    if suffix == ".stl":
        binary = size >= 84 and 84 + 50 * int.from_bytes(head[80:84], "little") == size
        text = head.lstrip()[:5].lower() == b"solid"
        return None if binary or text else "is not an STL mesh (neither binary nor text STL)"
    if suffix == ".dae" and b"collada" not in head[:4096].lower():
        return "is not a COLLADA mesh (no <COLLADA> element)"
    if suffix == ".ply" and not head.startswith(b"ply"):
        return "is not a PLY mesh (no 'ply' header)"
    if suffix == ".obj" and not any(line.strip().startswith((b"v ", b"f "))
                                    for line in head.splitlines()):
        return "is not an OBJ mesh (no vertex or face lines)"
    return None


@dataclass(frozen=True)
class MissingMeshes:
    """The mesh references of a URDF that cannot be used, per kind of geometry: the
    mesh names (with the problem for a file found that is not a mesh), how many references
    of that kind there are, and the links left without any collision geometry by them."""

    collision: list[str] = field(default_factory=list)
    visual: list[str] = field(default_factory=list)
    n_collision: int = 0
    n_visual: int = 0
    bare_links: list[str] = field(default_factory=list)


def without_missing_meshes(text: str, urdf_path: Path, package_dirs: list[str]
                           ) -> tuple[str, MissingMeshes]:
    """The URDF text without the ``<visual>``/``<collision>`` elements whose mesh file
    cannot be found or is not a mesh (``mesh_problem``), and what was left out
    (``MissingMeshes``). Identification needs no geometry: a URDF whose mesh package is
    not installed still loads."""
    try:
        root = etree.fromstring(text.encode("utf-8"))
    except etree.XMLSyntaxError:
        return text, MissingMeshes()
    missing: dict[str, list[str]] = {"collision": [], "visual": []}
    total = {"collision": 0, "visual": 0}
    had_collision = {link.get("name", "?") for link in root.findall("link")
                     if link.find("collision") is not None}
    for mesh in root.findall(".//mesh"):
        owner = mesh.getparent()
        while owner is not None and owner.tag not in ("visual", "collision"):
            owner = owner.getparent()
        if owner is None:
            continue
        total[owner.tag] += 1
        filename = mesh.get("filename", "")
        found = _mesh_file(filename, urdf_path, package_dirs)
        problem = None if found is None else mesh_problem(found)
        if found is None or problem is not None:
            missing[owner.tag].append(filename if problem is None else f"{filename} ({problem})")
            if owner.getparent() is not None:
                owner.getparent().remove(owner)
    if not (missing["collision"] or missing["visual"]):
        return text, MissingMeshes(n_collision=total["collision"], n_visual=total["visual"])
    bare = [link.get("name", "?") for link in root.findall("link")
            if link.get("name", "?") in had_collision and link.find("collision") is None]
    return etree.tostring(root, encoding="unicode"), MissingMeshes(
        missing["collision"], missing["visual"], total["collision"], total["visual"], bare)


def _say_missing_meshes(urdf_path: Path, found: MissingMeshes) -> None:
    """Once per file and process: a warning when collision meshes are missing (naming the
    links left without collision geometry: no clearance is checked for them), else a
    milder note for visual meshes only (the viewer draws nothing for them)."""
    if not (found.collision or found.visual) or str(urdf_path) in _WARNED_MESHES:
        return
    _WARNED_MESHES.add(str(urdf_path))
    visual = f"{len(found.visual)} of {found.n_visual} visual meshes" if found.visual else ""
    if found.collision:
        bare = found.bare_links
        said = (f"link{'s' if len(bare) > 1 else ''} {', '.join(bare)} "
                f"{'have' if len(bare) > 1 else 'has'} no collision geometry left: no "
                "clearance is checked for "
                f"{'them' if len(bare) > 1 else 'it'} in excite and point-to-point" if bare
                else "every link keeps other collision shapes, without these")
        print(f"hubo-arm: warning: {urdf_path}: {len(found.collision)} of {found.n_collision} "
              f"collision meshes not found or not meshes (first: {found.collision[0]}); "
              f"{said}" + (f"; also {visual} missing (the viewer draws nothing for them)" if visual
                           else "") + " (kinematics and dynamics are complete)",
              file=sys.stderr, flush=True)
        return
    print(f"hubo-arm: note: {urdf_path}: {visual} not found or not meshes (first: "
          f"{found.visual[0]}): the viewer "
          "draws nothing for them; the collision geometry, kinematics and dynamics are "
          "complete", file=sys.stderr, flush=True)


def _limits_or(values: np.ndarray, default: float) -> tuple[np.ndarray, np.ndarray]:
    """Missing (zero or non-finite) URDF limits replaced by ``default``, and which were."""
    values = np.array(values, dtype=float)
    missing = ~np.isfinite(values) | (values <= 0)
    values[missing] = default
    return values, missing


def load_robot(name_or_path: str | Path = "hubo_arm", joints: list[str] | None = None,
               lock_pose: dict[str, float] | None = None) -> Robot:
    """Load ``"hubo_arm"``, a URDF path, or an example-robot-data robot name.

    Joints not kept are locked at their neutral value (``pinocchio.buildReducedModel``),
    or at ``lock_pose[joint]`` (rad or m, e.g. where a log holds them) when given:
    by default the gripper, finger and hand joints and the ``<mimic>`` couplings at the
    end of the arm (``locked_by_default``); with ``joints=`` every joint not named.
    Gravity is -9.81 m/s^2 along the base z axis.
    """
    given = joints is not None
    name, urdf_path, tool_frame, package_dirs = _resolve(name_or_path)
    if joints is None and name in KNOWN_ROBOTS and KNOWN_ROBOTS[name].joints is not None:
        joints = list(KNOWN_ROBOTS[name].joints)  # the arm of a robot with more than one
    if joints is not None:
        twice = sorted({n for n in joints if list(joints).count(n) > 1})
        if twice:
            raise HuboArmError(f"{urdf_path}: joint '{twice[0]}' is given twice in the joints "
                               "to keep", joint=twice[0])
    text = _urdf_text(urdf_path)
    package_dirs = list(dict.fromkeys([*package_dirs, *ros_package_dirs(text, urdf_path)]))
    kinds = joint_kinds(text, str(urdf_path))
    coupled = end_couplings(text, str(urdf_path), frozenset(
        n for n in kinds if LOCKED_BY_DEFAULT.search(n)))
    report = _check_content(text, urdf_path, joints, kinds, coupled)
    model, visual, collision = _build_models(text, urdf_path, package_dirs)
    warnings = list(report.warnings)
    size = size_warning(model, str(urdf_path))  # a URDF in mm, said at load time
    if size is not None:
        warnings.append(size)
        if size not in _WARNED:
            _WARNED.add(size)
            print(f"hubo-arm: warning: {size}", file=sys.stderr, flush=True)
    unkept = ("not in the joints kept" if given else
              f"not part of the {name} arm")
    reasons = _locked_joints(model, urdf_path, joints, report.fixed_by_limits, coupled,
                             unkept)
    locked = list(reasons)
    urdf_joints = [model.names[j] for j in range(1, model.njoints)
                   if model.joints[j].nv == 1 and model.joints[j].nq == 1]
    unknown = sorted(set(lock_pose or {}) - set(locked))
    if unknown:
        raise HuboArmError(f"{urdf_path}: joint '{unknown[0]}' is given a lock pose but is not "
                           "locked", joint=unknown[0])
    model, visual, collision, locked_at = _serial_chain(model, visual, collision, urdf_path,
                                                        locked, lock_pose or {})
    _warn_about_locks(urdf_path, reasons, by_default=not given)
    model.gravity = pin.Motion(np.array([0, 0, -9.81, 0, 0, 0]))
    names = [model.names[j] for j in range(1, model.njoints)]
    model.armature = read_armature(text, names)  # <dynamics armature> of exported URDFs
    q_lower, q_upper, v_max, tau_max, defaulted = _limits_with_defaults(model, urdf_path)
    _warn_about_degrees(model, urdf_path, q_lower, q_upper)
    profile = profile_for(name)
    excitation = profile.excitation_limits(names)
    if excitation is not None:
        q_exc_lower, q_exc_upper = excitation
    else:
        q_exc_lower, q_exc_upper = q_lower.copy(), q_upper.copy()
    if tool_frame is None or not model.existFrame(tool_frame):
        tool_frame = _chain_end_frame(model, text)
    return Robot(
        name=name,
        urdf_path=urdf_path,
        model=model,
        visual_model=visual,
        collision_model=collision,
        q_lower=q_lower,
        q_upper=q_upper,
        v_max=v_max,
        tau_max=tau_max,
        q_exc_lower=q_exc_lower,
        q_exc_upper=q_exc_upper,
        tool_frame=tool_frame,
        package_dirs=package_dirs,
        joints=list(joints) if joints is not None else None,
        defaulted_limits=defaulted,
        fixed_by_limits={n: v for n, v in report.fixed_by_limits.items() if n in locked},
        urdf_joints=urdf_joints if given else None,
        locked_at=locked_at,
        profile=profile,
        urdf_warnings=warnings,
        locked_reasons=reasons,
    )


def _build_models(text: str, urdf_path: Path, package_dirs: list[str]
                  ) -> tuple[pin.Model, pin.GeometryModel, pin.GeometryModel]:
    """The kinematic and dynamic model and the visual and collision geometry of the URDF
    ``text`` (missing meshes warned about once and left out); HuboArmError with the
    parser's first complaint when Pinocchio cannot read it."""
    geometry_text, missing = without_missing_meshes(text, urdf_path, package_dirs)
    _say_missing_meshes(urdf_path, missing)
    stage = "model"
    try:
        with _native_stderr() as native:  # the URDF parser's own "Error: ..." lines
            model = pin.buildModelFromXML(text)
            stage = "geometry"
            visual = pin.buildGeomFromUrdfString(
                model, geometry_text, pin.GeometryType.VISUAL, package_dirs=package_dirs
            )
            collision = pin.buildGeomFromUrdfString(
                model, geometry_text, pin.GeometryType.COLLISION, package_dirs=package_dirs
            )
    except (RuntimeError, ValueError) as exc:
        said = [line.strip() for line in native if line.strip()
                and not line.strip().startswith(("From file", "at line", "in "))]
        lines = [line.strip() for line in str(exc).strip().splitlines()
                 if line.strip() and not line.strip().startswith(("From file", "at line"))]
        first = lines[0] if lines else type(exc).__name__
        if said:  # the parser's first complaint names the joint or link
            first = said[0].removeprefix("Error:").strip()
        if stage == "geometry":
            raise HuboArmError(f"{urdf_path}: a mesh or shape of its geometry cannot be read "
                               f"(Pinocchio: {first})") from exc
        raise HuboArmError(f"{urdf_path}: Pinocchio cannot load it: {first}") from exc
    return model, visual, collision


def locked_by_default(names: list[str], coupled: list[str]) -> list[str]:
    """The joints locked when no joints are given: gripper, finger and hand joints by
    name, and the ``coupled`` ones (``end_couplings``: a gripper's mechanism whatever its
    names, such as a drive joint and its knuckles)."""
    return [n for n in names if LOCKED_BY_DEFAULT.search(n) or n in coupled]


LOCK_BY_NAME = "gripper, finger or hand joint by name"
LOCK_COUPLED = "<mimic> coupling at the end of the arm"
LOCK_EQUAL_LIMITS = "equal position limits"


def _locked_joints(model: pin.Model, urdf_path: Path, joints: list[str] | None,
                   fixed_by_limits: dict[str, float], coupled: list[str],
                   unkept: str = "not in the joints kept") -> dict[str, str]:
    """The joints to lock and why (joint -> reason): those not in ``joints`` (``unkept``),
    or by default ``locked_by_default``'s and those whose limits are equal (warned about);
    HuboArmError for an unknown joint or a kept joint that cannot move."""
    all_names = [model.names[j] for j in range(1, model.njoints)]
    if joints is not None:
        unknown = [n for n in joints if n not in all_names]
        if unknown:
            raise HuboArmError(
                f"{urdf_path}: unknown joint '{unknown[0]}' (joints: {', '.join(all_names)})"
            )
        cannot = [n for n in joints if n in fixed_by_limits]
        if cannot:
            value = fixed_by_limits[cannot[0]]
            raise HuboArmError(
                f"{urdf_path}: joint '{cannot[0]}' cannot move: its lower and upper position "
                f"limits are both {value:.6g}; leave it out of the joints (it is then locked "
                "there) or give it a range", joint=cannot[0], value=value)
        return {n: unkept for n in all_names if n not in joints}
    locked = locked_by_default(all_names, coupled)
    fixed = [n for n in all_names if n in fixed_by_limits and n not in locked]
    _warn_once(urdf_path, "fixed", fixed, lambda names: (
        f"{urdf_path}: joint{'s' if len(names) > 1 else ''} {', '.join(names)} cannot move "
        "(lower and upper position limits equal): locked there as fixed joints"))
    reasons = {n: LOCK_BY_NAME if LOCKED_BY_DEFAULT.search(n) else LOCK_COUPLED
               for n in locked}
    return {**reasons, **{n: LOCK_EQUAL_LIMITS for n in fixed}}


def _warn_about_locks(urdf_path: Path, reasons: dict[str, str], by_default: bool = False
                      ) -> None:
    """One line naming every locked joint and why (those with equal limits are warned
    about on their own): a locked joint is held still and not identified. A warning when
    the joints were chosen (``--joints``); a note (``hubo_arm.notes``: silenced by ``--quiet``)
    for the documented default selection, a choice the user did not make to be told of,
    not warned about."""
    groups: dict[str, list[str]] = {}
    for name, why in reasons.items():
        if why != LOCK_EQUAL_LIMITS:
            groups.setdefault(why, []).append(name)
    names = [n for group in groups.values() for n in group]
    _warn_once(urdf_path, "locked", names, lambda _: (
        f"{urdf_path}: {len(names)} joint{'s' if len(names) > 1 else ''} locked"
        f"{' by default' if by_default else ''} (held still and not identified; the links "
        "they move are merged into the link they hang from): "
        + "; ".join(f"{', '.join(group)} ({why})" for why, group in groups.items())
        + ("; --joints keeps others" if by_default else "")),
        level="note" if by_default else "warning")


def _chain_end_frame(model: pin.Model, text: str) -> str:
    """The tool frame: from the last joint's child link, down the URDF's fixed joints
    while they do not branch (a tool0 or TCP link at the end of a chain; a gripper's
    base where its locked fingers hang from it). A locked moving joint is not followed;
    a locked side branch hanging from an earlier joint (a second finger) is not carried."""
    last = model.njoints - 1
    carried = [f.name for f in model.frames if f.parentJoint == last]
    if not carried:
        return model.frames[len(model.frames) - 1].name
    bodies = {f.name for f in model.frames
              if f.parentJoint == last and f.type == pin.FrameType.BODY}
    parents = link_parents(etree.fromstring(text.encode("utf-8")))
    link = next((c for c, (joint, _, _) in parents.items() if joint == model.names[last]), None)
    if link not in bodies:
        return carried[-1]
    while True:
        below = [c for c, (_, kind, parent) in parents.items()
                 if kind == "fixed" and parent == link and c in bodies]
        if len(below) != 1:
            return link
        link = below[0]


def _branch(model: pin.Model) -> str:
    """Where ``model`` (joints in depth-first order) stops being a chain, in words."""
    for j in range(2, model.njoints):
        if model.parents[j] != j - 1:
            parent = model.parents[j]
            others = [model.names[c] for c in range(1, j) if model.parents[c] == parent]
            where = f"joint '{model.names[parent]}'" if parent else "the base"
            return (f"joints '{others[0]}' and '{model.names[j]}' both hang from {where}"
                    if others else f"joint '{model.names[j]}' is not after the one before it")
    return "the first joint does not move the first coordinate"


def _serial_chain(model: pin.Model, visual: pin.GeometryModel, collision: pin.GeometryModel,
                  urdf_path: Path, locked: list[str], lock_pose: dict[str, float]
                  ) -> tuple[pin.Model, pin.GeometryModel, pin.GeometryModel, dict[str, float]]:
    """The models with the ``locked`` joints fixed at ``lock_pose`` or their neutral value
    (clipped to the limits), and where each 1-DOF locked joint is held; HuboArmError unless
    the rest is a serial chain of 1-DOF joints."""
    for jid in range(1, model.njoints):
        if model.joints[jid].nv != 1 or model.joints[jid].nq != 1:
            if model.names[jid] not in locked:
                raise HuboArmError(
                    f"{urdf_path}: joint '{model.names[jid]}' is not a 1-DOF revolute or "
                    "prismatic joint"
                )
    locked_at: dict[str, float] = {}
    if locked:
        ids = [model.getJointId(n) for n in locked]
        q_lock = np.clip(pin.neutral(model), model.lowerPositionLimit, model.upperPositionLimit)
        for name in locked:
            joint = model.joints[model.getJointId(name)]
            if joint.nq == 1:
                if name in lock_pose:
                    q_lock[joint.idx_q] = float(lock_pose[name])
                locked_at[name] = float(q_lock[joint.idx_q])
        model, (visual, collision) = pin.buildReducedModel(model, [visual, collision], ids, q_lock)
    if model.nv == 0:
        raise HuboArmError(f"{urdf_path}: no movable joint left")
    if model.joints[1].idx_q != 0 or any(
        model.parents[j] != j - 1 for j in range(1, model.njoints)
    ):
        raise HuboArmError(f"{urdf_path}: the kept joints do not form a serial chain "
                           f"({_branch(model)}): choose one chain with --joints (the others "
                           "are locked)")
    return model, visual, collision, locked_at


# A revolute range beyond this many turns each way reads as degrees (URDF limits are rad);
# ranges of 1e3 rad and more are a URDF's way of saying "unbounded", not degrees.
DEGREES_TURNS = 2.0
UNBOUNDED_RAD = 1e3


def _warn_about_degrees(model: pin.Model, urdf_path: Path, q_lower: np.ndarray,
                        q_upper: np.ndarray) -> None:
    """One warning naming the revolute joints whose position limits look like degrees."""
    limit = DEGREES_TURNS * 2.0 * math.pi
    joints = [(model.names[j], q_lower[j - 1], q_upper[j - 1]) for j in range(1, model.njoints)
              if not model.joints[j].shortname().startswith("JointModelP")]
    odd = [f"{name} {lo:g} .. {hi:g}" for name, lo, hi in joints
           if limit < max(abs(lo), abs(hi)) < UNBOUNDED_RAD]
    _warn_once(urdf_path, "degrees", odd, lambda items: (
        f"{urdf_path}: position limits beyond {DEGREES_TURNS:g} turns each way for "
        f"{', '.join(items)} rad: URDF limits are radians; are these degrees? (times "
        "0.017453292519943295)"))


def _limits_with_defaults(model: pin.Model, urdf_path: Path) -> tuple[
        np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, list[str]]]:
    """Position (rad or m), velocity and effort limits with the defaults where the URDF
    gives none (each warned about once), and the joints defaulted per kind."""
    q_lower = np.array(model.lowerPositionLimit, dtype=float)
    q_upper = np.array(model.upperPositionLimit, dtype=float)
    # Missing position limits (neither lower nor upper in the URDF; Pinocchio reads 0, 0):
    # +-pi. Equal limits are locked above and lower > upper refused by check_urdf, so a
    # bound is never dropped silently: each default is warned about and listed by info.
    bad = ~(np.isfinite(q_lower) & np.isfinite(q_upper)) | (q_lower >= q_upper)
    q_lower[bad], q_upper[bad] = -math.pi, math.pi
    v_max, v_missing = _limits_or(model.velocityLimit, DEFAULT_VELOCITY_LIMIT)
    tau_max, tau_missing = _limits_or(model.effortLimit, DEFAULT_EFFORT_LIMIT)
    names = [model.names[j] for j in range(1, model.njoints)]
    defaulted = {
        "position": [n for n, b in zip(names, bad, strict=True) if b],
        "velocity": [n for n, b in zip(names, v_missing, strict=True) if b],
        "effort": [n for n, b in zip(names, tau_missing, strict=True) if b],
    }
    defaults = {"position": "+-pi (rad, or m for a prismatic joint)",
                "velocity": f"{DEFAULT_VELOCITY_LIMIT:g} rad/s", "effort":
                f"{DEFAULT_EFFORT_LIMIT:g} N m"}
    try:
        zeros = zero_limits(urdf_path.read_bytes(), str(urdf_path))
    except (OSError, ValueError):
        zeros = {}
    for kind, joints_missing in defaulted.items():
        written = [n for n in joints_missing if kind in zeros.get(n, [])]
        _warn_once(urdf_path, kind, [n for n in joints_missing if n not in written],
                   lambda names, k=kind: (
                       f"{urdf_path}: the URDF gives no {k} limit for joint"
                       f"{'s' if len(names) > 1 else ''} {', '.join(names)}: {defaults[k]} "
                       "used"))
        _warn_once(urdf_path, f"{kind}=0", written, lambda names, k=kind: _zero_limit_message(
            model, urdf_path, k, names, v_max if k == "velocity" else tau_max, defaulted[k]))
    return q_lower, q_upper, v_max, tau_max, {k: n for k, n in defaulted.items() if n}


def _zero_limit_message(model: pin.Model, urdf_path: Path, kind: str, names: list[str],
                        values: np.ndarray, defaulted: list[str]) -> str:
    """What is done with a velocity or effort limit written as 0: read as not given (the
    placeholder of URDF exporters; taken literally the joint could not move, and a file
    that cannot be planned for helps no one), the default used, and whether the default is
    above every limit the URDF gives the other joints of the same kind (then the robot's
    own limit is surely lower)."""
    joints = [model.names[j] for j in range(1, model.njoints)]
    prismatic = {model.names[j] for j in range(1, model.njoints)
                 if model.joints[j].shortname().startswith("JointModelP")}
    unit = {"velocity": ("rad/s", "m/s"), "effort": ("N m", "N")}[kind]
    default = DEFAULT_VELOCITY_LIMIT if kind == "velocity" else DEFAULT_EFFORT_LIMIT
    parts = []
    for slider in (False, True):
        group = [n for n in names if (n in prismatic) == slider]
        if not group:
            continue
        given = [float(values[k]) for k, n in enumerate(joints)
                 if (n in prismatic) == slider and n not in defaulted]
        above = (f", above every {kind} limit the URDF gives its other joints (largest "
                 f"{max(given):g} {unit[slider]}): write the joint's own limit"
                 if given and max(given) < default else "")
        beside = [f"{joints[k]} {float(values[k]):g} {unit[slider]}" for n in group
                  for k in (joints.index(n) - 1, joints.index(n) + 1)
                  if 0 <= k < len(joints) and joints[k] not in defaulted
                  and (joints[k] in prismatic) == slider]
        parts.append(f"{', '.join(group)}: {default:g} {unit[slider]} used{above}"
                     + (f" (beside it: {', '.join(dict.fromkeys(beside))})" if beside else ""))
    return (f"{urdf_path}: {kind}=\"0\" in the URDF for joint{'s' if len(names) > 1 else ''} "
            f"{'; '.join(parts)} (0 is read as not given, the placeholder URDF exporters "
            "write: taken literally the joint could not move)")


_WARNED: set[str] = set()


@contextlib.contextmanager
def _native_stderr() -> Iterator[list[str]]:
    """Collect what C++ code writes to file descriptor 2 inside the block (lines, after it).

    On success the text is passed on to stderr unchanged; on failure the caller puts its
    first line into the one-line error instead of a dump above it.
    """
    lines: list[str] = []
    try:
        saved = os.dup(2)
    except OSError:  # no stderr at all: nothing to collect
        yield lines
        return
    with tempfile.TemporaryFile() as capture:
        sys.stderr.flush()
        os.dup2(capture.fileno(), 2)
        failed = False
        try:
            yield lines
        except BaseException:
            failed = True
            raise
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            capture.seek(0)
            text = capture.read().decode("utf-8", "replace")
            lines.extend(text.splitlines())
            if text and not failed:
                sys.stderr.write(text)


def _warn_once(urdf_path: Path, kind: str, names: list[str], message,
               level: str = "warning") -> None:
    """``message(names)`` as a warning (or a ``note``, unless ``hubo_arm.notes`` silences
    them) once per URDF, kind and joints in this process: the first load decides, so a
    stage re-loading the robot with the same joints named (a pipeline's) says nothing more."""
    key = f"{urdf_path}|{kind}|{','.join(names)}"
    if names and key not in _WARNED:
        _WARNED.add(key)
        if level == "warning" or notes_enabled():
            print(f"hubo-arm: {level}: {message(names)}", file=sys.stderr, flush=True)


def _check_content(text: str, urdf_path: Path, joints: list[str] | None,
                   kinds: dict[str, str], coupled: list[str]) -> UrdfReport:
    """``check_urdf`` on the joints that stay free: refuses mimic joints, non-finite
    inertials and limits that would drop a bound (HuboArmError naming the joint or link);
    warns once per process about physically inconsistent nominal inertials; returns the
    report (warnings, missing limits, joints fixed by equal limits). ``kinds``: the text's
    ``joint_kinds``; ``coupled``: its ``end_couplings``."""
    movable = [n for n, kind in kinds.items() if kind != "fixed"]
    locked = locked_by_default(movable, coupled)
    moving = list(joints) if joints is not None else [n for n in movable if n not in locked]
    report = check_urdf(text, str(urdf_path), moving_joints=moving)
    for warning in report.warnings:
        if warning not in _WARNED:
            _WARNED.add(warning)
            print(f"hubo-arm: warning: {warning}", file=sys.stderr, flush=True)
    return report


def resolve_robot(robot: Robot | str | Path, joints: list[str] | None = None) -> Robot:
    """A ``Robot`` as given, or loaded by name or URDF path (``load_robot``)."""
    return robot if isinstance(robot, Robot) else load_robot(robot, joints=joints)


def continuous_joints(robot: Robot) -> np.ndarray:
    """For every joint, whether its URDF type is ``continuous`` (loaded as revolute within
    +-2 pi: angles a turn apart are one pose)."""
    kinds = joint_kinds(_urdf_text(robot.urdf_path), str(robot.urdf_path))
    return np.array([kinds.get(name) == "continuous" for name in robot.joint_names], bool)
