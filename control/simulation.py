"""Closed-loop simulation: Pinocchio forward dynamics (aba) of the true robot under a controller.

Fixed-step RK4 (1 kHz by default). The controller is sampled at its own period
with zero-order hold on the torque, or, with ``control_dt=None``, evaluated at
every RK4 stage with theta_hat integrated along the state (continuous time).
Optional plant effects: viscous and Coulomb friction with a constant offset, a
point-mass payload added to a link at a given time, and Gaussian measurement
noise on what the controller sees (rotor inertia is the plant model's
``armature``, which ``aba`` uses). Joint position and velocity limits are checked
at every step (:class:`JointLimits`); ``stop_at_limit`` ends the run at the first
violation. Units: s, rad, rad/s, N m, kg, m.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from control.slotine_li import SlotineLiController
from control.trajectories import Trajectory, sample

CHECK_EVERY = 10  # steps between divergence checks


@dataclass(frozen=True)
class Friction:
    """Joint friction of the plant: tau_f = viscous qd + coulomb sign(qd) + offset
    (N m s/rad, N m, N m); ``offset`` None means zero."""

    viscous: np.ndarray
    coulomb: np.ndarray
    offset: np.ndarray | None = None

    def torque(self, qd: np.ndarray) -> np.ndarray:
        """Friction torque (N m) opposing the motion (plus the constant offset)."""
        out = self.viscous * qd + self.coulomb * np.sign(qd)
        return out if self.offset is None else out + self.offset


@dataclass(frozen=True)
class JointLimits:
    """Position range (rad) and speed limit (rad/s) per joint, checked at every step."""

    q_lower: np.ndarray
    q_upper: np.ndarray
    v_max: np.ndarray

    def outside(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Boolean arrays (same shape as q): position outside its range, speed over its limit."""
        return (q < self.q_lower) | (q > self.q_upper), np.abs(qd) > self.v_max


@dataclass(frozen=True)
class LimitReport:
    """Joint-limit violations of one run: integration steps (states) outside the limits."""

    position_count: np.ndarray  # (n,) states with the joint outside its range
    velocity_count: np.ndarray  # (n,) states with the joint faster than its limit
    first_time: float | None  # s, the first state outside any limit (None: never)
    first_joint: int | None
    first_kind: str | None  # "position" or "velocity"
    first_value: float | None  # rad or rad/s at that state
    first_limit: float | None  # the limit crossed (rad or rad/s)
    stopped: bool  # the run ended at the first violation (stop_at_limit)

    @property
    def total(self) -> int:
        """All violating (joint, state) pairs, position and velocity."""
        return int(self.position_count.sum() + self.velocity_count.sum())

    def message(self, names: list[str] | None = None) -> str:
        """One line saying where the first violation was (or that there was none)."""
        if self.first_time is None:
            return "no joint limit violated"
        unit = "rad" if self.first_kind == "position" else "rad/s"
        what = "position" if self.first_kind == "position" else "speed"
        value, limit = float(self.first_value), float(self.first_limit)
        digits = 4  # enough digits to show the two apart
        while digits < 12 and f"{value:.{digits}g}" == f"{limit:.{digits}g}":
            digits += 1
        return (f"{_joint_label(names, self.first_joint)} {what} {value:.{digits}g} {unit} "
                f"beyond its limit {limit:.{digits}g} {unit} at t = {self.first_time:.3f} s")


