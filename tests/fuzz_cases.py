"""The fuzz case classes of issue 22: their input generators and how each outcome is judged.

Shared by ``tests/test_fuzz.py`` (every class, derandomized, a bounded count each) and
``scripts/fuzz_report.py`` (the same generators with a seed and a count, the outcome table of
``docs/design/reliability.md``). A case class is a hypothesis strategy of inputs and a runner
that feeds one input to the library or the CLI's path guard (in-process) and says what came
out, one of ``OUTCOMES``:

- ``clear error``: one ``ValueError`` (the toolkit's ``InputError``, ``LimitError`` ... are
  ones) whose message is one line naming the file, column, line, joint, option or value;
- ``accepted valid``: a result that passes the class's invariants, checked against what the
  generator knows it wrote (the URDF's numbers, the log's values, an independent evaluation
  of the motion with Pinocchio's ``rnea``);
- ``unclear error``: a ``ValueError`` with an empty or multi-line message, or one that names
  none of what it is about;
- ``traceback``: any other exception (``MemoryError`` included);
- ``silently wrong``: a result that fails the invariants (an input accepted that had to be
  refused, a limit dropped, a file meant for the robot beyond its limits without the record);
- ``hang``: longer than ``TIME_LIMIT`` seconds (the case is interrupted by ``SIGALRM``).

Sizes are bounded: every accepted input stays small (so a case runs in milliseconds) and
every oversized one is oversized by a wide margin (so accepting it would show as a hang or a
``MemoryError`` under the address-space cap ``MEMORY_HEADROOM`` above what the process uses).
"""

from __future__ import annotations

import contextlib
import copy
import io
import itertools
import json
import math
import os
import resource
import shutil
import signal
import zipfile
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from hypothesis import strategies as st

OUTCOMES = ("clear error", "accepted valid", "unclear error", "traceback", "silently wrong",
            "hang")
GOOD = ("clear error", "accepted valid")
TIME_LIMIT = 20.0  # s per case: far above any bounded case (milliseconds)
MEMORY_HEADROOM = 6 << 30  # bytes of address space a case may add to the process

# ------------------------------------------------------------------------ outcomes


@dataclass(frozen=True)
class Outcome:
    """What one input gave: one of ``OUTCOMES`` and what was seen."""

    kind: str
    detail: str = ""

    @property
    def good(self) -> bool:
        return self.kind in GOOD


class Wrong(AssertionError):
    """Raised by a class's invariants: the result is silently wrong."""


class Hang(BaseException):
    """The case ran past ``TIME_LIMIT`` (a BaseException: no ``except Exception`` hides it)."""


def expect(condition: Any, message: str) -> None:
    """``Wrong(message)`` unless ``condition``."""
    if not condition:
        raise Wrong(message)


