"""JSON in and out: reading input files with one-line errors, and values made JSON-safe.

Every JSON input of the toolkit is read by ``read_json`` (or ``read_json_object`` for an
object, ``parse_json`` for text): a file nested deeper than ``MAX_DEPTH`` levels, or an
integer of more than ``MAX_INTEGER_DIGITS`` digits (beyond the float range), is refused
before anything recurses into it or converts it. ``numbers`` turns a JSON value into a float
array and refuses booleans and text where numbers belong (``true`` is not 1 N m/A).
"""

from __future__ import annotations

import json
import math
import os
from typing import Any

import numpy as np

from identification.errors import DataError, InputError

MAX_DEPTH = 64  # levels of nested lists and objects (the toolkit's files use at most 6)
MAX_INTEGER_DIGITS = 308  # an integer with more digits is beyond the float range (1.8e308)


def _integer(text: str) -> int:
    digits = len(text.lstrip("-"))
    if digits > MAX_INTEGER_DIGITS:
        raise DataError(f"an integer of {digits} digits (at most {MAX_INTEGER_DIGITS}: beyond "
                        "the float range)", value=f"{text[:12]}...", limit=MAX_INTEGER_DIGITS)
    return int(text)


def _depth(data: Any) -> int:
    """The nesting depth of lists and objects in ``data`` (iterative: no recursion)."""
    deepest, stack = 0, [(data, 1)]
    while stack:
        value, depth = stack.pop()
        if isinstance(value, dict):
            value = list(value.values())
        elif not isinstance(value, list):
            continue
        deepest = max(deepest, depth)
        if depth > MAX_DEPTH:
            return depth
        stack.extend((item, depth + 1) for item in value if isinstance(item, (list, dict)))
    return deepest


def parse_json(text: str, where: str) -> Any:
    """The JSON value of ``text`` (``where`` names it in errors): DataError for invalid JSON,
    nesting deeper than ``MAX_DEPTH`` or an integer beyond the float range."""
    try:
        data = json.loads(text, parse_int=_integer)
    except RecursionError as exc:
        raise DataError(f"{where}: JSON nested more than {MAX_DEPTH} levels deep",
                        file=where, limit=MAX_DEPTH) from exc
    except DataError as exc:  # from _integer: it does not know the file
        raise DataError(f"{where}: {exc.message}", file=where, value=exc.value,
                        limit=exc.limit) from exc
    except json.JSONDecodeError as exc:
        raise DataError(f"{where}: not valid JSON ({exc.msg}, line {exc.lineno})", file=where,
                        line=exc.lineno) from exc
    if _depth(data) > MAX_DEPTH:
        raise DataError(f"{where}: JSON nested more than {MAX_DEPTH} levels deep", file=where,
                        limit=MAX_DEPTH)
    return data


def read_json(path: str | os.PathLike, what: str = "file") -> Any:
    """The JSON value in ``path`` (``parse_json``); InputError naming the file if it is
    missing or a folder, DataError if it is not UTF-8 JSON."""
    where = str(path)
    try:
        with open(path, encoding="utf-8") as handle:
            text = handle.read()
    except FileNotFoundError as exc:
        raise InputError(f"{where}: {what} not found", file=where) from exc
    except IsADirectoryError as exc:
        raise InputError(f"{where}: is a folder, not a {what}", file=where) from exc
    except UnicodeDecodeError as exc:
        raise DataError(f"{where}: not a text (UTF-8) {what}", file=where) from exc
    return parse_json(text, where)


def read_json_object(path: str | os.PathLike, what: str = "file") -> dict[str, Any]:
    """The JSON object in ``path``; InputError naming the file if it is missing, DataError if
    it is not a JSON object (see ``read_json``)."""
    data = read_json(path, what)
    if not isinstance(data, dict):
        raise DataError(f"{path}: expected a JSON object in the {what}", file=str(path))
    return data


def _has_non_number(value: Any) -> bool:
    """True when a (nested) list holds a boolean, text, None or an object."""
    stack = [value]
    while stack:
        item = stack.pop()
        if isinstance(item, (list, tuple)):
            stack.extend(item)
        elif isinstance(item, np.ndarray):
            if item.dtype == bool or not np.issubdtype(item.dtype, np.number):
                return True
        elif isinstance(item, (bool, np.bool_)) or not isinstance(item, (int, float, np.number)):
            return True
    return False


def numbers(value: Any, name: str, where: str) -> np.ndarray:
    """``value`` (a JSON number or nested lists of them) as a float array; DataError naming
    ``name`` and ``where`` for booleans, text, None, ragged lists or values beyond the float
    range. Non-finite values (NaN, Infinity tokens) are returned: the caller decides."""
    if _has_non_number(value):
        raise DataError(f"{where}: '{name}' must be numbers, got {_shown(value)}", file=where)
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError) as exc:
        raise DataError(f"{where}: '{name}' is not numeric (ragged lists, or beyond the float "
                        "range)", file=where) from exc


def _shown(value: Any) -> str:
    try:
        text = json.dumps(to_jsonable(value))
    except (TypeError, ValueError):
        text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def to_jsonable(obj: Any) -> Any:
    """``obj`` as plain JSON values, recursively: numpy arrays and scalars become lists and
    numbers, tuples lists, keys strings, and non-finite floats (NaN, inf) ``None``."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def dumps(obj: Any, indent: int | None = 2) -> str:
    """``obj`` as JSON text (through ``to_jsonable``: never NaN or inf)."""
    return json.dumps(to_jsonable(obj), indent=indent, allow_nan=False)
