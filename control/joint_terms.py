"""Per-joint friction and rotor-inertia terms of the controller's model.

Each term adds one parameter per joint after the rigid-body parameters, in the
order given (params.json order: ``fv_*``, ``fc_*``, ``f0_*``, ``Ia_*``):

- ``fv`` viscous friction (N m s/rad), torque ``fv qd``;
- ``fc`` Coulomb friction (N m), torque ``fc tanh(qd / v_s)`` (a smooth sign);
- ``f0`` constant offset (N m, signed);
- ``Ia`` rotor inertia (kg m^2), torque ``Ia qdd_r`` in the control law (it adds
  ``diag(Ia)`` to M, so ``Mdot - 2 C`` stays skew-symmetric).

``fv``, ``fc`` and ``Ia`` are kept >= 0 by projection; ``f0`` may have either sign.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

JOINT_TERMS = ("fv", "fc", "f0", "Ia")
NON_NEGATIVE = frozenset({"fv", "fc", "Ia"})
DEFAULT_COULOMB_VELOCITY = 0.01  # rad/s, v_s of the smooth sign tanh(qd / v_s)


def check_terms(terms: Sequence[str]) -> tuple[str, ...]:
    """The terms as a tuple; ValueError on an unknown or repeated one."""
    out = tuple(terms)
    for term in out:
        if term not in JOINT_TERMS:
            raise ValueError(f"unknown joint term '{term}' (choose from {', '.join(JOINT_TERMS)})")
    if len(set(out)) != len(out):
        raise ValueError(f"joint terms repeated: {', '.join(out)}")
    return out


def smooth_sign(qd: np.ndarray, coulomb_velocity: float) -> np.ndarray:
    """tanh(qd / v_s): the controller's Coulomb direction (v_s in rad/s)."""
    return np.tanh(np.asarray(qd, dtype=float) / coulomb_velocity)


def control_values(
    term: str, qd: np.ndarray, qdd_r: np.ndarray, coulomb_velocity: float
) -> np.ndarray:
    """The regressor diagonal of ``term`` in the control law tau = Y theta - K_D s."""
    if term == "fv":
        return qd
    if term == "fc":
        return smooth_sign(qd, coulomb_velocity)
    if term == "f0":
        return np.ones_like(qd)
    return qdd_r  # "Ia"


def lower_bounds(terms: Sequence[str], n_rigid: int, n: int) -> np.ndarray:
    """Lower bounds of the whole adapted vector: -inf except 0 for fv, fc, Ia."""
    out = np.full(n_rigid + len(terms) * n, -np.inf)
    for k, term in enumerate(terms):
        if term in NON_NEGATIVE:
            out[n_rigid + k * n: n_rigid + (k + 1) * n] = 0.0
    return out


def terms_from_names(names: Sequence[str], n: int) -> list[str]:
    """The joint terms present in column names such as ``fv_1 .. fv_n, Ia_1 ..`` (in order)."""
    found = []
    for term in JOINT_TERMS:
        wanted = [f"{term}_{j + 1}" for j in range(n)]
        present = [name in names for name in wanted]
        if any(present) and not all(present):
            missing = wanted[present.index(False)]
            raise ValueError(f"joint term '{term}' lacks column '{missing}'")
        if all(present):
            found.append(term)
    return sorted(found, key=lambda t: list(names).index(f"{t}_1"))
