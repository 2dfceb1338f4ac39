"""Base parameters: the independent columns of W and how the others fold into them.

Paper section III.E: standard parameters are fully identifiable, identifiable only
in linear combination, or unidentifiable. Numerically: W is built on random
samples within the limits (seeded); the rank comes from QR with column pivoting;
the base columns are the first independent columns in Pinocchio's order (a QR
without pivoting, which keeps the expressions readable); every other column is
``W_dep = W_base @ beta``, so the base parameters are
``theta_base = theta[base] + beta @ theta[dep]``.

The rank is a physical decision, not only a numerical one (:data:`NEGLIGIBLE`): each
column is measured in units of the largest column of the same unit (a mass column against
the largest mass column, and so on: one arm's parameters of one kind share a scale), and
a column is dependent when its torques outside the span of the columns before it are
under ``NEGLIGIBLE`` there (a zero column is the extreme case). Such parts come from the
rounding of URDF numbers, not from the robot: xArm7's ``rpy="-1.5708 0 0"`` misses pi/2
by 3.7e-6 rad, which gives its ``Ia_2`` a part 4.7e-6 of its column outside ``Izz_2``'s;
SO-100's ``1.57079`` (6.3e-6 rad off) gives its ``mx_1`` a column 3.3e-6 of the largest
first moment's (SO-100 has 29 base
parameters with pi/2 exact, 31 with the numerical rank of its file). No joint torque
sensor resolves them, and kept as base parameters they make every regressor
ill-conditioned.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import scipy.linalg

from identification.regressor.observation import ColumnSet, observation_matrix

# Relative size under which a column's torques outside the span of the columns before it,
# against the largest column of its unit, count as nothing: joint torque sensing resolves
# 1e-3 to 1e-4 of its range, URDF numbers written with four or five decimals are off by up
# to 5e-5, and a base regressor holding a column as large as its unit's largest with that
# little of its own has a condition number (columns scaled to unit norm) of at least
# 1/NEGLIGIBLE = 1e4, the limit above which the identification refuses a log
# (``estimation.estimators.DEFAULT_MAX_CONDITION``). The measure is relative to the unit's
# largest column on purpose: a column whose whole effect is 1e-4 of its unit's largest is
# folded too, well conditioned or not (its torques are below what the sensors resolve).
NEGLIGIBLE = 1e-4
# The unit of a column from its name's prefix (columns of one unit are compared).
_UNIT_OF_PREFIX = {"m": "kg", "mx": "kg m", "my": "kg m", "mz": "kg m", "Ixx": "kg m^2",
                   "Ixy": "kg m^2", "Iyy": "kg m^2", "Ixz": "kg m^2", "Iyz": "kg m^2",
                   "Izz": "kg m^2", "Ia": "kg m^2 (rotor)"}

IDENTIFIABLE = "identifiable"
COMBINATION = "combination"
UNIDENTIFIABLE = "unidentifiable"


@dataclass(frozen=True)
class BaseParameters:
    """The base parameter set of one model and column set."""

    column_names: list[str]
    base_indices: np.ndarray  # independent columns, increasing
    dependent_indices: np.ndarray  # the others, increasing
    beta: np.ndarray  # (n_base, n_dependent): W[:, dep] = W[:, base] @ beta

    @property
    def n_base(self) -> int:
        """Number of base parameters."""
        return len(self.base_indices)

    @property
    def names(self) -> list[str]:
        """Each base parameter is named after its independent column."""
        return [self.column_names[i] for i in self.base_indices]

    @property
    def projection(self) -> np.ndarray:
        """K with ``theta_base = K @ theta`` (n_base x n_columns)."""
        k = np.zeros((self.n_base, len(self.column_names)))
        k[np.arange(self.n_base), self.base_indices] = 1.0
        k[:, self.dependent_indices] = self.beta
        return k

    def project(self, theta: np.ndarray) -> np.ndarray:
        """Base parameters of a full parameter vector."""
        return self.projection @ np.asarray(theta, dtype=float)

    def base_regressor(self, w: np.ndarray) -> np.ndarray:
        """The base columns of an observation matrix."""
        return w[:, self.base_indices]

    def standard_from_base(self, theta_base: np.ndarray) -> np.ndarray:
        """A full vector whose projection is ``theta_base``: zeros off the base columns."""
        theta = np.zeros(len(self.column_names))
        theta[self.base_indices] = theta_base
        return theta

    def expressions(self, digits: int = 4) -> list[str]:
        """A readable expression per base parameter, e.g. ``Iyy_2 + Izz_3 + 0.0324 m_3``."""
        out = []
        for row, index in enumerate(self.base_indices):
            terms = [self.column_names[index]]
            for col, dep in enumerate(self.dependent_indices):
                c = self.beta[row, col]
                if c == 0.0:
                    continue
                name = self.column_names[dep]
                if abs(c - 1.0) < 10 ** -(digits + 2):
                    terms.append(f"+ {name}")
                elif abs(c + 1.0) < 10 ** -(digits + 2):
                    terms.append(f"- {name}")
                else:
                    sign = "+" if c > 0 else "-"
                    terms.append(f"{sign} {abs(c):.{digits}g} {name}")
            out.append(" ".join(terms))
        return out

    def classification(self) -> dict[str, str]:
        """The paper's three groups for every column, by its stated test (section III.E).

        Zero column: unidentifiable; a non-zero column in the span of the others (it
        takes part in a regrouping, as base or as dependent column): combination;
        otherwise: identifiable.
        """
        groups: dict[str, str] = {}
        involved_base = np.any(self.beta != 0.0, axis=1)
        involved_dep = np.any(self.beta != 0.0, axis=0)
        for row, index in enumerate(self.base_indices):
            groups[self.column_names[index]] = COMBINATION if involved_base[row] else IDENTIFIABLE
        for col, index in enumerate(self.dependent_indices):
            groups[self.column_names[index]] = COMBINATION if involved_dep[col] else UNIDENTIFIABLE
        return {name: groups[name] for name in self.column_names}  # in column order


def random_states(
    rng: np.random.Generator,
    q_lower: np.ndarray,
    q_upper: np.ndarray,
    n_samples: int,
    v_scale: float = 1.0,
    a_scale: float = 1.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Uniform positions within limits, Gaussian velocities and accelerations."""
    nv = len(q_lower)
    q = rng.uniform(q_lower, q_upper, size=(n_samples, nv))
    dq = v_scale * rng.standard_normal((n_samples, nv))
    ddq = a_scale * rng.standard_normal((n_samples, nv))
    return q, dq, ddq


