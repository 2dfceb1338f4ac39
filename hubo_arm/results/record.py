"""``Record``: a frozen dataclass that is one JSON object, written by ``to_json`` and read back
by ``from_json`` / ``read`` with the types its fields declare.

The declared types are the contract: ``float``, ``int``, ``bool``, ``str``, ``Path``,
``tuple[X, ...]`` (a JSON list), ``dict[str, X]``, another ``Record`` (a JSON object),
``X | None`` and ``Json`` (plain JSON kept as it is: a nested structure whose keys the
file formats document, for readers that need a few of them). Every value is coerced to its
type when the record is made (numpy numbers and arrays included), so a record equals the
one read back from its file, and a file missing a field or holding a wrong type is refused
with a one-line ``DataError`` naming the file and the field.

Field options (``field(metadata=...)`` through ``json_field``): ``key`` (the JSON name,
when it is a Python keyword such as ``import``), ``omit_none`` (left out of the file when
None), ``in_file=False`` (not written: the paths a stage wrote, its timings).
"""

from __future__ import annotations

import dataclasses
import math
import os
import types
import typing
from pathlib import Path
from typing import Any, Self

import numpy as np

from identification.errors import DataError
from identification.io.json_file import read_json_object, to_jsonable

Json = Any  # plain JSON (dicts, lists, numbers, strings, None), kept as it is

_HINTS: dict[type, dict[str, Any]] = {}


def json_field(*, key: str | None = None, omit_none: bool = False, in_file: bool = True,
               default: Any = dataclasses.MISSING, compare: bool = True) -> Any:
    """A record field with its JSON options (see the module docstring)."""
    metadata = {"key": key, "omit_none": omit_none, "in_file": in_file}
    return dataclasses.field(default=default, compare=compare, metadata=metadata)


def not_in_file(default: Any = None, compare: bool = True) -> Any:
    """A field the file does not hold (a path the stage wrote, a timing): default None."""
    return json_field(in_file=False, default=default, compare=compare)


def _hints(cls: type) -> dict[str, Any]:
    if cls not in _HINTS:
        _HINTS[cls] = typing.get_type_hints(cls)
    return _HINTS[cls]


def _describe(hint: Any) -> str:
    if hint is type(None):
        return "null"
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_describe(a) for a in typing.get_args(hint))
    if origin is tuple:
        return f"a list of {_describe(typing.get_args(hint)[0])}"
    if origin is dict:
        return f"an object of {_describe(typing.get_args(hint)[1])}"
    if isinstance(hint, type) and issubclass(hint, Record):
        return "an object"
    return {float: "a number", int: "an integer", bool: "true or false", str: "a string",
            Path: "a path"}.get(hint, str(hint))


class _Mismatch(Exception):
    """A value that is not of the declared type (turned into a DataError by ``coerce``)."""


def _convert(value: Any, hint: Any, where: str) -> Any:
    if hint is Any:
        return to_jsonable(value)
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        options = typing.get_args(hint)
        if value is None and type(None) in options:
            return None
        if (type(None) in options and isinstance(value, (float, np.floating))
                and not math.isfinite(value)):
            return None  # the files hold no NaN or infinity: null instead
        for option in options:
            if option is type(None):
                continue
            try:
                return _convert(value, option, where)
            except _Mismatch:
                continue
        raise _Mismatch
    if origin is tuple:
        if isinstance(value, np.ndarray):
            value = value.tolist()
        if not isinstance(value, (list, tuple)):
            raise _Mismatch
        item = typing.get_args(hint)[0]
        return tuple(_convert(v, item, f"{where}[{i}]") for i, v in enumerate(value))
    if origin is dict:
        if not isinstance(value, dict):
            raise _Mismatch
        item = typing.get_args(hint)[1]
        return {str(k): _convert(v, item, f"{where}.{k}") for k, v in value.items()}
    if isinstance(hint, type) and issubclass(hint, Record):
        if isinstance(value, hint):
            return value
        if isinstance(value, dict):
            return hint.from_json(value, where)
        raise _Mismatch
    if hint is bool:
        if isinstance(value, (bool, np.bool_)):
            return bool(value)
        raise _Mismatch
    if hint is int:
        if isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_)):
            return int(value)
        raise _Mismatch
    if hint is float:
        if isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
                value, (bool, np.bool_)) and math.isfinite(value):
            return float(value)
        raise _Mismatch
    if hint is str:
        if isinstance(value, str):
            return value
        raise _Mismatch
    if hint is Path:
        if isinstance(value, (str, os.PathLike)):
            return Path(value)
        raise _Mismatch
    raise TypeError(f"{where}: unsupported record field type {hint!r}")


def coerce(value: Any, hint: Any, where: str) -> Any:
    """``value`` as the declared type ``hint``; DataError naming ``where`` if it is not one."""
    try:
        return _convert(value, hint, where)
    except _Mismatch:
        shown = repr(value)
        shown = shown if len(shown) <= 40 else shown[:37] + "..."
        raise DataError(f"{where} must be {_describe(hint)}, got {shown}",
                        value=shown) from None


def _plain(value: Any) -> Any:
    if isinstance(value, Record):
        return value.to_json()
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, Path):
        return str(value)
    return value


@dataclasses.dataclass(frozen=True, kw_only=True)
class Record:
    """One JSON object as a frozen dataclass (see the module docstring)."""

    def __post_init__(self) -> None:
        hints = _hints(type(self))
        for f in dataclasses.fields(self):
            value = coerce(getattr(self, f.name), hints[f.name], f"{type(self).__name__}.{f.name}")
            object.__setattr__(self, f.name, value)

    def to_json(self) -> dict[str, Any]:
        """The record as its JSON object (the fields in the file, in their order)."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            if not f.metadata.get("in_file", True):
                continue
            value = getattr(self, f.name)
            if value is None and f.metadata.get("omit_none"):
                continue
            out[f.metadata.get("key") or f.name] = _plain(value)
        return out

    @classmethod
    def from_json(cls, doc: Any, where: str = "record", **extra: Any) -> Self:
        """The record of the JSON object ``doc`` (``where`` names it in errors); ``extra``
        gives the fields the file does not hold."""
        if not isinstance(doc, dict):
            raise DataError(f"{where}: expected a JSON object", file=where)
        hints = _hints(cls)
        values: dict[str, Any] = {}
        for f in dataclasses.fields(cls):
            if not f.metadata.get("in_file", True):
                if f.name in extra:
                    values[f.name] = extra[f.name]
                continue
            key = f.metadata.get("key") or f.name
            if key not in doc:
                if f.default is not dataclasses.MISSING:
                    continue
                raise DataError(f"{where}: missing key '{key}'", file=where)
            values[f.name] = coerce(doc[key], hints[f.name], f"{where}: '{key}'")
        return cls(**values)

    @classmethod
    def read(cls, path: str | os.PathLike, **extra: Any) -> Self:
        """The record in the JSON file ``path`` (one-line DataError if it is not one); a
        field ``path`` not held by the file is set to it."""
        if any(f.name == "path" for f in dataclasses.fields(cls)):
            extra.setdefault("path", Path(path))
        return cls.from_json(read_json_object(path), str(path), **extra)

    @classmethod
    def read_if_present(cls, path: str | os.PathLike, **extra: Any) -> Self | None:
        """``read(path)``, or None when there is no such file."""
        return cls.read(path, **extra) if Path(path).is_file() else None
