"""The same run given twice under other bytes (another export: %.8g, float32, NPZ) is
refused as identical files are: its samples would count twice and every standard deviation
shrink by sqrt 2. Two runs whose values differ by a sensor's noise are not."""

from __future__ import annotations

import numpy as np
import pytest

from identification.errors import InputError
from identification.logs.log_import import SampleFingerprint, import_logs

JOINTS = ["a", "b"]
N = 2000  # 20 s at 100 Hz


def run(seed: int = 0, noise: float = 0.0) -> np.ndarray:
    """t, q_a, q_b, tau_a, tau_b of one simulated run (noise: N m on the torques)."""
    t = np.arange(N) * 0.01
    rng = np.random.default_rng(seed)
    q = np.column_stack([0.8 * np.sin(0.7 * t), -1.2 + 0.3 * np.cos(1.3 * t)])
    tau = np.column_stack([5 * np.cos(0.7 * t), 0.2 * np.sin(1.3 * t)])
    return np.column_stack([t, q, tau + noise * rng.standard_normal(tau.shape)])


def write(path, table: np.ndarray, fmt: str = "%.17g") -> str:
    np.savetxt(path, table, delimiter=",", fmt=fmt, comments="",
               header="t,q_a,q_b,tau_a,tau_b")
    return str(path)


def test_another_export_of_one_run_is_refused(tmp_path):
    table = run()
    full = write(tmp_path / "run.csv", table)
    short = write(tmp_path / "run_8g.csv", table, "%.8g")
    assert open(full).read() != open(short).read()  # other bytes
    with pytest.raises(InputError, match=r"run_8g.csv: the same samples as .*run.csv \(t = 0 "
                                         r"to 19.99 s.*would count twice"):
        import_logs([full, short], JOINTS)
    npz = tmp_path / "run32.npz"
    np.savez(npz, t=table[:, 0], q_a=table[:, 1].astype(np.float32),
             q_b=table[:, 2].astype(np.float32), tau_a=table[:, 3].astype(np.float32),
             tau_b=table[:, 4].astype(np.float32))
    with pytest.raises(InputError, match="run32.npz: the same samples as"):
        import_logs([full, str(npz)], JOINTS)
    # overlapping windows of two exports share samples; disjoint ones do not
    with pytest.raises(InputError, match=r"t = 8.* to 10 s"):
        import_logs([f"{full}@0:10", f"{short}@8:"], JOINTS)
    logs = import_logs([f"{full}@0:10", f"{short}@10.005:"], JOINTS)
    assert logs.summary["n_files"] == 2
    # windows of one file that touch (@0:10.005 and @10.005:, no row stamped there) split it
    logs = import_logs([f"{full}@0:10.005", f"{full}@10.005:"], JOINTS)
    assert sum(f["rows_in_window"] for f in logs.files) == N
    with pytest.raises(InputError, match="the same samples would count twice"):
        import_logs([f"{full}@0:10.5", f"{full}@10:"], JOINTS)


def test_two_runs_differing_by_sensor_noise_are_kept(tmp_path):
    # the same motion, torques with 0.01 N m of noise: 2e-3 of the 5 N m range
    a = write(tmp_path / "a.csv", run(seed=1, noise=0.01))
    b = write(tmp_path / "b.csv", run(seed=2, noise=0.01))
    assert import_logs([a, b], JOINTS).summary["n_files"] == 2


def test_fingerprint_compares_stamps_and_values():
    table = run()
    t, q, tau = table[:, 0], table[:, 1:3], table[:, 3:]
    fingerprint = SampleFingerprint.of("x", t, [q, tau], 0.01)
    assert fingerprint.t.shape[0] == 512 and fingerprint.values.shape == (512, 4)
    assert fingerprint.shared_span(t, [q, tau]) == (0.0, pytest.approx(19.99))
    assert fingerprint.shared_span(t + 0.005, [q, tau]) is None  # half a step off
    moved = tau.copy()
    moved[:, 1] += 1e-3  # tau_b off by 1e-3 N m, 5e-3 of its 0.2 N m range: not rounding
    assert fingerprint.shared_span(t, [q, moved]) is None
    assert fingerprint.shared_span(t[1500:], [q[1500:], tau[1500:]]) == pytest.approx(
        (15.0, 19.99))
    assert fingerprint.shared_span(t[:3] + 100, [q[:3], tau[:3]]) is None  # no overlap


def test_position_jumps_allow_for_the_logs_own_noise():
    """At 500 Hz a motion at 99 % of a 2 rad/s limit with 1 mrad of encoder noise steps up
    to 4 mrad + 6 x 1.4 mrad of noise: not a jump; a 0.05 rad glitch still is, and the
    noise estimate itself is the noise's (second differences, robust to the glitch)."""
    from identification.logs.log_import import position_jumps, step_noise

    rng = np.random.default_rng(5)
    t = np.arange(5000) / 500.0
    q = 0.99 * 2.0 / (2 * np.pi * 0.5) * np.sin(2 * np.pi * 0.5 * t)  # peak speed 1.98 rad/s
    noisy = q + 1e-3 * rng.standard_normal(t.shape)
    assert step_noise(noisy) == pytest.approx(np.sqrt(2) * 1e-3, rel=0.1)
    rows = np.arange(t.shape[0])
    assert position_jumps(t, noisy[:, None], rows, ["a"], [2.0], "log.csv", "line") == []
    glitched = noisy.copy()
    glitched[2500] += 0.05
    found = position_jumps(t, glitched[:, None], rows, ["a"], [2.0], "log.csv", "line")
    assert len(found) == 1 and found[0]["time"] == pytest.approx(t[2500])
