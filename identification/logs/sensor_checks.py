"""Dead or stuck sensors in a log, found from the log's own signals (no model).

* A torque column (``tau_``, or ``current_`` turned into torque) that is constant over a
  whole file (to 1e-12 of its magnitude: all zeros, a frozen value) is no sensor reading:
  a working sensor on a robot that moves shows at least its own noise.
* Measured velocities ``dq_`` against the derivative of the positions ``q_`` (and measured
  accelerations ``ddq_`` against that of ``dq_``, the same way): both are low-passed at
  ``velocity_lag.CHECK_CUTOFF`` (Hz, below the log's Nyquist frequency), where the motion
  lives and the noise is small. A joint is flagged when the two disagree grossly, i.e. the
  RMS of their difference is more than half the motion's RMS (``GROSS``: a factor of 2 in
  units, a flipped sign, a stuck signal all leave 0.5 to 2 times the motion) *and* more than
  ``NOISE_SIGMAS`` times what the two signals' own noise (``filtered_noise_std``, measured
  above the cut-off) explains. A joint at rest compares noise with noise and is never
  flagged. A position column that is constant while its dq_ moves is said so.

* Measured velocities that lag (or lead) the positions (``velocity_lag``, per file and per
  rate): named with the delay, its likely cause and what the velocity source does about it
  in the stage that reads the log (``USES``: the fit of identify, the states validate
  scores).

Each finding is one warning line naming the file, the column and the numbers; nothing is
refused: the checks know no model, and the data stay usable for what they measure right
(``--velocity-source positions`` ignores a wrong dq_).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from identification.logs.log_import import LogImport
from identification.logs.velocity_lag import check_band, lag_groups, log_file
from identification.signal.filters import DEFAULT_ORDER, filtered_noise_std, lowpass

GROSS = 0.5  # RMS difference / RMS motion beyond which the two disagree grossly
NOISE_SIGMAS = 5.0  # the difference must exceed this many times the noise's RMS
CONSTANT = 1e-12  # relative spread below which a column is constant
# what a biased velocity biases, by the stage that reads the log (``sensor_warnings(use=)``)
USES = {"fit": "the fit", "score": "the states the score is computed on"}


def _file_segments(logs: LogImport, index: int) -> list:
    return [s for s, f in zip(logs.segments, logs.segment_files, strict=True) if f == index]


def _constant(columns: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Per joint: whether ``columns`` (one (n, joints) array per segment) are constant over
    all of them, and their first value."""
    low = np.min([c.min(axis=0) for c in columns], axis=0)
    high = np.max([c.max(axis=0) for c in columns], axis=0)
    scale = np.maximum(np.abs(low), np.abs(high))
    return high - low <= CONSTANT * scale, columns[0][0]


