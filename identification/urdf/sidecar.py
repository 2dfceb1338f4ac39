"""The sidecar JSON of an exported URDF: the identified quantities a URDF cannot hold.

An identified model's joint torque (N m) is::

    tau = rnea(q, dq, ddq) + Ia ddq + fv dq + fc s(dq) + f0,
    s(v) = tanh(v / v_s)  (v_s > 0, the Coulomb smoothing speed),  sign(v)  (v_s = 0).

Where each quantity goes (``export.export_identified_urdf``):

- in the URDF: the inertials (``<inertial>``), ``fv`` as ``<dynamics damping>`` and
  ``fc`` as ``<dynamics friction>`` (standard URDF; Pinocchio reads both into
  ``model.damping`` and ``model.friction``), and ``Ia`` as the non-standard
  ``<dynamics armature>`` that this toolkit's loaders read and other parsers ignore;
- in the sidecar ``<urdf>.dynamics.json``: what no URDF field holds: ``f0`` (the
  friction offset), the Coulomb smoothing speed ``v_s`` and the sign function it
  implies, and ``Ia`` (a URDF has no rotor-inertia field, so the sidecar is its portable
  record), with the joint names and the URDF's SHA-256 (a sidecar read with another
  URDF is refused).

File fields: ``format`` (``FORMAT``), ``version``, ``urdf`` (file name), ``urdf_sha256``,
``joint_names``, ``torque_model`` (the equation above, as text), ``coulomb_speed``
(rad/s), ``coulomb_sign`` (``tanh(dq / coulomb_speed)`` or ``sign(dq)``), ``offset``
(``f0`` per joint, N m), ``armature`` (``Ia`` per joint, kg m^2), ``in_urdf`` and
``in_sidecar`` (which quantity went where), ``source`` (free-form provenance).

``read_exported_sidecar`` is the one reader of a URDF's sidecar (the export's reload and
validate's ``nominal`` both use it): the pair must match (SHA-256, joints) and the rotor
inertia agree with the URDF's ``<dynamics armature>``.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from identification.errors import DataError, InputError
from identification.io.json_file import read_json
from identification.io.provenance import file_sha256
from identification.urdf.reader import read_armature

FORMAT = "hubo-arm identified dynamics"
VERSION = 1
SUFFIX = ".dynamics.json"
TORQUE_MODEL = ("tau = rnea(q, dq, ddq) + armature * ddq + damping * dq "
                "+ friction * s(dq) + offset; s(v) = tanh(v / coulomb_speed), "
                "or sign(v) when coulomb_speed is 0")
IN_URDF = {
    "inertials": "<inertial> of each moving joint's child link (mass, CoM, inertia about it)",
    "fv": "<dynamics damping> (N m s/rad)",
    "fc": "<dynamics friction> (N m)",
    "Ia": "<dynamics armature> (kg m^2; not standard URDF, read by this toolkit only)",
}
IN_SIDECAR = {
    "f0": "offset (N m): no URDF field",
    "coulomb_speed": "coulomb_speed (rad/s) of the smooth sign: no URDF field",
    "Ia": "armature (kg m^2): no standard URDF field",
}


def sidecar_path(urdf_path: str | os.PathLike) -> Path:
    """The sidecar of an exported URDF: ``identified.urdf`` -> ``identified.urdf.dynamics.json``."""
    path = Path(urdf_path)
    return path.with_name(path.name + SUFFIX)


def coulomb_sign_text(coulomb_speed: float) -> str:
    """The sign function of a Coulomb smoothing speed, as text."""
    return "tanh(dq / coulomb_speed)" if coulomb_speed > 0 else "sign(dq)"


def sidecar_content(joint_names: list[str], offset: np.ndarray, armature: np.ndarray,
                    coulomb_speed: float, urdf_name: str, urdf_sha256: str,
                    source: dict[str, Any] | None = None) -> dict[str, Any]:
    """The sidecar's fields (see the module docstring)."""
    if not (math.isfinite(coulomb_speed) and coulomb_speed >= 0):
        raise InputError(f"Coulomb speed must be finite and >= 0 rad/s, got {coulomb_speed}",
                         value=coulomb_speed)
    return {
        "format": FORMAT,
        "version": VERSION,
        "urdf": urdf_name,
        "urdf_sha256": urdf_sha256,
        "joint_names": list(joint_names),
        "torque_model": TORQUE_MODEL,
        "coulomb_speed": float(coulomb_speed),
        "coulomb_sign": coulomb_sign_text(coulomb_speed),
        "offset": [float(v) for v in offset],
        "armature": [float(v) for v in armature],
        "in_urdf": IN_URDF,
        "in_sidecar": IN_SIDECAR,
        "source": source or {},
    }