def limit_report(
    t: np.ndarray, q: np.ndarray, qd: np.ndarray, limits: JointLimits, stopped: bool = False
) -> LimitReport:
    """Count the states (rows of q, qd) outside ``limits`` per joint and find the first."""
    bad_q, bad_v = limits.outside(q, qd)
    any_bad = bad_q.any(axis=1) | bad_v.any(axis=1)
    first = {"first_time": None, "first_joint": None, "first_kind": None,
             "first_value": None, "first_limit": None}
    if any_bad.any():
        k = int(np.argmax(any_bad))
        if bad_q[k].any():
            j = int(np.argmax(bad_q[k]))
            limit = limits.q_lower[j] if q[k, j] < limits.q_lower[j] else limits.q_upper[j]
            first.update(first_kind="position", first_value=float(q[k, j]),
                         first_limit=float(limit))
        else:
            j = int(np.argmax(bad_v[k]))
            first.update(first_kind="velocity", first_value=float(qd[k, j]),
                         first_limit=float(np.copysign(limits.v_max[j], qd[k, j])))
        first.update(first_time=float(t[k]), first_joint=j)
    return LimitReport(position_count=bad_q.sum(axis=0), velocity_count=bad_v.sum(axis=0),
                       stopped=stopped, **first)


@dataclass(frozen=True)
class Payload:
    """A point mass (kg) rigidly attached at ``position`` (m, in the frame of joint ``joint_id``)
    from ``time`` (s) on; ``joint_id`` 0 means the last joint."""

    mass: float
    time: float
    position: np.ndarray = field(default_factory=lambda: np.zeros(3))
    joint_id: int = 0


def with_point_mass(model: pin.Model, payload: Payload) -> pin.Model:
    """A copy of ``model`` whose link ``payload.joint_id`` carries the payload's mass."""
    if not np.isfinite(payload.mass) or payload.mass < 0:
        raise ValueError(f"payload mass must be a finite value >= 0 kg, got {payload.mass}")
    out = model.copy()
    jid = payload.joint_id or model.njoints - 1
    point = pin.Inertia(float(payload.mass), np.asarray(payload.position, dtype=float),
                        np.zeros((3, 3)))
    out.inertias[jid] = out.inertias[jid] + point
    return out


@dataclass
class SimulationResult:
    """Time series of one run, each row one integration step (t has N + 1 entries)."""

    t: np.ndarray  # (N+1,) s
    q: np.ndarray  # (N+1, n) rad
    qd: np.ndarray  # (N+1, n) rad/s
    q_d: np.ndarray  # (N+1, n) rad, desired
    qd_d: np.ndarray  # (N+1, n) rad/s, desired
    tau: np.ndarray  # (N+1, n) N m, applied (held) torque from t on
    theta_hat: np.ndarray  # (N+1, p) adapted parameters
    s: np.ndarray  # (N+1, n) rad/s, sliding variable of the true state
    saturation_count: np.ndarray  # (n,) controller samples with that joint saturated
    controller_steps: int
    limits: LimitReport | None = None  # joint-limit violations (when limits were given)

    def arrays(self) -> dict[str, np.ndarray]:
        """The time series as a dict of arrays (the NPZ content)."""
        return {k: getattr(self, k) for k in ("t", "q", "qd", "q_d", "qd_d", "tau",
                                               "theta_hat", "s")}


def _joint_label(names: list[str] | None, j: int) -> str:
    return names[j] if names is not None else f"joint {j + 1}"


def _check_state(
    t: float, q: np.ndarray, qd: np.ndarray, qd_limit: np.ndarray, names: list[str] | None
) -> None:
    """Raise ValueError naming the time and joint if the state is non-finite or runs away."""
    bad_q = ~np.isfinite(q)
    bad_v = ~np.isfinite(qd) | (np.abs(qd) > qd_limit)
    if not (bad_q.any() or bad_v.any()):
        return
    j = int(np.argmax(bad_q | bad_v))
    if not np.isfinite(q[j]) or not np.isfinite(qd[j]):
        what = "state is not finite"
    else:
        what = f"velocity {qd[j]:.3g} rad/s exceeds {qd_limit[j]:.3g} rad/s"
    raise ValueError(
        f"simulation diverged at t = {t:.3f} s: {_joint_label(names, j)} {what}; "
        "lower the gains, the trajectory speed, or the time step"
    )


