"""A few persistent worker processes fed over pipes by the calling thread itself.

``multiprocessing.Pool`` hands tasks and results over through two helper threads of the
calling process; while the caller computes its own share of a batch those threads wait
for the GIL (Python's switch interval), so a worker starts its chunk late and a good part
of the two-process speed-up is lost (measured in docs/benchmarks/excitation.md, "Parallel
evaluation"; the story in docs/design/excitation.md). Here the caller writes each
worker's task to its pipe before it starts its own chunk, and reads the results after: no
helper thread, no waiting for the GIL.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Sequence
from multiprocessing.connection import Connection
from typing import Any


def fork_available() -> bool:
    """True where workers start by ``fork`` (they inherit the caller's memory); else they
    start by ``spawn`` and get everything by pickle."""
    return "fork" in multiprocessing.get_all_start_methods()


def _serve(connection: Connection, initializer: Callable[..., None] | None,
           initargs: tuple) -> None:
    """Worker loop: run ``function(argument)`` for each message until ``None`` arrives;
    answer ``(True, result)`` or ``(False, exception)``."""
    if initializer is not None:
        initializer(*initargs)
    while True:
        try:
            message = connection.recv()
        except EOFError:
            return
        if message is None:
            return
        function, argument = message
        try:
            connection.send((True, function(argument)))
        except Exception as error:  # noqa: BLE001 - passed on to the caller
            connection.send((False, error))


class WorkerGroup:
    """``count`` worker processes (``fork`` where the platform has it, else ``spawn``);
    :meth:`map` runs one task per worker while the caller computes its own share."""

    def __init__(self, count: int, initializer: Callable[..., None] | None = None,
                 initargs: tuple = ()) -> None:
        if count < 1:
            raise ValueError(f"a worker group needs at least 1 worker, got {count}")
        context = multiprocessing.get_context("fork" if fork_available() else "spawn")
        self._connections: list[Connection] = []
        self._pending = 0
        self._processes = []
        for _ in range(count):
            mine, theirs = context.Pipe()
            process = context.Process(target=_serve, args=(theirs, initializer, initargs),
                                      daemon=True)
            process.start()
            theirs.close()
            self._connections.append(mine)
            self._processes.append(process)

    @property
    def size(self) -> int:
        """Number of worker processes."""
        return len(self._connections)

    def submit(self, function: Callable[[Any], Any], arguments: Sequence[Any]) -> None:
        """Send ``arguments[k]`` to worker k (at most one task per worker at a time)."""
        if len(arguments) > self.size:
            raise ValueError(f"{len(arguments)} tasks for {self.size} workers")
        self._pending = len(arguments)
        for connection, argument in zip(self._connections, arguments, strict=False):
            connection.send((function, argument))

    def collect(self) -> list[Any]:
        """The results of the last :meth:`submit`, in order; a worker's exception is raised
        here (after every result is read, so the pipes stay in step)."""
        answers = [connection.recv() for connection in self._connections[:self._pending]]
        self._pending = 0
        for ok, value in answers:
            if not ok:
                raise value
        return [value for _, value in answers]

    def close(self) -> None:
        """Stop the workers and wait for them."""
        for connection in self._connections:
            try:
                connection.send(None)
            except (BrokenPipeError, OSError):
                pass
            connection.close()
        for process in self._processes:
            process.join(timeout=10)
            if process.is_alive():
                process.terminate()
                process.join()
        self._connections, self._processes = [], []
