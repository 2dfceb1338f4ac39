"""The payload's inertia at a frame from loaded logs and the unloaded model.

With the unloaded model ``theta0`` (a full parameter vector: the identified standard
estimate, friction, rotor inertia) the loaded logs' torques are

    tau = W (theta0 + E phi + F df) + noise,

``phi`` the payload's ten parameters at FRAME (``inertia.frame_transform`` is E's block),
``df`` new friction values when they are re-fitted (a load changes friction: ``F`` selects
the ``fv_``, ``fc_``, ``f0_`` columns, whose unloaded values are then replaced). On the
``system.LoadedSystem`` this is a small least-squares problem per joint:

1. **Weighted least squares.** Ordinary least squares first, then each joint weighted by
   ``1 / sigma_j``, its residual's RMS (joints differ in noise and in unmodelled effects).
   The covariance is ``s^2 (A^T A)^-1`` times the filter's variance inflation (``s^2``: the
   weighted residual per degree of freedom), plus, given the unloaded estimate's standard
   deviations, its error carried through the fit (``_unloaded_covariance``): the unloaded
   model's parameters are estimated from a log as noisy, and their error moves the payload
   as much as the loaded log's noise does. (What the unloaded model lacks altogether -- its
   residual on its own run -- is orthogonal to every column of W: on the same motion it
   does not move the payload.)
2. **What the data see.** The mass and the centre of mass must be determined (else an error
   names the frame). The inertia about the centre of mass is *seen* when it differs from
   zero beyond the noise: its Wald statistic ``g^T cov(g)^-1 g`` (delta method) exceeds the
   99 % point of chi-square with 6 degrees of freedom, ``INERTIA_CHI2`` -- the test of the
   point-mass model against the full one. Otherwise the payload is fitted as a **point
   mass** (mass >= 0 and centre of mass, 4 parameters, bounded nonlinear least squares) and
   the estimate says so.
3. **Physically consistent.** A seen inertia whose least-squares values are not a physical
   body (pseudo-inertia not positive definite) is fitted again in the log-Cholesky
   parameters (``physical.log_cholesky``: every value is a physical body), from the nearest
   consistent one; a point mass of positive mass is one by construction.

The reported standard deviations of mass, centre of mass and inertia come from the
covariance of the fitted parameters (point mass: of its 4, from the nonlinear fit's
Jacobian) by the delta method.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from identification.errors import DataError, InputError
from identification.payload.inertia import (
    N_PAYLOAD,
    PayloadInertia,
    frame_transform,
    inertia_vector,
    payload_frame,
    point_mass_inertia,
)
from identification.payload.system import LoadedSystem
from identification.physical.log_cholesky import (
    from_dynamic_parameters,
    is_physically_consistent,
    jacobian,
    nearest_consistent,
    rotational_inertia,
    to_dynamic_parameters,
)

INERTIA_CHI2 = 16.811893829770927  # chi-square, 6 degrees of freedom, 99 % (scipy.stats.chi2)
MASS_SIGMAS = 3.0  # a mass within 3 standard deviations of 0: no payload seen
RESIDUAL_HINT = 1.5  # loaded residual over the unloaded fit's (per joint): something else changed
RANK_RTOL = 1e-9  # relative singular value of the column-scaled system below which: unseen
FRICTION_PREFIXES = ("fv", "fc", "f0")
LOG_BOUND = 30.0  # |log| of the log-Cholesky scale and diagonal (e^30: far beyond any body)
PARAMETER_NAMES = ("m", "mx", "my", "mz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")


@dataclass(frozen=True)
class ComLimit:
    """How far from the frame a payload's centre of mass can plausibly be (m): the
    extent of the frame's link from the frame (its farthest point) plus the arm's own
    reach scale, its longest link (the largest distance between consecutive joints, or
    from the last joint to the frame). A tool or object the arm carries fits within that;
    a centre farther out is a lever longer than any link of the arm -- what a near-zero
    mass whose first moments are noise gives (``c = h / m``)."""

    link_extent: float  # m, the frame's link's farthest point from the frame
    reach: float  # m, the arm's longest link

    @property
    def distance(self) -> float:
        return float(self.link_extent + self.reach)

    def to_dict(self) -> dict[str, Any]:
        return {"distance": self.distance, "link_extent": float(self.link_extent),
                "reach": float(self.reach),
                "rule": "the frame's link's extent from the frame plus the arm's longest "
                        "link"}


@dataclass
class PayloadEstimate:
    """The payload at ``frame``, its standard deviations, what the logs saw, the friction
    re-fit and the fit's residuals (see the module docstring; SI units)."""

    frame: str
    joint: str  # the frame's parent joint
    payload: PayloadInertia
    mass_std: float
    com_std: np.ndarray
    inertia_std: np.ndarray | None  # 3 x 3, None for a point mass
    inertia_identified: bool
    inertia_note: str
    inertia_wald: float | None
    consistent: bool
    projected: bool  # the least-squares values were not a physical body: fitted again
    least_squares: np.ndarray  # the ten parameters at FRAME, weighted least squares
    least_squares_std: np.ndarray
    residual_rms_unloaded: np.ndarray  # N m per joint: the unloaded model on the loaded logs
    residual_rms: np.ndarray  # N m per joint, with the payload (and the friction re-fit)
    joint_weights: np.ndarray  # 1 / N m
    equations: np.ndarray  # kept per joint
    friction: dict[str, Any] | None = None
    extras: dict[str, Any] = field(default_factory=dict)
    com_limit: ComLimit | None = None

    @property
    def mass_seen(self) -> bool:
        """True if the mass is more than ``MASS_SIGMAS`` standard deviations above 0."""
        return self.payload.mass > MASS_SIGMAS * self.mass_std

    @property
    def com_distance(self) -> float:
        """The centre of mass's distance from the frame (m)."""
        return float(np.linalg.norm(self.payload.com))

    @property
    def com_plausible(self) -> bool:
        """True unless the centre of mass is beyond ``com_limit`` (none given: True)."""
        return self.com_limit is None or self.com_distance <= self.com_limit.distance

    @property
    def detectable(self) -> bool:
        """A payload is detectable: its mass seen and its centre of mass plausible."""
        return self.mass_seen and self.com_plausible

    def no_payload_reason(self) -> str | None:
        """Why no payload is detectable, one sentence (None when one is)."""
        reasons = []
        if not self.mass_seen:
            factor = float(self.extras.get("residual_correlation", {}).get("factor", 1.0))
            reasons.append(f"its mass {self.payload.mass:.3g} +- {self.mass_std:.2g} kg is "
                           f"within {MASS_SIGMAS:g} standard deviations of 0"
                           + (f" (the residual's correlation in time widens the noise-only "
                              f"variance {factor:.3g} x)" if factor > 1.0 else ""))
        if not self.com_plausible:
            limit = self.com_limit
            reasons.append(f"its centre of mass is {self.com_distance:.3g} m from "
                           f"{self.frame}, beyond the plausible {limit.distance:.3g} m (the "
                           f"link's extent {limit.link_extent:.3g} m + the arm's longest link "
                           f"{limit.reach:.3g} m)")
        return "; ".join(reasons) or None

    def lines(self) -> list[str]:
        """One-line messages for the user: the payload, its inertia, the friction, the fit."""
        p = self.payload
        com = ", ".join(f"{v:.4g}" for v in p.com)
        com_std = ", ".join(f"{v:.2g}" for v in self.com_std)
        out = [f"payload at {self.frame}: {p.mass:.4g} +- {self.mass_std:.2g} kg, centre of "
               f"mass ({com}) +- ({com_std}) m in {self.frame}"]
        if not self.detectable:
            out.append(f"no payload detectable at {self.frame}: {self.no_payload_reason()}")
        if self.inertia_identified:
            moments = np.linalg.eigvalsh(p.inertia)
            out.append("inertia about the centre of mass: principal moments "
                       + ", ".join(f"{v:.3g}" for v in moments) + " kg m^2"
                       + (" (fitted again as a physical body)" if self.projected else ""))
        else:
            out.append(self.inertia_note)
        if self.friction is not None:
            percent = [abs(v) if v is not None else -1.0 for v in self.friction["change_percent"]]
            k = int(np.argmax(percent))
            change = self.friction["change_percent"][k]
            name = self.friction["names"][k]
            out.append(f"friction re-fitted: largest change {name} "
                       + (f"{change:+.3g} % " if change is not None else "")
                       + f"({self.friction['before'][k]:.4g} -> "
                       f"{self.friction['after'][k]:.4g})")
        out.append(f"residual RMS on the loaded logs (largest joint): unloaded model "
                   f"{self.residual_rms_unloaded.max():.3g} N m, with the payload "
                   f"{self.residual_rms.max():.3g} N m")
        own = self.extras.get("unloaded_fit_rms")
        if own is not None:
            ratio = np.asarray(self.residual_rms) / np.maximum(np.asarray(own, dtype=float),
                                                               1e-300)
            j = int(np.argmax(ratio))
            if ratio[j] > RESIDUAL_HINT:
                out.append(f"the loaded fit leaves {ratio[j]:.3g} x the unloaded fit's residual "
                           f"on joint {j + 1} ({self.residual_rms[j]:.3g} against {own[j]:.3g} "
                           "N m): more changed than the payload"
                           + ("" if self.friction is not None else
                              " (friction under the load?): try re-fitting the friction"))
        return out

    def to_dict(self) -> dict[str, Any]:
        """JSON-able fields (``payload.json``)."""
        def vector(values: np.ndarray | None) -> list | None:
            return None if values is None else np.asarray(values, dtype=float).tolist()

        return {
            "frame": self.frame,
            "joint": self.joint,
            **self.payload.to_dict(),
            "mass_std": float(self.mass_std),
            "com_std": vector(self.com_std),
            "inertia_std": vector(self.inertia_std),
            "mass_seen": bool(self.mass_seen),
            "payload_detectable": bool(self.detectable),
            "no_payload_reason": self.no_payload_reason(),
            "com_distance": self.com_distance,
            "com_limit": None if self.com_limit is None else self.com_limit.to_dict(),
            "inertia_identified": bool(self.inertia_identified),
            "point_mass": not self.inertia_identified,
            "inertia_note": self.inertia_note,
            "inertia_wald": self.inertia_wald,
            "inertia_wald_threshold": INERTIA_CHI2,
            "parameter_names": list(PARAMETER_NAMES),
            "parameters": vector(self.payload.parameters()),
            "consistent": bool(self.consistent),
            "projected": bool(self.projected),
            "least_squares": {"parameters": vector(self.least_squares),
                              "std": vector(self.least_squares_std)},
            "friction": None if self.friction is None else {
                k: (v if isinstance(v, list) else vector(v)) for k, v in self.friction.items()},
            "residual_rms_unloaded": vector(self.residual_rms_unloaded),
            "residual_rms": vector(self.residual_rms),
            "joint_weights": vector(self.joint_weights),
            "equations_kept": [int(v) for v in self.equations],
            **self.extras,
        }