class _QuickStateCheck:
    """A cheap test that the state is finite and within the velocity limit; when it
    fails, :func:`_check_state` decides exactly (and names the joint)."""

    def __init__(self, n: int, qd_limit: np.ndarray) -> None:
        self.qd_limit = qd_limit
        self.total, self.speed = np.empty(n), np.empty(n)
        self.finite, self.slow = np.empty(n, dtype=bool), np.empty(n, dtype=bool)
        self.all_true = np.ones(n, dtype=bool).tobytes()

    def __call__(self, q: np.ndarray, qd: np.ndarray) -> bool:
        """True if q + qd is finite and |qd| <= qd_limit on every joint."""
        np.isfinite(np.add(q, qd, out=self.total), out=self.finite)
        np.less_equal(np.abs(qd, out=self.speed), self.qd_limit, out=self.slow)
        np.logical_and(self.finite, self.slow, out=self.finite)
        return self.finite.tobytes() == self.all_true


class _LimitCheck:
    """A cheap per-step test that a state is inside the joint limits."""

    def __init__(self, n: int, limits: JointLimits) -> None:
        self.limits = limits
        self.speed = np.empty(n)
        self.ok, self.tmp = np.empty(n, dtype=bool), np.empty(n, dtype=bool)
        self.all_true = np.ones(n, dtype=bool).tobytes()

    def __call__(self, q: np.ndarray, qd: np.ndarray) -> bool:
        """True if every joint is inside its range and under its speed limit."""
        lim = self.limits
        np.greater_equal(q, lim.q_lower, out=self.ok)
        np.logical_and(self.ok, np.less_equal(q, lim.q_upper, out=self.tmp), out=self.ok)
        np.less_equal(np.abs(qd, out=self.speed), lim.v_max, out=self.tmp)
        np.logical_and(self.ok, self.tmp, out=self.ok)
        return self.ok.tobytes() == self.all_true


