"""Identify's settings chosen by the log itself: the Coulomb speed, the filter cut-off and
the friction model by blocked cross-validation (``identification.streaming.cross_validation``)
unless given; the result is the settings to identify with, the logs planned at the chosen
cut-off and the ``settings_selection`` record of params.json."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

from hubo_arm.input_checks import warn_always
from hubo_arm.results.identify import SettingChoice, SettingsSelection
from hubo_arm.robot import Robot
from hubo_arm.stages.log_reading import ReadLogs, plan_logs
from identification.errors import DataError, InputError
from identification.logs.log_import import LogImport
from identification.logs.segments import native_rates, upsampling_ratio
from identification.regressor.base_parameters import compute_base_parameters
from identification.regressor.friction import (
    COULOMB_SPEED_NOISE_FACTOR,
    FRICTION_MODELS,
    default_min_speed,
)
from identification.regressor.observation import ColumnSet
from identification.signal.attenuation import ATTENUATION_WARNING
from identification.signal.filters import DEFAULT_CUTOFF
from identification.signal.state_error import StateError, noise_dominated, state_errors
from identification.streaming.cross_validation import (
    COULOMB_SPEEDS,
    CutoffPass,
    Selection,
    Superset,
    candidates,
    cross_validate,
    cutoff_candidates,
    has_coulomb,
    reduce_blocks,
    scoring_cutoff,
    split_blocks,
)

METRIC = ("pooled normalised RMS (estimation.validation) of the left-out blocks against the "
          "raw measured torque, on the same rows for every candidate: the friction model and "
          "Coulomb speed on validate's states (measured, or low-passed at its default "
          f"cut-off; where that low-pass removes over {100 * ATTENUATION_WARNING:g} % of the "
          "motion, at the lowest candidate cut-off that keeps it), the cut-off on each "
          "candidate's own states (own_states_score) among the cut-offs whose states are not "
          "noise-dominated (states_noise, the noise's share of the filtered states' power, "
          f"above {100 * ATTENUATION_WARNING:g} % and above a lower cut-off's states_loss + "
          "states_noise: identification.signal.state_error)")
SETTINGS = ("friction_model", "coulomb_speed", "cutoff")


@dataclass(frozen=True)
class Choice:
    """The settings to identify with (every searched setting fixed), the logs planned at
    its cut-off, the record (None when nothing was searched) and the Coulomb speed's
    source (None: as the settings say)."""

    settings: Any  # IdentifySettings
    logs: ReadLogs
    record: SettingsSelection | None
    coulomb_source: str | None


def _fallback(s: Any, logs: ReadLogs, cutoff: float, say: Callable[[str], None],
              why: str) -> Choice:
    """The documented defaults when cross-validation cannot run."""
    say(f"identify: settings not cross-validated ({why}): the defaults are used")
    return Choice(replace(s, cutoff=cutoff), logs, None,
                  None if s.coulomb_speed is not None else
                  f"{COULOMB_SPEED_NOISE_FACTOR:g} x the velocity noise (not cross-validated: "
                  f"{why})")


def unused_cutoff(logs: ReadLogs, cutoff: float | None) -> str | None:
    """The warning when a given ``cutoff`` (Hz) filters none of some files' segments
    (their accelerations are measured, used as logged), else None.

    The cut-off is the low-pass of the *estimated* derivatives: with measured ddq_ there is
    nothing to estimate, and cross-validation does not search it either ("not searched: the
    derivatives are measured"). Applying it anyway would mean discarding the measured
    derivatives, which is what ``--velocity-source positions`` asks for explicitly; one
    option never silently switches another, so the cut-off is not applied there and this
    says so and how."""
    if cutoff is None:
        return None
    files = logs.imported.files
    measured = sorted({logs.imported.segment_files[index] for info, index in
                       zip(logs.plans.prepared, logs.plans.indices, strict=True)
                       if not info.filtered})
    if not measured:
        return None
    names = ", ".join(str(files[f].get("file", f)) for f in measured[:3])
    more = f" and {len(measured) - 3} more" if len(measured) > 3 else ""
    return (f"cut-off {cutoff:g} Hz not applied to {names}{more}: the accelerations are "
            "measured (ddq_ columns) and used as logged, with no filter; --velocity-source "
            "positions estimates velocities and accelerations from the positions at that "
            "cut-off")


def upsampling_notes(imported: LogImport) -> list[str]:
    """One line per file resampled above its own rate (its stds count its own samples)."""
    rates = native_rates(imported.files, list(range(len(imported.files))))
    lines = []
    for summary, native in zip(imported.files, rates, strict=True):
        rate = summary.get("rate_hz")
        ratio = 1.0 if rate is None else upsampling_ratio(rate, native)
        if ratio == 1.0:
            continue
        lines.append(f"{summary.get('file')}: resampled at {rate:g} Hz, {ratio:.3g}x its own "
                     f"{native:.4g} Hz: the interpolated rows are not independent, so the "
                     f"standard deviations count the log's own samples (variances inflated "
                     f"by up to {ratio:.3g})")
    return lines


def warn_reading(logs: ReadLogs, imported: LogImport, cutoff: float | None,
                 warn: Callable[[str], None]) -> None:
    """``warn`` a given cut-off that filters nothing and each upsampled file, once."""
    for line in [unused_cutoff(logs, cutoff), *upsampling_notes(imported)]:
        if line is not None:
            warn(line)


def choose_settings(robot: Robot, imported: LogImport, s: Any, say: Callable[[str], None],
                    warn: Callable[[str], None] = warn_always, cutoff_given: bool = True) -> Choice:
    """Cross-validate what ``s`` leaves open (None: ``cutoff``, ``coulomb_speed``,
    ``friction_model``; the cut-off where derivatives are estimated); ``warn_reading``."""
    reading = DEFAULT_CUTOFF if s.cutoff is None else float(s.cutoff)
    logs = plan_logs(imported, s.log, reading, s.decimate, say)
    warn_reading(logs, imported, s.cutoff if cutoff_given else None, warn)
    estimated = [p for p in logs.plans.prepared if p.filtered]
    model_given = s.friction_model is not None or s.friction
    models = (s.resolved_friction_model(),) if model_given else FRICTION_MODELS
    coulomb = any(has_coulomb(m) for m in models)
    speeds = (float(s.coulomb_speed),) if s.coulomb_speed is not None else COULOMB_SPEEDS
    if not estimated:
        cutoffs: tuple[float | None, ...] = (None,)
    elif s.cutoff is not None:
        cutoffs = (reading,)
    else:
        cutoffs = cutoff_candidates(min(p.rate for p in estimated))
    searched = {"friction_model": len(models) > 1,
                "coulomb_speed": coulomb and s.coulomb_speed is None,
                "cutoff": len(cutoffs) > 1}
    if not any(searched.values()):
        cutoff = reading if cutoffs[0] is None else cutoffs[0]
        if cutoff != reading:
            logs = plan_logs(imported, s.log, cutoff, s.decimate)
        return Choice(replace(s, cutoff=cutoff), logs, None, None)
    columns = ColumnSet(armature=bool(s.armature), friction_model="viscous-coulomb-offset",
                        coulomb_speed=speeds[0])
    base = compute_base_parameters(robot.model, robot.q_lower, robot.q_upper, columns,
                                   seed=s.seed)
    try:
        superset = Superset(base, columns, robot.nv, speeds)
    except InputError as exc:
        return _fallback(s, logs, reading, say, str(exc))
    read = {c: logs if c in (None, reading) else plan_logs(imported, s.log, c, s.decimate)
            for c in cutoffs}
    passes, blocks_text = cutoff_passes(read, s.min_speed, coulomb)
    judged = judge_states(logs, cutoffs, estimated)
    states = validate_states(imported, s, read, judged.at)
    grid = candidates(cutoffs, models, speeds)
    say(f"identify: cross-validating {len(grid)} settings on {blocks_text} "
        f"({len(cutoffs)} regressor pass(es))")
    if judged.moved:
        say(scoring_states_line(judged))
    try:
        reduced = reduce_blocks(robot.model, superset, passes, s.decimate, states=states)
        selection = cross_validate(reduced, superset, grid, blocks_text, judged.rejected)
    except (DataError, ValueError) as exc:
        return _fallback(s, logs, reading, say, str(exc))
    chosen = selection.chosen
    cutoff = reading if chosen.cutoff is None else chosen.cutoff
    settings = replace(s, cutoff=cutoff, friction_model=chosen.friction_model,
                       coulomb_speed=(chosen.coulomb_speed if has_coulomb(chosen.friction_model)
                                      else s.coulomb_speed))
    record = selection_record(selection, searched, estimated=bool(estimated), judged=judged)
    for line in [*rejection_lines(judged.candidates, selection.rejected),
                 chosen_line(record, blocks_text)]:
        say(line)
    source = "cross-validated" if searched["coulomb_speed"] else None
    return Choice(settings, read[chosen.cutoff], record, source)


def chosen_line(record: SettingsSelection, blocks_text: str) -> str:
    """The CLI's line of the settings chosen."""
    units = {"cutoff": " Hz", "coulomb_speed": " rad/s"}
    return ("identify: chose " + ", ".join(
        f"{c.setting.replace('_', ' ')} {c.chosen:g}{units.get(c.setting, '')}"
        if isinstance(c.chosen, float) else f"{c.setting.replace('_', ' ')} {c.chosen}"
        for c in record.choices if c.chosen is not None)
        + f" (cross-validated on {blocks_text})")


@dataclass(frozen=True)
class JudgedStates:
    """What the state errors decide (``signal.state_error``): the errors of the cut-off
    candidates and of validate's default cut-off ``default_at`` (Hz; None with measured
    derivatives), the candidates left out as noise-dominated and the cut-off ``at`` of the
    states the friction settings are scored on (``scoring_states_cutoff``)."""

    errors: list[StateError] | None
    candidates: list[StateError]
    rejected: list[float]
    default_at: float | None
    at: float | None

    @property
    def moved(self) -> bool:
        return self.at != self.default_at

    def record(self, cutoff: float | None, rejected: tuple[float, ...]) -> dict[str, Any]:
        """The grid entry's fields of a candidate at ``cutoff``: its state error and, when
        the friction settings were not scored on validate's default states, their cut-off."""
        e = next((x for x in self.candidates if x.cutoff == cutoff), None)
        out: dict[str, Any] = {} if e is None else {
            "states_loss": e.loss, "states_noise": e.noise,
            "noise_dominated": cutoff in rejected}
        if self.moved:
            out["score_states_cutoff"] = self.at
        return out


def judge_states(logs: ReadLogs, cutoffs: tuple[float | None, ...], estimated: list
                 ) -> JudgedStates:
    """``JudgedStates`` of the logs (as read at the default or given cut-off)."""
    default_at = scoring_cutoff(min(p.rate for p in estimated)) if estimated else None
    errors = cutoff_state_errors(logs, cutoffs, default_at)
    mine = [e for e in errors or () if e.cutoff in cutoffs]
    rejected = noise_dominated(mine) if len(mine) > 1 else []
    at = scoring_states_cutoff(errors, default_at, cutoffs, rejected)
    return JudgedStates(errors, mine, rejected, default_at, at)


def cutoff_state_errors(logs: ReadLogs, cutoffs: tuple[float | None, ...],
                        default_at: float | None) -> list[StateError] | None:
    """The state error (``signal.state_error``: the motion the low-pass removes, the noise
    share it lets into the regressor) of each cut-off candidate and of validate's default
    ``default_at`` (Hz), over the segments of ``logs`` whose derivatives are estimated;
    None with measured derivatives or fewer than two cut-offs."""
    if default_at is None or any(c is None for c in cutoffs):
        return None
    values = sorted({*(float(c) for c in cutoffs), float(default_at)})
    segments = [logs.imported.segments[i] for i, plan in
                zip(logs.plans.indices, logs.plans.prepared, strict=True) if plan.filtered]
    if len(values) < 2 or not segments:
        return None
    return state_errors(segments, values)


def scoring_states_cutoff(errors: list[StateError] | None, default_at: float | None,
                          cutoffs: tuple[float | None, ...], rejected: list[float]
                          ) -> float | None:
    """The cut-off (Hz) of the states the friction model and Coulomb speed are scored on:
    validate's default (``scoring_cutoff``) unless its low-pass removes more than
    ``ATTENUATION_WARNING`` of the motion (``StateError.loss``; validate then warns that
    its score counts the filter's cut as model error and advises a higher cut-off), else
    the lowest candidate above it that keeps the motion (a quarter of that, as validate's
    advice ``attenuation.keeping_cutoff``) and whose states are not noise-dominated: a
    friction law is judged on the states it will be validated on, not on states that cut
    the motion it must explain. The default when no candidate does."""
    if errors is None or default_at is None:
        return default_at
    by = {e.cutoff: e for e in errors}
    if by[float(default_at)].loss <= ATTENUATION_WARNING:
        return default_at
    keeping = [float(c) for c in sorted(c for c in cutoffs if c is not None)
               if c > default_at and c not in rejected
               and by[float(c)].loss <= ATTENUATION_WARNING / 4]
    return keeping[0] if keeping else default_at


def scoring_states_line(judged: JudgedStates) -> str:
    """What the CLI says when the friction settings are scored on other than validate's
    default states."""
    by = {e.cutoff: e for e in judged.errors or ()}
    at, default_at = judged.at, judged.default_at
    return (f"identify: friction model and Coulomb speed scored on the {at:g} Hz states: "
            f"validate's default {default_at:g} Hz low-pass removes "
            f"{100 * by[float(default_at)].loss:.3g} % (RMS) of the logged accelerations' "
            f"motion ({100 * by[float(at)].loss:.2g} % at {at:g} Hz)")


def rejection_lines(errors: list[StateError] | None, rejected: tuple[float, ...]) -> list[str]:
    """What the CLI says of each cut-off left out for noise-dominated states."""
    if not errors or not rejected:
        return []
    by = {e.cutoff: e for e in errors}
    lines = []
    for c in rejected:
        lower = min((e for e in errors if e.cutoff < c), key=lambda e: e.total)
        lines.append(
            f"identify: cut-off {c:g} Hz left out: its states are noise-dominated (the "
            f"noise is {100 * by[c].noise_acceleration:.3g} % of the filtered "
            f"accelerations' power, {100 * by[c].noise_velocity:.2g} % of the velocities'; "
            "least squares on them is biased by about as much (errors in the regressor), "
            "which a torque prediction on those same states rewards) against a state error "
            f"of {100 * lower.total:.3g} % at {lower.cutoff:g} Hz (motion it removes "
            f"{100 * lower.loss:.2g} %)")
    return lines


def validate_states(imported: LogImport, s: Any, read: dict[float | None, ReadLogs],
                    at: float | None) -> CutoffPass | None:
    """The blocks as validate's state estimate at ``at`` Hz reads them
    (``scoring_states_cutoff``), on which the Coulomb speed and friction model are scored;
    None with measured derivatives (the first pass's states are validate's)."""
    if at is None:
        return None
    logs = read.get(at) or plan_logs(imported, s.log, at, s.decimate)
    return cutoff_passes({at: logs}, 0.0, False)[0][0]


def cutoff_passes(read: dict[float | None, ReadLogs], min_speed: float | None, coulomb: bool
                  ) -> tuple[list[CutoffPass], str]:
    """Per cut-off candidate its blocks (the logs as planned at it) and the Coulomb mask's
    minimum speed (given, else from its velocity noise); and what the blocks are."""
    passes, text = [], ""
    for c, r in read.items():
        speed = (float(min_speed) if min_speed is not None else
                 default_min_speed(r.velocity_noise) if coulomb else 0.0)
        kept = r.plans.indices
        blocks, text = split_blocks([r.imported.segments[i] for i in kept],
                                    [r.imported.segment_files[i] for i in kept])
        passes.append(CutoffPass(c, blocks, speed))
    return passes, text


def selection_record(selection: Selection, searched: dict[str, bool], estimated: bool,
                     judged: JudgedStates | None = None) -> SettingsSelection:
    """``settings_selection`` of params.json; with ``judged`` each grid entry says its
    cut-off's state error (``states_loss``, ``states_noise``, ``noise_dominated``) and,
    when the friction settings were not scored on validate's default states, the cut-off
    of those they were scored on (``score_states_cutoff``)."""
    chosen = selection.chosen
    choices = []
    for setting in SETTINGS:
        profile = selection.profile(setting)
        value: Any = getattr(chosen, setting)
        if setting == "cutoff" and not estimated:
            source = "not searched: the derivatives are measured (no filter)"
        elif setting == "coulomb_speed" and not has_coulomb(chosen.friction_model):
            source = ("cross-validated (the chosen friction model has no Coulomb term)"
                      if searched[setting] else "not used (no Coulomb term)")
        else:
            source = "cross-validated" if searched[setting] else "given"
        choices.append(SettingChoice(
            setting=setting, chosen=value, source=source,
            candidates=tuple(v for v, _ in profile if v is not None),
            scores=tuple(score for v, score in profile if v is not None)))
    own = selection.own_scores

    def finite(x: float) -> float | None:
        return x if math.isfinite(x) else None

    grid = tuple({"cutoff": c.cutoff, "friction_model": c.friction_model,
                  "coulomb_speed": c.coulomb_speed, "score": finite(score),
                  **({} if own is None else {"own_states_score": finite(own[c])}),
                  **({} if judged is None else judged.record(c.cutoff, selection.rejected))}
                 for c, score in selection.scores.items())
    return SettingsSelection(metric=METRIC, blocks=selection.blocks, folds=selection.folds,
                             method=selection.method, choices=tuple(choices), grid=grid)


def choice_line(choice: SettingChoice) -> str:
    """The CLI's line for one setting."""
    unit = {"cutoff": " Hz", "coulomb_speed": " rad/s"}.get(choice.setting, "")
    name = choice.setting.replace("_", " ")
    value = choice.chosen if isinstance(choice.chosen, str) or choice.chosen is None \
        else f"{choice.chosen:.3g}"
    if not choice.candidates:
        return f"identify: {name} {value}{unit} ({choice.source})"
    best = dict(zip(choice.candidates, choice.scores, strict=True)).get(choice.chosen)
    tried = ", ".join(c if isinstance(c, str) else f"{c:g}" for c in choice.candidates)
    score = "" if best is None else f", score {best:.4g}"
    return (f"identify: {name} {value}{unit} ({choice.source}{score}; candidates {tried})")
