"""Limit the BLAS threads of the running process (OpenBLAS, as numpy and scipy wheels ship it).

Worker processes that each run BLAS with its own threads oversubscribe the cores (two
workers x two OpenBLAS threads on two cores ran slower than one process); setting
``OPENBLAS_NUM_THREADS`` works only before numpy is imported, so the workers call
:func:`limit_blas_threads` instead.
"""

from __future__ import annotations

import ctypes
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

_SETTERS = ("scipy_openblas_set_num_threads64_", "scipy_openblas_set_num_threads",
            "openblas_set_num_threads64_", "openblas_set_num_threads")


def _loaded_openblas() -> list[str]:
    """Paths of the OpenBLAS libraries mapped into this process (Linux; [] elsewhere)."""
    try:
        lines = Path("/proc/self/maps").read_text().splitlines()
    except OSError:
        return []
    paths = {line.split()[-1] for line in lines if "openblas" in line.lower() and "/" in line}
    return sorted(paths)


def limit_blas_threads(threads: int = 1) -> bool:
    """Set every loaded OpenBLAS to ``threads`` threads; True when one was found."""
    done = False
    for path in _loaded_openblas():
        try:
            library = ctypes.CDLL(path)
        except OSError:
            continue
        for name in _SETTERS:
            setter = getattr(library, name, None)
            if setter is not None:
                setter(int(threads))
                done = True
                break
    return done


_GETTERS = ("scipy_openblas_get_num_threads64_", "scipy_openblas_get_num_threads",
            "openblas_get_num_threads64_", "openblas_get_num_threads")


def blas_threads() -> dict[str, int]:
    """Threads of every loaded OpenBLAS, by library path (empty when none is found)."""
    threads = {}
    for path in _loaded_openblas():
        try:
            library = ctypes.CDLL(path)
        except OSError:
            continue
        for name in _GETTERS:
            getter = getattr(library, name, None)
            if getter is not None:
                threads[path] = int(getter())
                break
    return threads


@contextmanager
def single_blas_thread() -> Iterator[None]:
    """Every loaded OpenBLAS at one thread inside the block, as it was after."""
    before = blas_threads()
    limit_blas_threads(1)
    try:
        yield
    finally:
        for path, count in before.items():
            library = ctypes.CDLL(path)
            for name in _SETTERS:
                setter = getattr(library, name, None)
                if setter is not None:
                    setter(count)
                    break