def column_units(column_names: list[str]) -> list[str]:
    """The unit group of each column (by its name's prefix: ``mx_3`` -> kg m); a friction
    column (``fv_j``, ``fc_j``, ``f0_j``) is a group of its own kind."""
    return [_UNIT_OF_PREFIX.get(name.rsplit("_", 1)[0], name.rsplit("_", 1)[0])
            for name in column_names]


def unit_scales(w: np.ndarray, column_names: list[str]) -> np.ndarray:
    """Per column, the largest norm among the columns of its unit (``column_units``): the
    scale against which the rank decision judges the column's torques (1 for an all-zero
    unit)."""
    norms = np.linalg.norm(w, axis=0)
    units = np.array(column_units(list(column_names)))
    largest = np.array([norms[units == unit].max() for unit in units])
    return np.where(largest > 0, largest, 1.0)


def base_from_matrix(
    w: np.ndarray, column_names: list[str], tol: float = NEGLIGIBLE, beta_tol: float = 1e-9
) -> BaseParameters:
    """Base parameters of a (well-excited) observation matrix ``w``.

    Each column is measured in units of the largest column of its unit (``unit_scales``);
    a column is independent when its part outside the span of the independent columns
    before it (Pinocchio's order) exceeds ``tol`` there (:data:`NEGLIGIBLE`), and the
    rank is the number of pivots above ``tol`` of a QR with column pivoting of the same
    matrix. So the decision does not depend on the parameters' units, and a column that
    only the rounding of URDF numbers makes independent (or non-zero) is folded.
    """
    w = np.asarray(w, dtype=float)
    n_cols = w.shape[1]
    scaled = w / unit_scales(w, column_names)
    base = np.zeros(0, dtype=int)
    if n_cols:
        _, r_piv, piv = scipy.linalg.qr(scaled, mode="economic", pivoting=True)
        rank = int(np.sum(np.abs(np.diag(r_piv)) > tol))
        # Sequential choice (Pinocchio's order): a column is independent if its part outside
        # the span of the independent columns before it is not negligible.
        chosen: list[int] = []
        basis = np.zeros((w.shape[0], 0))
        for k in range(n_cols):
            residual = scaled[:, k] - basis @ (basis.T @ scaled[:, k])
            residual -= basis @ (basis.T @ residual)  # twice is enough (Kahan)
            size = float(np.linalg.norm(residual))
            if size > tol and len(chosen) < rank:
                chosen.append(k)
                basis = np.hstack([basis, (residual / size)[:, None]])
        if len(chosen) != rank:
            # Fall back on the pivoted choice if the sequential test disagrees with the rank.
            chosen = sorted(piv[:rank].tolist())
        base = np.asarray(chosen, dtype=int)
    dependent = np.setdiff1d(np.arange(n_cols), base)
    w_base = w[:, base]
    if len(dependent):
        beta, *_ = np.linalg.lstsq(w_base, w[:, dependent], rcond=None)
        beta[np.abs(beta) < beta_tol] = 0.0
        # a column whose torques are negligible altogether folds into nothing
        zero = np.linalg.norm(scaled[:, dependent], axis=0) <= tol
        beta[:, zero] = 0.0
    else:
        beta = np.zeros((len(base), 0))
    return BaseParameters(list(column_names), base, dependent, beta)