def _address_space() -> int:
    try:
        with open("/proc/self/status", encoding="ascii") as handle:
            for line in handle:
                if line.startswith("VmSize:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 0


@contextlib.contextmanager
def bounded(seconds: float | None = None) -> Iterator[None]:
    """Run the block with a time limit (``Hang``; default ``TIME_LIMIT`` s) and an
    address-space cap (``MemoryError`` instead of the machine swapping), both restored."""
    def on_alarm(_signum: int, _frame: Any) -> None:
        raise Hang()

    previous = signal.signal(signal.SIGALRM, on_alarm)
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    used = _address_space()
    capped = False
    if used:
        cap = used + MEMORY_HEADROOM
        if hard == resource.RLIM_INFINITY or cap <= hard:
            with contextlib.suppress(ValueError, OSError):
                resource.setrlimit(resource.RLIMIT_AS, (cap, hard))
                capped = True
    signal.setitimer(signal.ITIMER_REAL, TIME_LIMIT if seconds is None else seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
        if capped:
            resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


def judge_error(exc: BaseException, names: tuple[str, ...] = ()) -> Outcome:
    """``clear error`` or ``unclear error`` for a ValueError, ``traceback`` for the rest."""
    if not isinstance(exc, ValueError):
        return Outcome("traceback", f"{type(exc).__name__}: {str(exc)[:160]}")
    message = str(exc).strip()
    if not message or "\n" in message:
        return Outcome("unclear error", f"{type(exc).__name__}: {message[:160]!r}")
    if names and not any(name and name in message for name in names):
        return Outcome("unclear error", f"names none of {list(names)[:4]}: {message[:160]}")
    return Outcome("clear error", message[:160])


def run_case(call: Callable[[], Any], check: Callable[[Any], None] | None = None,
             names: tuple[str, ...] = (), refuse: str | None = None) -> Outcome:
    """The outcome of ``call()``: an error judged by ``judge_error`` (it must name one of
    ``names`` when given), or the result checked by ``check`` (``Wrong``: silently wrong).
    ``refuse``: why the input must be refused (then any result is silently wrong)."""
    try:
        with bounded():
            try:
                result = call()
            except Hang:
                raise
            except Exception as exc:  # noqa: BLE001 - judged, never hidden
                return judge_error(exc, names)
            if refuse is not None:
                return Outcome("silently wrong", f"accepted: {refuse}")
            try:
                if check is not None:
                    check(result)
            except Hang:
                raise
            except Exception as exc:  # noqa: BLE001 - a check that fails is a wrong result
                return Outcome("silently wrong", f"{type(exc).__name__}: {str(exc)[:200]}")
            return Outcome("accepted valid")
    except Hang:
        return Outcome("hang", f"more than {TIME_LIMIT:g} s")
    except MemoryError as exc:  # raised while leaving the block
        return Outcome("traceback", f"MemoryError: {exc}")


def worst(outcomes: list[Outcome]) -> Outcome:
    """The first outcome that is not good, else the first one."""
    return next((o for o in outcomes if not o.good), outcomes[0])


def write(path: Path, payload: bytes | str) -> Path:
    if isinstance(payload, str):
        payload = payload.encode("utf-8", "surrogatepass")  # lone surrogates: invalid UTF-8
    path.write_bytes(payload)
    return path


_counter = itertools.count()


def fresh(folder: Path, suffix: str) -> Path:
    """A name not used before in ``folder``."""
    return folder / f"case{next(_counter)}{suffix}"


# ------------------------------------------------------------------------ the workspace

TWO_LINK = """<?xml version="1.0"?>
<robot name="two">
  <link name="base"/>
  <joint name="j1" type="{type1}">
    <parent link="base"/><child link="l1"/>
    <origin xyz="{origin}" rpy="0 0 0"/><axis xyz="{axis}"/>
    {limit1}{mimic}
  </joint>
  <link name="l1">
    <inertial><origin xyz="0.1 0 0" rpy="0 0 0"/><mass value="{mass}"/>
      <inertia ixx="{ixx}" ixy="{ixy}" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/></inertial>
    <visual><geometry><box size="0.1 0.1 0.1"/></geometry></visual>
  </link>
  <joint name="j2" type="{type2}">
    <parent link="{parent2}"/><child link="l2"/>
    <origin xyz="0.2 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    {limit2}
  </joint>
  <link name="l2">
    <inertial><origin xyz="0.1 0 0" rpy="0 0 0"/><mass value="0.5"/>
      <inertia ixx="0.005" ixy="0" ixz="0" iyy="0.005" iyz="0" izz="0.005"/></inertial>
  </link>{extra}
</robot>
"""
LIMIT = '<limit lower="{lower}" upper="{upper}" velocity="{velocity}" effort="{effort}"/>'
# the two-link arm's limits as its URDF gives them (rad, rad/s, N m): the oracles' numbers
Q_LOWER, Q_UPPER, V_MAX, TAU_MAX = -1.5, 1.5, 2.0, 10.0
VALID_URDF = dict(type1="revolute", origin="0 0 0.1", axis="0 0 1", lower=str(Q_LOWER),
                  upper=str(Q_UPPER), velocity=str(V_MAX), effort=str(TAU_MAX), mimic="",
                  mass="1.0", ixx="0.01", ixy="0", iyy="0.01", izz="0.01", type2="revolute",
                  parent2="l1", extra="", limit2=LIMIT.format(lower=-1.5, upper=1.5,
                                                              velocity=2, effort=10))
JOINTS = ["j1", "j2"]


def two_link_text(**fields: str) -> str:
    values = {**VALID_URDF, **fields}
    if "limit1" not in fields:
        values["limit1"] = LIMIT.format(**{k: values[k] for k in
                                           ("lower", "upper", "velocity", "effort")})
    return TWO_LINK.format(**values)


class Workspace:
    """A folder of files the cases share (the two-link arm, its params template), made once."""

    def __init__(self, folder: Path) -> None:
        from hubo_arm.robot import load_robot

        self.folder = Path(folder)
        self.urdf = write(self.folder / "two.urdf", two_link_text())
        self.robot = load_robot(self.urdf)
        self.params_template = valid_params(self.robot)
        self._parser = None
        self._hubo = None

    def hubo(self) -> Any:
        """The bundled HUBO arm (it has collision geometry)."""
        if self._hubo is None:
            from hubo_arm.robot import load_robot

            self._hubo = load_robot("hubo_arm")
        return self._hubo

    def parser(self) -> Any:
        if self._parser is None:
            from hubo_arm.cli import build_parser

            self._parser = build_parser()
        return self._parser

    def case_folder(self) -> Path:
        path = self.folder / f"c{next(_counter)}"
        path.mkdir()
        return path


def valid_params(robot: Any, seed: int = 0) -> dict:
    """A consistent params.json for ``robot`` (random standard parameters)."""
    from identification.regressor.base_parameters import compute_base_parameters
    from identification.regressor.observation import ColumnSet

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


# ------------------------------------------------------------------------ shared strategies

NUMBER_TEXT = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-10**30, 10**30).map(str),
    st.sampled_from(["", " ", "nan", "-inf", "abc", '"1.5"', "1e999", "--1", "0x10", "1;2", "é",
                     "1_000", "true"]),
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


def fourier_q(q0: np.ndarray, a: np.ndarray, b: np.ndarray, omega: float, t: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eq. 18 of the paper written out again, term by term (the oracle of the motion):
    q = q0 + sum_l a_l / (w l) sin(w l t) - b_l / (w l) cos(w l t), and its derivatives."""
    q = np.tile(q0, (t.size, 1)).astype(float)
    qd = np.zeros_like(q)
    qdd = np.zeros_like(q)
    for row in range(a.shape[0]):
        w = omega * (row + 1)
        s, c = np.sin(w * t)[:, None], np.cos(w * t)[:, None]
        q += a[row] / w * s - b[row] / w * c
        qd += a[row] * c + b[row] * s
        qdd += -a[row] * w * s + b[row] * w * c
    return q, qd, qdd


def peaks(robot: Any, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> dict[str, np.ndarray]:
    """Per joint: lowest and highest position, peak |speed|, |acceleration| and |effort|
    (Pinocchio's rnea of the nominal model)."""
    data = robot.model.createData()
    tau = np.array([pin.rnea(robot.model, data, q[k], qd[k], qdd[k]) for k in range(len(q))])
    return {"low": q.min(axis=0), "high": q.max(axis=0), "speed": np.abs(qd).max(axis=0),
            "accel": np.abs(qdd).max(axis=0), "effort": np.abs(tau).max(axis=0)}


def beyond(p: dict[str, np.ndarray], accel: float, factor: float) -> list[str]:
    """The limits of the two-link arm that ``p`` leaves by more than ``factor`` (relative;
    positions relative to the range), as words; ``factor`` < 0: by less than that inside."""
    span = Q_UPPER - Q_LOWER
    out = []
    for j in range(p["low"].size):
        if p["low"][j] < Q_LOWER - factor * span or p["high"][j] > Q_UPPER + factor * span:
            out.append(f"position of j{j + 1}")
        for key, limit in (("speed", V_MAX), ("accel", accel), ("effort", TAU_MAX)):
            if p[key][j] > limit * (1 + factor):
                out.append(f"{key} of j{j + 1} {p[key][j]:.4g} (limit {limit:g})")
    return out


# ------------------------------------------------------------------------ the readers (files)


@st.composite
def csv_texts(draw) -> str | bytes:
    kind = draw(st.integers(0, 9))
    if kind == 0:
        return draw(st.binary(max_size=120))
    if kind <= 4:  # near valid: proper columns, increasing time, some values broken
        names = draw(st.lists(st.sampled_from(COLUMN_NAMES), min_size=1, max_size=7))
        names = ["t", *names] if draw(st.booleans()) else names
        if kind == 1:  # the columns of a two-joint log, a few values broken below
            names = ["t", "q_a", "q_b", "tau_a", "tau_b"]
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


def _check_data(result: Any) -> None:
    expect(result.n_samples >= 1 and result.q.shape == (result.n_samples, result.n_joints),
           "shapes")
    expect(result.tau.shape == result.q.shape, "tau shape")
    for array in (result.t, result.q, result.tau, result.dq, result.ddq):
        expect(array is None or np.all(np.isfinite(array)), "a non-finite value kept")
    expect(np.all(np.diff(result.t) > 0), "time not increasing")


def run_csv(text: str | bytes, ws: Workspace) -> Outcome:
    from identification.logs.data import read_data
    from identification.logs.data_limits import limit_warnings

    path = write(ws.folder / "data.csv", text)

    def check(result: Any) -> None:
        _check_data(result)
        n = result.n_joints
        for line in limit_warnings(result, -np.ones(n), np.ones(n), np.ones(n), np.ones(n)):
            expect("\n" not in line and "column" in line, f"warning {line!r}")

    return worst([run_case(lambda j=joints: read_data(path, j, n_parameters=2), check,
                           (path.name,)) for joints in (None, ["a", "b"])])


ARRAY_DTYPES = [np.float64, np.float32, np.int64, np.bool_, np.complex128, "<U3", object]


@st.composite
def npz_specs(draw) -> tuple:
    n = draw(st.integers(0, 6))
    keys = draw(st.lists(st.one_of(st.sampled_from(COLUMN_NAMES), st.text(max_size=4)),
                         max_size=6, unique=True))
    arrays = [(key, draw(st.sampled_from(ARRAY_DTYPES)), draw(st.integers(0, 5)),
               draw(st.integers(0, 2**16)), draw(st.integers(0, 6))) for key in keys]
    if draw(st.integers(0, 3)) == 0:  # a two-joint log, maybe one array of another kind
        n = max(n, 3)
        arrays = [(key, np.float64, 0, draw(st.integers(0, 2**16)), 6)
                  for key in ("t", "q_a", "q_b", "tau_a", "tau_b")]
        if draw(st.booleans()):
            k = draw(st.integers(0, 4))
            arrays[k] = (arrays[k][0], *draw(st.tuples(st.sampled_from(ARRAY_DTYPES),
                                                       st.integers(0, 5), st.integers(0, 9),
                                                       st.integers(0, 6))))
        return n, arrays, 6, 0.0, b""
    return n, arrays, draw(st.integers(0, 6)), draw(st.floats(0, 1)), draw(st.binary(max_size=64))


def npz_payload(spec: tuple, folder: Path) -> bytes:
    n, specs, damage, where, junk = spec
    arrays = {}
    for key, dtype, shape_kind, seed, nan_kind in specs:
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
    # np.savez's own layout, written here: an array named 'file' is savez's argument
    with zipfile.ZipFile(path, "w", zipfile.ZIP_STORED) as archive:
        for key, array in arrays.items():
            with archive.open(f"{key}.npy", "w", force_zip64=True) as member:
                np.lib.format.write_array(member, np.asanyarray(array), allow_pickle=True)
    payload = path.read_bytes()
    k = int(where * (len(payload) - 1))
    if damage == 0:  # truncated
        payload = payload[:k]
    elif damage == 1:  # one byte changed
        payload = payload[:k] + bytes([(payload[k] + 1) % 256]) + payload[k + 1:]
    elif damage == 2:
        payload = junk
    return payload


def run_npz(spec: tuple, ws: Workspace) -> Outcome:
    from identification.logs.data import read_data

    path = write(ws.folder / "data.npz", npz_payload(spec, ws.folder))
    return run_case(lambda: read_data(path), _check_data, (path.name,))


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
        if draw(st.integers(0, 2)) == 0:
            obj.pop(key, None)
        else:
            obj[key] = draw(JSON_VALUE)
    raw = draw(st.integers(0, 9))
    return draw(st.binary(max_size=40)) if raw == 0 else json.dumps(obj)


def run_trajectory(text: str | bytes, ws: Workspace) -> Outcome:
    from identification.trajectories.fourier import limit_violations, load_trajectory

    path = write(ws.folder / "traj.json", text)

    def call() -> tuple[Any, dict, list[str]]:
        trajectory, content = load_trajectory(path)
        n = trajectory.n_joints
        lines = limit_violations(trajectory, -np.ones(n), np.ones(n), np.ones(n),
                                 [f"j{k}" for k in range(n)], rate=50.0)
        return trajectory, content, lines

    def check(result: Any) -> None:
        trajectory, content, lines = result
        expect(np.all(np.isfinite(trajectory.q0)) and trajectory.omega_f > 0, "q0, omega_f")
        if "period" in content:
            expect(math.isclose(content["period"], 2 * math.pi / trajectory.omega_f,
                                rel_tol=1e-6), "period is not 2 pi / omega_f")
        for line in lines:
            expect(line.startswith(("joint j", "the motion is not finite")), line)

    return run_case(call, check, (path.name, "harmonic", "period"))


@st.composite
def params_texts(draw, template: dict) -> str | bytes:
    if draw(st.integers(0, 19)) == 0:
        return draw(st.binary(max_size=60))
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
    return json.dumps(obj)


def run_params(text: str | bytes, ws: Workspace) -> Outcome:
    from hubo_arm.params_file import read_params

    path = write(ws.folder / "params.json", text)
    unchanged = text == json.dumps(ws.params_template)  # (not ==: False == 0 in Python)

    def check(params: Any) -> None:
        expect(len(params.standard_estimate) == len(params.column_names), "lengths")
        expect(len(params.base_values) == len(params.base_indices), "base lengths")
        if unchanged:
            params.check_robot(ws.robot)  # the unchanged, consistent file is accepted

    first = run_case(lambda: read_params(path), check, (path.name,))
    if first.kind != "accepted valid" or unchanged:
        return first
    return worst([first, run_case(lambda: read_params(path).check_robot(ws.robot),
                                  names=(path.name,))])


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
    fields = {}
    for key in draw(st.lists(st.sampled_from(sorted(URDF_VALUES)), max_size=3, unique=True)):
        fields[key] = draw(URDF_VALUES[key])
    text = two_link_text(**fields)
    if kind == 2:  # cut anywhere
        text = text[: draw(st.integers(0, len(text)))]
    return text


def _urdf_path(ws: Workspace, text: str | bytes) -> Path:
    raw = text if isinstance(text, bytes) else text.encode("utf-8", "replace")
    return write(ws.folder / f"r{zlib.crc32(raw)}.urdf", text)


def run_urdf(text: str | bytes, ws: Workspace) -> Outcome:
    from hubo_arm.robot import load_robot
    from identification.urdf.checks import check_urdf

    path = _urdf_path(ws, text)

    def check_robot(robot: Any) -> None:
        expect(robot.nv >= 1, "no joint")
        for values in (robot.q_lower, robot.q_upper, robot.v_max, robot.tau_max):
            expect(np.all(np.isfinite(values)), "a non-finite limit")
        expect(np.all(robot.q_lower < robot.q_upper), "limits not ordered")
        expect(all(np.isfinite(robot.model.inertias[j].mass)
                   for j in range(1, robot.model.njoints)), "a non-finite mass")

    def check_report(report: Any) -> None:
        expect(all("\n" not in w for w in report.warnings), "a multi-line warning")

    with contextlib.redirect_stderr(io.StringIO()):
        out = worst([run_case(lambda: load_robot(path), check_robot, (path.name,)),
                     run_case(lambda: check_urdf(path.read_bytes(), str(path)), check_report,
                              (path.name,))])
    path.unlink()
    return out


# ------------------------------------------------------------------------ URDF limit typos

LIMIT_KINDS = ("valid", "swapped", "equal", "no lower", "no upper", "no position", "no limit",
               "negative velocity", "zero velocity", "no velocity", "negative effort",
               "zero effort", "no effort")


@st.composite
def urdf_limit_cases(draw) -> dict:
    low = draw(st.floats(-3, 2.5).map(lambda v: round(v, 3)))
    high = round(low + draw(st.floats(0.01, 3)), 3)
    return {"type": draw(st.sampled_from(["revolute", "prismatic"])),
            "kind": draw(st.sampled_from(LIMIT_KINDS)), "lower": low, "upper": high,
            "velocity": draw(st.floats(0.1, 10).map(lambda v: round(v, 3))),
            "effort": draw(st.floats(0.1, 100).map(lambda v: round(v, 3)))}


def limit_element(case: dict) -> str:
    kind = case["kind"]
    fields = {"lower": case["lower"], "upper": case["upper"], "velocity": case["velocity"],
              "effort": case["effort"]}
    if kind == "no limit":
        return ""
    if kind == "swapped":
        fields["lower"], fields["upper"] = case["upper"], case["lower"]
    elif kind == "equal":
        fields["upper"] = fields["lower"]
    elif kind.startswith(("negative", "zero")):
        quantity = kind.split()[1]
        fields[quantity] = -fields[quantity] if kind.startswith("negative") else 0
    drop = {"no lower": ["lower"], "no upper": ["upper"], "no position": ["lower", "upper"],
            "no velocity": ["velocity"], "no effort": ["effort"]}.get(kind, [])
    return "<limit " + " ".join(f'{k}="{v}"' for k, v in fields.items() if k not in drop) + "/>"


def run_urdf_limits(case: dict, ws: Workspace) -> Outcome:
    """One joint's limit element broken as a hurried edit breaks it; the oracle is the URDF
    convention (a missing lower or upper attribute is 0) and the issue's rules."""
    from hubo_arm.robot import load_robot

    kind = case["kind"]
    path = _urdf_path(ws, two_link_text(type1=case["type"], limit1=limit_element(case)))
    lower = 0.0 if kind == "no lower" else case["lower"]
    upper = 0.0 if kind == "no upper" else case["upper"]
    if kind == "swapped":
        lower, upper = case["upper"], case["lower"]
    refuse = None
    if kind.startswith("negative"):
        refuse = f"a {kind} limit"
    elif kind in ("swapped", "no lower", "no upper") and lower > upper:
        refuse = f"lower {lower} > upper {upper}"

    def check(robot: Any) -> None:
        if kind == "equal" or (kind in ("no lower", "no upper") and lower == upper):
            expect("j1" not in robot.joint_names and "j1" in robot.fixed_by_limits,
                   "equal limits: the joint is neither locked nor refused")
            return
        if kind == "no limit":  # no <limit> at all: every default said
            expect(all("j1" in robot.defaulted_limits.get(k, [])
                       for k in ("position", "velocity", "effort")), "a default not said")
            return
        j = robot.joint_names.index("j1")
        if kind == "no position":
            expect("j1" in robot.defaulted_limits.get("position", []),
                   "missing position limits not reported")
        else:
            expect((robot.q_lower[j], robot.q_upper[j]) == (lower, upper),
                   f"position limits {robot.q_lower[j]}, {robot.q_upper[j]} "
                   f"instead of the URDF's {lower}, {upper}")
        for quantity, values in (("velocity", robot.v_max), ("effort", robot.tau_max)):
            if kind in (f"zero {quantity}", f"no {quantity}"):
                expect("j1" in robot.defaulted_limits.get(quantity, []),
                       f"missing {quantity} limit not reported")
            else:
                expect(values[j] == case[quantity], f"{quantity} limit {values[j]} instead of "
                       f"the URDF's {case[quantity]}")

    with contextlib.redirect_stderr(io.StringIO()):
        out = run_case(lambda: load_robot(path), check, ("j1",), refuse)
    path.unlink()
    return out


# ------------------------------------------------------------------------ files for the robot


@st.composite
def sample_cases(draw) -> dict:
    harmonics = draw(st.integers(1, 2))
    scale = draw(st.sampled_from([0.2, 0.5, 1.0, 2.0, 5.0]))
    coef = st.floats(-1, 1)
    return {"q0": [draw(st.floats(-2, 2)) for _ in JOINTS],
            "a": [[draw(coef) * scale for _ in JOINTS] for _ in range(harmonics)],
            "b": [[draw(coef) * scale for _ in JOINTS] for _ in range(harmonics)],
            "omega_f": draw(st.floats(2.0, 6.0)), "allow": draw(st.booleans()),
            "format": draw(st.sampled_from(["csv", "joint-trajectory"])),
            "rate": draw(st.sampled_from([100.0, 250.0])),
            "accel": draw(st.sampled_from([None, 5.0, 50.0]))}


def _fourier_file(case: dict, folder: Path) -> Path:
    obj = {"harmonics": len(case["a"]), "omega_f": case["omega_f"], "q0": case["q0"],
           "a": case["a"], "b": case["b"], "joint_names": JOINTS}
    return write(fresh(folder, ".json"), json.dumps(obj))


def _dense_peaks(ws: Workspace, case: dict) -> dict[str, np.ndarray]:
    period = 2 * math.pi / case["omega_f"]
    t = np.linspace(0.0, period, int(period * 4000) + 1)
    a, b = np.array(case["a"]), np.array(case["b"])
    return peaks(ws.robot, *fourier_q(np.array(case["q0"]), a, b, case["omega_f"], t))


def _written_rows(path: Path) -> dict[str, np.ndarray]:
    """The columns of a sample CSV (``#`` lines skipped) or JSON JointTrajectory."""
    if path.suffix == ".csv":
        lines = [line for line in path.read_text().splitlines() if not line.startswith("#")]
        names = lines[0].split(",")
        table = np.loadtxt(io.StringIO("\n".join(lines[1:])), delimiter=",", ndmin=2)
        return {name: table[:, k] for k, name in enumerate(names)}
    message = json.loads(path.read_text())
    points = message["points"]
    out = {}
    for k, joint in enumerate(message["joint_names"]):
        for key, field in (("q", "positions"), ("dq", "velocities"), ("ddq", "accelerations"),
                           ("tau", "effort")):
            if points and field in points[0] and points[0][field]:
                out[f"{key}_{joint}"] = np.array([p[field][k] for p in points])
    return out


def _carries_record(path: Path) -> bool:
    text = path.read_text()
    if path.suffix == ".csv":
        return any(line.startswith("#") and "allow-limit-violation" in line
                   for line in text.splitlines())
    return "limit_violations" in json.loads(text)


def run_sample_case(case: dict, ws: Workspace) -> Outcome:
    """``sample`` writes the file the robot's controller plays: beyond the limits (an
    independent dense evaluation of eq. 18, rnea for the effort) it must refuse, or with
    ``allow`` carry the record; the rows it writes must be within the limits otherwise."""
    from hubo_arm.robot import DEFAULT_ACCELERATION_LIMIT
    from hubo_arm.stages.sample import run_sample

    traj = _fourier_file(case, ws.folder)
    out = fresh(ws.folder, ".csv" if case["format"] == "csv" else ".json")
    accel = DEFAULT_ACCELERATION_LIMIT if case["accel"] is None else case["accel"]
    clearly_beyond = beyond(_dense_peaks(ws, case), accel, 0.01)

    def check(_result: Any) -> None:
        if clearly_beyond and not case["allow"]:
            raise Wrong(f"wrote a file beyond the limits: {clearly_beyond[0]}")
        written = _written_rows(out)
        rows = {key: np.stack([written[f"{key}_{j}"] for j in JOINTS], axis=1)
                for key in ("q", "dq", "ddq") if f"{key}_j1" in written}
        p = {"low": rows["q"].min(0), "high": rows["q"].max(0),
             "speed": np.abs(rows["dq"]).max(0), "accel": np.abs(rows["ddq"]).max(0),
             "effort": (np.abs(np.stack([written[f"tau_{j}"] for j in JOINTS], 1)).max(0)
                        if "tau_j1" in written else np.zeros(2))}
        found = beyond(p, accel, 1e-6)
        if found:
            expect(case["allow"] and _carries_record(out),
                   f"rows beyond the limits without the record: {found[0]}")

    with contextlib.redirect_stderr(io.StringIO()):
        return run_case(lambda: run_sample(ws.robot, traj, out, rate=case["rate"],
                                           format=case["format"],
                                           allow_limit_violation=case["allow"],
                                           accel_limit=case["accel"]),
                        check, (traj.name, "j1", "j2"))


def broken_settings(draw: Any, good: dict[str, Any], bad: dict[str, list[Any]]) -> dict:
    """Settings drawn from ``good`` (strategies), one of them, one time in three, set to a
    value of ``bad`` (a typo: zero, negative, NaN, out of range)."""
    out = {key: draw(strategy) for key, strategy in good.items()}
    if draw(st.integers(0, 2)) == 0:
        key = draw(st.sampled_from(sorted(bad)))
        out[key] = draw(st.sampled_from(bad[key]))
    return out


@st.composite
def point_to_point_cases(draw) -> dict:
    return broken_settings(draw, {
        "points": st.integers(1, 3), "speed": st.floats(0.05, 1.0),
        "accel_limit": st.floats(0.5, 30.0), "rest": st.floats(0.0, 1.0),
        "margin": st.floats(0.0, 0.3), "seed": st.integers(0, 100), "allow": st.booleans()},
        {"speed": [0.0, -1.0, 1.5, 3.0, math.nan], "accel_limit": [0.0, -2.0, math.inf, 1e6],
         "rest": [-1.0, math.nan], "margin": [0.6, -0.1], "points": [0, -3]})


def _trajectory_peaks(ws: Workspace, path: Path) -> dict[str, np.ndarray]:
    from identification.trajectories.trajectory_file import load_any_trajectory

    trajectory, _ = load_any_trajectory(path)
    t = np.linspace(0.0, trajectory.period, int(trajectory.period * 2000) + 2)
    return peaks(ws.robot, *trajectory.evaluate(t))


def run_point_to_point_case(case: dict, ws: Workspace) -> Outcome:
    """``point-to-point`` plans the validation motion: the file it writes, evaluated again
    on a dense grid, must keep every limit (the acceleration limit it was given) unless it
    records that ``--allow-limit-violation`` let it leave them."""
    from hubo_arm.stages.point_to_point import run_point_to_point

    out = fresh(ws.folder, ".json")

    def check(_result: Any) -> None:
        found = beyond(_trajectory_peaks(ws, out), case["accel_limit"], 1e-3)
        if found:
            expect(case["allow"] and _carries_record(out),
                   f"a motion beyond the limits without the record: {found[0]}")

    settings = {k: case[k] for k in ("points", "speed", "accel_limit", "rest", "margin", "seed")}
    with contextlib.redirect_stderr(io.StringIO()):
        return run_case(lambda: run_point_to_point(ws.robot, out, **settings,
                                                   allow_limit_violation=case["allow"]),
                        check, (*settings, "acceleration", "j1", "j2", out.name))


@st.composite
def excite_cases(draw) -> dict:
    return broken_settings(draw, {
        "harmonics": st.integers(2, 3), "period": st.floats(1.0, 3.0),
        "particles": st.integers(2, 4), "iterations": st.integers(0, 3),
        "n_samples": st.integers(30, 80), "accel_limit": st.floats(1.0, 40.0),
        "seed": st.integers(0, 100), "allow": st.booleans()},
        {"accel_limit": [0.0, -1.0, math.nan], "period": [0.0, -2.0, math.inf],
         "harmonics": [0, 1, 200], "particles": [0, 1], "n_samples": [1, -5]})


def run_excite_case(case: dict, ws: Workspace) -> Outcome:
    """``excite`` writes the excitation trajectory the robot plays: its file, evaluated by
    eq. 18 written out again, must keep the limits or record the allowance."""
    from hubo_arm.stages.excite import run_excite

    out = fresh(ws.folder, ".json")

    def check(_result: Any) -> None:
        obj = json.loads(out.read_text())
        peaks_ = _dense_peaks(ws, {"q0": obj["q0"], "a": obj["a"], "b": obj["b"],
                                   "omega_f": obj["omega_f"]})
        found = beyond(peaks_, case["accel_limit"], 1e-3)
        if found:
            expect(case["allow"] and "limit_violations" in obj,
                   f"a trajectory beyond the limits without the record: {found[0]}")

    settings = {k: case[k] for k in ("harmonics", "period", "particles", "iterations",
                                     "n_samples", "accel_limit", "seed")}
    with contextlib.redirect_stderr(io.StringIO()):
        return run_case(lambda: run_excite(ws.robot, out, **settings, plot=False, jobs=1,
                                           restarts=1, allow_limit_violation=case["allow"]),
                        check, (*settings, "acceleration", "samples", "j1", "j2", out.name))


# ------------------------------------------------------------------------ output paths

INPUT_NAMES = {"trajectory": "traj.json", "params": "params.json", "data": "data.csv",
               "columns": "columns.json", "drive_gains": "gains.json",
               "obstacles": "obstacles.json"}
COMMANDS = {  # argv of each command (its inputs in the case folder), its output option, suffix
    "sample": (["--trajectory", "traj.json", "--columns", "columns.json"], "--out", ".csv"),
    "measure": (["--trajectory", "traj.json", "--drive-gains", "gains.json"], "--out", ".csv"),
    "point-to-point": (["--obstacles", "obstacles.json"], "--out", ".json"),
    "excite": (["--obstacles", "obstacles.json"], "--out", ".json"),
    "identify": (["--data", "data.csv", "--drive-gains", "gains.json", "--columns",
                  "columns.json"], "--out", ".json"),
    "view": (["--trajectory", "traj.json", "--obstacles", "obstacles.json"], "--html", ".html"),
    "validate": (["--params", "params.json", "--data", "data.csv", "--columns", "columns.json"],
                 "--out", ".json"),
    "export": (["--params", "params.json"], "--out", ".urdf"),
    "control": (["--params", "params.json", "--trajectory", "traj.json"], "--out", "/"),
    "pipeline": ([], "--out", "/"),
}
TARGETS = ("fresh", "fresh, wrong suffix", "an input", "an input, ./ spelling",
           "an input, absolute", "a symlink to an input", "a hard link to an input",
           "the robot", "a device", "a folder", "empty", "blank", "its plot onto an input",
           "the data's truth sidecar", "in a locked folder", "in a stale-locked folder",
           "a folder holding an input under a name written there")


@st.composite
def output_path_cases(draw) -> dict:
    return {"command": draw(st.sampled_from(sorted(COMMANDS))),
            "target": draw(st.sampled_from(TARGETS)),
            "input": draw(st.sampled_from(sorted(INPUT_NAMES)))}


def _target(case: dict, folder: Path, ws: Workspace, argv: list[str], suffix: str
            ) -> tuple[str, str | None]:
    """The output path of the case (``argv`` changed in place where the case needs it), and
    why it must be refused (None: it may be written, or refused)."""
    target = case["target"]
    is_folder = suffix == "/"
    ext = "" if is_folder else suffix
    given = [argv[k + 1] for k in range(0, len(argv), 2)]
    name = INPUT_NAMES[case["input"]]
    if name not in given:
        name = given[0] if given else ws.urdf.name
        if not given:
            shutil.copy(ws.urdf, folder / name)
            argv += ["--robot", name]
    if target == "fresh":
        return str(folder / f"new{ext}"), None
    if target == "fresh, wrong suffix":
        return str(folder / "new.txt"), None  # refused or written: both right
    if target == "a folder":
        return str(folder), None if is_folder else "a folder"
    if target == "empty":
        return "", "an empty path"
    if target == "blank":
        return "  ", "a blank path"
    if target == "a device":
        return os.devnull, "a device node"
    if target == "the robot":
        robot = argv[argv.index("--robot") + 1] if "--robot" in argv else str(ws.urdf)
        return robot, "the robot's URDF is an input"
    if target in ("in a locked folder", "in a stale-locked folder"):
        run = folder / "run"
        run.mkdir()
        (run / ".hubo-arm.lock").write_text(f"{os.getpid() + 10**6}\nnowhere\nold\n")
        return str(run if is_folder else run / f"out{ext}"), None  # the lock: see the runner
    if target == "its plot onto an input" and case["command"] == "excite":
        shutil.copy(folder / "obstacles.json", folder / "plot.png")
        argv[argv.index("obstacles.json")] = "plot.png"
        return "plot.json", "its plot plot.png is the obstacles input"
    if target == "the data's truth sidecar" and "data.csv" in argv:
        return "data.csv.truth.json", "data.csv.truth.json is read as the data's truth"
    if target == "a folder holding an input under a name written there" and \
            case["command"] == "control":
        shutil.copy(folder / "traj.json", folder / "summary.json")
        argv[argv.index("traj.json")] = "summary.json"
        return str(folder), "the trajectory summary.json is where control writes its summary"
    if target in ("its plot onto an input", "the data's truth sidecar",
                  "a folder holding an input under a name written there"):
        return str(folder / f"other{ext}"), None
    if target == "an input":
        return name, f"{name} is an input"
    if target == "an input, ./ spelling":
        return f"./{name}", f"{name} is an input"
    if target == "an input, absolute":
        return str(folder / name), f"{name} is an input"
    link = f"link{ext or '.json'}"
    if target == "a symlink to an input":
        (folder / link).symlink_to(folder / name)
        return link, f"{link} is a symlink to the input {name}"
    os.link(folder / name, folder / link)
    return link, f"{link} is a hard link to the input {name}"


def run_output_path(case: dict, ws: Workspace) -> Outcome:
    """The CLI's path guard (``hubo_arm.cli.paths.guard``) on a real command line: an output
    onto an input (whatever its role, however spelt), a device, a folder or '' must be
    refused before anything runs, as must one in a folder another live writer holds; a new
    name is accepted, and a lock left by a process that is gone is cleared."""
    import fcntl

    from hubo_arm.cli.paths import guard
    from identification.io import lock

    folder = ws.case_folder()
    for name in INPUT_NAMES.values():
        write(folder / name, "{}" if name.endswith(".json") else "t,q_j1\n0,0\n1,0\n")
    write(folder / "data.csv.truth.json", "{}")
    argv, option, suffix = COMMANDS[case["command"]]
    argv = list(argv)
    target, refuse = _target(case, folder, ws, argv, suffix)
    robot = [] if "--robot" in argv else ["--robot", str(ws.urdf)]
    line = [case["command"], *argv, *robot, option, target]
    held = None
    if case["target"] == "in a locked folder":
        held = os.open(folder / "run" / ".hubo-arm.lock", os.O_RDWR)
        fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)  # as another live writer holds it
        refuse = "a folder another live writer holds"

    def guarded() -> None:
        args = ws.parser().parse_args(line)
        with guard(args):
            pass

    cwd = os.getcwd()
    os.chdir(folder)
    try:
        with _not_ours(lock):
            return run_case(guarded, names=(target.strip() or option, option, "path",
                                            Path(target.strip() or ".").name, "run",
                                            *[a for a in argv if not a.startswith("-")]),
                            refuse=refuse)
    finally:
        os.chdir(cwd)
        if held is not None:
            os.close(held)
        shutil.rmtree(folder, ignore_errors=True)


@contextlib.contextmanager
def _not_ours(lock_module: Any) -> Iterator[None]:
    """The lock checks as seen from another process: no folder held by this one."""
    held = dict(lock_module._HELD)
    lock_module._HELD.clear()
    try:
        yield
    finally:
        lock_module._HELD.update(held)


# ------------------------------------------------------------------------ malformed logs

LOG_DEFECTS = ("none", "semicolons", "tabs", "spaces", "pipes", "decimal commas",
               "extra value", "missing value",
               "1_000", "boolean cell", "empty cell", "nan cell", "inf cell", "glitch",
               "zero torques", "flipped torques", "same file twice", "a copy of the file",
               "overlapping windows", "disjoint windows", "boolean gain", "negative gains",
               "torques x 1e300")
LOG_RATE = 100.0  # Hz
LOG_ROWS = 600


@st.composite
def log_cases(draw) -> dict:
    return {"defect": draw(st.sampled_from(LOG_DEFECTS)), "seed": draw(st.integers(0, 10**6)),
            "row": draw(st.integers(5, LOG_ROWS - 5)), "joint": draw(st.sampled_from(JOINTS)),
            "glitch": draw(st.floats(0.3, 100.0)) * draw(st.sampled_from([1, -1]))}


def simulated_log(ws: Workspace, seed: int) -> dict[str, np.ndarray]:
    """A log of the two-link arm moving within its limits: exact torques (rnea)."""
    rng = np.random.default_rng(seed)
    t = np.arange(LOG_ROWS) / LOG_RATE
    amp, freq, phase = rng.uniform(0.3, 1.0, 2), rng.uniform(0.2, 0.5, 2), rng.uniform(0, 6, 2)
    w = 2 * math.pi * freq
    q = amp * np.sin(np.outer(t, w) + phase)
    qd = amp * w * np.cos(np.outer(t, w) + phase)
    qdd = -amp * w**2 * np.sin(np.outer(t, w) + phase)
    data = ws.robot.model.createData()
    tau = np.array([pin.rnea(ws.robot.model, data, q[k], qd[k], qdd[k]) for k in range(len(t))])
    columns = {"t": t}
    for j, name in enumerate(JOINTS):
        columns[f"q_{name}"] = q[:, j]
    for j, name in enumerate(JOINTS):
        columns[f"tau_{name}"] = tau[:, j]
    return columns


def log_text(columns: dict[str, np.ndarray]) -> list[list[str]]:
    """The log's cells, header first (each row a list, to be edited)."""
    names = list(columns)
    return [names] + [[repr(float(columns[n][k])) for n in names]
                      for k in range(len(columns["t"]))]


def run_log(case: dict, ws: Workspace) -> Outcome:
    """A log as identify reads it (``read_logs``: import, checks, warnings), with one defect
    of the issue's list. Each defect has its rule: refused naming the line (and column), or
    flagged in a warning naming the column, or read with the values as written."""
    from hubo_arm.stages.log_reading import LogSettings, data_specs, read_logs
    from identification.signal.filters import DEFAULT_CUTOFF

    defect, k = case["defect"], case["row"]
    folder = ws.case_folder()
    columns = simulated_log(ws, case["seed"])
    jname = case["joint"]
    if defect == "glitch":
        columns[f"q_{jname}"] = columns[f"q_{jname}"].copy()
        columns[f"q_{jname}"][k] += case["glitch"]
    if defect == "zero torques":
        for name in JOINTS:
            columns[f"tau_{name}"] = np.zeros_like(columns["t"])
    if defect == "flipped torques":
        for name in JOINTS:
            columns[f"tau_{name}"] = -columns[f"tau_{name}"]
    if defect == "torques x 1e300":
        columns[f"tau_{jname}"] = columns[f"tau_{jname}"] * 1e300
    gains = None
    if defect in ("boolean gain", "negative gains"):
        for name in JOINTS:
            columns[f"current_{name}"] = columns.pop(f"tau_{name}") / 2.0
        gains = write(folder / "gains.json", json.dumps(
            {"j1": True, "j2": 2.0} if defect == "boolean gain" else {"j1": -2.0, "j2": -2.0}))
    cells = log_text(columns)
    line = k + 2  # file line of data row k (the header is line 1)
    column = [n for n in cells[0] if n.startswith("q_")][0]
    c = cells[0].index(column)
    if defect == "extra value":
        cells[k + 1].append("0.5")
    elif defect == "missing value":
        cells[k + 1].pop()
    elif defect in ("1_000", "boolean cell", "empty cell", "nan cell", "inf cell"):
        cells[k + 1][c] = {"1_000": "1_000", "boolean cell": "true", "empty cell": "",
                           "nan cell": "nan", "inf cell": "inf"}[defect]
    sep = {"semicolons": ";", "tabs": "\t", "spaces": "  ", "pipes": "|",
           "decimal commas": ";"}.get(defect, ",")
    if defect == "decimal commas":
        cells = [cells[0]] + [[cell.replace(".", ",") for cell in row] for row in cells[1:]]
    path = write(folder / "log.csv", "\n".join(sep.join(row) for row in cells) + "\n")
    specs = [str(path)]
    if defect == "same file twice":
        specs = [str(path), str(path)]
    elif defect == "a copy of the file":
        shutil.copy(path, folder / "copy.csv")
        specs = [str(path), str(folder / "copy.csv")]
    elif defect == "overlapping windows":
        specs = [f"{path}@0:3", f"{path}@2:5.9"]
    elif defect == "disjoint windows":
        specs = [f"{path}@0:2.5", f"{path}@3:5.9"]
    settings = LogSettings(drive_gains=str(gains) if gains else None)
    refuse = names = None
    if defect in ("extra value", "missing value"):
        refuse, names = f"a ragged row at line {line}", (f"line {line}",)
    elif defect in ("1_000", "boolean cell", "inf cell"):
        refuse, names = f"{defect} at line {line}", (f"line {line}",)
    elif defect in ("same file twice", "a copy of the file", "overlapping windows"):
        refuse, names = f"the same data given twice ({defect})", (path.name,)
    elif defect == "boolean gain":
        refuse, names = "a JSON true as a drive gain", ("j1", "gain")
    elif defect == "pipes":
        refuse, names = "a log separated by '|'", ("'|'",)
    elif defect == "decimal commas":
        refuse, names = "decimal commas", ("decimal comma",)
    elif defect == "torques x 1e300":
        refuse, names = "torques whose squares overflow", (f"tau_{jname}",)
    stderr = io.StringIO()

    def check(logs: Any) -> None:
        said = stderr.getvalue()
        if defect == "glitch":
            expect(f"q_{jname}" in said and "jump" in said,
                   f"a {case['glitch']:.3g} rad step at line {line} not flagged")
            return
        if defect in ("zero torques", "flipped torques"):
            expect("tau_j2" in said and "gravity" in said, f"{defect} not warned about")
            return
        if defect == "empty cell" or defect == "nan cell":
            dropped = sum(f.get("incomplete_rows_dropped", 0) for f in logs.imported.files)
            expect(dropped == 1, f"{defect}: {dropped} rows dropped, not 1")
            return
        if defect == "negative gains":
            tau = np.concatenate([s.tau for s in logs.segments])
            expect(np.all(np.sign(tau[np.abs(tau) > 1e-6]) != 0), "gains")
        # the values as written: each segment's q at its times against the log's own
        expected = simulated_log(ws, case["seed"])
        for segment in logs.segments:
            for j, name in enumerate(JOINTS):
                truth = np.interp(segment.t, expected["t"], expected[f"q_{name}"])
                expect(np.allclose(segment.q[:, j], truth, atol=1e-3),
                       f"q_{name} read as other values ({defect})")

    try:
        with contextlib.redirect_stderr(stderr):
            return run_case(lambda: read_logs(ws.robot, data_specs(specs), settings,
                                              cutoff=DEFAULT_CUTOFF, decimate=None),
                            check, names or (path.name,), refuse)
    finally:
        shutil.rmtree(folder, ignore_errors=True)


# ------------------------------------------------------------------------ deep and huge JSON

JSON_READERS = ("trajectory", "params", "obstacles", "column map", "drive gains")
JSON_KINDS = ("deep list", "deep object", "deep inside a key", "huge integer", "1e999",
              "NaN token", "long list", "long string", "empty", "BOM")


@st.composite
def json_cases(draw) -> dict:
    return {"reader": draw(st.sampled_from(JSON_READERS)),
            "kind": draw(st.sampled_from(JSON_KINDS)),
            "depth": draw(st.sampled_from([63, 65, 1000, 100_000])),
            "digits": draw(st.sampled_from([300, 310, 4000, 100_000]))}


def _json_text(case: dict, ws: Workspace) -> str:
    depth, kind = case["depth"], case["kind"]
    base = {"trajectory": {"harmonics": 1, "omega_f": 1.0, "q0": [0.0, 0.0], "a": [[0.1, 0.1]],
                           "b": [[0.0, 0.0]]},
            "params": ws.params_template,
            "obstacles": {"obstacles": [{"type": "sphere", "position": [1, 1, 1],
                                         "radius": 0.1}]},
            "column map": {"q_{joint}": "A{number}"},
            "drive gains": {"j1": 2.0, "j2": 3.0}}[case["reader"]]
    text = json.dumps(base)
    if kind == "deep list":
        return "[" * depth + "1" + "]" * depth
    if kind == "deep object":
        return '{"a":' * depth + "1" + "}" * depth
    if kind == "deep inside a key":
        key = next(iter(base))
        return json.dumps({**base, key: None}).replace("null", "[" * depth + "1" + "]" * depth, 1)
    if kind == "huge integer":
        key = next(iter(base))
        return json.dumps({**base, key: None}).replace("null", "9" * case["digits"], 1)
    if kind == "1e999":
        return json.dumps({**base, list(base)[-1]: None}).replace("null", "1e999", 1)
    if kind == "NaN token":
        return json.dumps({**base, list(base)[0]: None}).replace("null", "NaN", 1)
    if kind == "long list":
        return json.dumps({**base, "extra": [0.5] * 200_000})
    if kind == "long string":
        return json.dumps({**base, "extra": "x" * 1_000_000})
    if kind == "BOM":
        return "\ufeff" + text
    return ""


def run_json(case: dict, ws: Workspace) -> Outcome:
    """Every JSON reader on nesting far beyond any toolkit file, integers beyond the float
    range, non-finite tokens and long members: one line naming the file, or the file read."""
    from hubo_arm.params_file import read_params
    from identification.excitation.collision import load_obstacles
    from identification.logs.column_map import parse_column_map
    from identification.logs.log_import import parse_drive_gains
    from identification.trajectories.trajectory_file import load_any_trajectory

    path = write(fresh(ws.folder, ".json"), _json_text(case, ws))
    reader = {"trajectory": lambda: load_any_trajectory(path),
              "params": lambda: read_params(path),
              "obstacles": lambda: load_obstacles(path),
              "column map": lambda: parse_column_map(str(path)),
              "drive gains": lambda: parse_drive_gains(str(path), JOINTS)}[case["reader"]]
    refuse = None
    if case["kind"].startswith("deep") and case["depth"] > 1000:
        refuse = f"nesting {case['depth']} deep, far beyond any toolkit file"
    try:
        return run_case(reader, names=(path.name,), refuse=refuse)
    finally:
        path.unlink()


# ------------------------------------------------------------------------ oversized sizes

SIZE_KINDS = ("excite harmonics", "excite samples", "excite period", "measure idle",
              "measure rate", "measure periods", "identify rate", "sample rate",
              "sample periods", "sample too few rows", "trajectory harmonics",
              "point-to-point points")


@st.composite
def size_cases(draw) -> dict:
    return {"kind": draw(st.sampled_from(SIZE_KINDS)),
            "huge": draw(st.booleans()),
            "exponent": draw(st.floats(0.0, 1.0))}


def _size(case: dict, small: tuple[float, float], huge: tuple[float, float]) -> float:
    """A value in ``small`` (cheap when accepted) or ``huge`` (log-uniform)."""
    low, high = huge if case["huge"] else small
    return float(low * (high / low) ** case["exponent"])


def run_size(case: dict, ws: Workspace) -> Outcome:
    """A size a typo makes huge (harmonics, idle time, rates, periods): refused, naming the
    size, before anything is allocated; the small ones run (and write what they say)."""
    from hubo_arm.stages.excite import run_excite
    from hubo_arm.stages.log_reading import LogSettings, data_specs, read_logs
    from hubo_arm.stages.measure import run_measure
    from hubo_arm.stages.point_to_point import run_point_to_point
    from hubo_arm.stages.sample import run_sample
    from identification.signal.filters import DEFAULT_CUTOFF

    kind, huge = case["kind"], case["huge"]
    folder = ws.case_folder()
    traj = write(folder / "traj.json", json.dumps(
        {"harmonics": 1, "omega_f": math.pi, "q0": [0.0, 0.0], "a": [[0.2, 0.2]],
         "b": [[0.0, 0.0]], "joint_names": JOINTS}))  # a 2 s period
    out = folder / "out.json"
    name = kind.split()[-1]
    excite = dict(harmonics=2, period=2.0, particles=2, iterations=0, n_samples=20,
                  plot=False, jobs=1, restarts=1)
    if kind.startswith("excite"):
        field = {"harmonics": "harmonics", "samples": "n_samples", "period": "period"}[name]
        value = _size(case, (2, 8) if field == "harmonics" else (20, 40) if field == "n_samples"
                      else (1.0, 3.0), (1e6, 1e12))
        value = int(value) if field != "period" else value
        if field == "harmonics" and not huge:
            excite["n_samples"] = 2 * value + 2
        call = lambda: run_excite(ws.robot, out, **{**excite, field: value})  # noqa: E731
    elif kind.startswith("measure"):
        field = {"idle": "idle", "rate": "rate", "periods": "periods"}[name]
        value = _size(case, (0.0 + 1e-3, 2.0) if field == "idle" else (50.0, 200.0)
                      if field == "rate" else (1, 3), (1e8, 1e15))
        value = int(value) if field == "periods" else value
        out = folder / "out.csv"
        call = lambda: run_measure(ws.robot, traj, out, **{field: value})  # noqa: E731
    elif kind == "identify rate":
        value = _size(case, (20.0, 200.0), (1e7, 1e12))
        columns = simulated_log(ws, 0)
        log = write(folder / "log.csv", "\n".join(",".join(r) for r in log_text(columns)))
        call = lambda: read_logs(ws.robot, data_specs([str(log)]),  # noqa: E731
                                 LogSettings(rate=value), cutoff=DEFAULT_CUTOFF,
                                 decimate=None)
    elif kind == "sample too few rows":  # a period shorter than one step: no sample
        value = _size(case, (1e-6, 0.4), (1e-300, 1e-6))
        out = folder / "out.csv"
        call = lambda: run_sample(ws.robot, traj, out, rate=value)  # noqa: E731
        name = "rate"
    elif kind.startswith("sample"):
        field = name
        value = _size(case, (50.0, 200.0) if field == "rate" else (1, 3), (1e8, 1e15))
        value = int(value) if field == "periods" else value
        out = folder / "out.csv"
        call = lambda: run_sample(ws.robot, traj, out, **{field: value})  # noqa: E731
    elif kind == "trajectory harmonics":
        value = int(_size(case, (1, 5), (20_000, 200_000)))
        write(traj, json.dumps({"harmonics": value, "omega_f": math.pi, "q0": [0.0, 0.0],
                                "a": [[1e-9, 1e-9]] * value, "b": [[0.0, 0.0]] * value}))
        out = folder / "out.csv"
        call = lambda: run_sample(ws.robot, traj, out, rate=100.0)  # noqa: E731
        name = "harmonic"
    else:
        value = int(_size(case, (1, 3), (10_000, 10**12)))
        call = lambda: run_point_to_point(ws.robot, out, points=value)  # noqa: E731
    refuse = f"{kind} {value:.3g}: far beyond what fits" if huge else None
    if kind == "sample too few rows":
        refuse = f"a rate of {value:.3g} Hz: no sample within the period"

    def check(result: Any) -> None:
        if kind == "identify rate":
            rows = sum(s.n_samples for s in result.segments)
            expect(abs(rows - value * (LOG_ROWS - 1) / LOG_RATE) <= 2 * len(result.segments),
                   f"{rows} rows resampled at {value:g} Hz")
            return
        expect(out.is_file(), "nothing written")

    try:
        with contextlib.redirect_stderr(io.StringIO()):
            return run_case(call, check, (name, f"{value:g}", "samples", "values", "rows",
                                          "grid", "period", "log.csv"), refuse)
    finally:
        shutil.rmtree(folder, ignore_errors=True)


# ------------------------------------------------------------------------ column maps

MAP_ENTRY_TYPOS: dict[str, Callable[[str, str, str], str]] = {  # (target, source, bare source)
    "none": lambda t, s, b: f"{t}={s}",
    "a brace left out": lambda t, s, b: (f"{t}={s}".replace("}", "", 1) if "{" in t + s
                                         else f"{t}={s}{{"),
    "an extra brace": lambda t, s, b: f"{t}={s}}}",
    "a misspelt field": lambda t, s, b: f"{t}=A{{nubmer}}",
    "no '='": lambda t, s, b: t + s,
    "'=='": lambda t, s, b: f"{t}=={s}",
    "an empty source": lambda t, s, b: f"{t}=",
    "an empty target": lambda t, s, b: f"={s}",
    "a factor that is not a number": lambda t, s, b: f"{t}={b}*abc",
    "a zero factor": lambda t, s, b: f"{t}={b}*0",
    "a NaN factor": lambda t, s, b: f"{t}={b}*nan",
    "an unknown signal": lambda t, s, b: f"qq_{{joint}}={s}",
    "spaces": lambda t, s, b: f" {t} = {s} ",
}
MAP_TYPOS = (*MAP_ENTRY_TYPOS, "the same target twice", "a trailing comma", "as an object")
MAP_VALID = "t=time*1e-9,q_{joint}=A{number}*0.5,tau_{joint}=T{index}"


@st.composite
def column_map_cases(draw) -> dict:
    return {"typo": draw(st.sampled_from(MAP_TYPOS)), "where": draw(st.integers(0, 2))}


def _map_text(case: dict) -> str | dict:
    items = MAP_VALID.split(",")
    k, typo = case["where"], case["typo"]
    target, source = items[k].split("=", 1)
    if typo in MAP_ENTRY_TYPOS:
        items[k] = MAP_ENTRY_TYPOS[typo](target, source, source.split("*")[0])
    elif typo == "the same target twice":
        items.append(items[k])
    elif typo == "a trailing comma":
        items.append("")
    if typo == "as an object":
        return dict(item.split("=", 1) for item in items)
    return ",".join(items)


EXPECTED_MAP = {"t": ("time", 1e-9), "q_j1": ("A1", 0.5), "q_j2": ("A2", 0.5),
                "tau_j1": ("T0", 1.0), "tau_j2": ("T1", 1.0)}
LOG_COLUMNS = {name: np.arange(4.0) + k for k, name in enumerate(["time", "A1", "A2", "T0",
                                                                  "T1", "other"])}


def run_column_map(case: dict, ws: Workspace) -> Outcome:
    """A ``--columns`` map with one typo, parsed, resolved over the joints and applied to a
    log's columns (as the import does): refused naming the entry or the column, or the
    log's columns renamed and scaled as the untouched map says."""
    from identification.logs.column_map import parse_column_map

    spec = _map_text(case)
    typo = case["typo"]
    benign = typo in ("none", "spaces", "as an object", "a trailing comma")

    def call() -> dict[str, np.ndarray]:
        column_map = parse_column_map(spec)
        return column_map.apply(LOG_COLUMNS, JOINTS, "log.csv")

    def check(columns: dict[str, np.ndarray]) -> None:
        expect(benign, f"accepted a column map with {typo}")
        for target, (source, factor) in EXPECTED_MAP.items():
            expect(np.array_equal(columns[target], LOG_COLUMNS[source] * factor),
                   f"{target} is not {source} x {factor:g}")

    text = spec if isinstance(spec, str) else json.dumps(spec)
    entries = [item.strip() for item in text.strip("{}").split(",") if item.strip()]
    names = (*entries, *[e.split("=")[0].strip() for e in entries], "column map")
    return run_case(call, check, names)


# ------------------------------------------------------------------------ drive gains

GAIN_VALUES = ("1.5,2", "-10,5", "1e-300,1", "true,1", "1,2,3", "1", "nan,1", "0,1", "1e400,1",
               "a,b", " , ", "")
GAIN_JSON = ({"j1": True, "j2": 1.0}, {"j1": "1", "j2": 1.0}, {"j1": 1.0}, {"j1": 1, "j3": 2},
             {"drive_gains": {"j1": 2.0, "j2": -3.0}}, [1.0, 2.0], {"j1": None, "j2": 1},
             {"j1": 2.0, "j2": 3.0}, {"j1": [1], "j2": 1})


def _number(value: Any) -> float | None:
    """A finite number written as a JSON number or a string of one (not a boolean)."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        return None
    return number if math.isfinite(number) and not isinstance(value, bool) else None


@st.composite
def gain_cases(draw) -> dict:
    kind = draw(st.integers(0, 2))
    if kind == 0:
        return {"text": draw(st.sampled_from(GAIN_VALUES))}
    if kind == 1:  # numbers as a hurried user types them
        return {"text": ",".join(draw(st.lists(NUMBER_TEXT.filter(lambda t: "," not in t),
                                               min_size=1, max_size=3)))}
    return {"json": draw(st.sampled_from(GAIN_JSON))}


def run_gains(case: dict, ws: Workspace) -> Outcome:
    """``--drive-gains`` inline or as a JSON file: booleans, text, NaN, zero, the wrong count
    refused naming the joint or value; numbers read as given, in joint order."""
    from identification.logs.log_import import parse_drive_gains

    if "text" in case:
        value: Any = case["text"]
        numbers = [_number(f.strip()) for f in value.strip().removesuffix(",").split(",")]
        expected = numbers if len(numbers) == 2 and None not in numbers and 0.0 not in numbers \
            else None
    else:
        obj = case["json"]
        value = str(write(fresh(ws.folder, ".json"), json.dumps(obj)))
        gains = obj.get("drive_gains", obj) if isinstance(obj, dict) else None
        ok = isinstance(gains, dict) and set(gains) == set(JOINTS) and all(
            type(v) in (int, float, str) and _number(v) not in (None, 0.0)
            for v in gains.values())
        expected = [_number(gains[j]) for j in JOINTS] if ok else None

    def check(result: Any) -> None:
        expect(expected is not None, f"accepted {value!r}")
        expect(np.array_equal(np.asarray(result, dtype=float), expected),
               f"read {result} instead of {expected}")

    return run_case(lambda: parse_drive_gains(value, JOINTS), check,
                    ("j1", "j2", "gain", str(value)[:20]))


# ------------------------------------------------------------------------ obstacles

OBSTACLE_TYPOS = ("none", "none", "none", "a negative radius", "a NaN position", "no type",
                  "an unknown type", "a zero normal", "a name twice", "a size of two values",
                  "a boolean radius")


@st.composite
def obstacle_cases(draw) -> dict:
    coordinate = st.floats(-0.6, 0.6)
    items = []
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["sphere", "box", "halfspace"]))
        item: dict[str, Any] = {"type": kind}
        if kind == "sphere":
            item.update(position=[draw(coordinate) for _ in range(3)],
                        radius=draw(st.floats(0.01, 0.3)))
        elif kind == "box":
            item.update(position=[draw(coordinate) for _ in range(3)],
                        size=[draw(st.floats(0.01, 0.5)) for _ in range(3)])
        else:
            item.update(normal=[0.0, 0.0, 1.0], offset=draw(st.floats(-1.5, 0.5)))
        items.append(item)
    return {"items": items, "typo": draw(st.sampled_from(OBSTACLE_TYPOS))}


def run_obstacles(case: dict, ws: Workspace) -> Outcome:
    """An obstacle file for the arm (the bundled HUBO arm, which has collision geometry):
    refused naming the obstacle and key, or every obstacle kept in the clearance check
    (never dropped, even one that touches or overlaps the arm at rest, which is then said
    in a warning)."""
    from identification.excitation.collision import load_obstacles

    items = copy.deepcopy(case["items"])
    tag = next(_counter)
    for k, item in enumerate(items):
        item["name"] = f"ob{tag}_{k}"
    first, typo = items[0], case["typo"]
    if typo == "a negative radius":
        first.update(type="sphere", position=[0.5, 0, 0], radius=-0.1)
    elif typo == "a NaN position":
        first.update(type="sphere", position=[math.nan, 0, 0], radius=0.1)
    elif typo == "no type":
        first.pop("type")
    elif typo == "an unknown type":
        first["type"] = "cylinder"
    elif typo == "a zero normal":
        first.update(type="halfspace", normal=[0, 0, 0], offset=0.0)
    elif typo == "a name twice":
        items.append(dict(first))
    elif typo == "a size of two values":
        first.update(type="box", position=[0.5, 0, 0], size=[0.1, 0.1])
    elif typo == "a boolean radius":
        first.update(type="sphere", position=[0.5, 0, 0], radius=True)
    path = write(fresh(ws.folder, ".json"), json.dumps({"obstacles": items}))
    stderr = io.StringIO()

    def call() -> Any:
        return ws.hubo().collision_checker(0.02, load_obstacles(path), grid_margin=0.0)

    def check(checker: Any) -> None:
        expect(typo == "none", f"accepted an obstacle file with {typo}")
        paired = {name for pair in checker.pair_names for name in pair}
        for item in items:
            expect(item["name"] in paired, f"obstacle {item['name']} dropped from the check")
        said = stderr.getvalue()
        for contact in checker.obstacle_contacts:
            expect(contact["pair"][1] in said, f"a contact with {contact['pair'][1]} not said")

    with contextlib.redirect_stderr(stderr):
        return run_case(call, check, (path.name, first["name"]))


# ------------------------------------------------------------------------ --joints

HUBO_JOINTS = ["LSP", "LSR", "LSY", "LEP", "LWY", "LWP"]


@st.composite
def joint_list_cases(draw) -> str:
    names = st.sampled_from([*HUBO_JOINTS, *HUBO_JOINTS, "lsp", " LSP", "XX", "", "LSP;LSR"])
    return ",".join(draw(st.lists(names, max_size=7)))


def run_joint_list(text: str, ws: Workspace) -> Outcome:
    """``info --robot hubo_arm --joints TEXT`` in-process (the parser, the robot, the
    description ``info`` prints): a name twice or unknown refused naming it; else exactly
    the joints named, in the model's order, described without error."""
    from hubo_arm.cli.common import load_robot_from_args
    from hubo_arm.model_info import describe, format_text

    names = [n.strip() for n in text.split(",") if n.strip()]
    refuse = None
    if len(set(names)) < len(names):
        refuse = "a joint given twice"
    elif any(n not in HUBO_JOINTS for n in names):
        refuse = "an unknown joint"

    def call() -> Any:
        args = ws.parser().parse_args(["info", "--robot", "hubo_arm", "--joints", text])
        robot = load_robot_from_args(args)
        return robot, format_text(describe(robot))

    def check(result: Any) -> None:
        robot, _text = result
        wanted = [n for n in HUBO_JOINTS if n in names] if names else HUBO_JOINTS
        expect(robot.joint_names == wanted, f"joints {robot.joint_names}, not {wanted}")

    with contextlib.redirect_stderr(io.StringIO()):
        return run_case(call, check, tuple(names) + ("joint",), refuse)


# ------------------------------------------------------------------------ the classes


@dataclass(frozen=True)
class CaseClass:
    """One row of the outcome table: inputs (``strategy(ws)``), the runner, the CI count."""

    name: str
    strategy: Callable[[Workspace], Any]
    run: Callable[[Any, Workspace], Outcome]
    count: int


CASE_CLASSES = (
    CaseClass("data CSV (read_data)", lambda ws: csv_texts(), run_csv, 400),
    CaseClass("data NPZ (read_data)", lambda ws: npz_specs(), run_npz, 300),
    CaseClass("trajectory JSON", lambda ws: trajectory_objects(), run_trajectory, 400),
    CaseClass("params JSON (and the robot check)",
              lambda ws: params_texts(ws.params_template), run_params, 300),
    CaseClass("URDF (load_robot, check_urdf)", lambda ws: urdf_texts(), run_urdf, 400),
    CaseClass("URDF limit typos", lambda ws: urdf_limit_cases(), run_urdf_limits, 150),
    CaseClass("output paths (CLI path guard)", lambda ws: output_path_cases(),
              run_output_path, 150),
    CaseClass("files for the robot: sample", lambda ws: sample_cases(), run_sample_case, 60),
    CaseClass("files for the robot: point-to-point", lambda ws: point_to_point_cases(),
              run_point_to_point_case, 25),
    CaseClass("files for the robot: excite", lambda ws: excite_cases(), run_excite_case, 15),
    CaseClass("malformed logs (identify's reading)", lambda ws: log_cases(), run_log, 80),
    CaseClass("drive gains", lambda ws: gain_cases(), run_gains, 150),
    CaseClass("deep and huge JSON (every JSON reader)", lambda ws: json_cases(), run_json, 80),
    CaseClass("oversized sizes", lambda ws: size_cases(), run_size, 60),
    CaseClass("column-map typos", lambda ws: column_map_cases(), run_column_map, 60),
    CaseClass("obstacles (kept, or refused)", lambda ws: obstacle_cases(), run_obstacles, 40),
    CaseClass("joint lists (--joints)", lambda ws: joint_list_cases(), run_joint_list, 30),
)
