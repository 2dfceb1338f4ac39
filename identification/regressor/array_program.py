"""Straight-line numpy programs: element-wise arithmetic traced once, then run on arrays.

A computation written with :func:`add`, :func:`sub`, :func:`mul`, :func:`neg`,
:func:`cos` and :func:`sin` on Python floats and :class:`Node` inputs is recorded (exact
zeros and ones folded away, constants computed at once) and compiled into one Python
function of ``numpy`` ufunc calls with ``out=`` buffers, reused as soon as a value is no
longer needed. Run on arrays of N samples, it costs one ufunc call per operation whatever
N is, with no temporaries and no Python arithmetic left: what makes
:mod:`identification.regressor.batch` cheaper than one Pinocchio call per sample.

Every operation is element-wise, so each sample's result depends on that sample alone
(and equals the same arithmetic in the same order on Python floats).
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence

import numpy as np


class Node:
    """One value per sample: an input (``op`` 'input', ``args`` (array name, row)) or the
    result of an operation on earlier nodes and constants."""

    __slots__ = ("tape", "op", "args", "index")

    def __init__(self, tape: Tape, op: str, args: tuple) -> None:
        self.tape = tape
        self.op = op
        self.args = args
        self.index = len(tape.nodes)
        tape.nodes.append(self)


class Tape:
    """The recorded operations, in the order they were made (a topological order)."""

    def __init__(self) -> None:
        self.nodes: list[Node] = []

    def inputs(self, name: str, count: int) -> list[Node]:
        """``count`` input rows of the array passed as ``name`` when the program runs."""
        return [Node(self, "input", (name, k)) for k in range(count)]


def is_zero(x) -> bool:
    """An exact constant zero (operations with it are folded away)."""
    return not isinstance(x, Node) and x == 0.0


def _tape(x, y=None) -> Tape:
    return x.tape if isinstance(x, Node) else y.tape


def add(x, y):
    if is_zero(x):
        return y
    if is_zero(y):
        return x
    if isinstance(x, Node) or isinstance(y, Node):
        return Node(_tape(x, y), "add", (x, y))
    return x + y


def sub(x, y):
    if is_zero(y):
        return x
    if is_zero(x):
        return neg(y)
    if isinstance(x, Node) or isinstance(y, Node):
        return Node(_tape(x, y), "subtract", (x, y))
    return x - y


def mul(x, y):
    if is_zero(x) or is_zero(y):
        return 0.0
    if not isinstance(x, Node) and x == 1.0:
        return y
    if not isinstance(y, Node) and y == 1.0:
        return x
    if isinstance(x, Node) or isinstance(y, Node):
        return Node(_tape(x, y), "multiply", (x, y))
    return x * y


def neg(x):
    if is_zero(x):
        return 0.0
    if isinstance(x, Node):
        return Node(x.tape, "negative", (x,))
    return -x


def cos(x):
    return Node(x.tape, "cos", (x,)) if isinstance(x, Node) else float(np.cos(x))


def sin(x):
    return Node(x.tape, "sin", (x,)) if isinstance(x, Node) else float(np.sin(x))


def total(*terms):
    """The sum of the terms, left to right."""
    result = 0.0
    for term in terms:
        result = add(result, term)
    return result


class Program:
    """The compiled computation of ``outputs`` (one value, a Node or a constant, per
    output row): see :meth:`run`."""

    def __init__(self, tape: Tape, outputs: Sequence) -> None:
        self.n_outputs = len(outputs)
        self.n_operations = 0
        self.n_slots = 0
        self._function = self._compile(tape, list(outputs))
        self._local = threading.local()  # each thread its own buffers

    def _compile(self, tape: Tape, outputs: list) -> Callable:
        needed = [False] * len(tape.nodes)
        for value in outputs:
            if isinstance(value, Node):
                needed[value.index] = True
        for node in reversed(tape.nodes):  # dead operations removed
            if needed[node.index]:
                for arg in node.args:
                    if isinstance(arg, Node):
                        needed[arg.index] = True
        last_use = {}
        for node in tape.nodes:
            if needed[node.index]:
                for arg in node.args:
                    if isinstance(arg, Node):
                        last_use[arg.index] = node.index
        home: dict[int, int] = {}  # node -> the output row computed in place
        for row, value in enumerate(outputs):
            if isinstance(value, Node) and value.op != "input":
                home.setdefault(value.index, row)
        location: dict[int, str] = {}
        free: list[int] = []
        lines = []
        slots = 0
        for node in tape.nodes:
            if not needed[node.index]:
                continue
            if node.op == "input":
                location[node.index] = f"{node.args[0]}[{node.args[1]}]"
                continue
            operands = [location[a.index] if isinstance(a, Node) else repr(float(a))
                        for a in node.args]
            for arg in node.args:  # operands used for the last time: their slots are free
                if isinstance(arg, Node) and last_use.get(arg.index) == node.index \
                        and arg.index not in home and arg.op != "input" \
                        and location[arg.index].startswith("b["):
                    slot = int(location[arg.index][2:-1])
                    if slot not in free:
                        free.append(slot)
            if node.index in home:
                target = f"o[{home[node.index]}]"
            else:
                if free:
                    slot = free.pop()
                else:
                    slot, slots = slots, slots + 1
                target = f"b[{slot}]"
            location[node.index] = target
            lines.append(f"    {node.op}({', '.join(operands)}, out={target})")
        for row, value in enumerate(outputs):
            if not isinstance(value, Node):
                lines.append(f"    o[{row}].fill({float(value)!r})")
            elif home.get(value.index) != row:
                lines.append(f"    copyto(o[{row}], {location[value.index]})")
        self.n_operations = len(lines)
        self.n_slots = slots
        names = sorted({node.args[0] for node in tape.nodes if node.op == "input"})
        source = (f"def program({', '.join(names)}, o, b):\n" + "\n".join(lines or ["    pass"])
                  + "\n")
        namespace = {name: getattr(np, name) for name in
                     ("add", "subtract", "multiply", "negative", "cos", "sin", "copyto")}
        exec(compile(source, "<array program>", "exec"), namespace)  # noqa: S102
        self.source = source
        return namespace["program"]

    def run(self, arrays: dict[str, np.ndarray], rows: Sequence[np.ndarray]) -> None:
        """Fill the output ``rows`` (n_outputs arrays of N values) from the inputs (the rows
        of the named arrays, N values each)."""
        n = rows[0].shape[-1]
        local = self._local
        if getattr(local, "n", None) != n:
            local.slots, local.n = list(np.empty((max(1, self.n_slots), n))), n
        self._function(**arrays, o=rows, b=local.slots)
