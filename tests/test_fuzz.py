"""Property-based tests of the readers: any input ends in a valid result or one ValueError.

Each reader (data CSV, data NPZ, trajectory JSON, params JSON, URDF) gets at least
1 000 generated files, from near-valid ones with one field broken to arbitrary bytes.
The property: the reader returns a result that passes its own invariants, or raises
one ValueError (HuboArmError is one) with a one-line message; never another
exception. Derandomized (the same cases on every run) and without an example
database, so a run is reproducible.
"""

from __future__ import annotations

import copy
import json
import math
import tempfile
import zlib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hubo_arm.params_file import read_params
from hubo_arm.robot import load_robot
from identification.logs.data import ExperimentData, read_data
from identification.logs.data_limits import limit_warnings
from identification.regressor.base_parameters import compute_base_parameters
from identification.regressor.observation import ColumnSet
from identification.trajectories.fourier import limit_violations, load_trajectory
from identification.urdf.checks import check_urdf

CASES = 1000
FUZZ = settings(
    max_examples=CASES,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                           HealthCheck.filter_too_much],
)

TWO_LINK = """<?xml version="1.0"?>
<robot name="two">
  <link name="base"/>
  <joint name="j1" type="{type1}">
    <parent link="base"/><child link="l1"/>
    <origin xyz="{origin}" rpy="0 0 0"/><axis xyz="{axis}"/>
    <limit lower="{lower}" upper="{upper}" velocity="{velocity}" effort="{effort}"/>{mimic}
  </joint>
  <link name="l1">
    <inertial><origin xyz="0.1 0 0" rpy="0 0 0"/><mass value="{mass}"/>
      <inertia ixx="{ixx}" ixy="{ixy}" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/></inertial>
    <visual><geometry><box size="0.1 0.1 0.1"/></geometry></visual>
  </link>
  <joint name="j2" type="{type2}">
    <parent link="{parent2}"/><child link="l2"/>
    <origin xyz="0.2 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.5" upper="1.5" velocity="2" effort="10"/>
  </joint>
  <link name="l2">
    <inertial><origin xyz="0.1 0 0" rpy="0 0 0"/><mass value="0.5"/>
      <inertia ixx="0.005" ixy="0" ixz="0" iyy="0.005" iyz="0" izz="0.005"/></inertial>
  </link>{extra}
</robot>
"""
VALID_URDF = dict(type1="revolute", origin="0 0 0.1", axis="0 0 1", lower="-1.5", upper="1.5",
                  velocity="2", effort="10", mimic="", mass="1.0", ixx="0.01", ixy="0",
                  iyy="0.01", izz="0.01", type2="revolute", parent2="l1", extra="")


@pytest.fixture(scope="module")
def folder():
    with tempfile.TemporaryDirectory(prefix="hubo-fuzz-") as name:
        yield Path(name)


@pytest.fixture(scope="module")
def two_link(folder):
    path = folder / "two.urdf"
    path.write_text(TWO_LINK.format(**VALID_URDF))
    return load_robot(path)


def outcome(call):
    """The result of ``call()``, or None after one ValueError with a one-line message."""
    try:
        return call()
    except ValueError as exc:
        message = str(exc).strip()
        assert message, f"{type(exc).__name__} without a message"
        assert "\n" not in message, f"multi-line message: {message!r}"
        return None


def write(path: Path, payload: bytes | str) -> Path:
    if isinstance(payload, str):
        payload = payload.encode("utf-8", "surrogatepass")  # lone surrogates: invalid UTF-8
    path.write_bytes(payload)
    return path


# ------------------------------------------------------------------------ strategies

NUMBER_TEXT = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-10**30, 10**30).map(str),
    st.sampled_from(["", " ", "nan", "-inf", "abc", '"1.5"', "1e999", "--1", "0x10", "1;2", "é"]),
    st.text(max_size=4),
)
COLUMN_NAMES = ["t", "q_a", "q_b", "dq_a", "dq_b", "ddq_a", "ddq_b", "tau_a", "tau_b", "x"]
JSON_LEAF = st.one_of(st.none(), st.booleans(), st.floats(), st.integers(-10**400, 10**400),
                      st.text(max_size=3))
