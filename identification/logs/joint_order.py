"""The joint order a log states in its own text columns, checked against a column map.

ROS tools export ``sensor_msgs/JointState`` with the joints' names beside their values
(``rostopic echo -p``: ``field.name0 .. field.nameK``, ``field.position0 ..``), in the
publisher's order, which need not be the URDF's. A map ``q_{joint}=field.position{index}``
then gives each joint another joint's values, and nothing else in the numbers says so.
``check_joint_order`` reads the text columns that hold the robot's joint names and refuses
a map that puts a joint's quantity in a column whose name column (the one with the same
index) names another joint, or whose names change from row to row.
"""

from __future__ import annotations

import re
from pathlib import Path

from identification.errors import DataError

_INDEX = re.compile(r"\d+")
_QUANTITY = re.compile(r"^(q|dq|ddq|tau|current)_(.+)$")


def _index(name: str) -> str | None:
    """The last number in a column name (``field.position3`` -> ``3``), else None."""
    found = _INDEX.findall(name)
    return found[-1] if found else None


def name_columns(path: Path, joints: list[str], max_rows: int = 1_000_000
                 ) -> dict[str, set[str]]:
    """Text columns of a CSV whose first row holds one of ``joints``: column -> the values
    it takes (every row read, up to ``max_rows``). Empty for an NPZ or a file without."""
    if path.suffix.lower() not in (".csv", ".txt", ".tsv"):
        return {}
    with open(path, encoding="utf-8", errors="replace") as handle:
        lines = (line for line in handle if line.strip() and not line.lstrip().startswith("#"))
        header = next(lines, None)
        first = next(lines, None)
        if header is None or first is None:
            return {}
        sep = next((c for c in (",", ";", "\t") if c in header), None)
        names = [n.strip().strip('"') for n in (header.split(sep) if sep else header.split())]
        split = (lambda line: line.split(sep)) if sep else (lambda line: line.split())
        fields = [f.strip().strip('"') for f in split(first)]
        wanted = set(joints)
        columns = [i for i, f in enumerate(fields) if i < len(names) and f in wanted]
        if not columns:
            return {}
        values: dict[str, set[str]] = {names[i]: {fields[i]} for i in columns}
        for k, line in enumerate(lines):
            if k >= max_rows:
                break
            row = split(line)
            for i in columns:
                if i < len(row):
                    values[names[i]].add(row[i].strip().strip('"'))
    return values


def check_joint_order(path: Path, mapping: dict[str, tuple[str, float]],
                      joints: list[str]) -> None:
    """DataError when the map reads a joint's quantity from a column whose name column
    (same last index, holding joint names) names another joint or changes between rows."""
    names = name_columns(path, joints)
    if not names:
        return
    by_index = {_index(column): (column, values) for column, values in names.items()}
    wrong, order = [], {}
    for target, (source, _) in mapping.items():
        match = _QUANTITY.match(target)
        key = _index(source)
        if match is None or key not in by_index or match.group(2) not in joints:
            continue
        column, values = by_index[key]
        if len(values) > 1:
            raise DataError(
                f"{path}: the joint named by column {column} changes between rows "
                f"({', '.join(sorted(values)[:4])}): the rows come in more than one joint "
                "order (several publishers?); split the log by its name columns first",
                file=str(path), column=column)
        (named,) = values
        order[source] = named
        if named != match.group(2):
            wrong.append((target, source, column, named))
    if wrong:
        target, source, column, named = wrong[0]
        fixed = [f"{t.split('_', 1)[0]}_{order[s]}={s}" for t, s, _, _ in wrong]
        raise DataError(
            f"{path}: the map reads {target} from {source}, but column {column} says that "
            f"is joint '{named}' ({len(wrong)} such): the log's joints are in its own order; "
            f"map them by name, e.g. --columns '{','.join(fixed[:6])}"
            f"{',...' if len(fixed) > 6 else ''}'", file=str(path), column=source)
