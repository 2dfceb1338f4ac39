"""The toolkit's errors: one small hierarchy of ``ValueError`` subclasses.

Raise them where the problem is found, with the facts a caller needs as keyword fields
(``file``, ``column``, ``joint``, ``value``, ``limit``, ``time``, ``line``); the message
already names them, so the command line prints ``str(error)`` as one line and exits with
code 2. Nothing re-wraps an error to change its message: a caller that knows more (the file
a row came from) raises its own error ``from`` the first.

This module is the base of every layer: it imports nothing of the project, and every
module of ``identification``, and ``hubo_arm``, may import it.
"""

from __future__ import annotations

from typing import Any

FIELDS = ("file", "column", "joint", "value", "limit", "time", "line")


class ToolkitError(ValueError):
    """Bad input or a failed step; ``str()`` is one line naming what is wrong."""

    def __init__(self, message: str, **facts: Any) -> None:
        unknown = sorted(set(facts) - set(FIELDS))
        if unknown:
            raise TypeError(f"unknown error field '{unknown[0]}' (known: {', '.join(FIELDS)})")
        super().__init__(message)
        self.message = message
        self.facts = {k: v for k, v in facts.items() if v is not None}

    def __getattr__(self, name: str) -> Any:
        if name in FIELDS:
            return self.__dict__.get("facts", {}).get(name)
        raise AttributeError(name)


class InputError(ToolkitError):
    """An option, file or value the toolkit cannot use (a bad path, unit, setting)."""


class DataError(InputError):
    """Malformed data: a missing column, a NaN, a ragged row, an impossible jump."""


class LimitError(ToolkitError):
    """A motion or data beyond the robot's position, velocity, acceleration or torque
    limits or its clearances (``joint``, ``value``, ``limit``, ``time``)."""


class SolverError(ToolkitError):
    """A solver or optimiser that did not converge or found nothing usable."""
