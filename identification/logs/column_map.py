"""A robot log's own column names and units mapped onto the toolkit's (``t``, ``q_<joint>``...).

A real log rarely names its columns ``q_<joint>``: a UR controller writes ``actual_q_0``, a
ROS bag exported to CSV ``position_0``, time may be in nanoseconds, angles in degrees and
currents of the opposite sign. A column map says, per toolkit column, which column of the
file to take and by what factor to multiply it::

    t=timestamp*1e-9, q_{joint}=actual_q_{index}, dq_{joint}=actual_qd_{index},
    current_{joint}=actual_current_{index}*-1

``{joint}`` is the URDF joint name, ``{index}`` its position from 0 in the joint order the
log follows and ``{number}`` from 1: the identified joints, or, when some of the URDF's
joints are locked by the user (``--joints``), the URDF's own order of all its joints (a
log's arrays keep their columns whatever is kept; ``order``); a template entry stands for
one column per joint. The same
map is given as a JSON object ``{"t": "timestamp*1e-9", "q_{joint}": "actual_q_{index}"}``
in a file.

A source may address a column of a 2-D array (an NPZ holding one N x k array per
quantity; ``table_reader.read_npz`` names its columns ``name[0]`` .. ``name[k-1]``):
``name[K]`` is column K counted from 0, K an integer, ``{index}``, ``{number}`` or either
plus or minus an integer (``data[{number}+7]``); numpy's ``name[:, K]`` means the same::

    t=times, q_{joint}=positions[{index}], tau_{joint}=torques[{index}]

Brackets holding a unit (a letter, no field: ``t [s]``, ``q_{joint} [rad]``) are part of a
header's column name, which the map then names as it is written.

Mapped columns replace the file's columns of the same name; the file's source
columns are no longer seen under their own names. The same map also writes a trajectory
the robot's way (:meth:`ColumnMap.export`, ``hubo-arm sample --columns``).
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from identification.errors import DataError, InputError
from identification.io.json_file import read_json

SIGNALS = ("t", "q", "dq", "ddq", "tau", "current")  # what a map may produce
_FIELDS = ("joint", "index", "number")
_TEMPLATE = re.compile(r"\{([^{}]*)\}")
# ``name[K]`` (or numpy's ``name[:, K]``): K an integer, {index} or {number}, +- an integer
_COLUMN = re.compile(r"^(?P<array>.*?)\[\s*(?::\s*,\s*)?(?P<k>[^\[\]]*?)\s*\]$")
_COLUMN_NUMBER = re.compile(r"^(?:\d+|\{index\}|\{number\})(?:\s*[-+]\s*\d+)?$")
_SUM = re.compile(r"^(\d+)(?:\s*([-+])\s*(\d+))?$")


def array_column(name: str, k: int) -> str:
    """The name of column ``k`` (from 0) of a 2-D array ``name``: ``name[k]``."""
    return f"{name}[{k}]"


def split_array_column(source: str) -> tuple[str, int] | None:
    """``(array, k)`` of a resolved source ``array[k]``, None for a plain column name."""
    match = _COLUMN.match(source)
    if match is None:
        return None
    found = _SUM.match(match.group("k"))
    if found is None:
        return None
    k = int(found.group(1))
    if found.group(2):
        k = k + int(found.group(3)) if found.group(2) == "+" else k - int(found.group(3))
    return match.group("array").strip(), k


def _canonical(source: str, where: str) -> str:
    """A resolved source with ``[K +- L]`` evaluated (``positions[3+7]`` -> ``positions[10]``);
    a negative column is an error."""
    match = _COLUMN.match(source)
    if match is None:
        return source
    parts = split_array_column(source)
    if parts is None:
        return source
    array, k = parts
    if k < 0:
        raise InputError(f"column map: '{where}': column {k} of array '{array}' (columns "
                         "count from 0)", column=source)
    return array_column(array, k)


@dataclass(frozen=True)
class ColumnMapEntry:
    """One toolkit column (or template) taken from a file column (or template) x factor."""

    target: str  # e.g. "q_{joint}" or "t"
    source: str  # e.g. "actual_q_{index}"
    factor: float = 1.0


@dataclass(frozen=True)
class ColumnMap:
    """The entries of a column map, in the order given (``parse_column_map``)."""

    entries: tuple[ColumnMapEntry, ...]
    text: str  # as given, for the provenance of the outputs

    def resolve(self, joint_names: list[str], order: list[str] | None = None
                ) -> dict[str, tuple[str, float]]:
        """Toolkit column -> (file column, factor), templates expanded over the joints;
        ``{index}`` is a joint's position in ``order`` (default: ``joint_names``)."""
        order = list(joint_names) if order is None else list(order)
        outside = [j for j in joint_names if j not in order]
        if outside:
            raise ValueError(f"column map: joint '{outside[0]}' is not in the joint order "
                             f"({', '.join(order)})")
        out: dict[str, tuple[str, float]] = {}
        for entry in self.entries:
            templated = "{" in entry.target
            for joint in (joint_names if templated else [None]):
                index = order.index(joint) if templated else 0
                fields = {"joint": joint, "index": index, "number": index + 1}
                target = entry.target.format(**fields) if templated else entry.target
                source = entry.source.format(**fields) if templated else entry.source
                source = _canonical(source, f"{target}={entry.source}")
                if target in out:
                    raise ValueError(f"column map: '{target}' is mapped twice")
                out[target] = (source, entry.factor)
        return out

    def resolve_any(self, joint_names: list[str], order: list[str] | None = None
                    ) -> dict[str, tuple[str, float]]:
        """``resolve`` joint by joint, leaving out a joint whose columns the map cannot
        address (a negative array column: the map shifts ``{index}`` to another layout)."""
        out: dict[str, tuple[str, float]] = {}
        for joint in joint_names:
            try:
                out.update(self.resolve([joint], order))
            except InputError:
                continue
        return out

    def apply(self, columns: dict[str, np.ndarray], joint_names: list[str],
              where: str, partial: bool = False, order: list[str] | None = None
              ) -> dict[str, np.ndarray]:
        """The file's ``columns`` renamed and scaled; a one-line error naming the file
        and the missing column. ``partial``: the targets whose source the file lacks are
        left out instead (one file of a run given as several, ``log_import``). ``order``:
        the joint order ``{index}`` counts (``resolve``); the joints of ``order`` beyond
        ``joint_names`` (locked ones) are mapped too when the file has their sources."""
        mapping = self.resolve(joint_names, order)
        extra = [j for j in (order or []) if j not in joint_names]
        if extra:  # the locked joints' columns, those the file has
            mapping.update({target: pair for target, pair in self.resolve_any(extra, order).items()
                            if target not in mapping and pair[0] in columns})
        required = set(self.resolve(joint_names, order))
        sources = {source for source, _ in mapping.values()}
        out = {name: values for name, values in columns.items()
               if name not in sources and name not in mapping}
        for target, (source, factor) in mapping.items():
            if source not in columns:
                if partial or target not in required:
                    continue
                raise DataError(f"{where}: column map: {missing_source(source, columns)} "
                                f"for {target}{_order_hint(source, joint_names, order)}",
                                file=where, column=source)
            values = columns[source]
            out[target] = values if factor == 1.0 else values * factor
        return out

    def export(self, columns: dict[str, np.ndarray], joint_names: list[str],
               order: list[str] | None = None) -> dict[str, np.ndarray]:
        """The toolkit's ``columns`` written the log's way (the inverse of :meth:`apply`:
        the same map reads the file back): each mapped column under its source name,
        divided by its factor; unmapped columns keep their names."""
        mapping = {target: pair for target, pair in self.resolve(joint_names, order).items()
                   if target in columns}
        names = [source for source, _ in mapping.values()]
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:
            raise ValueError(f"column map: '{twice[0]}' would be written twice")
        out = {}
        for name, values in columns.items():
            if name in mapping:
                source, factor = mapping[name]
                out[source] = values if factor == 1.0 else values / factor
            else:
                out[name] = values
        if len(out) != len(columns):  # a source name is also an unmapped column's
            clash = sorted(set(names) & (set(columns) - set(mapping)))
            raise ValueError(f"column map: '{clash[0]}' would be written twice")
        return out

    def to_dict(self) -> dict[str, str]:
        """The JSON-object form (for the outputs' provenance)."""
        return {e.target: e.source + ("" if e.factor == 1.0 else f"*{e.factor!r}")
                for e in self.entries}


