"""The arithmetic opcodes of a field program, each defined once: its name, arity and rules.

A *field program* is a list of instructions in static single assignment over the
coordinates ``x, y, z`` -- the form of libfive's and Fidget's tapes and of the Prospero
challenge's ``.vm`` files.  This module is the registry: :data:`OPS` maps each opcode's
name to an :class:`Op` (code, arity, the numpy rule that is its reference); the value,
interval and derivative rules of each code are written once, in the numba kernels of
:mod:`.ops_kernel`, which evaluate a :class:`~volcsg.shapes.program.Tape` over points,
over boxes (with the choice each ``min``/``max`` made, for tape simplification) and in
forward mode (exact gradients).  No numba here: importing the registry costs nothing.

Interval rules (``[a] = [alo, ahi]``): ``add``/``sub``/``neg`` exact; ``mul`` the four
products; ``div`` unbounded where the divisor's interval holds 0; ``square``, ``abs`` and
even powers from 0 where the interval holds 0; ``sqrt``/``log`` of the part in their
domain (NaN outside it, as the values); ``exp`` monotone; ``sin``/``cos`` by their
extrema in the interval; ``atan2`` ``[-pi, pi]`` unless the point's half-plane is
decided; ``hypot`` by the ranges of ``|a|`` and ``|b|``; ``min``/``max`` exact, and where
one operand's interval lies wholly below (or above) the other's the instruction records
which one wins: its *choice*, from which a box's children get a tape without the losing
branch; ``ifge0 a b`` (``a`` where ``a >= 0``, else ``b``: the two sides of an exact
distance) chooses ``a`` where ``a``'s interval is >= 0, ``b`` where it is < 0, else spans
both; ``floor`` and ``lt a b`` (1 where ``a < b``, else 0: a winding test's crossing) are
the steps of a repeat's rounding and a polygon's parity, monotone (``floor``) or decided
where the operands' intervals do not overlap (``lt``), derivative 0.  Bounds are computed in round to
nearest (not outward-rounded); the samplers grow every box by at least half a sample
step, far more than the few units in the last place that this can miss.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Op:
    """One opcode.

    Attributes
    ----------
    code : int
        The number the kernels dispatch on.
    name : str
        Its name in programs (the Prospero/Fidget spelling) and formulas.
    arity : int
        Operands: 0 (a variable or a constant), 1 or 2.
    ref : callable
        The numpy rule, the reference the kernels are tested against.
    """
    code: int
    name: str
    arity: int
    ref: object


VAR_X, VAR_Y, VAR_Z, CONST, EXTERN = 0, 1, 2, 3, 4                 # no operand
COPY, NEG, ABS, SQUARE, SQRT, EXP, LOG, SIN, COS, POWI, FLOOR = 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15
ADD, SUB, MUL, DIV, MIN, MAX, ATAN2, HYPOT, IFGE0, LT = 16, 17, 18, 19, 20, 21, 22, 23, 24, 25


def _powi(a, n):
    return a ** int(n)


_TABLE = [
    (VAR_X, "var-x", 0, None), (VAR_Y, "var-y", 0, None), (VAR_Z, "var-z", 0, None),
    (CONST, "const", 0, None), (COPY, "copy", 1, lambda a: a),
    (NEG, "neg", 1, np.negative), (ABS, "abs", 1, np.abs), (SQUARE, "square", 1, lambda a: a * a),
    (SQRT, "sqrt", 1, np.sqrt), (EXP, "exp", 1, np.exp), (LOG, "ln", 1, np.log),
    (SIN, "sin", 1, np.sin), (COS, "cos", 1, np.cos), (POWI, "powi", 1, _powi),
    (FLOOR, "floor", 1, np.floor),
    (ADD, "add", 2, np.add), (SUB, "sub", 2, np.subtract), (MUL, "mul", 2, np.multiply),
    (DIV, "div", 2, np.divide), (MIN, "min", 2, np.minimum), (MAX, "max", 2, np.maximum),
    (ATAN2, "atan2", 2, np.arctan2), (HYPOT, "hypot", 2, np.hypot),
    (IFGE0, "ifge0", 2, lambda a, b: np.where(a >= 0, a, b)),
    (LT, "lt", 2, lambda a, b: np.where(a < b, 1.0, 0.0)),
]

#: the external call: a node kept in numpy (an RBF field, a Volume's lattice, an
#: elevation spline) enters a program as one instruction ``extern k``, whose value, interval
#: and gradient its node computes at the coordinates the program hands it (see
#: :class:`volcsg.shapes.program.Tape`); not an arithmetic rule, so not in :data:`OPS`
EXTERN_NAME = "extern"

#: name -> Op, every opcode a program or a formula may use
OPS = {name: Op(code, name, arity, ref) for code, name, arity, ref in _TABLE}
#: code -> Op
BY_CODE = {op.code: op for op in OPS.values()}
