"""One writer per output folder: a lock file that names its holder.

``FolderLock(folder)`` holds ``<folder>/.hubo-arm.lock`` for the life of a command: the file
holds the writer's PID, host and command, and an exclusive ``flock`` on it lasts as long as
the process (the kernel releases it when the process ends, however it ends). A second
writer finds the flock taken and gets one line naming the holder's PID; a lock file left by
a process that is gone has no flock and is taken over (cleared). ``check_unlocked`` tells
whether a path lies in a folder some other process holds, so that no file is written into a
run folder another command is writing (``hubo-arm pipeline`` while ``identify --out
run/identify/params.json`` runs). Locks are re-entrant within one process.
"""

from __future__ import annotations

import fcntl
import os
import socket
import sys
from pathlib import Path
from types import TracebackType

from identification.errors import InputError

LOCK_NAME = ".hubo-arm.lock"
_HELD: dict[Path, int] = {}  # folder (resolved) -> nesting count, in this process
_FILES: dict[Path, int] = {}  # folder -> the open lock file descriptor


def _resolved(folder: str | os.PathLike) -> Path:
    try:
        return Path(folder).resolve()
    except (OSError, RuntimeError):
        return Path(os.path.abspath(folder))


def _holder(lock: Path) -> str:
    """Who the lock file says holds it (``PID 123 on host (command)``), or ``?``."""
    try:
        fields = lock.read_text(encoding="utf-8", errors="replace").split("\n")
    except OSError:
        return "another process"
    pid = fields[0].strip() if fields else ""
    host = fields[1].strip() if len(fields) > 1 else ""
    command = fields[2].strip() if len(fields) > 2 else ""
    text = f"PID {pid}" if pid.isdigit() else "another process"
    if host and host != socket.gethostname():
        text += f" on {host}"
    return text + (f" ({command[:60]})" if command else "")


def _busy(lock: Path) -> str | None:
    """The holder of ``lock`` when another live process holds its flock, else None."""
    try:
        fd = os.open(lock, os.O_RDONLY)
    except OSError:
        return None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            return _holder(lock)
        except OSError:
            return None
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None
    finally:
        os.close(fd)


def check_unlocked(path: str | os.PathLike) -> None:
    """InputError when ``path`` (a file or folder to write) is, or is inside, a folder whose
    lock another live process holds."""
    target = _resolved(path)
    for folder in (target, *target.parents):
        if folder in _HELD:
            continue  # ours
        lock = folder / LOCK_NAME
        if not lock.is_file():
            continue
        holder = _busy(lock)
        if holder is not None:
            raise InputError(f"{folder}: this run folder is being written by {holder} (lock "
                             f"file {lock}); wait for it to finish or write elsewhere",
                             file=str(folder))


class FolderLock:
    """Hold ``<folder>/.hubo-arm.lock`` (see the module); the folder is made if missing, and
    removed again on release when nothing was written into it (a command that failed leaves
    no empty folder behind). InputError naming the holder's PID when another live process
    holds it."""

    def __init__(self, folder: str | os.PathLike) -> None:
        self.folder = Path(folder)
        self.made: list[Path] = []  # the folders acquire made, deepest first

    def acquire(self) -> FolderLock:
        key = _resolved(self.folder)
        if key in _HELD:
            _HELD[key] += 1
            return self
        check_unlocked(key.parent)
        self.made = [p for p in (self.folder, *self.folder.parents) if not p.exists()]
        self.folder.mkdir(parents=True, exist_ok=True)
        lock = self.folder / LOCK_NAME
        for _ in range(10):  # a lock file replaced while we opened it: open the new one
            fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                raise InputError(f"{self.folder}: this run folder is being written by "
                                 f"{_holder(lock)} (lock file {lock}); two writers of one "
                                 "folder cannot both succeed: wait for it or write elsewhere",
                                 file=str(self.folder)) from None
            try:
                same = os.fstat(fd).st_ino == os.stat(lock).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)  # unlinked by its last holder meanwhile
        else:  # pragma: no cover - ten races in a row
            raise InputError(f"{lock}: cannot take the lock file", file=str(lock))
        command = " ".join(os.path.basename(a) if i == 0 else a
                           for i, a in enumerate(sys.argv)).replace("\n", " ")
        os.ftruncate(fd, 0)  # a stale holder's PID is cleared
        os.write(fd, f"{os.getpid()}\n{socket.gethostname()}\n{command}\n".encode())
        _HELD[key], _FILES[key] = 1, fd
        return self

    def release(self) -> None:
        key = _resolved(self.folder)
        if key not in _HELD:
            return
        _HELD[key] -= 1
        if _HELD[key] > 0:
            return
        del _HELD[key]
        fd = _FILES.pop(key)
        try:
            (self.folder / LOCK_NAME).unlink(missing_ok=True)  # still holding: no one else's
        except OSError:
            pass
        os.close(fd)
        for folder in self.made:  # deepest first; a folder with anything in it stays
            try:
                folder.rmdir()
            except OSError:
                break
        self.made = []

    def __enter__(self) -> FolderLock:
        return self.acquire()

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.release()
