"""Stage settings: each stage has a frozen dataclass of its options (``ExciteSettings``,
``MeasureSettings``, ...); a stage call takes one, plus keyword changes to it."""

from __future__ import annotations

import dataclasses
from typing import Any, TypeVar

from hubo_arm.errors import HuboArmError

S = TypeVar("S")


def with_changes(cls: type[S], settings: S | None, changes: dict[str, Any]) -> S:
    """``settings`` (default: ``cls()``) with the fields named in ``changes`` replaced;
    HuboArmError naming an unknown setting."""
    base = cls() if settings is None else settings
    if not isinstance(base, cls):
        raise HuboArmError(f"expected {cls.__name__}, got {type(base).__name__}")
    known = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(changes) - known)
    if unknown:
        raise HuboArmError(f"unknown {cls.__name__} setting '{unknown[0]}' "
                           f"(known: {', '.join(sorted(known))})")
    return dataclasses.replace(base, **changes) if changes else base


def settings_dict(settings: Any) -> dict[str, Any]:
    """A settings dataclass as a plain dict (for the files a stage writes)."""
    return dataclasses.asdict(settings)