# ---------------------------------------------------------------- the small system


@dataclass
class _Blocks:
    """Per joint ``(A_j, b_j)`` with ``||A_j p - b_j||^2`` joint j's residual energy for
    ``p = [phi; friction]``, the equations per joint and the friction columns."""

    a: list[np.ndarray]
    b: list[np.ndarray]
    equations: np.ndarray
    friction: list[int]
    friction_before: np.ndarray
    base: list[np.ndarray] | None = None  # per joint: the base regressor's rows (R_j S_j)
    # per block of consecutive samples: per joint (A^T A, A^T b) (the jackknife's)
    stretches: list[tuple[list[np.ndarray], list[np.ndarray]]] | None = None

    @property
    def n(self) -> int:
        return self.a[0].shape[1]

    def stacked(self, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return (np.vstack([w * a for w, a in zip(weights, self.a, strict=True)]),
                np.concatenate([w * b for w, b in zip(weights, self.b, strict=True)]))

    def stacked_base(self, weights: np.ndarray) -> np.ndarray:
        return np.vstack([w * r for w, r in zip(weights, self.base, strict=True)])

    def joint_energy(self, p: np.ndarray) -> np.ndarray:
        return np.array([float(np.sum((a @ p - b) ** 2)) for a, b in
                         zip(self.a, self.b, strict=True)])

    def joint_rms(self, p: np.ndarray) -> np.ndarray:
        return np.sqrt(self.joint_energy(p) / np.maximum(self.equations, 1))


def _blocks(system: LoadedSystem, model: pin.Model, frame: str, theta0: np.ndarray,
            refit_friction: bool, base_indices: np.ndarray | None = None
            ) -> tuple[_Blocks, int]:
    joint, placement = payload_frame(model, frame)
    names = system.column_names
    theta0 = np.asarray(theta0, dtype=float)
    if theta0.shape != (len(names),):
        raise InputError(f"payload: the unloaded model has {theta0.size} parameters, its "
                         f"columns {len(names)} ({names[0]} .. {names[-1]})", value=theta0.size)
    friction = ([i for i, name in enumerate(names) if name.split("_")[0] in FRICTION_PREFIXES]
                if refit_friction else [])
    if refit_friction and not friction:
        raise InputError("payload: the unloaded model has no friction columns (fv_, fc_, f0_) "
                         "to re-fit")
    design = np.zeros((len(names), N_PAYLOAD + len(friction)))
    design[N_PAYLOAD * (joint - 1): N_PAYLOAD * joint, :N_PAYLOAD] = frame_transform(placement)
    design[friction, N_PAYLOAD + np.arange(len(friction))] = 1.0
    fixed = theta0.copy()
    fixed[friction] = 0.0
    select = None
    if base_indices is not None:
        select = np.zeros((len(names), len(base_indices)))
        select[np.asarray(base_indices, dtype=int), np.arange(len(base_indices))] = 1.0
    a, b, base = [], [], []
    for j in range(system.reduced.n_joints):
        r, z, cols = system.joint_system(j)
        a.append(r @ design[cols])
        b.append(z - r @ fixed[cols])
        if select is not None:
            base.append(r @ select[cols])
    stretches = None if system.blocks is None else [
        _stretch_equations(part, design, fixed) for part in system.blocks]
    return _Blocks(a, b, system.reduced.joint_equations(), friction, theta0[friction],
                   base if select is not None else None, stretches), joint


def _stretch_equations(part, design: np.ndarray, fixed: np.ndarray
                       ) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """One block of consecutive samples (a ``ReducedSystem``) as per-joint normal
    equations ``(A_j^T A_j, A_j^T b_j)`` of the payload's unknowns."""
    normal, rhs = [], []
    for j in range(part.n_joints):
        r = part.factors[j]
        cols = part.columns[j]
        a = r[:, :-1] @ design[cols]
        b = r[:, -1] - r[:, :-1] @ fixed[cols]
        normal.append(a.T @ a)
        rhs.append(a.T @ b)
    return normal, rhs


def _scaled_svd(a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(scale, U, S, Vt)`` of ``a / scale`` (columns scaled to unit norm)."""
    scale = np.linalg.norm(a, axis=0)
    scale[scale == 0] = 1.0
    u, s, vt = np.linalg.svd(a / scale, full_matrices=False)
    return scale, u, s, vt


def _rank(a: np.ndarray) -> int:
    _, _, s, _ = _scaled_svd(a)
    return int(np.sum(s > RANK_RTOL * s[0])) if s.size and s[0] > 0 else 0


def _covariance(a: np.ndarray, residual: np.ndarray, dof: int, inflation: float) -> np.ndarray:
    """``s^2 (A^T A)^+ x inflation`` with ``s^2 = |residual|^2 / dof`` (column-scaled SVD)."""
    scale, _, s, vt = _scaled_svd(a)
    keep = s > RANK_RTOL * s[0]
    inverse = (vt[keep].T / s[keep] ** 2) @ vt[keep]
    s2 = float(residual @ residual) / max(dof, 1)
    return s2 * inflation * inverse / np.outer(scale, scale)


def _unloaded_covariance(blocks: _Blocks, weights: np.ndarray, base_std: np.ndarray
                         ) -> np.ndarray | None:
    """The unloaded estimate's base-parameter covariance, approximated: its shape that of a
    fit on the loaded log's motion (``(B^T B)^-1`` of the weighted base regressor, exact
    when the unloaded run is the same motion), its scale matched to the standard
    deviations ``base_std`` it recorded (the median ratio). None without them."""
    std = np.asarray(base_std, dtype=float)
    if blocks.base is None or not np.all(np.isfinite(std)) or not np.any(std > 0):
        return None
    rows = blocks.stacked_base(weights)
    scale, _, s, vt = _scaled_svd(rows)
    keep = s > RANK_RTOL * s[0]
    shape = ((vt[keep].T / s[keep] ** 2) @ vt[keep]) / np.outer(scale, scale)
    diagonal = np.diag(shape)
    usable = (diagonal > 0) & (std > 0)
    ratio = float(np.median(std[usable] ** 2 / diagonal[usable]))
    return ratio * shape


def residual_correlation(blocks: _Blocks, weights: np.ndarray, noise_covariance: np.ndarray
                         ) -> tuple[float, float | None]:
    """How much the residual's correlation in time widens the payload's uncertainty: the
    delete-a-block jackknife variance of the weighted least-squares payload (each of the
    consecutive blocks of samples left out in turn) over the noise-only variance, the
    median over the ten payload parameters, at least 1 -- ``(factor, jackknife mass
    std)``; ``(1, None)`` without blocks. The noise-only covariance assumes independent
    equations; model error correlated over many samples makes the effective number of
    independent samples ``n / factor``."""
    if not blocks.stretches or len(blocks.stretches) < 2:
        return 1.0, None
    w2 = np.asarray(weights, dtype=float) ** 2
    normals = [sum(w * n for w, n in zip(w2, normal, strict=True))
               for normal, _ in blocks.stretches]
    rhss = [sum(w * c for w, c in zip(w2, rhs, strict=True)) for _, rhs in blocks.stretches]
    total_n, total_c = sum(normals), sum(rhss)
    scale = np.sqrt(np.maximum(np.diag(total_n), 0.0))
    scale[scale == 0] = 1.0
    left_out = []
    for n_k, c_k in zip(normals, rhss, strict=True):
        m = (total_n - n_k) / np.outer(scale, scale)
        left_out.append(np.linalg.lstsq(m, (total_c - c_k) / scale, rcond=None)[0] / scale)
    estimates = np.array(left_out)[:, :N_PAYLOAD]
    k = estimates.shape[0]
    spread = estimates - estimates.mean(axis=0)
    variance = (k - 1) / k * np.sum(spread ** 2, axis=0)
    noise = np.diag(noise_covariance)[:N_PAYLOAD]
    usable = noise > 0
    if not np.any(usable):
        return 1.0, None
    factor = max(1.0, float(np.median(variance[usable] / noise[usable])))
    return factor, float(np.sqrt(variance[0]))


def _propagated(design: np.ndarray, base_rows: np.ndarray, covariance: np.ndarray
                ) -> np.ndarray:
    """Covariance of a least-squares solution of ``design`` whose right-hand side moves by
    ``base_rows @ d`` with ``cov(d) = covariance`` (the unloaded model's error)."""
    scale = np.linalg.norm(design, axis=0)
    scale[scale == 0] = 1.0
    gain = np.linalg.lstsq(design / scale, base_rows, rcond=None)[0] / scale[:, None]
    return gain @ covariance @ gain.T


# ---------------------------------------------------------------- derived quantities


def inertia_about_com_vector(phi: np.ndarray) -> np.ndarray:
    """The six inertia values about the centre of mass of the ten parameters ``phi``."""
    m, h = phi[0], phi[1:4]
    return inertia_vector(rotational_inertia(phi) - point_mass_inertia(1.0 / m, h))


def outputs(phi: np.ndarray) -> np.ndarray:
    """``[m, c (3), I_c (6)]`` of the ten parameters ``phi`` (mass > 0)."""
    return np.concatenate([[phi[0]], phi[1:4] / phi[0], inertia_about_com_vector(phi)])


def outputs_jacobian(phi: np.ndarray) -> np.ndarray:
    """d outputs / d phi (10 x 10), analytic."""
    m, h = float(phi[0]), np.asarray(phi[1:4], dtype=float)
    out = np.zeros((10, 10))
    out[0, 0] = 1.0
    out[1:4, 0] = -h / m**2
    out[1:4, 1:4] = np.eye(3) / m
    out[4:, 4:] = np.eye(6)
    out[4:, 0] = inertia_vector(point_mass_inertia(1.0, h)) / m**2
    for k in range(3):
        e = np.zeros(3)
        e[k] = 1.0
        derivative = 2.0 * h[k] * np.eye(3) - (np.outer(e, h) + np.outer(h, e))
        out[4:, 1 + k] = -inertia_vector(derivative) / m
    return out


def _symmetric(six: np.ndarray) -> np.ndarray:
    xx, xy, yy, xz, yz, zz = six
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


def _point_mass_parameters(m: float, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The ten parameters of a point mass and their Jacobian (10 x 4) in ``[m, c]``."""
    phi = np.concatenate([[m], m * c, inertia_vector(point_mass_inertia(m, c))])
    jac = np.zeros((10, 4))
    jac[:, 0] = np.concatenate([[1.0], c, inertia_vector(point_mass_inertia(1.0, c))])
    for k in range(3):
        e = np.zeros(3)
        e[k] = 1.0
        jac[1 + k, 1 + k] = m
        jac[4:, 1 + k] = m * inertia_vector(2.0 * c[k] * np.eye(3) - (np.outer(e, c)
                                                                      + np.outer(c, e)))
    return phi, jac


# ---------------------------------------------------------------- the estimate


@dataclass
class _Fitted:
    """A fit of the payload (the ten parameters at FRAME, then the friction re-fit) with
    its standard deviations (SI units)."""

    p: np.ndarray
    payload: PayloadInertia
    mass_std: float
    com_std: np.ndarray
    inertia_std: np.ndarray | None
    friction_std: np.ndarray
    projected: bool = False


def estimate_payload(model: pin.Model, system: LoadedSystem, frame: str, theta0: np.ndarray,
                     refit_friction: bool = False,
                     unloaded_std: tuple[np.ndarray, np.ndarray] | None = None,
                     unloaded_rms: np.ndarray | None = None,
                     com_limit: ComLimit | None = None) -> PayloadEstimate:
    """The payload at ``frame`` (module docstring) from the loaded logs' ``system``
    (``system.reduce_loaded``) and the unloaded model's full parameter vector ``theta0``
    (over ``system.column_names``); ``refit_friction``: fit the friction columns again.
    ``unloaded_std``: the unloaded estimate's ``(base_indices, base std)`` (params.json):
    its uncertainty is then added to the payload's (``_unloaded_covariance``), in the
    standard deviations and in the test of the inertia; without it they count the loaded
    logs' noise only. ``unloaded_rms``: the unloaded fit's residual RMS per joint (N m,
    params.json ``residual_rms``): a loaded fit leaving more than ``RESIDUAL_HINT`` times it
    is pointed out (``lines``). ``com_limit``: how far from the frame a centre of mass is
    plausible (``ComLimit``); beyond it, or with a mass not seen, no payload is
    detectable (``PayloadEstimate.detectable``)."""
    base_indices = None if unloaded_std is None else np.asarray(unloaded_std[0], dtype=int)
    blocks, joint = _blocks(system, model, frame, theta0, refit_friction, base_indices)
    start = np.concatenate([np.zeros(N_PAYLOAD), blocks.friction_before])
    p, weights = _weighted_least_squares(blocks, start)
    a, b = blocks.stacked(weights)
    _check_point_determined(a, blocks.n, frame)
    covariance = _covariance(a, a @ p - b, int(blocks.equations.sum()) - blocks.n,
                             system.inflation)
    noise_std = np.sqrt(np.diag(covariance)[:N_PAYLOAD])
    correlation, jackknife_mass_std = residual_correlation(blocks, weights, covariance)
    covariance = correlation * covariance
    unloaded = (None if unloaded_std is None else
                _unloaded_covariance(blocks, weights, np.asarray(unloaded_std[1], dtype=float)))
    if unloaded is not None:
        covariance = covariance + _propagated(a, blocks.stacked_base(weights), unloaded)
    phi = p[:N_PAYLOAD]
    phi_std = np.sqrt(np.diag(covariance)[:N_PAYLOAD])
    note, wald = _inertia_unseen(a, phi, phi_std, covariance, frame)
    if note:
        fitted = _point_mass_fit(a, b, p, blocks, weights, system.inflation * correlation,
                                 unloaded)
    else:
        fitted = _inertia_fit(a, b, p, covariance)
    ok, _ = fitted.payload.consistent()
    return PayloadEstimate(
        frame=frame, joint=str(model.names[joint]), payload=fitted.payload,
        mass_std=fitted.mass_std, com_std=np.asarray(fitted.com_std),
        inertia_std=fitted.inertia_std, inertia_identified=not note,
        inertia_note=note or "inertia about the centre of mass identified", inertia_wald=wald,
        consistent=ok, projected=fitted.projected, least_squares=phi,
        least_squares_std=phi_std, residual_rms_unloaded=blocks.joint_rms(start),
        residual_rms=blocks.joint_rms(fitted.p), joint_weights=weights,
        equations=blocks.equations,
        friction=_friction_change(blocks, system.column_names, fitted), com_limit=com_limit,
        extras={"n_samples": int(system.n_samples), "min_speed": float(system.min_speed),
                "variance_inflation": float(system.inflation),
                "uncertainty_from": ("the loaded logs' noise and the unloaded model's "
                                     "standard deviations" if unloaded is not None else
                                     "the loaded logs' noise only"),
                "least_squares_noise_std": noise_std.tolist(),
                "residual_correlation": {
                    "factor": correlation,
                    "blocks": 0 if not blocks.stretches else len(blocks.stretches),
                    "effective_equations": float(blocks.equations.sum()) / correlation,
                    "jackknife_mass_std": jackknife_mass_std,
                    "rule": "the noise-only covariance times the median ratio of the "
                            "delete-a-block jackknife variance (consecutive blocks of "
                            "samples) to it over the ten payload parameters, at least 1"},
                "unloaded_fit_rms": (None if unloaded_rms is None else
                                     [float(v) for v in unloaded_rms])})


def _weighted_least_squares(blocks: _Blocks, start: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ordinary least squares, then weighted by each joint's residual RMS: the
    parameters and the joints' weights (1 / N m); DataError when too few equations."""
    n_p = blocks.n
    if int(blocks.equations.sum()) - n_p <= 0:
        raise DataError(f"payload: {int(blocks.equations.sum())} equations kept for {n_p} "
                        "parameters: record a longer loaded run")
    weights = (blocks.equations > 0).astype(float)
    p = start
    for _ in range(2):
        a, b = blocks.stacked(weights)
        scale = np.linalg.norm(a, axis=0)
        scale[scale == 0] = 1.0
        p = np.linalg.lstsq(a / scale, b, rcond=None)[0] / scale
        sigma = blocks.joint_rms(p)
        floor = max(1e-9 * float(sigma.max()), 1e-15)
        weights = np.where(blocks.equations > 0, 1.0 / np.maximum(sigma, floor), 0.0)
    return p, weights


def _check_point_determined(a: np.ndarray, n_p: int, frame: str) -> None:
    """DataError unless the mass and centre of mass (with any friction re-fit) are
    determined by the weighted system ``a``."""
    point_columns = [0, 1, 2, 3, *range(N_PAYLOAD, n_p)]
    rank = _rank(a[:, point_columns])
    if rank < len(point_columns):
        raise DataError(f"payload: the loaded logs do not determine the mass and centre of "
                        f"mass at {frame} (rank {rank} of {len(point_columns)}): move the "
                        f"joints between the base and {frame} more", value=frame)


def _inertia_unseen(a: np.ndarray, phi: np.ndarray, phi_std: np.ndarray,
                    covariance: np.ndarray, frame: str) -> tuple[str, float | None]:
    """Why a point mass is used (``''``: the inertia about the centre of mass is seen) and
    the Wald statistic of that inertia (None when not computed)."""
    n_p = a.shape[1]
    if _rank(a) != n_p:
        return (f"the loaded logs do not determine the payload's inertia at {frame} (rank "
                f"{_rank(a)} of {n_p}): a point mass is used"), None
    if not phi[0] > MASS_SIGMAS * phi_std[0]:
        return "no inertia without a mass seen: a point mass is used", None
    g = inertia_about_com_vector(phi)
    jac = outputs_jacobian(phi)[4:]
    cov_g = jac @ covariance[:N_PAYLOAD, :N_PAYLOAD] @ jac.T
    wald = float(g @ np.linalg.lstsq(cov_g, g, rcond=None)[0])
    if wald <= INERTIA_CHI2:
        return (f"the loaded logs do not see the payload's inertia about its centre of mass "
                f"(Wald statistic {wald:.3g} <= {INERTIA_CHI2:.3g}, chi-square 6 dof at 99 "
                "%): a point mass is used"), wald
    return "", wald


def _inertia_fit(a: np.ndarray, b: np.ndarray, p: np.ndarray,
                 covariance: np.ndarray) -> _Fitted:
    """The seen inertia: the least-squares values, fitted again in log-Cholesky
    parameters (every value a physical body) when they are not a physical body."""
    from scipy.optimize import least_squares

    projected = not is_physically_consistent(p[:N_PAYLOAD])[0]
    if projected:
        eta0 = from_dynamic_parameters(nearest_consistent(p[:N_PAYLOAD]))

        def residual(x: np.ndarray) -> np.ndarray:
            return a @ np.concatenate([to_dynamic_parameters(x[:N_PAYLOAD]),
                                       x[N_PAYLOAD:]]) - b

        def derivative(x: np.ndarray) -> np.ndarray:
            return np.hstack([a[:, :N_PAYLOAD] @ jacobian(x[:N_PAYLOAD]), a[:, N_PAYLOAD:]])

        x0 = np.concatenate([eta0, p[N_PAYLOAD:]])
        bound = np.full(x0.shape, np.inf)
        bound[:4] = LOG_BOUND  # alpha, d1..d3 are logarithms: no overflow of exp
        x0[:4] = np.clip(x0[:4], -0.9 * LOG_BOUND, 0.9 * LOG_BOUND)
        found = least_squares(residual, x0, jac=derivative, bounds=(-bound, bound),
                              x_scale="jac", method="trf", max_nfev=500)
        p = np.concatenate([to_dynamic_parameters(found.x[:N_PAYLOAD]), found.x[N_PAYLOAD:]])
    values = outputs(p[:N_PAYLOAD])
    jac = outputs_jacobian(p[:N_PAYLOAD])
    std = np.sqrt(np.maximum(np.diag(jac @ covariance[:N_PAYLOAD, :N_PAYLOAD] @ jac.T), 0))
    return _Fitted(p=p, payload=PayloadInertia(float(values[0]), values[1:4],
                                               _symmetric(values[4:])),
                   mass_std=float(std[0]), com_std=std[1:4], inertia_std=_symmetric(std[4:]),
                   friction_std=np.sqrt(np.diag(covariance)[N_PAYLOAD:]), projected=projected)


def _point_mass_fit(a: np.ndarray, b: np.ndarray, p: np.ndarray, blocks: _Blocks,
                    weights: np.ndarray, inflation: float,
                    unloaded: np.ndarray | None) -> _Fitted:
    """A point mass (mass >= 0 and centre of mass, with any friction re-fit) by bounded
    nonlinear least squares from the least-squares values ``p``."""
    from scipy.optimize import least_squares

    phi = p[:N_PAYLOAD]
    m0 = max(float(phi[0]), 1e-6)
    c0 = phi[1:4] / m0 if phi[0] > 0 else np.zeros(3)
    x0 = np.concatenate([[m0], c0, p[N_PAYLOAD:]])

    def residual(x: np.ndarray) -> np.ndarray:
        values, _ = _point_mass_parameters(x[0], x[1:4])
        return a @ np.concatenate([values, x[4:]]) - b

    def derivative(x: np.ndarray) -> np.ndarray:
        _, jac = _point_mass_parameters(x[0], x[1:4])
        return np.hstack([a[:, :N_PAYLOAD] @ jac, a[:, N_PAYLOAD:]])

    lower = np.full(x0.shape, -np.inf)
    lower[0] = 0.0
    x = least_squares(residual, x0, jac=derivative, bounds=(lower, np.inf),
                      x_scale="jac", method="trf", max_nfev=500).x
    values, _ = _point_mass_parameters(x[0], x[1:4])
    cov_x = _covariance(derivative(x), residual(x), int(blocks.equations.sum()) - len(x),
                        inflation)
    if unloaded is not None:
        cov_x = cov_x + _propagated(derivative(x), blocks.stacked_base(weights), unloaded)
    std = np.sqrt(np.maximum(np.diag(cov_x), 0))
    return _Fitted(p=np.concatenate([values, x[4:]]),
                   payload=PayloadInertia.point_mass(float(x[0]), x[1:4]),
                   mass_std=float(std[0]), com_std=std[1:4], inertia_std=None,
                   friction_std=std[4:])


def _friction_change(blocks: _Blocks, column_names: list[str],
                     fitted: _Fitted) -> dict[str, Any] | None:
    """The re-fitted friction values against the unloaded ones (None without a re-fit)."""
    if not blocks.friction:
        return None
    after = fitted.p[N_PAYLOAD:]
    before = blocks.friction_before
    percent = [100.0 * float(x - y) / abs(float(y)) if y != 0 else None
               for x, y in zip(after, before, strict=True)]
    return {"names": [column_names[i] for i in blocks.friction], "before": before,
            "after": after, "std": fitted.friction_std, "change": after - before,
            "change_percent": percent}
