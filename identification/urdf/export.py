"""Write a robot's URDF with identified inertial parameters, friction and rotor inertia,
and the sidecar JSON with what a URDF cannot hold; reload both.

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
- the sidecar ``<out>.dynamics.json`` (``sidecar``) holds the friction offsets ``f0``,
  the Coulomb smoothing speed (the URDF's ``friction`` is a Coulomb coefficient; which
  sign function goes with it is not URDF) and the rotor inertia again as the portable
  record. ``load_identified_dynamics`` reads the pair and ``IdentifiedDynamics.torques``
  gives the estimate's torques; the export checks that to ``TORQUE_TOLERANCE`` on random
  states before writing.

Relative and ``package://`` mesh file names are made absolute (when the file is
found), so the written URDF loads from any folder. The export refuses a physically
inconsistent estimate or negative friction, naming the link or joint, and reloads
its own output to check it before writing both files (atomically, both or neither).
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from lxml import etree

from identification.errors import InputError
from identification.io.atomic import OutputSet
from identification.io.json_file import dumps
from identification.physical.log_cholesky import N_LINK, inconsistent_links, inertia_about_com
from identification.regressor.friction import smooth_sign
from identification.regressor.observation import ColumnSet, observation_matrix
from identification.regressor.parameters import standard_parameter_names, standard_parameters
from identification.urdf.reader import (
    armature_of,
    parse_urdf,
    rename_links_named_like_joints,
    revolute_urdf_text,
)
from identification.urdf.sidecar import (
    IN_SIDECAR,
    IN_URDF,
    read_exported_sidecar,
    sidecar_content,
    sidecar_path,
)

PARITY_TOLERANCE = 1e-10  # relative, on the reloaded parameters
TORQUE_TOLERANCE = 1e-12  # relative to the largest torque: URDF + sidecar against W theta
TORQUE_CHECK_STATES = 50  # random states of the torque check (seeded)


@dataclass(frozen=True)
class IdentifiedParameters:
    """Standard parameters (10 n, joint frames) and per-joint friction and rotor inertia."""

    standard: np.ndarray
    viscous: np.ndarray  # N m s/rad
    coulomb: np.ndarray  # N m
    armature: np.ndarray  # kg m^2
    offset: np.ndarray | None = None  # f0, N m (None: 0)

    @property
    def offsets(self) -> np.ndarray:
        """The friction offsets f0 (N m), zeros when none were identified."""
        return np.zeros(self.n_joints) if self.offset is None else self.offset

    @property
    def n_joints(self) -> int:
        """Number of joints."""
        return self.viscous.shape[0]


def split_parameters(
    theta: np.ndarray, column_names: list[str], n_joints: int
) -> IdentifiedParameters:
    """A full vector over ``column_names`` (``m_1..Izz_n`` then ``fv_*``, ``fc_*``, ``f0_*``,
    ``Ia_*``) as standard parameters plus friction, offsets and armature (0 where a column
    is absent)."""
    theta = np.asarray(theta, dtype=float).reshape(-1)
    if theta.shape[0] != len(column_names):
        raise ValueError(f"{theta.shape[0]} parameter values for {len(column_names)} columns")
    expected = standard_parameter_names(n_joints)
    if list(column_names[: N_LINK * n_joints]) != expected:
        raise ValueError(f"the first {N_LINK * n_joints} columns must be m_1 ... Izz_{n_joints}")
    extras = {"fv": np.zeros(n_joints), "fc": np.zeros(n_joints), "Ia": np.zeros(n_joints),
              "f0": np.zeros(n_joints)}  # f0 (friction offset): the sidecar holds it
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
                                extras["Ia"], extras["f0"])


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
    sidecar_name: str | None = None,
) -> str:
    """The URDF of ``urdf_path`` with ``parameters`` on the moving joints ``joint_names``
    (``sidecar_name``: the sidecar file the header comment points to)."""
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
        "identification.urdf.export.load_identified_model applies it."
        + ("" if sidecar_name is None else
           f" The friction offsets, the Coulomb smoothing speed and the rotor inertia are in "
           f"the sidecar {sidecar_name} beside this file "
           "(identification.urdf.export.load_identified_dynamics reads both).") + " "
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
    rename_links_named_like_joints(root)  # Pinocchio cannot lock a joint named like a link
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


@dataclass
class IdentifiedDynamics:
    """An exported model reloaded: the Pinocchio model (inertials, ``armature``,
    ``damping`` = fv, ``friction`` = fc) plus the sidecar's offsets and Coulomb speed."""

    model: pin.Model
    joint_names: list[str]
    coulomb_speed: float  # rad/s; 0: hard sign
    offset: np.ndarray  # f0, N m
    sidecar: str | None  # the sidecar read (None: the URDF alone)

    def torques(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> np.ndarray:
        """Joint torques (n_samples, nv), N m: ``rnea`` (with ``armature * ddq``) +
        ``damping * dq + friction * s(dq) + offset`` (``sidecar`` module docstring)."""
        q, dq, ddq = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (q, dq, ddq))
        data = self.model.createData()
        tau = np.empty_like(dq)
        for k in range(q.shape[0]):
            tau[k] = pin.rnea(self.model, data, q[k], dq[k], ddq[k])
        return (tau + np.asarray(self.model.damping) * dq
                + np.asarray(self.model.friction) * smooth_sign(dq, self.coulomb_speed)
                + self.offset)