def _order_hint(source: str, joint_names: list[str], order: list[str] | None) -> str:
    """`` ({index} counts all 7 joints ...)`` for an array column a map misses when
    ``{index}`` counts more joints than those kept (``--joints``), else ''."""
    if not order or len(order) == len(joint_names) or not joint_names:
        return ""
    if split_array_column(source) is None:
        return ""
    first = order.index(joint_names[0])
    return (f" ({{index}} counts all {len(order)} joints of the URDF with --joints, "
            f"{joint_names[0]} is {first}: for arrays of the kept joints only, subtract it, "
            f"e.g. [{{index}}-{first}])")


def missing_source(source: str, columns: dict[str, np.ndarray]) -> str:
    """Why ``source`` is not among ``columns``, in words: ``no column 'x'``, or for an array
    column how many columns the array has (or that it is 1-D)."""
    parts = split_array_column(source)
    if parts is not None:
        array, k = parts
        width = sum(1 for name in columns if split_array_column(name) is not None
                    and split_array_column(name)[0] == array)
        if width:
            return (f"array '{array}' has {width} columns (0 to {width - 1}), no column {k}")
        if array in columns:
            return f"array '{array}' is 1-D: name it without [{k}]"
    return f"no column '{source}'"


def _items(text: str) -> list[str]:
    """The comma-separated entries of an inline map; commas inside ``[...]`` (numpy's
    ``positions[:, 0]``) do not separate."""
    items, depth, start = [], 0, 0
    for i, char in enumerate(text):
        if char == "[":
            depth += 1
        elif char == "]":
            depth = max(depth - 1, 0)
        elif char == "," and depth == 0:
            items.append(text[start:i])
            start = i + 1
    items.append(text[start:])
    return [item.strip() for item in items]


