"""Controller gains for a sampled loop: K_D lowered until the discrete velocity loop is stable."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

KD_STABILITY = 0.5  # largest eig(M^-1 K_D) * control period allowed by the K_D cap


def mass_matrices(model: pin.Model, qs: np.ndarray) -> list[np.ndarray]:
    """The joint-space inertia M(q) (symmetric, kg m^2) at each pose of ``qs``."""
    data = model.createData()
    out = []
    for q in qs:
        m = pin.crba(model, data, q)
        out.append(np.triu(m) + np.triu(m, 1).T)
    return out


def cap_kd(
    model: pin.Model, kd: np.ndarray, qs: np.ndarray, control_dt: float,
    limit: float = KD_STABILITY, max_iterations: int = 500,
) -> tuple[np.ndarray, float]:
    """K_D lowered until max eig(M(q)^-1 K_D) * control_dt <= limit on the poses qs.

    A sampled velocity feedback with zero-order hold goes unstable near 2; the
    paper's K_D on HUBO's light distal links is far beyond (continuous time).
    Greedy: at the worst pose, the joints carrying the fastest mode (their share
    k_j x_j^2 of its energy) are lowered, the main one by the whole excess.
    Returns the K_D used and the largest eig * dt of the requested K_D.
    """
    masses = mass_matrices(model, qs)

    def worst(gain: np.ndarray) -> tuple[float, np.ndarray]:
        best, mode = -1.0, np.zeros(len(gain))
        for m in masses:
            values, vectors = np.linalg.eig(np.linalg.solve(m, np.diag(gain)))
            k = int(np.argmax(np.abs(values)))
            if abs(values[k]) > best:
                best, mode = float(abs(values[k])), np.real(vectors[:, k])
        return best * control_dt, mode

    before, _ = worst(kd)
    out = np.array(kd, dtype=float)
    for _ in range(max_iterations):
        ratio, mode = worst(out)
        ratio /= limit
        if ratio <= 1.0:
            break
        share = out * mode**2
        share = share / max(float(share.max()), 1e-300)
        out = out * (1.02 * ratio) ** (-share)
    return out, before
