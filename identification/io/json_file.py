"""JSON in and out: reading input files with one-line errors, and values made JSON-safe."""

from __future__ import annotations

import json
import math
import os
from typing import Any

import numpy as np

from identification.errors import DataError, InputError


def read_json_object(path: str | os.PathLike, what: str = "file") -> dict[str, Any]:
    """The JSON object in ``path``; InputError naming the file if it is missing, DataError if
    it is not a JSON object."""
    where = str(path)
    try:
        with open(path, encoding="utf-8") as handle:
            data = json.load(handle)
    except FileNotFoundError as exc:
        raise InputError(f"{where}: {what} not found", file=where) from exc
    except IsADirectoryError as exc:
        raise InputError(f"{where}: is a folder, not a {what}", file=where) from exc
    except UnicodeDecodeError as exc:
        raise DataError(f"{where}: not a text (UTF-8) {what}", file=where) from exc
    except json.JSONDecodeError as exc:
        raise DataError(f"{where}: not valid JSON ({exc.msg}, line {exc.lineno})", file=where,
                        line=exc.lineno) from exc
    if not isinstance(data, dict):
        raise DataError(f"{where}: expected a JSON object in the {what}", file=where)
    return data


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