def parse_column_map(spec: str | dict[str, Any] | ColumnMap | None) -> ColumnMap | None:
    """A column map from ``spec``: None, a JSON file, a JSON object (dict) or the inline form
    ``target=source[*factor],...`` (see the module docstring). One-line ValueError on a bad
    entry, naming it."""
    if spec is None or isinstance(spec, ColumnMap):
        return spec
    if isinstance(spec, dict):
        pairs = list(spec.items())
        text = json.dumps(spec)
    else:
        text = str(spec).strip()
        path = Path(text)
        if text.endswith(".json") or _is_file(path):
            try:
                raw = read_json(path, "column map")
            except OSError as exc:
                raise InputError(f"{path}: column map: cannot read it ({exc.strerror or exc})",
                                 file=str(path)) from exc
            if not isinstance(raw, dict):
                raise ValueError(f"{path}: column map: expected a JSON object "
                                 "{\"q_{joint}\": \"their_q_{index}\", ...}")
            try:
                return _column_map(list(raw.items()), text)
            except ValueError as exc:
                raise InputError(f"{path}: {exc}", file=str(path)) from exc
        else:
            pairs = []
            for item in _items(text):
                if not item:
                    continue
                target, sep, source = item.partition("=")
                if not sep:
                    raise ValueError(f"column map: '{item}' is not target=source")
                if source.lstrip().startswith("="):
                    raise InputError(f"column map: '{item}': one '=' separates the target and "
                                     "the source", column=target.strip())
                pairs.append((target, source))
    return _column_map(pairs, text)


