"""payload, like identify, counts a log's own samples: resampled at ``--rate`` above the
log's own rate, the interpolated rows are not independent, so the payload's standard
deviations stay those of the log at its own rate (and the file is warned about)."""

from __future__ import annotations

import numpy as np
import pytest

from hubo_arm.stages.identify import run_identify
from hubo_arm.stages.payload import run_payload
from identification.logs.measurement import JointFriction, simulate_log, write_columns
from identification.payload.inertia import PayloadInertia, attach_payload
from identification.trajectories.fourier import (
    FourierTrajectory,
    coefficients_from_free,
    rest_basis,
)

RATE = 100.0  # Hz, the logs' own
POINT = PayloadInertia.point_mass(1.0, [0.02, -0.01, 0.05])  # kg, m in the tool frame
GIVEN = {"friction_model": "viscous"}  # as simulated


@pytest.fixture(scope="module")
def logs(hubo, tmp_path_factory):
    """An unloaded and a loaded 100 Hz log of the same excitation, each written with dq_ and
    ddq_ (``full``: measured derivatives) and with positions only (``q``)."""
    folder = tmp_path_factory.mktemp("payload_upsampling")
    n = hubo.nv
    rng = np.random.default_rng(21)
    a, b = coefficients_from_free(0.3 * rng.standard_normal(n * 8), rest_basis(5), n)
    trajectory = FourierTrajectory(0.5 * (hubo.q_exc_lower + hubo.q_exc_upper), a, b,
                                   2 * np.pi / 6.0)
    friction = JointFriction(np.full(n, 0.5), np.zeros(n), np.zeros(n))
    paths = {}
    for name, model, seed in (("unloaded", hubo.model, 4),
                              ("loaded", attach_payload(hubo.model, hubo.tool_frame, POINT),
                               5)):
        rng = np.random.default_rng(seed)
        columns = simulate_log(model, trajectory, hubo.joint_names, rate=RATE, periods=2,
                               torque_noise=0.02, position_noise=1e-4, velocity_noise=0.01,
                               friction=friction, rng=rng)
        ddq = trajectory.evaluate(columns["t"])[2] + 0.05 * rng.standard_normal(
            (len(columns["t"]), n))
        full = dict(columns) | {f"ddq_{j}": ddq[:, k] for k, j in enumerate(hubo.joint_names)}
        only_q = {k: v for k, v in columns.items() if not k.startswith("dq_")}
        for kind, cols in (("full", full), ("q", only_q)):
            paths[name, kind] = write_columns(folder / f"{name}_{kind}.csv", cols)
    return folder, paths


@pytest.mark.parametrize("kind, options", [
    ("full", {}),  # measured derivatives: every interpolated row is an equation
    ("q", {"cutoff": 5.0}),  # estimated at a cut-off below the log's own rate
])
def test_upsampling_keeps_the_payload_stds(hubo, logs, kind, options):
    folder, paths = logs
    params = folder / f"params_{kind}.json"
    run_identify(hubo, paths["unloaded", kind], params, warn=lambda _m: None, **GIVEN,
                 **options)
    found = {}
    for rate in (None, 5 * RATE):
        said: list[str] = []
        found[rate] = run_payload(hubo, params, paths["loaded", kind],
                                  folder / f"payload_{kind}_{rate}.json", rate=rate,
                                  warn=said.append)
        resampled = [line for line in said if "resampled at 500 Hz, 5x its own 100 Hz" in line]
        assert len(resampled) == (0 if rate is None else 1), said
    own, up = found[None], found[5 * RATE]
    if kind == "full":  # not decimated: the rows are the upsampled grid's
        assert up.n_samples > 4 * own.n_samples
    # the noise-only stds (the rows' count) and the reported ones (with the jackknife's
    # correlation and the unloaded model's uncertainty) are the log's own
    for name in ("least_squares_noise_std", "com_std"):
        ratio = np.array(getattr(up, name)) / np.array(getattr(own, name))
        assert np.all((ratio > 0.8) & (ratio < 1.25)), (name, ratio)
    assert 0.8 < up.mass_std / own.mass_std < 1.25
    # the same payload within its std
    assert abs(up.mass - own.mass) < own.mass_std
    assert abs(up.mass - 1.0) < 4 * up.mass_std