def _derivative_mismatch(segments: list, measured: str = "dq", of: str = "q"
                         ) -> tuple[np.ndarray, ...] | None:
    """Per joint over the segments with the ``measured`` derivative (``dq`` or ``ddq``):
    RMS of (measured - derived from ``of``), RMS of the motion (the larger of the two), RMS
    of the noise both carry (per s), the gain of measured on derived, and the cut-off
    (Hz); None without that column to check. One joint at a time: the memory beyond the
    log is a few columns."""
    n_joints = segments[0].n_joints
    sums = np.zeros((6, n_joints))  # diff^2, measured^2, derived^2, cross, noise^2, weight
    cutoff = None
    for segment in segments:
        n = segment.n_samples
        if getattr(segment, measured) is None or getattr(segment, of) is None \
                or n < 16 * (DEFAULT_ORDER + 1):
            continue
        band = check_band(segment)
        if band is None:
            continue
        rate, cut = band
        cutoff = cut if cutoff is None else min(cutoff, cut)
        edge = min(int(np.ceil(3 * rate / cut)), n // 4)
        kept = slice(edge, n - edge)
        for j in range(n_joints):
            x, y = getattr(segment, of)[:, j:j + 1], getattr(segment, measured)[:, j:j + 1]
            m = lowpass(y, rate, cut)[kept, 0]
            d = lowpass(np.gradient(x, segment.t, axis=0), rate, cut)[kept, 0]
            noise = (filtered_noise_std(y, rate, cut, DEFAULT_ORDER, 0)[0] ** 2
                     + filtered_noise_std(x, rate, cut, DEFAULT_ORDER, 1)[0] ** 2)
            sums[:, j] += (np.sum((m - d) ** 2), np.sum(m**2), np.sum(d**2), np.sum(m * d),
                           m.shape[0] * noise, m.shape[0])
    weight = sums[5]
    if not weight.any():
        return None
    diff2, measured2, derived2, cross, noise2 = sums[:5] / weight
    gain = np.divide(cross, derived2, out=np.full_like(cross, np.inf), where=derived2 > 0)
    return (np.sqrt(diff2), np.sqrt(np.maximum(measured2, derived2)), np.sqrt(noise2), gain,
            cutoff)


def sensor_warnings(logs: LogImport, use: str = "fit") -> list[str]:
    """One line per dead or stuck sensor column in every file of ``logs`` (see the
    module), naming the file, the column and the numbers; ``use`` (a key of ``USES``):
    what the stage reading the logs does with them, named by the lag warnings."""
    if use not in USES:
        raise ValueError(f"unknown use of the logs '{use}' (choose from {', '.join(USES)})")
    lines = []
    lags = _lag_lines(logs.segments, use)
    for index, summary in enumerate(logs.files):
        segments = _file_segments(logs, index)
        if not segments:
            continue
        where = summary.get("file", segments[0].source)
        names = segments[0].joint_names
        torque = "current" if "current" in str(summary.get("torque_source", "")) else "tau"
        rows = sum(s.n_samples for s in segments)
        dead, value = _constant([s.tau for s in segments])
        for j in np.flatnonzero(dead):
            lines.append(f"{where}: column {torque}_{names[j]} is constant ({value[j]:.6g} "
                         f"{'N m' if torque == 'tau' else 'N m after the drive gain'} over all "
                         f"{rows} rows): a dead or disconnected sensor? the equations of "
                         f"{names[j]} fit it")
        lines += _mismatch_lines(where, names, segments)
        lines += lags.pop(log_file(segments[0]), [])  # once per file, however many windows
    return lines


def _lag_lines(segments: list, use: str) -> dict[str, list[str]]:
    """Per file (``log_file``): a warning per joint whose measured dq_ lags (or
    leads) the positions' derivative by a delay that matters (``velocity_lag.lag_groups``:
    per file and rate), with what velocity source auto does about it."""
    groups = lag_groups(segments)
    rates = {g.source: sum(h.source == g.source for h in groups) for g in groups}
    out: dict[str, list[str]] = {}
    for group in groups:
        lag = group.lag
        if lag is None:
            continue
        names = segments[group.indices[0]].joint_names
        at = f" at {group.rate:.6g} Hz" if rates[group.source] > 1 else ""
        explicit = any(segments[i].ddq is not None for i in group.indices)
        then = ("velocity source auto keeps measured dq_ and ddq_ as logged; "
                "--velocity-source positions estimates both from the positions" if explicit
                else "velocity source auto takes that joint's velocity from the positions "
                "when their noise is smaller than that")
        for j in np.flatnonzero(lag.significant):
            late = lag.delay[j] > 0
            cause = ("a drive's filtered velocity, or dq_ sampled after q_?" if late else
                     "positions logged late (q_ sampled after dq_) or a time-shifted dq_ "
                     "column?")
            out.setdefault(group.source, []).append(
                f"{group.source}: column dq_{names[j]} {'lags' if late else 'leads'} the "
                f"derivative of q_{names[j]}{at} by {1e3 * abs(lag.delay[j]):.3g} ms "
                f"(aligned, their difference falls from {100 * lag.share_at_zero[j]:.2g} % "
                f"to {100 * lag.share_aligned[j]:.2g} % of the motion, {lag.bias[j]:.3g} "
                f"rad/s): {cause} it biases {USES[use]} ({then})")
    return out


def _mismatch_lines(where: str, names: list[str], segments: list) -> list[str]:
    """The warnings of measured dq_ against q_ and measured ddq_ against dq_ (a stuck
    position sensor named as such)."""
    lines = []
    for measured, of in (("dq", "q"), ("ddq", "dq")):
        found = _derivative_mismatch(segments, measured, of)
        if found is None:
            continue
        diff, motion, noise, gain, cutoff = found
        still, value = _constant([getattr(s, of) for s in segments])
        bad = (diff > GROSS * motion) & (diff > NOISE_SIGMAS * noise)
        for j in np.flatnonzero(bad):
            if still[j]:
                lines.append(f"{where}: column {of}_{names[j]} is constant ({value[j]:.6g}) "
                             f"while {measured}_{names[j]} moves (RMS {motion[j]:.3g} per s "
                             f"below {cutoff:g} Hz): a stuck "
                             f"{'position' if of == 'q' else 'velocity'} sensor?")
                continue
            lines.append(f"{where}: column {measured}_{names[j]} disagrees with the derivative "
                         f"of {of}_{names[j]}: RMS difference {diff[j]:.3g} against "
                         f"{motion[j]:.3g} of motion below {cutoff:g} Hz and {noise[j]:.3g} of "
                         f"noise (per s), gain {gain[j]:.3g} where 1 is expected: wrong sign, "
                         f"units, or a stuck sensor? (--velocity-source positions does not use "
                         f"dq_ or ddq_)")
    return lines


def warn_sensors(logs: LogImport, warn: Callable[[str], None], use: str = "fit"
                 ) -> list[str]:
    """``sensor_warnings`` of ``logs`` (``use``: the stage's, a key of ``USES``), each
    passed to ``warn`` and recorded in the import summary (``sensor_warnings``, when there
    are any); returns them."""
    lines = sensor_warnings(logs, use)
    for line in lines:
        warn(line)
    if lines:
        logs.summary["sensor_warnings"] = lines
    return lines
