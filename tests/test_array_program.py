"""Traced element-wise programs against the same arithmetic on Python floats."""

from __future__ import annotations

import math

import numpy as np

from identification.regressor import array_program as ap


def expression(x, y, z):
    """Shared subexpressions, constants (zeros and ones folded) and every operation."""
    s = ap.sin(x)
    c = ap.cos(y)
    u = ap.add(ap.mul(s, c), ap.mul(2.5, z))
    v = ap.sub(ap.mul(u, u), ap.neg(ap.mul(s, 0.0)))
    w = ap.total(ap.mul(1.0, v), ap.mul(c, -3.0), 0.0, ap.sub(0.0, x))
    return [u, v, w, ap.mul(ap.sub(1.0, c), w), 0.0, 4.0, u, x]


def test_program_equals_float_arithmetic_bit_for_bit():
    rng = np.random.default_rng(0)
    samples = rng.normal(size=(3, 257))
    tape = ap.Tape()
    x = tape.inputs("x", 3)
    program = ap.Program(tape, expression(x[0], x[1], x[2]))
    rows = np.full((8, samples.shape[1]), np.nan)
    program.run({"x": samples}, list(rows))
    for k in range(samples.shape[1]):
        expected = expression(*(float(v) for v in samples[:, k]))
        assert rows[:, k].tolist() == [float(e) for e in expected]


def test_buffers_are_reused_and_dead_operations_dropped():
    tape = ap.Tape()
    (x,) = tape.inputs("x", 1)
    value = x
    for k in range(1, 51):  # a long chain: one buffer suffices (the last goes to the output)
        value = ap.add(ap.mul(value, 0.5), float(k))
    ap.mul(x, 7.0)  # never used
    program = ap.Program(tape, [value])
    assert program.n_slots == 1 and program.n_operations == 100
    data = np.linspace(-1.0, 1.0, 11)
    out = np.empty((1, 11))
    program.run({"x": data[None]}, list(out))
    expected = data.copy()
    for k in range(1, 51):
        expected = expected * 0.5 + k
    assert np.array_equal(out[0], expected)


def test_constants_are_folded():
    assert ap.mul(0.0, 3.0) == 0.0 and ap.add(2.0, 3.0) == 5.0
    assert ap.cos(0.0) == 1.0 and math.isclose(ap.sin(math.pi / 2), 1.0)
    tape = ap.Tape()
    (x,) = tape.inputs("x", 1)
    assert ap.mul(x, 1.0) is x and ap.add(0.0, x) is x and ap.mul(x, 0.0) == 0.0
    assert len(tape.nodes) == 1


def test_the_compiled_form_is_integer_tables():
    tape = ap.Tape()
    x = tape.inputs("x", 3)
    program = ap.Program(tape, expression(x[0], x[1], x[2]))
    assert program.instructions and program.inputs == ["x"]
    for operation, operands, target in program.instructions:
        assert isinstance(operation, int) and 0 <= operation <= ap.COPY
        for kind, index, row in (*operands, target):
            assert all(isinstance(v, int) for v in (kind, index, row))
            if kind == ap.CONSTANT:
                assert isinstance(program.constants[index], float)
            elif kind == ap.SLOT:
                assert 0 <= index < program.n_slots
        assert target[0] in (ap.SLOT, ap.OUTPUT)
    # every output row is written: computed in place, filled with a constant or copied
    assert {t[1] for _, _, t in program.instructions if t[0] == ap.OUTPUT} == set(range(8))