def load_identified_dynamics(urdf: str | os.PathLike, sidecar: str | os.PathLike | None = None,
                             joint_names: list[str] | None = None,
                             require_sidecar: bool = True) -> IdentifiedDynamics:
    """An exported URDF and its sidecar (default ``sidecar.sidecar_path(urdf)``) as one
    model whose ``torques`` are the identified ones. The sidecar must belong to this URDF
    (SHA-256) and name its joints; ``joint_names`` (default the sidecar's) must agree.
    Without a sidecar (``require_sidecar=False`` and none found): the URDF alone, offsets
    0 and the hard sign. The rotor inertia is the sidecar's; if the URDF's
    ``<dynamics armature>`` differs, DataError names the joint
    (``sidecar.read_exported_sidecar``)."""
    urdf = Path(urdf)
    path = Path(sidecar) if sidecar is not None else sidecar_path(urdf)
    if not path.is_file():
        if sidecar is not None or require_sidecar:
            raise InputError(f"{path}: no sidecar beside {urdf.name} (export writes one; "
                             "it holds the friction offsets and the Coulomb speed)",
                             file=str(path))
        names = list(joint_names or [])
        model = load_identified_model(urdf, names)
        return IdentifiedDynamics(model, names, 0.0, np.zeros(model.nv), None)
    content = read_exported_sidecar(urdf, path, joint_names)
    names = content["joint_names"]
    model = load_identified_model(urdf, names)
    model.armature = content["armature"].copy()
    return IdentifiedDynamics(model, names, content["coulomb_speed"], content["offset"],
                              str(path))


