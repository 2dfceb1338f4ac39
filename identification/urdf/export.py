"""Write a robot's URDF with identified inertial parameters, friction and rotor inertia.

Robot-agnostic. For every moving joint j of the identified model:

- the child link of joint j gets ``<inertial>`` = the identified link j: mass (kg),
  CoM (m, link frame = joint frame in URDF) and inertia about the CoM in URDF order
  ``ixx ixy ixz iyy iyz izz`` (kg m^2), ``rpy="0 0 0"``;
- every other link that Pinocchio merges into joint j (children through fixed joints,
  e.g. HUBO's palm, and the subtrees of locked joints such as the Panda's fingers)
  loses its ``<inertial>``: the identified parameters are the merged body, so reloading
  gives exactly the identified values instead of counting those links twice;
- ``<dynamics damping="fv_j" friction="fc_j" armature="Ia_j"/>``. ``damping`` and
  ``friction`` are standard URDF (Pinocchio reads them into ``model.damping`` and
  ``model.friction``); URDF has no rotor-inertia tag, so ``armature`` (kg m^2) is an
  extra attribute that URDF parsers ignore and ``load_identified_model`` applies to
  ``model.armature``. Joints without identified friction get 0.

Relative and ``package://`` mesh file names are made absolute (when the file is
found), so the written URDF loads from any folder. The export refuses a physically
inconsistent estimate or negative friction, naming the link or joint, and reloads
its own output to check it before writing (atomically).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
from lxml import etree

from identification.io.atomic import atomic_write_text
from identification.physical.log_cholesky import N_LINK, inconsistent_links, inertia_about_com
from identification.regressor.parameters import standard_parameter_names, standard_parameters
from identification.urdf.reader import armature_of, parse_urdf, revolute_urdf_text

PARITY_TOLERANCE = 1e-10  # relative, on the reloaded parameters


@dataclass(frozen=True)
class IdentifiedParameters:
    """Standard parameters (10 n, joint frames) and per-joint friction and rotor inertia."""

    standard: np.ndarray
    viscous: np.ndarray  # N m s/rad
    coulomb: np.ndarray  # N m
    armature: np.ndarray  # kg m^2

    @property
    def n_joints(self) -> int:
        """Number of joints."""
        return self.viscous.shape[0]


def split_parameters(
    theta: np.ndarray, column_names: list[str], n_joints: int
) -> IdentifiedParameters:
    """A full vector over ``column_names`` (``m_1..Izz_n`` then ``fv_*``, ``fc_*``, ``Ia_*``)
    as standard parameters plus friction and armature (0 where a column is absent)."""
    theta = np.asarray(theta, dtype=float).reshape(-1)
    if theta.shape[0] != len(column_names):
        raise ValueError(f"{theta.shape[0]} parameter values for {len(column_names)} columns")
    expected = standard_parameter_names(n_joints)
    if list(column_names[: N_LINK * n_joints]) != expected:
        raise ValueError(f"the first {N_LINK * n_joints} columns must be m_1 ... Izz_{n_joints}")
    extras = {"fv": np.zeros(n_joints), "fc": np.zeros(n_joints), "Ia": np.zeros(n_joints),
              "f0": np.zeros(n_joints)}  # f0 (friction offset): URDF has no tag for it
    for name, value in zip(column_names[N_LINK * n_joints :], theta[N_LINK * n_joints :],
                           strict=True):
        prefix, _, index = name.partition("_")
        if prefix not in extras or not index.isdigit() or not 1 <= int(index) <= n_joints:
            raise ValueError(f"unknown column '{name}' (expected fv_j, fc_j, f0_j or Ia_j)")
        extras[prefix][int(index) - 1] = value
    if not np.all(np.isfinite(theta)):
        bad = column_names[int(np.flatnonzero(~np.isfinite(theta))[0])]
        raise ValueError(f"parameter {bad} is not finite")
    return IdentifiedParameters(theta[: N_LINK * n_joints].copy(), extras["fv"], extras["fc"],
                                extras["Ia"])


def check_exportable(parameters: IdentifiedParameters, joint_names: list[str],
                     link_names: list[str] | None = None) -> None:
    """Raise ``ValueError`` naming the first inconsistent link or negative friction value."""
    for link, reason in inconsistent_links(parameters.standard, parameters.n_joints):
        label = f"link {link}" + (f" ({link_names[link - 1]})" if link_names else "")
        raise ValueError(
            f"{label}: {reason}; a physically inconsistent estimate cannot be exported "
            "(identify with --method physical)"
        )
    for label, unit, values in (("viscous friction fv", "N m s/rad", parameters.viscous),
                                ("Coulomb friction fc", "N m", parameters.coulomb),
                                ("rotor inertia Ia", "kg m^2", parameters.armature)):
        for j, value in enumerate(values):
            if value < 0:
                raise ValueError(
                    f"joint {joint_names[j]}: negative {label}_{j + 1} = {value:.6g} {unit}"
                )


def _float(value: float) -> str:
    """Shortest text that reads back as the same double."""
    return repr(float(value))


class _Tree:
    """The kinematic tree of a URDF: parent joint of each link, child link of each joint."""

    def __init__(self, root: etree._Element, where: str):
        self.links = {link.get("name"): link for link in root.findall("link")}
        self.joints = {joint.get("name"): joint for joint in root.findall("joint")}
        self.parent_joint: dict[str, etree._Element] = {}
        for joint in self.joints.values():
            child = joint.find("child")
            if child is None or child.get("link") not in self.links:
                raise ValueError(f"{where}: joint '{joint.get('name')}' has no valid child link")
            self.parent_joint[child.get("link")] = joint

    def child_link(self, joint_name: str) -> str:
        return self.joints[joint_name].find("child").get("link")

    def owner(self, link: str, moving: set[str]) -> str | None:
        """The nearest moving joint above ``link`` (None: attached to the base)."""
        seen = set()
        while link in self.parent_joint and link not in seen:
            seen.add(link)
            joint = self.parent_joint[link]
            if joint.get("name") in moving:
                return joint.get("name")
            link = joint.find("parent").get("link")
        return None


def _resolve_mesh(filename: str, urdf_dir: Path, package_dirs: list[str]) -> str:
    if filename.startswith("package://"):
        rest = filename[len("package://") :]
        for folder in package_dirs:
            candidate = Path(folder) / rest
            if candidate.is_file():
                return str(candidate.resolve())
        return filename
    if "://" in filename or os.path.isabs(filename):
        return filename
    candidate = urdf_dir / filename
    return str(candidate.resolve()) if candidate.is_file() else filename


def _set_inertial(link: etree._Element, block: np.ndarray) -> None:
    mass, com, inertia_c = inertia_about_com(block)
    for old in link.findall("inertial"):
        link.remove(old)
    inertial = etree.Element("inertial")
    etree.SubElement(inertial, "origin", xyz=" ".join(_float(v) for v in com), rpy="0 0 0")
    etree.SubElement(inertial, "mass", value=_float(mass))
    etree.SubElement(
        inertial,
        "inertia",
        ixx=_float(inertia_c[0, 0]), ixy=_float(inertia_c[0, 1]), ixz=_float(inertia_c[0, 2]),
        iyy=_float(inertia_c[1, 1]), iyz=_float(inertia_c[1, 2]), izz=_float(inertia_c[2, 2]),
    )
    link.insert(0, inertial)


def _set_dynamics(joint: etree._Element, viscous: float, coulomb: float, armature: float) -> None:
    for old in joint.findall("dynamics"):
        joint.remove(old)
    etree.SubElement(joint, "dynamics", damping=_float(viscous), friction=_float(coulomb),
                     armature=_float(armature))


def identified_urdf_text(
    urdf_path: str | os.PathLike,
    joint_names: list[str],
    parameters: IdentifiedParameters,
    package_dirs: list[str] | None = None,
    comment: str | None = None,
) -> str:
    """The URDF of ``urdf_path`` with ``parameters`` on the moving joints ``joint_names``."""
    where = str(urdf_path)
    if len(joint_names) != parameters.n_joints:
        raise ValueError(f"{len(joint_names)} joint names for {parameters.n_joints} joints")
    try:
        tree = etree.parse(str(urdf_path), etree.XMLParser(remove_blank_text=True))
    except (OSError, etree.XMLSyntaxError) as exc:
        raise ValueError(f"{where}: cannot read the URDF: {exc}") from exc
    root = tree.getroot()
    if root.tag != "robot":
        raise ValueError(f"{where}: not a URDF (root element is <{root.tag}>)")
    urdf_tree = _Tree(root, where)
    for name in joint_names:
        if name not in urdf_tree.joints:
            raise ValueError(f"{where}: no joint '{name}' in the URDF")
        if urdf_tree.joints[name].get("type") not in ("revolute", "continuous", "prismatic"):
            raise ValueError(f"{where}: joint '{name}' is not revolute, continuous or prismatic")
    link_names = [urdf_tree.child_link(name) for name in joint_names]
    check_exportable(parameters, joint_names, link_names)

    moving = set(joint_names)
    for link_name, link in urdf_tree.links.items():
        owner = urdf_tree.owner(link_name, moving)
        if owner is not None and link_name not in link_names:
            for old in link.findall("inertial"):
                link.remove(old)
    for j, name in enumerate(joint_names):
        block = parameters.standard[N_LINK * j : N_LINK * (j + 1)]
        _set_inertial(urdf_tree.links[link_names[j]], block)
        _set_dynamics(urdf_tree.joints[name], parameters.viscous[j], parameters.coulomb[j],
                      parameters.armature[j])
    urdf_dir = Path(urdf_path).resolve().parent
    dirs = list(package_dirs or [])
    for mesh in root.iter("mesh"):
        if mesh.get("filename"):
            mesh.set("filename", _resolve_mesh(mesh.get("filename"), urdf_dir, dirs))
    note = comment or f"identified inertial parameters, exported from {Path(urdf_path).name}"
    note = note.replace("--", "- -")
    root.insert(0, etree.Comment(
        f" {note}. Inertials of the moving joints' child links are the identified (merged) "
        "bodies; <dynamics armature> is the rotor inertia (kg m^2), not standard URDF: "
        "identification.urdf.export.load_identified_model applies it. "
    ))
    return etree.tostring(root, pretty_print=True, xml_declaration=True,
                          encoding="utf-8").decode("utf-8")


def load_identified_model(urdf: str | os.PathLike, joint_names: list[str]) -> pin.Model:
    """The Pinocchio model of an exported URDF (path or text) with only ``joint_names`` moving.

    Other joints are locked at their neutral position (clipped to the limits), as the
    robot loader does; ``model.armature`` is set from ``<dynamics armature>``.
    Gravity is -9.81 m/s^2 along z.
    """
    root, where = parse_urdf(urdf)
    try:
        model = pin.buildModelFromXML(revolute_urdf_text(root))
    except (RuntimeError, ValueError) as exc:
        raise ValueError(f"{where}: Pinocchio cannot load it: {exc}") from exc
    names = [model.names[j] for j in range(1, model.njoints)]
    missing = [n for n in joint_names if n not in names]
    if missing:
        raise ValueError(f"{where}: no moving joint '{missing[0]}'")
    locked = [model.getJointId(n) for n in names if n not in joint_names]
    if locked:
        q_lock = np.clip(pin.neutral(model), model.lowerPositionLimit, model.upperPositionLimit)
        model = pin.buildReducedModel(model, locked, q_lock)
    model.gravity = pin.Motion(np.array([0.0, 0.0, -9.81, 0.0, 0.0, 0.0]))
    kept = [model.names[j] for j in range(1, model.njoints)]
    if kept != list(joint_names):
        raise ValueError(f"{where}: joint order {kept} differs from {list(joint_names)}")
    model.armature = armature_of(root, joint_names)
    return model


def model_torques(
    model: pin.Model, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray
) -> np.ndarray:
    """Joint torques (n_samples, nv), N m: rnea (which includes ``model.armature * ddq``)
    plus ``model.damping * dq + model.friction * sign(dq)``."""
    q, dq, ddq = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (q, dq, ddq))
    data = model.createData()
    tau = np.empty_like(dq)
    for k in range(q.shape[0]):
        tau[k] = pin.rnea(model, data, q[k], dq[k], ddq[k])
    return tau + np.asarray(model.damping) * dq + np.asarray(model.friction) * np.sign(dq)


def reloaded_parameters(model: pin.Model) -> IdentifiedParameters:
    """The standard parameters, friction and armature a loaded model carries."""
    return IdentifiedParameters(standard_parameters(model), np.array(model.damping, dtype=float),
                                np.array(model.friction, dtype=float),
                                np.array(model.armature, dtype=float))


def export_identified_urdf(
    urdf_path: str | os.PathLike,
    out_path: str | os.PathLike,
    joint_names: list[str],
    theta: np.ndarray,
    column_names: list[str],
    package_dirs: list[str] | None = None,
    comment: str | None = None,
) -> dict:
    """Write ``out_path``: the URDF of ``urdf_path`` with the identified full vector ``theta``
    (over ``column_names``). Checks that reloading reproduces the parameters (relative
    ``PARITY_TOLERANCE`` per link) before writing atomically; returns a summary dict.
    """
    parameters = split_parameters(theta, column_names, len(joint_names))
    text = identified_urdf_text(urdf_path, joint_names, parameters, package_dirs, comment)
    reloaded = reloaded_parameters(load_identified_model(text, joint_names))
    worst = 0.0
    for j in range(len(joint_names)):
        sl = slice(N_LINK * j, N_LINK * (j + 1))
        scale = np.max(np.abs(parameters.standard[sl]))
        worst = max(worst, float(np.max(np.abs(reloaded.standard[sl] - parameters.standard[sl]))
                                 / scale))
    for got, want in ((reloaded.viscous, parameters.viscous),
                      (reloaded.coulomb, parameters.coulomb),
                      (reloaded.armature, parameters.armature)):
        scale = max(float(np.max(np.abs(want))), 1e-300)
        worst = max(worst, float(np.max(np.abs(got - want))) / scale if np.any(want) else
                    float(np.max(np.abs(got))))
    if worst > PARITY_TOLERANCE:
        raise ValueError(
            f"{urdf_path}: the exported URDF does not reload to the identified parameters "
            f"(relative difference {worst:.3g}); its structure is not a serial chain of "
            f"{', '.join(joint_names)}"
        )
    atomic_write_text(out_path, text)
    masses = parameters.standard[0::N_LINK]
    return {
        "urdf": str(out_path),
        "source_urdf": str(urdf_path),
        "joint_names": list(joint_names),
        "masses": [float(m) for m in masses],
        "viscous": parameters.viscous.tolist(),
        "coulomb": parameters.coulomb.tolist(),
        "armature": parameters.armature.tolist(),
        "reload_relative_difference": worst,
    }
