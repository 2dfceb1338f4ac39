"""payload on real-like data: the significance of a payload counts the residual's
correlation in time (the delete-a-block jackknife of ``fit.residual_correlation``), a
centre of mass beyond the arm's reach scale is implausible, and "no payload detectable"
is said, recorded and refused by export. The oracles: a simulated log with white noise
(the jackknife agrees with the noise-only covariance), the same log with a slow
unmodelled torque (model error: no payload there), a real 2 kg payload under it (still
found), and the unloaded KUKA LWR4+ logs (no payload, skipped when absent)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hubo_arm.cli import main
from identification.io.provenance import file_sha256
from identification.logs.log_import import import_logs
from identification.logs.measurement import simulate_log, write_columns
from identification.payload.fit import ComLimit, estimate_payload
from identification.payload.inertia import PayloadInertia, attach_payload
from identification.payload.system import reduce_loaded
from tests.test_payload import COLUMNS, FRICTION, NOISE, excitation, true_theta  # noqa: F401

KUKA = Path("/work/shared/data/kuka_lwr4")
KUKA_MAP = ("t=times,q_{joint}=positions[{index}],dq_{joint}=velocities[{index}],"
            "ddq_{joint}=accelerations[{index}],tau_{joint}=torques[{index}]")
BOX = PayloadInertia.point_mass(2.0, [0.02, -0.01, 0.05])


def system_of(hubo, trajectory, payload, folder: Path, seed: int, drift: float):
    """A loaded HUBO log (white torque noise ``NOISE``) plus, per joint, a slow unmodelled
    torque of RMS ``drift`` N m (random sines below 0.3 Hz: model error correlated over
    seconds), folded into the payload's system."""
    model = hubo.model if payload is None else attach_payload(hubo.model, hubo.tool_frame,
                                                              payload)
    rng = np.random.default_rng(seed)
    columns = simulate_log(model, trajectory, hubo.joint_names, rate=200.0, periods=2,
                           torque_noise=NOISE, position_noise=1e-4, friction=FRICTION,
                           rng=rng)
    t = columns["t"]
    for joint in hubo.joint_names:
        f = rng.uniform(0.05, 0.3, 4)
        phase = rng.uniform(0, 2 * np.pi, 4)
        slow = np.sin(2 * np.pi * f[None, :] * t[:, None] + phase).sum(axis=1)
        columns[f"tau_{joint}"] = columns[f"tau_{joint}"] + drift * slow / slow.std()
    path = folder / f"loaded_{seed}.csv"
    write_columns(path, columns)
    return reduce_loaded(hubo.model, import_logs([path], hubo.joint_names).segments, COLUMNS)


def test_white_noise_keeps_the_noise_only_uncertainty(hubo, excitation, tmp_path):  # noqa: F811
    system = system_of(hubo, excitation, BOX, tmp_path, seed=21, drift=0.0)
    found = estimate_payload(hubo.model, system, hubo.tool_frame, true_theta(hubo))
    record = found.extras["residual_correlation"]
    assert record["blocks"] >= 10 and 1.0 <= record["factor"] < 2.5
    assert found.detectable and abs(found.payload.mass - 2.0) < 4 * found.mass_std


def test_slow_model_error_is_no_payload_and_a_real_one_is_still_found(hubo, excitation,  # noqa: F811
                                                                       tmp_path):
    unloaded = system_of(hubo, excitation, None, tmp_path, seed=22, drift=0.3)
    found = estimate_payload(hubo.model, unloaded, hubo.tool_frame, true_theta(hubo))
    factor = found.extras["residual_correlation"]["factor"]
    assert factor > 2  # the slow error is many samples long
    assert not found.detectable
    assert any(line.startswith("no payload detectable at") for line in found.lines())
    assert found.to_dict()["payload_detectable"] is False
    loaded = system_of(hubo, excitation, BOX, tmp_path, seed=23, drift=0.3)
    found = estimate_payload(hubo.model, loaded, hubo.tool_frame, true_theta(hubo))
    assert found.detectable and abs(found.payload.mass - 2.0) < 4 * found.mass_std
    assert found.payload.mass > 10 * found.mass_std


def test_a_centre_of_mass_beyond_the_reach_scale_is_not_a_payload(hubo, excitation,  # noqa: F811
                                                                    tmp_path):
    far = PayloadInertia.point_mass(1.0, [0.0, 0.0, 0.9])
    system = system_of(hubo, excitation, far, tmp_path, seed=24, drift=0.0)
    limit = ComLimit(link_extent=0.1, reach=0.2)
    found = estimate_payload(hubo.model, system, hubo.tool_frame, true_theta(hubo),
                             com_limit=limit)
    assert found.mass_seen and found.com_distance > limit.distance
    assert not found.com_plausible and not found.detectable
    assert "beyond the plausible 0.3 m" in found.no_payload_reason()
    near = estimate_payload(hubo.model, system, hubo.tool_frame, true_theta(hubo),
                            com_limit=ComLimit(link_extent=0.1, reach=1.0))
    assert near.detectable


@pytest.mark.skipif(not KUKA.is_dir(), reason="KUKA LWR4+ logs absent")
def test_the_unloaded_kuka_has_no_payload_and_export_refuses_it(tmp_path, capsys):
    urdf = KUKA / "kuka_lwr4.urdf"
    params, payload = tmp_path / "k2.json", tmp_path / "pl.json"
    assert main(["identify", "--robot", str(urdf), "--data", str(KUKA / "measurements_2.npz"),
                 "--columns", KUKA_MAP, "--out", str(params), "--quiet"]) == 0
    capsys.readouterr()
    assert main(["payload", "--params", str(params), "--data",
                 str(KUKA / "measurements_1.npz"), "--columns", KUKA_MAP, "--out",
                 str(payload), "--quiet"]) == 0
    err = capsys.readouterr().err.splitlines()
    said = [line for line in err if "no payload detectable at lwr_7_link" in line]
    assert len(said) == 1 and said[0].startswith("hubo-arm: warning: ")
    record = json.loads(payload.read_text())
    assert record["payload_detectable"] is False and not record["mass_seen"]
    assert record["residual_correlation"]["factor"] > 5
    assert record["robot"] == str(urdf.resolve())
    assert {"path": str(urdf.resolve()), "sha256": file_sha256(urdf)} in record["inputs"]
    code = main(["export", "--params", str(params), "--payload", str(payload), "--out",
                 str(tmp_path / "x.urdf")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and "no payload detectable" in err[-1]
    assert err[-1].startswith("hubo-arm: error: ") and not (tmp_path / "x.urdf").exists()
    code = main(["control", "--params", str(params), "--payload", str(payload), "--duration",
                 "0.5", "--out", str(tmp_path / "ctl")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and "no payload detectable" in err[-1] and "without --payload" in err[-1]
    assert not (tmp_path / "ctl").exists()