def simulate(
    model: pin.Model,
    controller: SlotineLiController,
    trajectory: Trajectory,
    duration: float,
    dt: float = 1e-3,
    control_dt: float | None = 1e-3,
    q0: np.ndarray | None = None,
    qd0: np.ndarray | None = None,
    friction: Friction | None = None,
    payload: Payload | None = None,
    noise_std: tuple[float, float] = (0.0, 0.0),
    rng: np.random.Generator | None = None,
    qd_limit: np.ndarray | None = None,
    joint_names: list[str] | None = None,
    progress: Callable[[str], None] | None = None,
    limits: JointLimits | None = None,
    stop_at_limit: bool = False,
) -> SimulationResult:
    """Simulate ``model`` (the true plant) under ``controller`` tracking ``trajectory``.

    ``duration``, ``dt`` and ``control_dt`` in s (``control_dt`` a multiple of
    ``dt``; ``None`` = continuous-time controller). ``q0``/``qd0``: initial state
    (default: on the desired trajectory at t = 0). ``noise_std``: (rad, rad/s)
    standard deviations of the measurement noise, drawn from ``rng``.
    ``qd_limit`` (rad/s, default 1000): beyond it the run counts as diverged and
    a ValueError names the time and joint; nothing non-finite is returned.
    ``controller.step`` must return a new torque array on each call (the run keeps
    the arrays it is given; :class:`SlotineLiController` does so). ``limits``:
    every state is checked against them and the result's ``limits`` counts the
    violations per joint; with ``stop_at_limit`` the run ends at the first state
    outside them (the result then ends there, ``limits.stopped`` is True).
    """
    if stop_at_limit and limits is None:
        raise ValueError("stop_at_limit needs the joint limits")
    if control_dt is None and getattr(controller, "composite", None) is not None:
        raise ValueError("composite adaptation needs a sampled controller (control_dt)")
    n = model.nv
    steps, hold = step_counts(duration, dt, control_dt, noise_std, rng)
    noise_q, noise_qd = (float(x) for x in noise_std)
    qd_limit = np.full(n, 1000.0) if qd_limit is None else np.asarray(qd_limit, dtype=float)
    t = np.arange(steps + 1) * dt
    fine, q, qd = _desired_and_initial(trajectory, steps, dt, n, q0, qd0)
    q_des, qd_des, qdd_des = (a[::2] for a in fine)

    plant = model
    plant_data = plant.createData()
    switch_step = steps + 1
    if payload is not None:
        switch_step = int(np.ceil(payload.time / dt - 1e-9))
        loaded = with_point_mass(model, payload)

    out_x = np.empty((steps + 1, 2 * n))  # rows [q, qd]: the controller takes them stacked
    out_q, out_qd = out_x[:, :n], out_x[:, n:]
    x_des = np.hstack([q_des, qd_des])
    taus: list[np.ndarray] = []  # torque applied over each step (held arrays repeat)
    out_theta = np.empty((steps + 1, controller.n_theta))
    out_q[0], out_qd[0] = q, qd
    x, q, qd = out_x[0], out_q[0], out_qd[0]  # the state lives in the output rows (no copy)
    fric = None if friction is None else friction.torque
    # step-size factors as vectors: vector * vector is cheaper than scalar * vector in numpy
    factors = tuple(np.full(n, c) for c in (dt, 0.5 * dt, dt / 6.0, 0.25 * dt * dt,
                                            dt * dt / 6.0))
    rk4 = _held_rk4(n, factors)
    control_step = controller.step
    # the stacked fast path is the same law; a subclass overriding step() keeps its own
    stacked = (type(controller).step is SlotineLiController.step and noise_q == 0
               and noise_qd == 0)
    step_stacked = controller.step_stacked if stacked else None
    dt_control = hold * dt
    tau = np.zeros(n)
    quick_check = _QuickStateCheck(n, qd_limit)
    stop_check = _LimitCheck(n, limits) if stop_at_limit else None
    stopped = False
    report_every = max(1, steps // 10) if progress is not None else steps + 1
    rows = zip(range(steps), x_des[:-1], qdd_des[:-1], out_x[1:], out_q[1:], out_qd[1:],
               out_theta[:-1], strict=True)
    # a diverging run overflows (inf, nan) before the state check sees it: no numpy
    # warnings then, the check names the time and joint
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        for k, x_d, qdd_d, x_next, q_next, qd_next, theta_row in rows:  # iterating: cheap views
            if k == switch_step:
                plant, plant_data = loaded, loaded.createData()
            if k % CHECK_EVERY == 0 and not quick_check(q, qd):
                _check_state(t[k], q, qd, qd_limit, joint_names)
            theta_row[...] = controller.theta_hat
            if hold:
                if k % hold == 0 and stacked:
                    tau, _ = step_stacked(q, qd, x, x_d, qdd_d, dt_control)
                elif k % hold == 0:
                    qm, qdm = q, qd
                    if noise_q > 0:
                        qm = q + rng.normal(0.0, noise_q, n)
                    if noise_qd > 0:
                        qdm = qd + rng.normal(0.0, noise_qd, n)
                    tau, _ = control_step(qm, qdm, x_d[:n], x_d[n:], qdd_d, dt_control)
                taus.append(tau)  # a fresh array from the controller: no copy needed
                rk4(plant, plant_data, x, q, qd, tau, fric, q_next, qd_next)
            else:
                q_new, qd_new, tau = _continuous_rk4_step(plant, plant_data, controller, friction,
                                                          fine, k, q, qd, dt)
                q_next[...], qd_next[...] = q_new, qd_new
                taus.append(tau)
            x, q, qd = x_next, q_next, qd_next
            if stop_check is not None and not stop_check(q, qd):
                stopped, steps = True, k + 1
                break
            if (k + 1) % report_every == 0:
                progress(f"simulated {t[k + 1]:.2f} / {t[-1]:.2f} s")
    _check_state(t[steps], q, qd, qd_limit, joint_names)
    out_theta[steps] = controller.theta_hat
    taus.append(taus[-1] if steps else tau)
    m = steps + 1  # rows kept: all of them, or up to the first state outside the limits
    return _result(controller, t[:m], out_q[:m], out_qd[:m], q_des[:m], qd_des[:m],
                   np.array(taus, dtype=float).reshape(m, n), out_theta[:m], limits, stopped)


def _desired_and_initial(
    trajectory: Trajectory, steps: int, dt: float, n: int,
    q0: np.ndarray | None, qd0: np.ndarray | None,
) -> tuple[tuple[np.ndarray, np.ndarray, np.ndarray], np.ndarray, np.ndarray]:
    """The desired (q, qd, qdd) at every half step (rad, rad/s, rad/s^2) and the
    initial state (default: on the desired trajectory at t = 0); ValueError on a
    wrong-sized initial state."""
    fine = sample(trajectory, np.arange(2 * steps + 1) * (0.5 * dt), n)
    q = np.array(fine[0][0] if q0 is None else q0, dtype=float)
    qd = np.array(fine[1][0] if qd0 is None else qd0, dtype=float)
    if q.shape != (n,) or qd.shape != (n,):
        raise ValueError(f"initial state must have {n} joint values")
    return fine, q, qd


def _result(
    controller: SlotineLiController, t: np.ndarray, q: np.ndarray, qd: np.ndarray,
    q_des: np.ndarray, qd_des: np.ndarray, tau: np.ndarray, theta: np.ndarray,
    limits: JointLimits | None, stopped: bool,
) -> SimulationResult:
    """The run's time series with its sliding variable and limit report; ValueError
    naming the first time with a non-finite state, torque or parameter."""
    q, qd = np.ascontiguousarray(q), np.ascontiguousarray(qd)
    if not (np.isfinite(q).all() and np.isfinite(qd).all() and
            np.isfinite(tau).all() and np.isfinite(theta).all()):
        k = int(np.argmax(~np.isfinite(np.hstack([q, qd, tau, theta])).any(1)))
        raise ValueError(f"simulation diverged at t = {t[k]:.3f} s: non-finite state or torque")
    e = q - q_des
    lam = controller.lam
    s = qd - qd_des + (e * lam if lam.ndim == 1 else e @ lam.T)
    return SimulationResult(
        t=t, q=q, qd=qd, q_d=q_des, qd_d=qd_des, tau=tau, theta_hat=theta,
        s=s, saturation_count=controller.saturation_count.copy(),
        controller_steps=controller.steps,
        limits=None if limits is None else limit_report(t, q, qd, limits, stopped),
    )


def step_counts(
    duration: float, dt: float, control_dt: float | None, noise_std: tuple[float, float],
    rng: np.random.Generator | None,
) -> tuple[int, int]:
    """Number of integration steps and of steps per controller sample (0: continuous);
    ValueError on inconsistent timing or unseeded noise."""
    if not (np.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be > 0 s, got {duration}")
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"time step must be > 0 s, got {dt}")
    noisy = noise_std[0] > 0 or noise_std[1] > 0
    if control_dt is None:
        hold = 0
        if noisy:
            raise ValueError("measurement noise needs a sampled controller (control_dt)")
    else:
        hold = int(round(control_dt / dt))
        if hold < 1 or abs(hold * dt - control_dt) > 1e-9 * max(control_dt, 1.0):
            raise ValueError(f"control period {control_dt} s must be a multiple of the "
                             f"integration step {dt} s")
    if noisy and rng is None:
        raise ValueError("measurement noise needs a seeded numpy Generator (rng)")
    return int(round(duration / dt)), hold


def _held_rk4(
    n: int, factors: tuple[np.ndarray, ...]
) -> Callable[..., None]:
    """RK4 on (q, qd) with the torque held over the step, as a function
    ``rk4(plant, plant_data, q, qd, tau, fric, q_out, qd_out)`` writing the new state
    (rad, rad/s) into ``q_out``, ``qd_out``.

    The position stages are written with v2 = qd + h/2 a1 etc. substituted (same
    result, fewer array operations); every operation writes in place into (n,)
    arrays allocated here once. ``factors``: h, h/2, h/6, h^2/4, h^2/6 as (n,) vectors.
    """
    h, h2, h6, hh4, hh6 = factors
    # stage 2 and 4 start from x = [q, qd]: one addition of stacked (2 n,) arrays each
    step2, x2, step4, x4 = np.empty((4, 2 * n))
    (hq, hv2), (q2, v2), (hq4, hv4), (q4, v4) = (a.reshape(2, n) for a in (step2, x2, step4, x4))
    q3, v3, a23, a123, tmp = np.empty((5, n))
    aba, add, mul = pin.aba, np.add, np.multiply

    def rk4(
        plant: pin.Model, plant_data: pin.Data, x: np.ndarray, q: np.ndarray, qd: np.ndarray,
        tau: np.ndarray, fric: Callable[[np.ndarray], np.ndarray] | None,
        q_out: np.ndarray, qd_out: np.ndarray,
    ) -> None:
        a1 = aba(plant, plant_data, q, qd, tau if fric is None else tau - fric(qd))
        mul(h2, qd, out=hq)
        mul(h2, a1, out=hv2)
        add(x, step2, out=x2)  # q2 = q + h/2 qd, v2 = qd + h/2 a1
        a2 = aba(plant, plant_data, q2, v2, tau if fric is None else tau - fric(v2))
        add(q2, mul(hh4, a1, out=tmp), out=q3)
        add(qd, mul(h2, a2, out=tmp), out=v3)
        a3 = aba(plant, plant_data, q3, v3, tau if fric is None else tau - fric(v3))
        mul(h, v3, out=hq4)
        mul(h, a3, out=hv4)
        add(x, step4, out=x4)  # q4 = q + h v3, v4 = qd + h a3
        a4 = aba(plant, plant_data, q4, v4, tau if fric is None else tau - fric(v4))
        add(a2, a3, out=a23)
        add(a1, a23, out=a123)
        add(add(q2, hq, out=q_out), mul(hh6, a123, out=tmp), out=q_out)
        add(add(a123, a23, out=tmp), a4, out=tmp)
        add(qd, mul(h6, tmp, out=tmp), out=qd_out)

    return rk4


def _continuous_rk4_step(
    plant: pin.Model,
    plant_data: pin.Data,
    controller: SlotineLiController,
    friction: Friction | None,
    fine: tuple[np.ndarray, np.ndarray, np.ndarray],
    k: int,
    q: np.ndarray,
    qd: np.ndarray,
    dt: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """RK4 on (q, qd, theta_hat) with the controller evaluated at each stage."""
    q_f, qd_f, qdd_f = fine

    def deriv(i: int, qq: np.ndarray, vv: np.ndarray, th: np.ndarray, first: bool):
        tau, th_dot, _ = controller.law(qq, vv, q_f[i], qd_f[i], qdd_f[i], theta=th)
        tau = controller.saturate(tau, count=first)
        applied = tau if friction is None else tau - friction.torque(vv)
        return pin.aba(plant, plant_data, qq, vv, applied).copy(), th_dot, tau

    th = controller.theta_hat
    h2 = 0.5 * dt
    a1, t1, tau = deriv(2 * k, q, qd, th, True)
    a2, t2, _ = deriv(2 * k + 1, q + h2 * qd, qd + h2 * a1, th + h2 * t1, False)
    v2 = qd + h2 * a1
    v3 = qd + h2 * a2
    a3, t3, _ = deriv(2 * k + 1, q + h2 * v2, v3, th + h2 * t2, False)
    v4 = qd + dt * a3
    a4, t4, _ = deriv(2 * k + 2, q + dt * v3, v4, th + dt * t3, False)
    q_new = q + dt / 6.0 * (qd + 2.0 * (v2 + v3) + v4)
    qd_new = qd + dt / 6.0 * (a1 + 2.0 * (a2 + a3) + a4)
    controller.theta_hat = controller.project(th + dt / 6.0 * (t1 + 2.0 * (t2 + t3) + t4))
    controller.steps += 1
    return q_new, qd_new, tau