def _column_map(pairs: list[tuple[Any, Any]], text: str) -> ColumnMap:
    """The checked entries of ``pairs`` (target, source) as a map; a target given twice is
    an error (which one was meant?)."""
    entries = tuple(_entry(str(target).strip(), source) for target, source in pairs)
    if not entries:
        raise ValueError("column map: no entries")
    targets = [entry.target for entry in entries]
    twice = next((t for t in targets if targets.count(t) > 1), None)
    if twice is not None:
        raise InputError(f"column map: '{twice}' is given twice; keep one", column=twice)
    return ColumnMap(entries, text)


def _entry(target: str, source: Any) -> ColumnMapEntry:
    """One checked entry; ``source`` is ``name`` or ``name*factor``."""
    if not isinstance(source, str) or not source.strip():
        raise ValueError(f"column map: '{target}' needs a source column name")
    name, star, factor_text = source.strip().partition("*")
    factor = 1.0
    if star:
        try:
            if "_" in factor_text:
                raise ValueError(factor_text)
            factor = float(factor_text)
        except ValueError:
            raise ValueError(f"column map: '{target}={source}': the factor '{factor_text}' "
                             "is not a number") from None
        if not math.isfinite(factor) or factor == 0.0:
            raise ValueError(f"column map: '{target}={source}': the factor must be finite "
                             "and non-zero")
    name = name.strip()
    signal = target.split("_", 1)[0] if target != "t" else "t"
    if signal not in SIGNALS or (signal != "t" and "_" not in target):
        raise ValueError(f"column map: '{target}' is not a column the toolkit reads "
                         "(t, q_<joint>, dq_<joint>, ddq_<joint>, tau_<joint>, "
                         "current_<joint>)")
    for side, text in (("target", target), ("source", name)):
        if _TEMPLATE.sub("", text).count("{") or _TEMPLATE.sub("", text).count("}"):
            raise InputError(f"column map: '{target}={source}': unbalanced braces in the "
                             f"{side} '{text}' (a field is {{joint}}, {{index}} or {{number}})",
                             column=text)
        unknown = [f for f in _TEMPLATE.findall(text) if f not in _FIELDS]
        if unknown:
            raise ValueError(f"column map: '{target}={source}': unknown field "
                             f"'{{{unknown[0]}}}' in the {side} (use {{joint}}, {{index}} "
                             "or {number})")
    column = _COLUMN.match(name)
    if column is not None and "[" in name and is_unit(column.group("k")):
        pass  # a header name with its unit in brackets (``t [s]``): the column so named
    elif column is not None and "[" in name:
        selector = column.group("k").strip()
        if not _COLUMN_NUMBER.match(selector):
            raise InputError(f"column map: '{target}={source}': '[{selector}]' is not a column "
                             "of a 2-D array (use [K] from 0, [{index}], [{number}], or one of "
                             "them +- an integer)", column=name)
        compact = re.sub(r"\s+", "", selector)
        name = f"{column.group('array').strip()}[{compact}]"
    elif "[" in name or "]" in name:
        raise InputError(f"column map: '{target}={source}': unbalanced brackets (a column of "
                         "a 2-D array is name[K])", column=name)
    if ("{" in name) and "{" not in target:
        raise ValueError(f"column map: '{target}={source}': a template source needs a "
                         "template target such as q_{joint}")
    if target != "t" and "{" in target and "{joint}" not in target:
        raise ValueError(f"column map: '{target}': a per-joint target is named by "
                         "{joint}, e.g. q_{joint}")
    return ColumnMapEntry(target, name, factor)


def is_unit(selector: str) -> bool:
    """True when the text between brackets is a unit (``s``, ``rad/s``, ``N m``): it holds a
    letter and no field, so it is no column of a 2-D array (``name[K]``)."""
    return (not re.search(r"[{}]", selector) and any(c.isalpha() for c in selector)
            and ":" not in selector)


def _is_file(path: Path) -> bool:
    """``path.is_file()``, False for a text no file system takes as a name (an inline map
    longer than a file name may be)."""
    try:
        return path.is_file()
    except OSError:
        return False
