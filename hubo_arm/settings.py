"""Stage settings: each stage has a frozen dataclass of its options (``ExciteSettings``,
``MeasureSettings``, ...), checked once when it is made (``__post_init__``); a stage call
takes one, plus keyword changes to it. A setting that is itself a settings dataclass (the
``log`` of identify and validate, a ``LogSettings``) takes changes to its own fields by
their names."""

from __future__ import annotations

import dataclasses
import math
import typing
from typing import Any, TypeVar

from hubo_arm.errors import HuboArmError
from identification.errors import InputError

S = TypeVar("S")


def _nested(settings: Any) -> dict[str, Any]:
    """The fields of ``settings`` that are settings dataclasses themselves."""
    return {f.name: getattr(settings, f.name) for f in dataclasses.fields(settings)
            if dataclasses.is_dataclass(getattr(settings, f.name))}


def setting_names(settings: Any) -> set[str]:
    """Every name ``with_changes`` accepts for ``settings``: its fields and those of its
    nested settings."""
    names = {f.name for f in dataclasses.fields(settings)}
    for sub in _nested(settings).values():
        names |= {f.name for f in dataclasses.fields(sub)}
    return names


def with_changes(cls: type[S], settings: S | None, changes: dict[str, Any]) -> S:
    """``settings`` (default: ``cls()``) with the fields named in ``changes`` replaced (a
    field of a nested settings dataclass by its own name); HuboArmError naming an unknown
    setting. The changed settings are checked again (their ``__post_init__``)."""
    base = cls() if settings is None else settings
    if not isinstance(base, cls):
        raise HuboArmError(f"expected {cls.__name__}, got {type(base).__name__}")
    own = {f.name for f in dataclasses.fields(cls)}
    nested = _nested(base)
    top: dict[str, Any] = {}
    inner: dict[str, dict[str, Any]] = {}
    for name, value in changes.items():
        if name in own:
            top[name] = value
            continue
        owner = next((key for key, sub in nested.items()
                      if name in {f.name for f in dataclasses.fields(sub)}), None)
        if owner is None:
            known = ", ".join(sorted(setting_names(base)))
            raise HuboArmError(f"unknown {cls.__name__} setting '{name}' (known: {known})",
                               value=name)
        inner.setdefault(owner, {})[name] = value
    for owner, sub_changes in inner.items():
        top[owner] = dataclasses.replace(top.get(owner, nested[owner]), **sub_changes)
    return dataclasses.replace(base, **top) if top else base


def baseline(cls: type[S], settings: S | None, ideal: bool) -> S | None:
    """The settings a stage call starts from: ``cls.ideal()`` (the paper's idealised
    setting) with ``ideal``, else ``settings`` (None: the defaults); InputError for both."""
    if not ideal:
        return settings
    if settings is not None:
        raise InputError(f"give {cls.__name__} or ideal=True, not both")
    return cls.ideal()


def settings_dict(settings: Any) -> dict[str, Any]:
    """A settings dataclass as a plain dict (for the files a stage writes)."""
    return dataclasses.asdict(settings)


def check_choice(name: str, value: Any, choices: Any) -> None:
    """InputError unless ``value`` is one of ``choices`` (a ``Literal`` type or a tuple)."""
    options = typing.get_args(choices) if typing.get_origin(choices) is typing.Literal \
        else tuple(choices)
    if value not in options:
        raise InputError(f"unknown {name} '{value}' (choose from {', '.join(options)})",
                         value=value)


def is_number(value: Any) -> bool:
    """A finite int or float (not a bool)."""
    return (isinstance(value, (int, float)) and not isinstance(value, bool)
            and math.isfinite(value))