JSON_VALUE = st.recursive(
    JSON_LEAF,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=3), inner,
                                                                max_size=3),
    max_leaves=12,
)


@st.composite
def csv_texts(draw) -> str | bytes:
    kind = draw(st.integers(0, 9))
    if kind == 0:
        return draw(st.binary(max_size=120))
    if kind <= 4:  # near valid: proper columns, increasing time, some values broken
        names = draw(st.lists(st.sampled_from(COLUMN_NAMES), min_size=1, max_size=7))
        names = ["t", *names] if draw(st.booleans()) else names
        n_rows = draw(st.integers(0, 6))
        rows = []
        for k in range(n_rows):
            values = [repr(float(k)) if name == "t" else repr(draw(st.floats(-10, 10)))
                      for name in names]
            if draw(st.integers(0, 5)) == 0 and values:
                values[draw(st.integers(0, len(values) - 1))] = draw(NUMBER_TEXT)
            rows.append(",".join(values))
        separator = ","
    else:
        names = draw(st.lists(st.one_of(st.sampled_from(COLUMN_NAMES), st.text(max_size=5)),
                              max_size=8))
        rows = [",".join(draw(st.lists(NUMBER_TEXT, max_size=9)))
                for _ in range(draw(st.integers(0, 5)))]
        separator = draw(st.sampled_from([",", ";", "\t", ", "]))
    if draw(st.booleans()):
        names = [f'"{n}"' for n in names]
    text = separator.join(names) + "\n" + "\n".join(r.replace(",", separator) for r in rows)
    if draw(st.booleans()):
        text = "\ufeff" + text
    if draw(st.integers(0, 4)) == 0:
        text += "\n\n"
    return text


ARRAY_DTYPES = [np.float64, np.float32, np.int64, np.bool_, np.complex128, "<U3", object]
NPZ_KEYS = st.lists(st.one_of(st.sampled_from(COLUMN_NAMES), st.text(max_size=4)), max_size=6,
                    unique=True)
NPZ_ARRAY = st.tuples(st.sampled_from(ARRAY_DTYPES), st.integers(0, 5), st.integers(0, 2**16),
                      st.integers(0, 6))
NPZ_DAMAGE = st.tuples(st.integers(0, 6), st.floats(0, 1), st.binary(max_size=64))


@st.composite
def npz_payloads(draw, folder: Path) -> bytes:
    n = draw(st.integers(0, 6))
    arrays = {}
    for key in draw(NPZ_KEYS):
        dtype, shape_kind, seed, nan_kind = draw(NPZ_ARRAY)
        shape = [(n,), (n,), (n,), (n + 1,), (), (n, 2)][shape_kind]
        values = np.random.default_rng(seed).uniform(-1e3, 1e3, int(np.prod(shape)))
        if key == "t":
            values = np.arange(values.size, dtype=float)
        if dtype is object:
            array = np.array(list(values) + [None], dtype=object)
        else:
            array = values.reshape(shape).astype(dtype)
        if dtype == np.float64 and nan_kind < 2 and array.size:
            array.flat[0] = (math.nan, math.inf)[nan_kind]
        arrays[key.replace("/", "_") or "k"] = array
    path = folder / "payload.npz"
    with open(path, "wb") as handle:
        np.savez(handle, **arrays)
    payload = path.read_bytes()
    damage, where, junk = draw(NPZ_DAMAGE)
    k = int(where * (len(payload) - 1))
    if damage == 0:  # truncated
        payload = payload[:k]
    elif damage == 1:  # one byte changed
        payload = payload[:k] + bytes([(payload[k] + 1) % 256]) + payload[k + 1:]
    elif damage == 2:
        payload = junk
    return payload


