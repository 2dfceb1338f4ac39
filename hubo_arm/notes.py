"""Notes: a default choice stated on stderr (``hubo-arm: note: ...``), such as the joints a
robot locks by default (``robot.load_robot``). Unlike warnings they are silenced by
``--quiet`` and ``--json`` (``say_notes``, which the CLI sets around each subcommand)."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

_ENABLED = [True]


@contextlib.contextmanager
def say_notes(enabled: bool) -> Iterator[None]:
    """Within the block, print notes (``enabled``) or not; the setting before is restored."""
    before = _ENABLED[0]
    _ENABLED[0] = bool(enabled)
    try:
        yield
    finally:
        _ENABLED[0] = before


def notes_enabled() -> bool:
    """True when notes are printed."""
    return _ENABLED[0]

