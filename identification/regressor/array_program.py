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


# Where a value lives while the program runs: an input row, a scratch buffer, an output row
# or a constant. A location is (kind, index, row): (INPUT, array, row) is row ``row`` of the
# ``array``-th input array (names sorted), (SLOT, k, 0) buffer k, (OUTPUT, r, 0) output row r,
# (CONSTANT, k, 0) constant k of the program's table of constants.
INPUT, SLOT, OUTPUT, CONSTANT = range(4)
OPERATIONS = ("add", "subtract", "multiply", "negative", "cos", "sin")  # numpy ufuncs
FILL, COPY = len(OPERATIONS), len(OPERATIONS) + 1  # output row set to a constant, copied

Location = tuple[int, int, int]


class Program:
    """The compiled computation of ``outputs`` (one value, a Node or a constant, per
    output row): see :meth:`run`.

    ``instructions`` is the compiled form, integer tables only: one
    ``(operation, operands, target)`` per step, ``operation`` an index into
    ``OPERATIONS`` (or ``FILL``, ``COPY``) and operands and target locations (see
    ``INPUT``); ``constants`` the constant operands; ``inputs`` the input arrays' names.
    The function that runs it is generated from these tables."""

    def __init__(self, tape: Tape, outputs: Sequence) -> None:
        self.n_outputs = len(outputs)
        self.inputs = sorted({node.args[0] for node in tape.nodes if node.op == "input"})
        self.constants: list[float] = []
        self.instructions: list[tuple[int, tuple[Location, ...], Location]] = []
        self.n_slots = 0
        self._allocate(tape, list(outputs))
        self.n_operations = len(self.instructions)
        self.source = self._source()
        self._function = self._compiled(self.source)
        self._local = threading.local()  # each thread its own buffers

    def _constant(self, value: float) -> Location:
        self.constants.append(float(value))
        return (CONSTANT, len(self.constants) - 1, 0)

    def _allocate(self, tape: Tape, outputs: list) -> None:
        """Fill ``instructions``: dead operations left out, each value computed into its
        output row when it is one (else into a buffer, reused once its last use is past)."""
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
        array_number = {name: k for k, name in enumerate(self.inputs)}
        location: dict[int, Location] = {}
        free: list[int] = []
        for node in tape.nodes:
            if not needed[node.index]:
                continue
            if node.op == "input":
                location[node.index] = (INPUT, array_number[node.args[0]], node.args[1])
                continue
            operands = tuple(location[a.index] if isinstance(a, Node) else self._constant(a)
                             for a in node.args)
            for arg in node.args:  # operands used for the last time: their slots are free
                if isinstance(arg, Node) and last_use.get(arg.index) == node.index \
                        and arg.index not in home and location[arg.index][0] == SLOT:
                    slot = location[arg.index][1]
                    if slot not in free:
                        free.append(slot)
            if node.index in home:
                target = (OUTPUT, home[node.index], 0)
            else:
                if free:
                    slot = free.pop()
                else:
                    slot, self.n_slots = self.n_slots, self.n_slots + 1
                target = (SLOT, slot, 0)
            location[node.index] = target
            self.instructions.append((OPERATIONS.index(node.op), operands, target))
        for row, value in enumerate(outputs):
            if not isinstance(value, Node):
                self.instructions.append((FILL, (self._constant(value),), (OUTPUT, row, 0)))
            elif home.get(value.index) != row:
                self.instructions.append((COPY, (location[value.index],), (OUTPUT, row, 0)))

    def _text(self, where: Location) -> str:
        kind, index, row = where
        if kind == INPUT:
            return f"{self.inputs[index]}[{row}]"
        if kind == CONSTANT:
            return repr(self.constants[index])
        return f"{'b' if kind == SLOT else 'o'}[{index}]"

    def _source(self) -> str:
        """The Python function of the instruction table: one numpy call per instruction."""
        lines = []
        for operation, operands, target in self.instructions:
            if operation == FILL:
                lines.append(f"    {self._text(target)}.fill({self._text(operands[0])})")
            elif operation == COPY:
                lines.append(f"    copyto({self._text(target)}, {self._text(operands[0])})")
            else:
                args = ", ".join(self._text(a) for a in operands)
                lines.append(f"    {OPERATIONS[operation]}({args}, out={self._text(target)})")
        return (f"def program({', '.join(self.inputs)}, o, b):\n"
                + "\n".join(lines or ["    pass"]) + "\n")

    @staticmethod
    def _compiled(source: str) -> Callable:
        namespace = {name: getattr(np, name) for name in (*OPERATIONS, "copyto")}
        exec(compile(source, "<array program>", "exec"), namespace)  # noqa: S102
        return namespace["program"]

    def run(self, arrays: dict[str, np.ndarray], rows: Sequence[np.ndarray]) -> None:
        """Fill the output ``rows`` (n_outputs arrays of N values) from the inputs (the rows
        of the named arrays, N values each)."""
        n = rows[0].shape[-1]
        local = self._local
        if getattr(local, "n", None) != n:
            local.slots, local.n = list(np.empty((max(1, self.n_slots), n))), n
        self._function(**arrays, o=rows, b=local.slots)