@st.composite
def trajectory_objects(draw):
    n = draw(st.integers(1, 3))
    harmonics = draw(st.integers(1, 3))
    floats = st.floats(-2, 2)
    omega = draw(st.one_of(st.floats(0.2, 5), JSON_LEAF))
    obj = {
        "harmonics": harmonics,
        "omega_f": omega,
        "q0": draw(st.lists(floats, min_size=n, max_size=n)),
        "a": [draw(st.lists(floats, min_size=n, max_size=n)) for _ in range(harmonics)],
        "b": [draw(st.lists(floats, min_size=n, max_size=n)) for _ in range(harmonics)],
        "joint_names": [f"j{k}" for k in range(n)],
    }
    if draw(st.booleans()) and isinstance(omega, float) and omega > 0:
        obj["period"] = 2 * math.pi / omega
    for key in draw(st.lists(st.sampled_from(sorted(obj) + ["period"]), max_size=3)):
        action = draw(st.integers(0, 2))
        if action == 0:
            obj.pop(key, None)
        else:
            obj[key] = draw(JSON_VALUE)
    return obj


def valid_params(robot, seed: int = 0) -> dict:
    """A consistent params.json for ``robot`` (random standard parameters)."""
    columns = ColumnSet()
    base = compute_base_parameters(robot.model, robot.q_lower, robot.q_upper, columns, seed=seed)
    theta = np.random.default_rng(seed).standard_normal(10 * robot.nv)
    values = base.project(theta)
    return {
        "robot": str(robot.urdf_path),
        "joint_names": robot.joint_names,
        "method": "ols",
        "column_names": columns.names(robot.nv),
        "base_indices": [int(i) for i in base.base_indices],
        "base_parameters": [{"name": name, "value": float(v), "std": 0.1}
                            for name, v in zip(base.names, values, strict=True)],
        "standard_estimate": theta.tolist(),
        "seed": seed,
    }


@st.composite
def params_objects(draw, template: dict):
    obj = copy.deepcopy(template)
    for _ in range(draw(st.integers(0, 3))):
        key = draw(st.sampled_from(sorted(obj)))
        action = draw(st.integers(0, 4))
        if action == 0:
            del obj[key]
        elif action == 1:
            obj[key] = draw(JSON_VALUE)
        elif isinstance(obj[key], list) and obj[key]:
            k = draw(st.integers(0, len(obj[key]) - 1))
            if action == 2:
                del obj[key][k]
            elif isinstance(obj[key][k], dict):
                field = draw(st.sampled_from(["name", "value", "std"]))
                obj[key][k][field] = draw(JSON_VALUE)
            else:
                obj[key][k] = draw(JSON_VALUE)
        if not obj:
            break
    return obj


URDF_VALUES = {
    "type1": st.sampled_from(["revolute", "prismatic", "continuous", "fixed", "floating",
                              "planar", "spherical", ""]),
    "type2": st.sampled_from(["revolute", "prismatic", "continuous", "fixed", "x"]),
    "origin": st.sampled_from(["0 0 0.1", "0 0", "nan 0 0", "a b c", "", "1e400 0 0"]),
    "axis": st.sampled_from(["0 0 1", "1 0 0", "0 0 0", "0 0 nan", "1", "0 0 1e-30"]),
    "lower": NUMBER_TEXT, "upper": NUMBER_TEXT, "velocity": NUMBER_TEXT, "effort": NUMBER_TEXT,
    "mimic": st.sampled_from(["", '<mimic joint="j2" multiplier="1"/>', "<mimic/>",
                              '<mimic joint="zz"/>']),
    "mass": NUMBER_TEXT, "ixx": NUMBER_TEXT, "ixy": NUMBER_TEXT, "iyy": NUMBER_TEXT,
    "izz": NUMBER_TEXT,
    "parent2": st.sampled_from(["l1", "l1", "base", "l2", "nowhere"]),
    "extra": st.sampled_from(["", '<link name="l1"/>', '<joint name="j1" type="fixed"/>',
                              '<link name="free"/>', "<!-- c -->", "&x;", "<robot/>"]),
}


@st.composite
def urdf_texts(draw) -> str | bytes:
    kind = draw(st.integers(0, 19))
    if kind == 0:
        return draw(st.binary(max_size=100))
    if kind == 1:
        return draw(st.text(max_size=60))
    fields = dict(VALID_URDF)
    for key in draw(st.lists(st.sampled_from(sorted(URDF_VALUES)), max_size=3, unique=True)):
        fields[key] = draw(URDF_VALUES[key])
    text = TWO_LINK.format(**fields)
    if kind == 2:  # cut anywhere
        text = text[: draw(st.integers(0, len(text)))]
    return text