def _vector(content: dict, key: str, n: int, where: str) -> np.ndarray:
    values = content.get(key)
    if not isinstance(values, list) or len(values) != n:
        raise DataError(f"{where}: '{key}' must be a list of {n} numbers", file=where,
                        column=key)
    try:
        out = np.array([float(v) for v in values])
    except (TypeError, ValueError) as exc:
        raise DataError(f"{where}: '{key}' holds a value that is not a number", file=where,
                        column=key) from exc
    if not np.all(np.isfinite(out)):
        raise DataError(f"{where}: '{key}' holds a NaN or infinite value", file=where,
                        column=key)
    return out


def read_sidecar(path: str | os.PathLike, urdf_sha256: str | None = None) -> dict[str, Any]:
    """The checked fields of a sidecar: ``joint_names``, ``coulomb_speed``, ``offset`` and
    ``armature`` as arrays. ``urdf_sha256``: the URDF it must belong to (DataError if not)."""
    where = str(path)
    try:
        content = read_json(path, "sidecar")
    except OSError as exc:
        raise InputError(f"{where}: cannot read the sidecar: {exc.strerror or exc}",
                         file=where) from exc
    if not isinstance(content, dict) or content.get("format") != FORMAT:
        raise DataError(f"{where}: not an identified-dynamics sidecar (format is not "
                        f"'{FORMAT}')", file=where, column="format")
    if content.get("version") != VERSION:
        raise DataError(f"{where}: sidecar version {content.get('version')!r}, this toolkit "
                        f"reads {VERSION}", file=where, column="version")
    if urdf_sha256 is not None and content.get("urdf_sha256") != urdf_sha256:
        raise DataError(f"{where}: written for another URDF than the one given (SHA-256 "
                        "differs); export again to get a matching pair", file=where,
                        column="urdf_sha256")
    names = content.get("joint_names")
    if not isinstance(names, list) or not names or not all(isinstance(x, str) for x in names):
        raise DataError(f"{where}: 'joint_names' must be a list of joint names", file=where,
                        column="joint_names")
    n = len(names)
    speed = content.get("coulomb_speed")
    if isinstance(speed, bool) or not isinstance(speed, (int, float)) \
            or not (math.isfinite(speed) and speed >= 0):
        raise DataError(f"{where}: 'coulomb_speed' must be a number >= 0 rad/s, got {speed!r}",
                        file=where, column="coulomb_speed", value=speed)
    return {"joint_names": names, "coulomb_speed": float(speed),
            "offset": _vector(content, "offset", n, where),
            "armature": _vector(content, "armature", n, where), "raw": content}


def read_exported_sidecar(urdf: str | os.PathLike, sidecar: str | os.PathLike,
                          joint_names: list[str] | None = None) -> dict[str, Any]:
    """``read_sidecar`` of ``sidecar``, checked against the exported URDF file ``urdf``: it
    must be written for that URDF (SHA-256), name ``joint_names`` in that order (when
    given; DataError naming the sidecar), and its rotor inertia equal the URDF's
    ``<dynamics armature>`` wherever the URDF gives one (not 0; DataError naming the URDF
    and the joint: the pair was edited apart)."""
    where = str(sidecar)
    content = read_sidecar(sidecar, urdf_sha256=file_sha256(urdf))
    names = content["joint_names"]
    if joint_names is not None and list(joint_names) != names:
        raise DataError(f"{where}: the sidecar's joints {', '.join(names)} differ from the "
                        f"{', '.join(joint_names)} asked for", file=where,
                        column="joint_names")
    in_urdf = read_armature(urdf, names)
    for j, name in enumerate(names):
        if in_urdf[j] != 0.0 and in_urdf[j] != content["armature"][j]:
            raise DataError(f"{urdf}: joint {name}: <dynamics armature> {in_urdf[j]!r} kg m^2 "
                            f"differs from the sidecar's {content['armature'][j]!r} "
                            f"({Path(sidecar).name}); export again to get a matching pair",
                            file=str(urdf), joint=name, value=float(in_urdf[j]))
    return content