def estimate_torques(model: pin.Model, parameters: IdentifiedParameters, coulomb_speed: float,
                     q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> np.ndarray:
    """The estimate's own torques (n_samples, nv), N m: the standard regressor times the
    identified links plus ``fv dq + fc s(dq) + f0 + Ia ddq`` (no rnea: the oracle of the
    export's torque check)."""
    w = observation_matrix(model, model.createData(), q, dq, ddq, ColumnSet())
    rigid = (w @ parameters.standard).reshape(q.shape[0], -1)
    return (rigid + parameters.viscous * dq + parameters.coulomb * smooth_sign(dq, coulomb_speed)
            + parameters.offsets + parameters.armature * ddq)


def _check_states(model: pin.Model, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Seeded states of the torque check: positions within the limits (or +-pi)."""
    rng = np.random.default_rng(0)
    lower = np.where(np.isfinite(model.lowerPositionLimit), model.lowerPositionLimit, -np.pi)
    upper = np.where(np.isfinite(model.upperPositionLimit), model.upperPositionLimit, np.pi)
    q = rng.uniform(lower, upper, (n, model.nq))
    return q, rng.normal(0.0, 1.0, (n, model.nv)), rng.normal(0.0, 3.0, (n, model.nv))


def export_identified_urdf(
    urdf_path: str | os.PathLike,
    out_path: str | os.PathLike,
    joint_names: list[str],
    theta: np.ndarray,
    column_names: list[str],
    package_dirs: list[str] | None = None,
    comment: str | None = None,
    *,
    coulomb_speed: float = 0.0,
    sidecar: str | os.PathLike | None = None,
    source: dict[str, Any] | None = None,
) -> dict:
    """Write ``out_path``, the URDF of ``urdf_path`` with the identified full vector
    ``theta`` (over ``column_names``), and its sidecar (default
    ``sidecar.sidecar_path(out_path)``) with the offsets, ``coulomb_speed`` (rad/s, the
    estimate's smooth sign; 0 the hard sign) and the rotor inertia; ``source``: provenance
    recorded in the sidecar. Before writing (both files atomically, or neither), checks
    that reloading reproduces the parameters (relative ``PARITY_TOLERANCE`` per link) and
    the estimate's torques (relative ``TORQUE_TOLERANCE`` on seeded random states).
    Returns a summary: what went where (``in_urdf``, ``in_sidecar``), the masses,
    friction, offsets, rotor inertia and both check results.
    """
    parameters = split_parameters(theta, column_names, len(joint_names))
    side = Path(sidecar) if sidecar is not None else sidecar_path(out_path)
    if side.resolve() == Path(out_path).resolve():
        raise InputError(f"{side}: the sidecar cannot be the URDF itself", file=str(side))
    text = identified_urdf_text(urdf_path, joint_names, parameters, package_dirs, comment,
                                sidecar_name=side.name)
    model = load_identified_model(text, joint_names)
    reloaded = reloaded_parameters(model)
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
        raise InputError(
            f"{urdf_path}: the exported URDF does not reload to the identified parameters "
            f"(relative difference {worst:.3g}); its structure is not a serial chain of "
            f"{', '.join(joint_names)}", file=str(urdf_path), value=worst,
            limit=PARITY_TOLERANCE)
    encoded = text.encode("utf-8")
    content = sidecar_content(joint_names, parameters.offsets, parameters.armature,
                              float(coulomb_speed), Path(out_path).name,
                              hashlib.sha256(encoded).hexdigest(), source)
    dynamics = IdentifiedDynamics(model, list(joint_names), float(coulomb_speed),
                                  parameters.offsets.copy(), str(side))
    dynamics.model.armature = parameters.armature.copy()
    states = _check_states(model, TORQUE_CHECK_STATES)
    want = estimate_torques(model, parameters, float(coulomb_speed), *states)
    got = dynamics.torques(*states)
    torque_difference = float(np.max(np.abs(got - want)) / max(np.max(np.abs(want)), 1e-300))
    if torque_difference > TORQUE_TOLERANCE:
        raise InputError(
            f"{urdf_path}: the exported URDF and sidecar do not reproduce the estimate's "
            f"torques (relative difference {torque_difference:.3g})", file=str(urdf_path),
            value=torque_difference, limit=TORQUE_TOLERANCE)
    with OutputSet() as out:
        out.bytes(out_path, encoded)
        out.text(side, dumps(content) + "\n")
    masses = parameters.standard[0::N_LINK]
    return {
        "urdf": str(out_path),
        "sidecar": str(side),
        "source_urdf": str(urdf_path),
        "joint_names": list(joint_names),
        "masses": [float(m) for m in masses],
        "viscous": parameters.viscous.tolist(),
        "coulomb": parameters.coulomb.tolist(),
        "offset": parameters.offsets.tolist(),
        "armature": parameters.armature.tolist(),
        "coulomb_speed": float(coulomb_speed),
        "in_urdf": sorted(IN_URDF),
        "in_sidecar": sorted(IN_SIDECAR),
        "reload_relative_difference": worst,
        "torque_relative_difference": torque_difference,
    }
