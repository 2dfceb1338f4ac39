"""Stage ``validate``: score one or more models on the same logged samples.

What is scored (docs/design/validation.md): every row of each log but a logger's stale
repeats and the rows outside a ``file@T0:T1`` window, against its raw measured torque, on
states from validate's own estimator (``identification.streaming.scoring``: measured
velocities and accelerations as logged, else the zero-phase low-pass at validate's
``cutoff`` and central differences, per segment between gaps, interpolated back to each
row's stamp). The samples and states depend on the logs and validate's options only, so
every model is scored on the same ones.

A model is a ``params.json`` (``W(q, dq, ddq) @ standard_estimate`` over its columns, its
friction model and Coulomb speed included) or ``nominal`` (the URDF's own inertials, rotor
inertia and ``<dynamics damping friction>``, with an export's sidecar beside it its
offsets, Coulomb speed and rotor inertia: what export wrote; with none of them
Pinocchio's ``rnea``). The steps of ``run_validate``: read the
models (the robot from the first parameters file), check the outputs, read the logs with
their rows, choose the states, score every model in blocks (the metrics of
``identification.estimation.validation`` accumulated as they go; nothing of the log's size
kept unless plots are drawn or predictions written, the predictions written in blocks),
draw the figures (the models overlaid), then write ``report.json`` (``ValidateResult``),
the PNGs ``torque.png`` and ``torque_error.png`` and the predictions file, all or none.
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from hubo_arm.errors import HuboArmError
from hubo_arm.input_checks import state_units, units_of, warn_always
from hubo_arm.params_file import ParamsFile, read_params
from hubo_arm.results.validate import ValidateResult
from hubo_arm.robot import Robot, continuous_joints, resolve_robot
from hubo_arm.settings import is_number, with_changes
from hubo_arm.software import software_versions
from hubo_arm.stages.log_reading import (
    LOCK_TOLERANCE,
    LogSettings,
    data_specs,
    data_text,
    read_rows,
)
from hubo_arm.stages.params_robot import params_robot
from identification.errors import InputError
from identification.estimation.state_range import (
    OUTSIDE_WARNING,
    RangeExcess,
    StateRange,
    merged,
)
from identification.estimation.validation import ErrorSums
from identification.io.atomic import OutputSet
from identification.io.json_file import read_json_object
from identification.io.provenance import check_outputs, file_sha256, inputs_record
from identification.io.table_writer import BlockTable
from identification.logs.log_import import DataSpec, LogImport
from identification.regressor.friction import model_from_terms
from identification.regressor.observation import ColumnSet
from identification.regressor.parameters import N_LINK_PARAMETERS, standard_parameters
from identification.signal.attenuation import (
    ATTENUATION_WARNING,
    keeping_cutoff,
    motion_shares,
)
from identification.signal.filters import DEFAULT_CUTOFF, DEFAULT_ORDER
from identification.streaming.scoring import (
    ModelSums,
    ScoredBlock,
    ScoredModel,
    estimated,
    score_segments,
    scored_rows,
    state_segments,
    state_sources,
)
from identification.streaming.stream import stderr_progress
from identification.urdf.sidecar import read_exported_sidecar, sidecar_path

DEFAULT_MOVING_SPEED = 0.05  # rad/s: a joint "moves" above this speed (about 3 deg/s)
NOMINAL = "nominal"  # --params nominal: the URDF's own model (and an export's sidecar)
PLOT_BUCKETS = 4000  # longer series are plotted as the extremes of this many time buckets
PLOT_NAMES = ("torque.png", "torque_error.png")
PREDICTION_SUFFIXES = (".csv", ".npz")


@dataclass(frozen=True)
class ValidateSettings:
    """How the validation logs are read (``log``, a ``LogSettings``, as identify reads
    them); ``cutoff`` (Hz): the low-pass of validate's own state estimate (not the
    parameters file's); ``moving_speed`` (rad/s): a joint moves where its estimated speed
    exceeds this (the "moving" metrics)."""

    log: LogSettings = field(default_factory=LogSettings)
    cutoff: float = DEFAULT_CUTOFF
    moving_speed: float = DEFAULT_MOVING_SPEED

    def __post_init__(self) -> None:
        if not (is_number(self.moving_speed) and self.moving_speed >= 0):
            raise InputError(f"moving speed must be >= 0 rad/s, got {self.moving_speed}",
                             value=self.moving_speed)
        if not (is_number(self.cutoff) and self.cutoff > 0):
            raise InputError(f"validation cut-off must be a positive number of Hz, got "
                             f"{self.cutoff}", value=self.cutoff)


def check_output_path(path: str | os.PathLike) -> Path:
    """Raise unless ``path`` can be written as a file (its folder exists or can be made)."""
    target = Path(path)
    if target.is_dir():
        raise InputError(f"{target}: is a folder, not a file name", file=str(target))
    folder = target.parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir():
        raise InputError(f"{folder}: exists and is not a folder (output {target})",
                         file=str(folder))
    if not os.access(folder, os.W_OK | os.X_OK):
        raise InputError(f"{folder}: folder is not writable (output {target})", file=str(folder))
    return target


def plot_rows(error: np.ndarray, buckets: int = PLOT_BUCKETS) -> np.ndarray:
    """Rows to draw of a long series: all when short, else per bucket of consecutive
    samples those where some column of ``error`` (n, k) is smallest or largest, so spikes
    stay visible (a figure of 1e6 points per line costs hundreds of MB to draw)."""
    n = error.shape[0]
    if n <= 4 * buckets:
        return np.arange(n)
    size = -(-n // buckets)
    full = (n // size) * size
    blocks = error[:full].reshape(-1, size, error.shape[1])
    starts = (np.arange(blocks.shape[0]) * size)[:, None]
    picked = [starts + blocks.argmin(axis=1), starts + blocks.argmax(axis=1), starts,
              np.arange(full, n)[None, :]]
    return np.unique(np.concatenate([p.reshape(-1) for p in picked] + [np.array([n - 1])]))


# ----------------------------------------------------------------------------- the models


@dataclass(frozen=True)
class Model:
    """A model to validate: its name (the predictions' ``pred_<name>_<joint>``), where it
    comes from (a parameters file or ``nominal``) and what it predicts with."""

    name: str
    source: str
    params: ParamsFile | None  # None: the nominal model
    scored: ScoredModel
    note: str | None = None  # nominal: what of the URDF (and its sidecar) it holds
    sidecar: str | None = None  # nominal: the export sidecar read beside the URDF

    @property
    def method(self) -> str | None:
        return (self.params.method or None) if self.params is not None else None

    @cached_property
    def fitted_record(self) -> dict[str, Any]:
        """What the model says of its fit: its params file, or for ``nominal`` the
        ``source`` an export's sidecar records (its params file's ``state_range`` and the
        ``inputs`` it was identified on, as ``identified_on``); {} for a plain URDF. Read
        once per model (the sidecar is a file)."""
        if self.params is not None:
            return self.params.raw
        if self.sidecar is None:
            return {}
        source = read_json_object(self.sidecar, "sidecar").get("source") or {}
        return {"state_range": source.get("state_range"),
                "inputs": source.get("identified_on") or [],
                "import": {"locked_joints": source.get("locked_joints")}
                } if isinstance(source, dict) else {}


def is_nominal(path: Any) -> bool:
    """True for ``nominal`` (the URDF's model), not a file."""
    return isinstance(path, str) and path == NOMINAL


def model_names(sources: list[str]) -> list[str]:
    """A short distinct name per model: ``nominal``, or the file's stem (its folder's name
    in front when two stems are equal, then numbered); letters, digits, ``_`` and ``-``."""
    def clean(text: str) -> str:
        return re.sub(r"[^A-Za-z0-9_-]+", "_", text).strip("_") or "model"

    stems = [NOMINAL if is_nominal(s) else clean(Path(s).stem) for s in sources]
    names = []
    for source, stem in zip(sources, stems, strict=True):
        name = stem
        if stems.count(stem) > 1 and not is_nominal(source):
            name = clean(f"{Path(source).resolve().parent.name}_{stem}")
        base, k = name, 2
        while name in names:
            name, k = f"{base}_{k}", k + 1
        names.append(name)
    return names


@dataclass(frozen=True)
class NominalDynamics:
    """What ``nominal`` scores beyond the URDF's inertials: its joints' viscous and
    Coulomb friction (``<dynamics damping friction>``), rotor inertia (``<dynamics
    armature>``) and, from an export's sidecar beside it, the friction offsets, the
    Coulomb smoothing speed and the rotor inertia (``identification.urdf.sidecar``)."""

    viscous: np.ndarray  # N m s/rad
    coulomb: np.ndarray  # N m
    offset: np.ndarray  # N m
    armature: np.ndarray  # kg m^2
    coulomb_speed: float  # rad/s; 0: the hard sign
    sidecar: str | None  # the sidecar read, None: none beside the URDF

    def columns(self) -> ColumnSet:
        """The columns that hold these terms (the friction ones a model needs)."""
        viscous, coulomb = bool(np.any(self.viscous)), bool(np.any(self.coulomb))
        offset = bool(np.any(self.offset))
        if offset:
            viscous = coulomb = True  # an offset comes with both (the friction models)
        model = model_from_terms(viscous, coulomb, offset)
        return ColumnSet(armature=bool(np.any(self.armature)), friction_model=model,
                         coulomb_speed=self.coulomb_speed if coulomb else 0.0)

    def describe(self, urdf: Path) -> str:
        """One line: what of the URDF (and the sidecar) the nominal model holds."""
        terms = ["inertials"]
        terms += ["<dynamics damping> (viscous)"] if np.any(self.viscous) else []
        terms += ["<dynamics friction> (Coulomb, "
                  + (f"tanh(dq / {self.coulomb_speed:g} rad/s))" if self.coulomb_speed > 0
                     else "sign(dq))")] if np.any(self.coulomb) else []
        terms += ["rotor inertia"] if np.any(self.armature) else []
        terms += ["friction offsets"] if np.any(self.offset) else []
        text = f"nominal model of {urdf.name}: its {', '.join(terms)}"
        if self.sidecar is not None:
            text += f", with the sidecar {Path(self.sidecar).name} (offsets, Coulomb speed, " \
                    "rotor inertia)"
        return text


def nominal_dynamics(robot: Robot) -> NominalDynamics:
    """The URDF's joint dynamics and, when an export's sidecar is beside it (checked
    against the URDF's SHA-256, joints and ``<dynamics armature>``:
    ``sidecar.read_exported_sidecar``, as the export's reload), the sidecar's offsets,
    Coulomb speed and rotor inertia."""
    model = robot.model
    n = robot.nv
    viscous = np.asarray(model.damping, dtype=float).copy()
    coulomb = np.asarray(model.friction, dtype=float).copy()
    armature = np.asarray(model.armature, dtype=float).copy()
    offset, speed, found = np.zeros(n), 0.0, None
    path = sidecar_path(robot.urdf_path)
    if path.is_file():  # the export's own reader: the pair must match, armature too
        content = read_exported_sidecar(robot.urdf_path, path, robot.joint_names)
        offset, speed = content["offset"], float(content["coulomb_speed"])
        armature, found = content["armature"].copy(), str(path)
    return NominalDynamics(viscous, coulomb, offset, armature, speed, found)


def nominal_model(robot: Robot, dynamics: NominalDynamics | None = None) -> ScoredModel:
    """The URDF's own model: its link inertials, its joints' rotor inertia and friction
    (``nominal_dynamics``: the URDF's ``<dynamics>`` and an export's sidecar), on the
    columns of the observation matrix (with neither: Pinocchio's ``rnea``)."""
    dynamics = nominal_dynamics(robot) if dynamics is None else dynamics
    columns = dynamics.columns()
    theta = standard_parameters(robot.model)
    n = robot.nv
    values = {"fv": dynamics.viscous, "fc": dynamics.coulomb, "f0": dynamics.offset,
              "Ia": dynamics.armature}
    extra = [values[name.partition("_")[0]][int(name.partition("_")[2]) - 1]
             for name in columns.names(n)[N_LINK_PARAMETERS * n:]]
    return ScoredModel(NOMINAL, np.concatenate([theta, np.asarray(extra, dtype=float)]),
                       columns)


def read_models(robot: Robot | str | None, params_paths: list,
                warn: Callable[[str], None] | None = None,
                say: Callable[[str], None] | None = None) -> tuple[Robot, list[Model]]:
    """The robot and every model of ``params_paths`` (files or ``nominal``): the robot is
    the given one or the first file's, and every file must fit it (its joints; another
    URDF than the identified one is a warning, ``stages.params_robot``)."""
    warn = warn or warn_always
    say = say or (lambda _msg: None)
    sources = [p if is_nominal(p) else os.fspath(p) for p in params_paths]
    if not sources:
        raise InputError("no parameters given (--params params.json, or nominal)")
    files = {s: read_params(s) for s in sources if not is_nominal(s)}
    if files:
        for params in files.values():
            robot = params_robot(params, robot, warn, "validate")
    elif robot is None:
        raise HuboArmError("--params nominal needs the robot: give --robot (or a parameters "
                           "file)")
    else:
        robot = resolve_robot(robot)
    models = []
    for name, source in zip(model_names(sources), sources, strict=True):
        if is_nominal(source):
            dynamics = nominal_dynamics(robot)
            note = dynamics.describe(Path(robot.urdf_path))
            say(f"validate: {note}")
            models.append(Model(name, NOMINAL, None, nominal_model(robot, dynamics), note,
                                dynamics.sidecar))
            continue
        params = files[source]
        models.append(Model(name, source, params, ScoredModel(
            name, params.standard_estimate, params.columns)))
    return robot, models


# ----------------------------------------------------------------------------- the steps


def output_targets(out_path: str | os.PathLike | None, plot_dir: str | os.PathLike | None,
                   predictions: str | os.PathLike | None, inputs: list
                   ) -> tuple[Path | None, list[Path], Path | None]:
    """The report, plot and predictions paths, checked writable, distinct and none of them
    an input (the predictions a .csv or .npz)."""
    report = check_output_path(out_path) if out_path is not None else None
    plots = ([check_output_path(Path(plot_dir) / name) for name in PLOT_NAMES]
             if plot_dir is not None else [])
    table = check_output_path(predictions) if predictions is not None else None
    targets = ([report] if report is not None else []) + plots
    if len({t.resolve() for t in targets}) < len(targets):
        raise InputError(f"{out_path}: the report would overwrite a plot of {plot_dir}",
                         file=str(out_path))
    if table is not None and table.resolve() in {t.resolve() for t in targets}:
        raise InputError(f"{predictions}: the predictions would overwrite another output",
                         file=str(predictions))
    outputs: dict[Any, tuple[str, ...] | None] = {t: None for t in targets}
    if table is not None:
        outputs[table] = PREDICTION_SUFFIXES
    check_outputs(outputs, inputs)
    return report, plots, table


@dataclass
class ValidationLogs:
    """The logs read (``imported``) and the segments as the states are estimated."""

    imported: LogImport
    segments: list
    velocity_choice: Any
    attenuation: dict[str, float] | None = None  # motion_attenuation
    fit_logs: list[tuple[str, str]] = field(default_factory=list)  # (log, params): in-sample
    # per model and log file, its rows outside the states it was identified on (None: none
    # recorded)
    coverage: list[list[RangeExcess] | None] = field(default_factory=list)
    # per model name, the locked joints whose pose the logs moved (``moved_locks``)
    moved_locks: dict[str, dict[str, Any]] = field(default_factory=dict)

    @property
    def n_rows(self) -> int:
        return scored_rows(self.segments)


def read_validation_logs(robot: Robot, specs: list[DataSpec], s: ValidateSettings,
                         say: Callable[[str], None]) -> ValidationLogs:
    """The logs with their rows (``read_rows``) and the segments the states come from
    (``state_segments``: validate's cut-off and velocity source)."""
    imported = read_rows(robot, specs, s.log)
    segments, choice = state_segments(imported.segments, float(s.cutoff),
                                      s.log.velocity_source)
    if choice is not None:
        say(f"validate: {choice.describe()}")
    logs = ValidationLogs(imported, segments, choice)
    logs.attenuation = motion_attenuation(robot, logs, float(s.cutoff))
    return logs


def fit_logs(models: list[Model], specs: list[DataSpec],
             warn: Callable[[str], None] | None) -> list[tuple[str, str]]:
    """``(log, params file)`` for each whole log (no window given) a model was identified
    on (the same SHA-256 in its params file's ``inputs``): its score is an in-sample fit,
    not a held-out prediction; each one ``warn``-ed (None: not)."""
    logs = {file_sha256(p): str(p) for spec in specs if spec.t_start is None
            and spec.t_end is None for p in spec.paths if Path(p).is_file()}
    found = []
    for model in models:
        fitted = {e.get("sha256") for e in (model.fitted_record.get("inputs") or [])
                  if isinstance(e, dict)}
        found += [(path, model.source) for digest, path in logs.items() if digest in fitted]
    for path, source in found if warn is not None else []:
        warn(f"validate: {path} is a log {source} was identified on (the same SHA-256): its "
             "score is the fit's, not a prediction of new data")
    return found


def identified_ranges(robot: Robot, models: list[Model], n_files: int,
                      say: Callable[[str], None]) -> list[list[RangeExcess] | None]:
    """Per model, one counter per log file of the scored rows outside the positions and
    velocities its params file says it was identified on (``state_range``; continuous
    joints modulo a turn); None: the nominal model, a file written before it was recorded,
    or one identified on other joints."""
    periodic = continuous_joints(robot)
    out: list[list[RangeExcess] | None] = []
    for model in models:
        record = model.fitted_record.get("state_range")
        identified = (None if record is None else StateRange.from_json(
            record, robot.joint_names, model.source, periodic))
        out.append(None if identified is None
                   else [RangeExcess(identified) for _ in range(n_files)])
        if identified is None and model.params is not None:
            say(f"validate: {model.name}: its params file records no identified states "
                "(state_range: written before it was, or for other joints): rows outside them "
                "are not counted")
    return out


def warn_outside(robot: Robot, models: list[Model], logs: ValidationLogs,
                 warn: Callable[[str], None]) -> None:
    """One ``warn`` line per model and log file with OUTSIDE_WARNING or more of its scored
    rows outside the states the model was identified on, naming the joint most often
    outside and how."""
    units = state_units(robot)
    files = [f["file"] for f in logs.imported.files]
    for model, counts in zip(models, logs.coverage, strict=True):
        for name, excess in zip(files, counts, strict=True) if counts else ():
            if excess.rows == 0 or excess.share < OUTSIDE_WARNING:
                continue
            where = f" of {name}" if len(files) > 1 else ""
            warn(f"validate: {model.name}: {100 * excess.share:.1f} % of the scored rows{where} "
                 "leave the states its identification logs covered "
                 f"({excess.worst(robot.joint_names, units)}): its score there measures "
                 "extrapolation; identify on logs that cover them")


def moved_locks(model: Model, logs: ValidationLogs) -> dict[str, Any]:
    """The joints locked both in the model's identification and here whose lock pose the
    logs moved (by more than LOCK_TOLERANCE): joint -> {"identified", "logged"} (rad or m):
    the links they carry sit where the fit never saw them."""
    fitted = (model.fitted_record.get("import") or {}).get("locked_joints") or {}
    logged = logs.imported.summary.get("locked_joints") or {}
    out = {}
    for joint, entry in fitted.items():
        here = logged.get(joint)
        if not (isinstance(entry, dict) and isinstance(here, dict)):
            continue
        a, b = entry.get("position"), here.get("position")
        if isinstance(a, (int, float)) and isinstance(b, (int, float)) \
                and abs(float(a) - float(b)) > LOCK_TOLERANCE:
            out[joint] = {"identified": float(a), "logged": float(b)}
    return out


def warn_moved_locks(models: list[Model], logs: ValidationLogs,
                     warn: Callable[[str], None]) -> dict[str, dict[str, Any]]:
    """Per model (by name) its ``moved_locks``, each ``warn``-ed in one line."""
    found = {}
    for model in models:
        moved = moved_locks(model, logs)
        if moved:
            found[model.name] = moved
            warn(f"validate: {model.name}: the logs hold locked joint"
                 f"{'s' if len(moved) > 1 else ''} " + ", ".join(
                     f"{j} at {m['logged']:.4g} where it was identified at {m['identified']:.4g}"
                     for j, m in moved.items())
                 + " (rad or m): the links it carries sit where the fit never saw them, so the "
                 "score measures extrapolation; identify on such a log, or keep the joint "
                 "(--joints)")
    return found


def range_record(counts: list[RangeExcess] | None, logs: ValidationLogs, names: list[str],
                 moved: dict[str, Any] | None = None) -> dict[str, Any] | None:
    """A model's ``state_range`` entry: the rows outside over every file, per file, and the
    locked joints the logs hold elsewhere than the fit (``moved_locks``)."""
    extra = {"locked_joints_moved": moved} if moved else {}
    if counts is None or not sum(c.rows for c in counts):
        return extra or None
    files = [f["file"] for f in logs.imported.files]
    return merged(counts).to_json(names) | {"files": [
        {"file": name, "rows": c.rows, "rows_outside": c.rows_outside,
         "share_outside": c.share} for name, c in zip(files, counts, strict=True)]} | extra


def motion_attenuation(robot: Robot, logs: ValidationLogs, cutoff: float
                       ) -> dict[str, float] | None:
    """Per joint, the relative RMS error validate's low-pass puts into the estimated
    accelerations of the logged motion below ``cutoff`` (``signal.attenuation``), over the
    segments whose states are estimated (None when none is); a ``warn_always`` line when
    one exceeds ATTENUATION_WARNING and stands above the scatter the positions' noise
    leaves in it (3 sigma), with the cut-off that would keep it below a quarter of that:
    the score would blame the model for what the filter cut."""
    segments = [seg for seg in logs.segments if estimated(seg)]
    found = motion_shares(segments, cutoff)
    if found is None:
        return None
    share, seen = found
    worst = int(np.argmax(seen))
    if seen[worst] > ATTENUATION_WARNING:
        better = keeping_cutoff(segments, cutoff, [cutoff * 2 ** k for k in range(1, 6)])
        warn_always(
            f"validate: the {cutoff:g} Hz low-pass of the states removes "
            f"{100 * share[worst]:.1f} % (RMS) of {robot.joint_names[worst]}'s accelerations "
            "in the logged motion: the score counts that as model error"
            + (f"; validate with --cutoff {better:g}" if better is not None else ""))
    return dict(zip(robot.joint_names, (float(x) for x in share), strict=True))


def prediction_columns(joints: list[str], models: list[Model], several_logs: bool) -> list[str]:
    """The predictions file's columns: t, (log,) tau_, q_, dq_, ddq_ per joint, then
    pred_<model>_<joint> per model."""
    names = ["t"] + (["log"] if several_logs else [])
    for prefix in ("tau", "q", "dq", "ddq"):
        names += [f"{prefix}_{j}" for j in joints]
    for model in models:
        names += [f"pred_{model.name}_{j}" for j in joints]
    return names


@dataclass
class Series:
    """The scored rows kept to draw them (only with plots)."""

    file: list[np.ndarray] = field(default_factory=list)
    t: list[np.ndarray] = field(default_factory=list)
    measured: list[np.ndarray] = field(default_factory=list)
    predicted: list[list[np.ndarray]] = field(default_factory=list)

    def add(self, block: ScoredBlock) -> None:
        self.file.append(np.full(block.states.n, block.file))
        self.t.append(block.states.t)
        self.measured.append(block.states.tau)
        self.predicted.append(block.predicted)


def score_models(robot: Robot, logs: ValidationLogs, models: list[Model], s: ValidateSettings,
                 series: Series | None, table: BlockTable | None, verbose: bool,
                 say: Callable[[str], None]) -> list[ModelSums]:
    """Every model scored on every logged row, in blocks (predictions written and series
    kept as they go, when asked)."""
    n_files = len(logs.imported.files)
    say(f"validate: scoring {len(models)} model(s) on {logs.n_rows} samples of {n_files} "
        f"log(s), {len(logs.segments)} segment(s)")

    def on_block(block: ScoredBlock) -> None:
        for counts in logs.coverage:
            if counts is not None:
                counts[block.file].add(block.states.q, block.states.dq)
        if series is not None:
            series.add(block)
        if table is not None:
            st = block.states
            parts = [st.t[:, None]] + ([np.full((st.n, 1), float(block.file))]
                                       if n_files > 1 else [])
            parts += [st.tau, st.q, st.dq, st.ddq, *block.predicted]
            table.add(np.hstack(parts))

    callback = stderr_progress("validate", write=say) if verbose else None
    return score_segments(robot.model, logs.segments, logs.imported.segment_files, n_files,
                          [m.scored for m in models], cutoff=float(s.cutoff),
                          moving_speed=float(s.moving_speed), on_block=on_block,
                          progress=callback)


def sample_record(logs: ValidationLogs) -> dict[str, Any]:
    """How the samples were chosen, per file: the rows read, stale rows dropped, rows
    outside the window, rows scored (rows with a repeated stamp among them)."""
    files = []
    for index, summary in enumerate(logs.imported.files):
        scored = sum(seg.rows.n_rows for seg, f in zip(logs.segments,
                                                       logs.imported.segment_files,
                                                       strict=True) if f == index)
        read, stale = int(summary["rows_read"]), int(summary["stale_rows_dropped"])
        files.append({
            "file": summary["file"], "window": summary["window"], "rows_read": read,
            "incomplete_rows_dropped": summary["incomplete_rows_dropped"],
            "stale_rows_dropped": stale, "rows_outside_window": read - stale - scored,
            "repeated_stamps_scored": scored - int(summary["rows_in_window"]),
            "rows_scored": scored,
            "segments": sum(1 for f in logs.imported.segment_files if f == index)})
    return {"rows_scored": logs.n_rows,
            "rule": "every row of the window but stale rows (exact repeats of the row before)",
            "files": files,
            **({"identification_logs": [{"file": log, "params": source}
                                        for log, source in logs.fit_logs]}
               if logs.fit_logs else {})}


def states_record(logs: ValidationLogs, s: ValidateSettings) -> dict[str, Any]:
    """How the states were estimated (the same for every model)."""
    kinds = {estimated(seg) for seg in logs.segments}
    derivatives = ("estimated" if kinds == {True} else "measured" if kinds == {False}
                   else "measured in part")
    first = next((seg for seg in logs.segments if estimated(seg) == (True in kinds)),
                 logs.segments[0])
    resampled = any(f["resampled"] for f in logs.imported.files)
    out: dict[str, Any] = {
        "estimator": "validate (docs/design/validation.md)",
        "derivatives": derivatives,
        "sources": state_sources(first, float(s.cutoff)),
        "cutoff_hz": float(s.cutoff),
        **({} if logs.attenuation is None else {"motion_attenuation": logs.attenuation}),
        "filter": f"Butterworth order {DEFAULT_ORDER}, zero phase (forward and backward), odd "
                  "padding over three cut-off periods at each segment end",
        "differences": "central, one-sided at each segment's first and last sample",
        "rows": ("resampled to a uniform grid (cubic spline) for the estimate; the states "
                 "at each row's stamp by 4-point Lagrange interpolation" if resampled
                 else "the uniform samples themselves"),
        "velocity_source": s.log.velocity_source,
        "segments": len(logs.segments),
        "segments_of_one_row": sum(1 for seg in logs.segments if seg.n_samples == 1),
    }
    if logs.velocity_choice is not None:
        out["velocity_choice"] = {**logs.velocity_choice.to_dict(),
                                  "text": logs.velocity_choice.describe()}
    if derivatives != "estimated":
        out["measured"] = "measured dq_ and ddq_ as logged (velocity_source positions: " \
                          "estimated instead)"
    return out


def unit_groups(robot: Robot) -> dict[str, list[int]] | None:
    """The joints (indices) of each effort unit -- ``N m`` revolute, ``N`` prismatic --
    when the arm has both; None when every joint has the same unit."""
    groups: dict[str, list[int]] = {}
    for j, units in enumerate(units_of(robot)):
        groups.setdefault(units["effort"], []).append(j)
    return groups if len(groups) > 1 else None


POOLED_BY_UNIT = ("the joints are not all in one unit: the pooled RMS and max errors are "
                  "given per unit (overall_by_unit: N m over the revolute joints, N over the "
                  "prismatic ones); overall pools only the normalised RMS (sqrt(sum e^2 / "
                  "sum tau^2)) and the variance explained, which have no unit")


def scored(sums: ErrorSums | None, names: list[str],
           groups: dict[str, list[int]] | None) -> dict[str, Any] | None:
    """The metrics per joint and pooled (None: nothing counted). With ``groups`` (joints
    in N m and in N): the pooled RMS and max errors are None, which would add N m to N,
    and ``overall_by_unit`` holds the pooled entry of each unit's joints."""
    if sums is None or sums.n_counted == 0:
        return None
    out = sums.score(names).to_dict()
    if groups is not None:
        out["overall"] |= {"rms_error": None, "max_error": None}
        out["overall_by_unit"] = {unit: None if (pooled := sums.pooled(joints)) is None
                                  else pooled.to_dict() for unit, joints in groups.items()}
    return out


def model_entry(model: Model, sums: ModelSums, logs: ValidationLogs, names: list[str],
                groups: dict[str, list[int]] | None = None,
                coverage: list[RangeExcess] | None = None) -> dict[str, Any]:
    """One model's entry of report.json (``groups``: ``unit_groups``)."""
    every = scored(sums.total("all"), names, groups)
    files = []
    for index, summary in enumerate(logs.imported.files):
        part = sums.all[index]
        entry: dict[str, Any] = {"file": summary["file"], "window": summary["window"],
                                 "rows": int(part.count[0])}
        if part.count[0]:
            score = scored(part, names, groups)
            entry["rms_error"] = part.rms_error().tolist()
            entry["overall"] = score["overall"]
            if groups is not None:
                entry["overall_by_unit"] = score["overall_by_unit"]
        files.append(entry)
    columns = model.scored.columns
    return {
        "name": model.name, "params": model.source, "method": model.method,
        "friction_model": columns.model, "coulomb_speed": columns.coulomb_speed,
        "joints": every["joints"], "overall": every["overall"],
        "overall_by_unit": every.get("overall_by_unit"),
        "moving": scored(sums.total("moving"), names, groups) or {
            "joints": dict.fromkeys(names), "overall": None},
        "files": files,
        "against_filtered_torque": scored(sums.total("filtered"), names, groups),
        "nominal": model.note,
        "state_range": range_record(coverage, logs, names, logs.moved_locks.get(model.name)),
    }


def validate_result(robot: Robot, models: list[Model], specs: list[DataSpec],
                    s: ValidateSettings, logs: ValidationLogs, sums: list[ModelSums],
                    plots: list[Path], report: Path | None, predictions: Path | None
                    ) -> ValidateResult:
    """The result of the steps, as report.json holds it."""
    names = robot.joint_names
    groups = unit_groups(robot)
    sidecars = [m.sidecar for m in models if m.sidecar is not None]
    sources = [m.source for m in models if m.params is not None]
    return ValidateResult(
        software=software_versions(),
        robot=robot.name,
        joint_names=names, data=data_text(specs), n_samples=logs.n_rows,
        samples=sample_record(logs), states=states_record(logs, s),
        moving_speed=float(s.moving_speed),
        models=[model_entry(m, own, logs, names, groups, c) for m, own, c in zip(
            models, sums, logs.coverage or [None] * len(models), strict=True)],
        effort_units=None if groups is None else {
            "joints": {name: units["effort"] for name, units in zip(names, units_of(robot),
                                                                    strict=True)},
            "pooled": POOLED_BY_UNIT},
        import_summary={**logs.imported.summary, "files": logs.imported.files},
        inputs=inputs_record([*dict.fromkeys(sources), robot.urdf_path, *sidecars[:1],
                              *[p for spec in specs for p in spec.paths],
                              *s.log.input_files()]),
        plots=[str(p) for p in plots],
        predictions=None if predictions is None else str(predictions), path=report,
    )


def render_plots(robot: Robot, result: ValidateResult, series: Series, specs: list[DataSpec],
                 plots: list[Path], say: Callable[[str], None]) -> list[tuple[Path, bytes]]:
    """The two figures as PNG bytes (every model overlaid), rendered before any file is
    written (a plotting failure leaves nothing behind); long series drawn by ``plot_rows``."""
    from hubo_arm.plots.identification import figure_png, torque_error_figure, torque_fit_figure

    fit_path, error_path = plots
    say(f"validate: drawing {fit_path.name} and {error_path.name}")
    files = np.concatenate(series.file)
    t = np.concatenate(series.t)
    measured = np.concatenate(series.measured)
    predicted = [np.concatenate([block[k] for block in series.predicted])
                 for k in range(len(result.models))]
    t_plot = np.empty_like(t)
    shift = 0.0
    for index in np.unique(files):  # the logs one after the other on the time axis
        mine = files == index
        t_plot[mine] = t[mine] - t[mine][0] + shift
        shift = t_plot[mine][-1] + (float(np.median(np.diff(t[mine])))
                                    if np.count_nonzero(mine) > 1 else 0.0)
    errors = [p - measured for p in predicted]
    rows = plot_rows(np.hstack(errors))
    names = robot.joint_names
    labels = [m.name for m in result.models]
    drawn = {label: p[rows] for label, p in zip(labels, predicted, strict=True)}
    drawn_errors = {label: e[rows] for label, e in zip(labels, errors, strict=True)}
    rms = {m.name: [m.joints[j].rms_error for j in names] for m in result.models}
    name = ", ".join(spec.path.name for spec in specs)
    return [
        (fit_path, figure_png(torque_fit_figure(
            t_plot[rows], measured[rows], drawn, names,
            title=f"Measured and predicted torque ({name})"))),
        (error_path, figure_png(torque_error_figure(
            t_plot[rows], drawn_errors, names,
            title=f"Torque error, predicted - measured ({name})", rms=rms))),
    ]


def run_validate(
    robot: Robot | str | None,
    params_path: str | os.PathLike | list,
    data_path: str | os.PathLike | list,
    out_path: str | os.PathLike | None = None,
    plot_dir: str | os.PathLike | None = None,
    progress: Callable[[str], None] | None = None,
    settings: ValidateSettings | None = None,
    predictions_path: str | os.PathLike | None = None,
    warn: Callable[[str], None] | None = None,
    fit_data: bool = False,
    **changes: Any,
) -> ValidateResult:
    """Score the models ``params_path`` (a ``params.json``, ``"nominal"`` or a list of them)
    on ``data_path`` (one log or a list, each ``file`` or ``file@T0:T1``); returns the result
    (and writes it to ``out_path``, if given); PNG plots go to ``plot_dir`` (None: no
    plots), the predictions to ``predictions_path`` (.csv or .npz; None: none). ``robot``
    None loads the robot named in the first parameters file. ``settings`` / ``changes``:
    ``ValidateSettings`` (the fields of its ``log`` by their names); ``warn`` gets what
    the user must not miss (default: printed on stderr), among it a log a model was
    identified on, unless ``fit_data`` says the fit is what is scored (recorded either way:
    ``samples.identification_logs``)."""
    say = progress or (lambda _msg: None)
    s = with_changes(ValidateSettings, settings, changes)
    specs = data_specs(data_path)
    paths = list(params_path) if isinstance(params_path, (list, tuple)) else [params_path]
    robot, models = read_models(robot, paths, warn, say)
    inputs = [*[m.source for m in models if m.params is not None],
              *[p for spec in specs for p in spec.paths]]
    report, plots, table_path = output_targets(out_path, plot_dir, predictions_path, inputs)
    say(f"validate: {robot.name}, model(s) {', '.join(m.name for m in models)}, reading "
        f"{len(specs)} data file(s)")
    logs = read_validation_logs(robot, specs, s, say)
    logs.fit_logs = fit_logs(models, specs, None if fit_data else (warn or warn_always))
    logs.coverage = identified_ranges(robot, models, len(logs.imported.files), say)
    series = Series() if plots else None
    table = (BlockTable(table_path, prediction_columns(robot.joint_names, models,
                                                       len(specs) > 1), logs.n_rows)
             if table_path is not None else None)
    try:
        sums = score_models(robot, logs, models, s, series, table, progress is not None, say)
        warn_outside(robot, models, logs, warn or warn_always)
        logs.moved_locks = warn_moved_locks(models, logs, warn or warn_always)
        result = validate_result(robot, models, specs, s, logs, sums, plots, report,
                                 table_path)
        pngs = render_plots(robot, result, series, specs, plots, say) if plots else []
        with OutputSet() as out:
            for path, payload in pngs:
                out.bytes(path, payload)
            if table is not None:
                out.write(table_path, table.writer())
            if report is not None:
                out.json(report, result.to_json())
    finally:
        if table is not None:
            table.close()
    say_scores(result, [p for p in (out_path, table_path) if p], say)
    return result


def say_scores(result: ValidateResult, written: list, say: Callable[[str], None]) -> None:
    """One progress line per model (its pooled and moving-sample errors) and the files
    written."""
    for model in result.models:
        say(f"validate: {model.name}: {result.n_samples} samples, RMS error "
            f"{rms_text(model.overall, model.overall_by_unit)} (normalised "
            f"{_text(model.overall.normalised_rms)})"
            + (f", moving samples {rms_text(model.moving.overall, model.moving.overall_by_unit)}"
               if model.moving.overall else ""))
    if written:
        say("validate: wrote " + ", ".join(str(p) for p in written))


def _text(value: float | None) -> str:
    return "-" if value is None else f"{value:.4g}"


def rms_text(overall: Any, by_unit: dict[str, Any] | None) -> str:
    """The pooled RMS error with its unit: ``0.12 N m``, or per unit (``0.12 N m, 1.5 N``)
    when the joints are not all in one."""
    if by_unit is None:
        return f"{overall.rms_error:.4g} N m"
    return ", ".join(f"{_text(None if m is None else m.rms_error)} {unit}"
                     for unit, m in by_unit.items())
