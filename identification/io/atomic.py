"""Atomic file output: write to a temporary file beside the target, then rename.

``atomic_write`` writes one file; ``OutputSet`` writes the several files of one stage all or
none (each to a temporary name first, all renamed at the end). Temporary names are
``.<stem>.<pid>.<random><suffix>``; a write to a target first removes the temporaries of
that target left by processes that no longer run (a kill leaves them behind).
"""

from __future__ import annotations

import os
import re
import stat
import tempfile
from collections.abc import Callable
from pathlib import Path
from types import TracebackType
from typing import Any

from identification.errors import InputError
from identification.io.json_file import dumps


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError):
        return True
    return True


def remove_orphans(target: str | os.PathLike) -> list[Path]:
    """Remove the temporaries of ``target`` whose writing process is gone; returns them."""
    target = Path(target)
    pattern = re.compile(rf"^\.{re.escape(target.stem)}\.(\d+)\.[^.]+{re.escape(target.suffix)}$")
    removed = []
    try:
        entries = list(target.parent.iterdir())
    except OSError:
        return removed
    for entry in entries:
        match = pattern.match(entry.name)
        if match and not _pid_alive(int(match.group(1))):
            try:
                entry.unlink()
                removed.append(entry)
            except OSError:
                pass
    return removed


def output_target(path: str | os.PathLike) -> Path:
    """``path`` as an output file: InputError unless it names a regular file or a new one
    (an empty name, a folder, a device node, a pipe or a socket are refused: replacing one
    by a regular file, e.g. ``/dev/null``, is never what was meant)."""
    text = os.fspath(path)
    if not str(text).strip():
        raise InputError("an empty output file name", file=str(text))
    target = Path(text)
    try:
        mode = os.stat(target).st_mode
    except FileNotFoundError:
        return target
    except OSError as exc:  # e.g. a parent that is a file: the write says it better
        if isinstance(exc, NotADirectoryError):
            raise InputError(f"{target}: a parent of this output is a file, not a folder",
                             file=str(target)) from exc
        return target
    if stat.S_ISDIR(mode):
        raise InputError(f"{target}: is a folder, not a file name", file=str(target))
    if not stat.S_ISREG(mode):
        kind = ("a device node" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode) else
                "a named pipe" if stat.S_ISFIFO(mode) else
                "a socket" if stat.S_ISSOCK(mode) else "not a regular file")
        raise InputError(f"{target}: is {kind}; an output must be a regular file (or a new "
                         "one)", file=str(target))
    return target


def _prepare_target(path: str | os.PathLike) -> Path:
    target = output_target(path)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError) as exc:
        raise NotADirectoryError(f"{target.parent}: exists and is not a folder") from exc
    remove_orphans(target)
    return target


def _temporary(target: Path) -> Path:
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{target.stem}.{os.getpid()}.",
                                        suffix=target.suffix, dir=target.parent)
    except PermissionError as exc:
        raise PermissionError(exc.errno, "permission denied (cannot write there)",
                              str(target)) from exc
    os.close(fd)
    return Path(tmp_name)


def _write_temporary(target: Path, writer: Callable[[Path], None]) -> Path:
    """``writer(tmp)`` into a fresh temporary of ``target``; errors name the target."""
    tmp = _temporary(target)
    try:
        writer(tmp)
        # mkstemp makes the file private (0600); give it the mode a plain open() would.
        os.chmod(tmp, 0o666 & ~_umask())
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        if exc.strerror:
            raise type(exc)(exc.errno, exc.strerror, str(target)) from exc
        raise
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return tmp


def atomic_write(path: str | os.PathLike, writer: Callable[[Path], None]) -> Path:
    """Call ``writer(tmp_path)`` then move the result to ``path``; on failure remove it.

    ``writer`` gets a temporary path in the target's folder with the target's suffix,
    so libraries that pick a format by suffix (matplotlib, numpy) keep working.
    """
    target = _prepare_target(path)
    tmp = _write_temporary(target, writer)
    try:
        os.replace(tmp, target)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return target


def _umask() -> int:
    """The process umask (read by setting and restoring it)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    return atomic_write(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


def atomic_write_bytes(path: str | os.PathLike, payload: bytes) -> Path:
    """Write ``payload`` to ``path`` atomically."""
    return atomic_write(path, lambda tmp: tmp.write_bytes(payload))


def atomic_write_json(path: str | os.PathLike, obj: Any) -> Path:
    """Write ``obj`` as indented JSON to ``path`` atomically (numpy values become lists and
    numbers, non-finite floats ``null``: see ``json_file.to_jsonable``)."""
    return atomic_write_text(path, dumps(obj) + "\n")


class OutputSet:
    """The files of one stage, written all or none.

    Each ``write*`` call writes a temporary beside its target at once; ``commit`` renames
    them all. Used as a context manager, it commits when the block ends normally and
    removes every temporary when it raises, so a failed stage leaves no new file.
    """

    def __init__(self) -> None:
        self._pending: list[tuple[Path, Path]] = []

    def write(self, path: str | os.PathLike, writer: Callable[[Path], None]) -> Path:
        """Write one file through ``writer(tmp_path)``; it appears at ``commit``."""
        target = _prepare_target(path)
        if any(t == target for t, _ in self._pending):
            raise ValueError(f"{target}: written twice by one stage")
        self._pending.append((target, _write_temporary(target, writer)))
        return target

    def text(self, path: str | os.PathLike, text: str) -> Path:
        """Write ``text`` (UTF-8)."""
        return self.write(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))

    def bytes(self, path: str | os.PathLike, payload: bytes) -> Path:
        """Write ``payload``."""
        return self.write(path, lambda tmp: tmp.write_bytes(payload))

    def json(self, path: str | os.PathLike, obj: Any) -> Path:
        """Write ``obj`` as indented JSON (see ``atomic_write_json``)."""
        return self.text(path, dumps(obj) + "\n")

    def temporary(self, target: str | os.PathLike) -> Path:
        """Where the file written for ``target`` lies until ``commit`` (to read it back, e.g.
        for its SHA-256)."""
        target = Path(target)
        for written, tmp in self._pending:
            if written == target or written.resolve() == target.resolve():
                return tmp
        raise KeyError(str(target))

    @property
    def targets(self) -> list[Path]:
        """The files written so far (not yet in place before ``commit``)."""
        return [t for t, _ in self._pending]

    def discard(self) -> None:
        """Remove every temporary; nothing is written."""
        for _, tmp in self._pending:
            tmp.unlink(missing_ok=True)
        self._pending.clear()

    def commit(self) -> list[Path]:
        """Move every temporary to its target; returns the targets."""
        done = []
        try:
            for target, tmp in self._pending:
                os.replace(tmp, target)
                done.append(target)
        finally:
            for _, tmp in self._pending:
                tmp.unlink(missing_ok=True)
            self._pending.clear()
        return done

    def __enter__(self) -> OutputSet:
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if kind is None:
            self.commit()
        else:
            self.discard()