# ------------------------------------------------------------------------ properties


def _check_data(result: ExperimentData) -> None:
    assert result.n_samples >= 1 and result.q.shape == (result.n_samples, result.n_joints)
    assert result.tau.shape == result.q.shape
    for array in (result.t, result.q, result.tau, result.dq, result.ddq):
        assert array is None or np.all(np.isfinite(array))
    assert np.all(np.diff(result.t) > 0)


@FUZZ
@given(text=csv_texts())
def test_csv_reader(folder, text):
    path = write(folder / "data.csv", text)
    for joints in (None, ["a", "b"]):
        result = outcome(lambda j=joints: read_data(path, j, n_parameters=2))
        if result is not None:
            _check_data(result)
            n = result.n_joints
            for line in outcome(lambda r=result, n=n: limit_warnings(
                    r, -np.ones(n), np.ones(n), np.ones(n), np.ones(n))) or []:
                assert "\n" not in line and "column" in line


@FUZZ
@given(data=st.data())
def test_npz_reader(folder, data):
    payload = data.draw(npz_payloads(folder))
    path = write(folder / "data.npz", payload)
    result = outcome(lambda: read_data(path))
    if result is not None:
        _check_data(result)


@FUZZ
@given(obj=trajectory_objects(), raw=st.integers(0, 9), junk=st.binary(max_size=40))
def test_trajectory_reader(folder, obj, raw, junk):
    text = junk if raw == 0 else json.dumps(obj)  # NaN and Infinity tokens included
    path = write(folder / "traj.json", text)
    result = outcome(lambda: load_trajectory(path))
    if result is None:
        return
    trajectory, content = result
    assert np.all(np.isfinite(trajectory.q0)) and trajectory.omega_f > 0
    if "period" in content:
        assert content["period"] == pytest.approx(2 * math.pi / trajectory.omega_f)
    n = trajectory.n_joints
    lines = outcome(lambda: limit_violations(trajectory, -np.ones(n), np.ones(n), np.ones(n),
                                             [f"j{k}" for k in range(n)], rate=50.0))
    for line in lines or []:
        assert line.startswith(("joint j", "the motion is not finite"))


@pytest.fixture(scope="module")
def params_template(two_link):
    return valid_params(two_link)


@FUZZ
@given(data=st.data(), raw=st.integers(0, 19))
def test_params_reader(folder, two_link, params_template, data, raw):
    template = params_template
    if raw == 0:
        text: str | bytes = data.draw(st.binary(max_size=60))
    else:
        text = json.dumps(data.draw(params_objects(template)))
    path = write(folder / "params.json", text)
    params = outcome(lambda: read_params(path))
    if params is None:
        return
    assert len(params.standard_estimate) == len(params.column_names)
    assert len(params.base_values) == len(params.base_indices)
    if text == json.dumps(template):  # (not ==: False == 0 in Python, not in the file)
        params.check_robot(two_link)  # the unchanged, consistent file is accepted
    else:
        outcome(lambda: params.check_robot(two_link))


def test_params_reader_accepts_the_consistent_file(folder, two_link):
    path = write(folder / "ok.json", json.dumps(valid_params(two_link, seed=3)))
    read_params(path).check_robot(two_link)


@FUZZ
@given(text=urdf_texts())
def test_urdf_reader(folder, text):
    name = f"r{zlib.crc32(text if isinstance(text, bytes) else text.encode('utf-8', 'replace'))}"
    path = write(folder / f"{name}.urdf", text)
    robot = outcome(lambda: load_robot(path))
    report = outcome(lambda: check_urdf(path.read_bytes(), str(path)))
    if robot is not None:
        assert robot.nv >= 1
        for values in (robot.q_lower, robot.q_upper, robot.v_max, robot.tau_max):
            assert np.all(np.isfinite(values))
        assert np.all(robot.q_lower < robot.q_upper)
        assert np.all([np.isfinite(robot.model.inertias[j].mass)
                       for j in range(1, robot.model.njoints)])
    if report is not None:
        assert all("\n" not in w for w in report.warnings)
    path.unlink()