def check_limits(model: pin.Model, q_lower: np.ndarray, q_upper: np.ndarray) -> None:
    """Raise ValueError unless the limits are ``model.nv`` finite values each, lower <= upper."""
    lower = np.asarray(q_lower, dtype=float)
    upper = np.asarray(q_upper, dtype=float)
    for label, values in (("lower", lower), ("upper", upper)):
        if values.shape != (model.nv,):
            raise ValueError(f"base parameters: {label} position limits must have {model.nv} "
                             f"values (one per joint), got shape {values.shape}")
    for j in range(model.nv):
        name = model.names[j + 1] if j + 1 < model.njoints else str(j + 1)
        if not (np.isfinite(lower[j]) and np.isfinite(upper[j])):
            raise ValueError(f"base parameters: joint '{name}' has non-finite position limits "
                             f"[{lower[j]}, {upper[j]}] rad")
        if lower[j] > upper[j]:
            raise ValueError(f"base parameters: joint '{name}' has its lower position limit "
                             f"{lower[j]:.6g} rad above its upper limit {upper[j]:.6g} rad")


def compute_base_parameters(
    model: pin.Model,
    q_lower: np.ndarray,
    q_upper: np.ndarray,
    columns: ColumnSet = ColumnSet(),
    n_samples: int = 200,
    seed: int = 0,
    tol: float = NEGLIGIBLE,
) -> BaseParameters:
    """Base parameters of ``model`` from W on ``n_samples`` random states (seeded); ``tol``
    as in ``base_from_matrix``.

    ``q_lower``, ``q_upper``: ``model.nv`` finite position limits (rad) with
    ``q_lower <= q_upper``; ValueError naming the joint otherwise.
    """
    check_limits(model, q_lower, q_upper)
    if int(n_samples) != n_samples or n_samples < 1:
        raise ValueError(f"base parameters: n_samples must be a whole number >= 1, got {n_samples}")
    rng = np.random.default_rng(seed)
    data = model.createData()
    q, dq, ddq = random_states(rng, np.asarray(q_lower), np.asarray(q_upper), n_samples)
    w = observation_matrix(model, data, q, dq, ddq, columns)
    return base_from_matrix(w, columns.names(model.nv), tol=tol)
