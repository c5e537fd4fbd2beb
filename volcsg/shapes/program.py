"""Field programs as Shapes: formulas, Prospero/Fidget ``.vm`` files and CSG lowered to one tape.

:class:`Builder` writes a program in static single assignment over the opcodes of
:mod:`.ops` (identical instructions shared, constants folded); :class:`Tape` is its
runnable form (only the instructions the result needs, registers reused: the 7 866
instructions of the Prospero challenge need 42 registers); :class:`Program` is a Shape
evaluated by that tape: values, interval bounds, exact gradients (forward mode) and
pruned samplers whose boxes hand their children a shortened tape.  :func:`lower` turns
every Shape tree into one such program (``Shape.program()``): each node with an
arithmetic form (:mod:`.lowering`, :func:`register`) as opcodes, each other node (an
RBF field, a Volume's lattice, an elevation spline, a round join) as one ``extern`` row,
libfive's oracle: its own numpy value, interval and gradient at the coordinates the
program hands it.  A program without an extern runs the numba walks (tape shortening
box by box); one with an extern is sampled level by level, the externs' nodes called
once per level over all its boxes.

:func:`formula` parses HyperFun-style infix text (never ``eval``); :func:`load_program`
reads the SSA text format, which is negative inside, so the Shape is its negation.
"""
from __future__ import annotations

import math
import os
import re
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from ..errors import ParameterError, ProgramError, not_finite
from . import base as _base
from .base import Shape, Transformed
from .ops import (ABS, ADD, ATAN2, BY_CODE, CONST, COPY, COS, DIV, EXP, EXTERN, FLOOR, HYPOT, IFGE0,
                  LOG, LT, MAX, MIN, MUL, NEG, OPS, POWI, SIN, SQRT, SQUARE, SUB, VAR_X, VAR_Y, VAR_Z)


MAX_INSTRUCTIONS = 1_000_000       # a program longer than this is refused (about 200 B of memory each)
MAX_FORMULA = 100_000              # characters of a formula
MAX_DEPTH = 100                    # nesting of a formula (about 6 Python frames a level)


class Builder:
    """A program under construction: SSA rows ``(opcode, a, b, imm)``.

    Identical rows are written once; a row whose operands are all constants is folded
    into a constant (the same float64 operation numpy would do); ``mul a a`` is written
    ``square a`` (the same value; its interval knows both factors are one).
    """

    def __init__(self):
        self.rows = []
        self._index = {}
        self.externs = []            # (node, (x, y, z) ids) of each extern row, by its imm
        self._extern_index = {}

    class NotLowered(Exception):
        """Raised by a lowering for a node (or a case of one) with no arithmetic form."""

    def _constant(self, i):
        return self.rows[i][3] if i >= 0 and self.rows[i][0] == CONST else None

    def emit(self, op, a=-1, b=-1, imm=0.0):
        """The SSA id of ``op(a, b)`` (``imm``: a constant's value, a power's exponent).

        Identities that keep the value (for finite operands) and tighten the interval
        are applied: ``a * a`` is ``square a``, ``a - a`` is 0, ``a + 0``, ``a - 0``,
        ``a * 1``, ``a / 1`` and ``--a`` are ``a``, ``a * -1`` is ``-a``, ``a * 0`` is 0.
        """
        if op == MUL and a == b:                  # the same value, a tighter interval
            op, b = SQUARE, -1
        ca, cb = self._constant(a), self._constant(b)
        if op == SUB and a == b:
            return self.const(0.0)
        if (op == ADD and cb == 0.0) or (op == SUB and cb == 0.0) or (op in (MUL, DIV) and cb == 1.0):
            return a
        if (op == ADD or op == MUL) and ca == (0.0 if op == ADD else 1.0) and cb is None:
            return b
        if op == MUL and (cb == 0.0 or ca == 0.0) and not (ca is not None and cb is not None):
            return self.const(0.0)
        if op == MUL and (cb == -1.0 or ca == -1.0) and not (ca is not None and cb is not None):
            return self.emit(NEG, a if cb == -1.0 else b)
        if op == NEG and a >= 0 and self.rows[a][0] == NEG:
            return self.rows[a][1]
        if op == CONST and isinstance(imm, float) and math.isnan(imm):
            key = (op, a, b, "nan")
        else:
            key = (op, a, b, imm)
        if op != CONST and a >= 0 and self.rows[a][0] == CONST and (b < 0 or self.rows[b][0] == CONST):
            x = np.float64(self.rows[a][3])
            with np.errstate(all="ignore"):
                if b < 0:
                    v = BY_CODE[op].ref(x) if op != POWI else x ** int(imm)
                else:
                    v = BY_CODE[op].ref(x, np.float64(self.rows[b][3]))
            return self.emit(CONST, imm=float(v))
        i = self._index.get(key)
        if i is None:
            if len(self.rows) >= MAX_INSTRUCTIONS:
                raise ProgramError(f"a program may have at most {MAX_INSTRUCTIONS} instructions")
            i = self._index[key] = len(self.rows)
            self.rows.append((op, a, b, float(imm)))
        return i

    def const(self, value):
        return self.emit(CONST, imm=float(value))

    c = const

    # the opcodes by name, for lowerings: b.add(u, v), b.sqrt(u), ...
    def add(self, a, b): return self.emit(ADD, a, b)
    def sub(self, a, b): return self.emit(SUB, a, b)
    def mul(self, a, b): return self.emit(MUL, a, b)
    def div(self, a, b): return self.emit(DIV, a, b)
    def min(self, a, b): return self.emit(MIN, a, b)
    def max(self, a, b): return self.emit(MAX, a, b)
    def hypot(self, a, b): return self.emit(HYPOT, a, b)
    def ifge0(self, a, b): return self.emit(IFGE0, a, b)
    def atan2(self, a, b): return self.emit(ATAN2, a, b)
    def neg(self, a): return self.emit(NEG, a)
    def abs(self, a): return self.emit(ABS, a)
    def sqrt(self, a): return self.emit(SQRT, a)
    def square(self, a): return self.emit(SQUARE, a)
    def exp(self, a): return self.emit(EXP, a)
    def log(self, a): return self.emit(LOG, a)
    def sin(self, a): return self.emit(SIN, a)
    def cos(self, a): return self.emit(COS, a)
    def floor(self, a): return self.emit(FLOOR, a)
    def lt(self, a, b): return self.emit(LT, a, b)

    def extern(self, node, xyz):
        """The id of an external call: ``node``'s own field (its numpy ``_eval``,
        ``_interval`` and gradient) at the coordinates ``xyz`` (three ids).  One row per
        node and coordinates, however often it is asked for."""
        key = (id(node), tuple(xyz))
        k = self._extern_index.get(key)
        if k is None:
            k = self._extern_index[key] = len(self.externs)
            self.externs.append((node, tuple(xyz)))
        return self.emit(EXTERN, imm=float(k))

    def lower(self, shape, xyz):
        """The id of ``shape``'s field at the coordinates ``xyz`` (three ids), by its
        registered lowering; raises :class:`Builder.NotLowered` for a node without one."""
        return _lower(shape, self, xyz)

    def var(self, axis):
        return self.emit((VAR_X, VAR_Y, VAR_Z)[axis])

    def inline(self, tape, xyz):
        """Copy a :class:`Tape` with its variables replaced by the ids ``xyz``; returns
        the id of its result (a tuple of ids for a tape of several)."""
        ids = []
        for (op, _, a, b), imm in zip(tape.ssa.tolist(), tape.imm.tolist()):
            if op <= VAR_Z:
                ids.append(xyz[op])
            elif op == EXTERN:
                node, coords = tape.externs[int(imm)]
                ids.append(self.extern(node, self.inline(coords, xyz)))
            else:
                k = BY_CODE[op].arity
                ids.append(self.emit(op, ids[a] if k >= 1 else -1, ids[b] if k == 2 else -1, imm))
        out = tuple(ids[j] for j in tape.results)
        return out[0] if len(out) == 1 else out

    def tape(self, result):
        """The runnable :class:`Tape` computing SSA id ``result`` (or ids: one tape with
        several results)."""
        rows = np.array(self.rows, dtype=np.float64).reshape(-1, 4)
        return Tape.from_ssa(rows, result, self.externs)


class Tape:
    """A program ready to run: only the rows its result needs.

    Attributes
    ----------
    ssa : (n, 4) ndarray of int64
        SSA rows ``(opcode, j, a, b)``: row ``j``'s value, from the values of the earlier
        rows ``a`` and ``b`` (0 where the opcode has fewer operands); the last row is the
        (last) result.  What intervals, tape shortening and inlining read.
    imm : (n,) ndarray of float64
        A constant's value, an integer power's exponent (0 elsewhere).
    code : (n, 4) ndarray of int64
        The same rows over reused registers ``(opcode, out, a, b)``, result ``k`` in
        register ``k``: what the value and gradient kernels run.
    registers : int
    results : tuple of int
        The SSA rows of the results (one for a Shape's field; three for the x, y, z an
        extern reads).
    externs : list of (Shape, Tape)
        The node of each ``extern k`` row (``imm`` k) and the tape of the x, y, z it
        reads (three results, their rows shared): before the kernels run, the node's
        value (interval, gradient) is computed with numpy at those coordinates and handed
        in as an extra input.
    """

    def __init__(self, ssa, imm, code, registers, externs=(), results=None):
        self.ssa, self.imm, self.code, self.registers = ssa, imm, code, int(registers)
        self.externs = list(externs)
        self.results = (len(ssa) - 1,) if results is None else tuple(results)
        self.slots = np.arange(len(self.results))    # result k's register (0 .. K-1)

    def __len__(self):
        return len(self.ssa)

    @classmethod
    def from_ssa(cls, rows, result, externs=()):
        """From Builder rows ``(opcode, a, b, imm)`` (-1: no operand), keeping what row
        ``result`` (or the rows ``result``, a sequence) needs; ``externs`` the Builder's."""
        from .ops_kernel import allocate_outputs
        rows = np.asarray(rows, dtype=np.float64)
        ops = rows[:, 0].astype(np.int64)
        a = rows[:, 1].astype(np.int64)
        b = rows[:, 2].astype(np.int64)
        wanted = [int(result)] if np.ndim(result) == 0 else [int(r) for r in result]
        need = np.zeros(len(rows), dtype=bool)
        need[wanted] = True
        for j in range(max(wanted), -1, -1):      # what the results depend on
            if need[j]:
                if a[j] >= 0:
                    need[a[j]] = True
                if b[j] >= 0:
                    need[b[j]] = True
        keep = np.flatnonzero(need)
        renum = np.zeros(len(rows), dtype=np.int64)
        renum[keep] = np.arange(len(keep))
        n = len(keep)
        ssa = np.empty((n, 4), dtype=np.int64)
        ssa[:, 0] = ops[keep]
        ssa[:, 1] = np.arange(n)
        ssa[:, 2] = np.where(a[keep] >= 0, renum[np.maximum(a[keep], 0)], 0)
        ssa[:, 3] = np.where(b[keep] >= 0, renum[np.maximum(b[keep], 0)], 0)
        imm = np.ascontiguousarray(rows[keep, 3])
        used = []                                # the externs kept, renumbered in order
        for j in np.flatnonzero(ssa[:, 0] == EXTERN):
            node, xyz = externs[int(imm[j])]
            imm[j] = len(used)
            used.append((node, cls.from_ssa(rows, xyz, externs)))
        results = renum[wanted]
        distinct = np.array(list(dict.fromkeys(results.tolist())), dtype=np.int64)
        code = np.empty((n, 4), dtype=np.int64)
        registers = allocate_outputs(ssa, n, distinct, np.empty(n, np.int64), np.empty(n, np.int64), code)
        tape = cls(ssa, imm, code, registers, used, results.tolist())
        tape.slots = np.array([distinct.tolist().index(r) for r in results.tolist()], dtype=np.int64)
        return tape

    def identity(self):
        """Whether this tape's results are just x, y, z (an extern's usual input)."""
        return [int(self.ssa[j, 0]) for j in self.results] == [VAR_X, VAR_Y, VAR_Z]


# -- running a tape with its externs -----------------------------------------------------------
# An extern's coordinates are a tape of their own (often bare x, y, z); its node is
# evaluated by numpy there, and the values are handed to the kernels as an extra input.

def _results(tape, a):
    """The kernels' per-register outputs ``a (K, ...)`` in the order of ``tape.results``
    (no copy where each result has its own register in order, as a Shape's one)."""
    return a if len(tape.slots) == len(a) and np.array_equal(tape.slots, np.arange(len(a))) else a[tape.slots]


def _run_values(tape, p):
    """The tape's results at ``p (N, 3)``: ``(K, N)``, its externs' nodes evaluated first."""
    from .ops_kernel import run_values
    out = np.empty((tape.slots.max() + 1, len(p)))
    if len(p):
        p = np.ascontiguousarray(p, dtype=np.float64)
        ext = np.empty((len(tape.externs), len(p)))
        for k, (node, coords) in enumerate(tape.externs):
            ext[k] = node._eval_numpy(p if coords.identity() else np.ascontiguousarray(_run_values(coords, p).T))
        p = p.view()
        p.flags.writeable = False          # always the read-only kernel: one compilation, not two
        with np.errstate(all="ignore"):
            run_values(p, ext, tape.code, tape.imm, tape.registers, out)
    return _results(tape, out)


def tape_values(tape, p):
    """The tape's values at ``p (N, 3)``, its externs' nodes evaluated first."""
    return _run_values(tape, p)[0]


def _run_intervals(tape, lo, hi):
    from .ops_kernel import run_intervals
    flo, fhi = np.empty((tape.slots.max() + 1, len(lo))), np.empty((tape.slots.max() + 1, len(lo)))
    if len(lo) == 0:
        return _results(tape, flo), _results(tape, fhi)
    if tape.externs:
        clo, chi = [lo], [hi]
        for node, coords in tape.externs:
            if coords.identity():
                qlo, qhi = lo, hi
            else:
                qlo, qhi = (np.ascontiguousarray(v.T) for v in _run_intervals(coords, lo, hi))
            elo, ehi = node._interval(qlo, qhi)
            clo.append(np.asarray(elo, dtype=np.float64)[:, None])
            chi.append(np.asarray(ehi, dtype=np.float64)[:, None])
        lo, hi = np.hstack(clo), np.hstack(chi)
    lo = np.ascontiguousarray(lo, dtype=np.float64)
    hi = np.ascontiguousarray(hi, dtype=np.float64)
    run_intervals(lo, hi, tape.code, tape.imm, tape.registers, flo, fhi)
    bad = np.isnan(flo) | np.isnan(fhi)
    flo[bad], fhi[bad] = -np.inf, np.inf
    return _results(tape, flo), _results(tape, fhi)


def tape_intervals(tape, lo, hi):
    """The tape's bounds over boxes ``[lo, hi] (B, 3)``; NaN bounds prove nothing."""
    flo, fhi = _run_intervals(tape, lo, hi)
    return flo[0], fhi[0]


def _run_gradients(tape, p):
    from .ops_kernel import run_gradients
    k = tape.slots.max() + 1
    val, grad = np.empty((k, len(p))), np.empty((k, len(p), 3))
    if len(p) == 0:
        return _results(tape, val), _results(tape, grad)
    if tape.externs:
        cols = [p]
        for node, coords in tape.externs:
            if coords.identity():
                q, jac = p, None
            else:
                q, jac = _run_gradients(coords, p)           # (3, N), (3, N, 3)
                q = np.ascontiguousarray(q.T)
            v, g_local = node._value_gradient_numpy(q)
            g = g_local if jac is None else np.einsum("nk,kni->ni", g_local, jac)
            cols += [v[:, None], g]
        p = np.hstack(cols)
    p = np.ascontiguousarray(p, dtype=np.float64)
    with np.errstate(all="ignore"):
        run_gradients(p, tape.code, tape.imm, tape.registers, val, grad)
    return _results(tape, val), _results(tape, grad)


def tape_gradients(tape, p):
    """The tape's values and exact gradients at ``p (N, 3)`` (an extern's gradient is
    its node's, through the Jacobian of the coordinates it reads)."""
    val, grad = _run_gradients(tape, p)
    return val[0], grad[0]


def reference_values(tape, p, every=False):
    """The tape's values at ``p (N, 3)`` by numpy, one opcode at a time over all points
    with the opcode's own reference rule (:data:`.ops.OPS`), its externs' nodes by their
    numpy ``_eval``: the reference the kernels are tested against, and a dense numpy peer
    for the benchmarks.  ``every``: a list of each result's values (else the first's)."""
    p = np.asarray(p, dtype=np.float64)
    vals = []
    with np.errstate(all="ignore"):
        for (op, _, a, b), imm in zip(tape.ssa.tolist(), tape.imm.tolist()):
            if op <= VAR_Z:
                v = p[:, op]
            elif op == CONST:
                v = np.full(len(p), imm)
            elif op == EXTERN:
                node, coords = tape.externs[int(imm)]
                v = node._eval_numpy(np.stack(reference_values(coords, p, every=True), axis=1))
            elif op == POWI:
                v = vals[a] ** int(imm)
            else:
                ref = BY_CODE[op].ref
                v = ref(vals[a]) if BY_CODE[op].arity == 1 else ref(vals[a], vals[b])
            vals.append(v)
    out = [np.array(vals[j], dtype=np.float64) for j in tape.results]
    return out if every else out[0]


# -- the Shape ------------------------------------------------------------------------------

class Program(Shape):
    """A Shape evaluated by a field program (positive inside).

    Made by :func:`formula`, :func:`load_program` or :func:`lower`.

    Parameters
    ----------
    tape : Tape
    bounds : pair of (3,) array_like of float
        A box outside which the field is <= 0 (the user's word: a program has no
        proven extent); entries may be infinite.
    kind : str
        What it came from, for its repr (``"formula"``, ``"program"``, ``"lowered"``).
    source : str
        The formula's text, the file's name, or the lowered tree's type.

    Attributes
    ----------
    tape : Tape
    """

    def __init__(self, tape, bounds, kind="program", source=""):
        super().__init__(bounds)
        self.tape, self.kind, self.source = tape, kind, source

    def __repr__(self):
        lo, hi = self._bounds
        src = self.source if len(self.source) <= 60 else self.source[:57] + "..."
        ext = f", {len(self.tape.externs)} external" if self.tape.externs else ""
        return (f"<Program {self.kind} {src!r}: {len(self.tape)} instructions{ext}, "
                f"{self.tape.registers} registers, bounds {lo.tolist()}..{hi.tolist()}>")

    def program(self) -> Program:
        return self

    @property
    def arithmetic(self) -> bool:
        """True where every node is opcodes (no ``extern`` row): the pruned walks of the
        sampler and of :func:`volcsg.slice` run it, its gradients are exact."""
        return not self.tape.externs

    def _eval(self, p):
        p = np.asarray(p, dtype=np.float64)
        out = tape_values(self.tape, p)
        if len(p):
            self._finite(out, p)
        return out

    def _finite(self, values, p):
        """A formula's or program's NaN or infinity (its own arithmetic: ``1/x`` at
        ``x = 0``) is a ParameterError naming it and the first such point."""
        if self.kind in ("formula", "program"):
            bad = ~np.isfinite(values.reshape(len(p), -1)).all(axis=1)
            if bad.any():
                i = int(np.argmax(bad))
                v = values.reshape(len(p), -1)[i]
                v = v[~np.isfinite(v)][0]
                src = self.source if len(self.source) <= 60 else self.source[:57] + "..."
                raise ParameterError(f"{self.kind} {src!r} {not_finite(v, p[i])}")

    def _interval(self, lo, hi):
        # NaN bounds (a square root of a negative interval) prove nothing
        return tape_intervals(self.tape, np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64))

    def value_gradient(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Values and exact gradients at ``p`` (``(N, 3)`` float64) in one forward-mode
        pass: ``(values (N,), grad (N, 3))``."""
        p = np.ascontiguousarray(p, dtype=np.float64)
        val, grad = tape_gradients(self.tape, p)
        if len(p):
            self._finite(val, p)
        return val, grad

    def gradient(self, points: ArrayLike, eps: float | None = None) -> np.ndarray:
        """Exact gradient of the field (forward mode on the tape; ``eps`` is ignored).

        At a ``min``/``max`` tie the first operand's derivative is taken; at a kink of
        ``abs`` or the apex of ``sqrt`` the derivative is 0 there.
        """
        from .base import as_points
        p = np.ascontiguousarray(as_points(points), dtype=np.float64)
        _, grad = self.value_gradient(p)
        if len(p):
            self._finite(grad, p)
        return grad


def _box_bounds(bounds, name):
    if bounds is None:
        return (np.full(3, -np.inf), np.full(3, np.inf))
    try:
        lo, hi = (np.asarray(b, dtype=np.float64).reshape(3) for b in bounds)
    except (TypeError, ValueError):
        raise ParameterError(f"{name}: bounds must be a pair (lo, hi) of 3-vectors, got {bounds!r}") from None
    if np.any(np.isnan(lo)) or np.any(np.isnan(hi)) or np.any(lo >= hi):
        raise ParameterError(f"{name}: bounds must have lo < hi on every axis, got {bounds!r}")
    return lo, hi


# -- formulas -------------------------------------------------------------------------------

_TOKEN = re.compile(r"\s*(?:(?P<num>(?:\d+\.\d*|\.\d+|\d+)(?:[eE][+-]?\d+)?)|(?P<name>[A-Za-z_][A-Za-z0-9_]*)"
                    r"|(?P<op>\*\*|[-+*/^(),]))")
_UNARY = {"sqrt": SQRT, "abs": ABS, "exp": EXP, "log": LOG, "ln": LOG, "sin": SIN, "cos": COS,
          "square": SQUARE, "neg": NEG}
_NARY = {"min": MIN, "max": MAX}
FUNCTIONS = sorted([*_UNARY, *_NARY, "atan2", "tan", "pow"])
CONSTANTS = {"pi": math.pi, "e": math.e}


class _Parser:
    """Recursive descent over the grammar of :func:`formula`."""

    def __init__(self, text, params, builder):
        self.text, self.params, self.b = text, params, builder
        self.used = set()                 # the parameters the text names
        self.toks = []
        pos = 0
        while True:
            m = _TOKEN.match(text, pos)
            if m is None or m.end() == pos:
                rest = text[pos:].strip()
                if not rest:
                    break
                col = len(text) - len(text[pos:].lstrip()) + 1
                raise ProgramError(f"formula: unexpected {rest[0]!r} at column {col}")
            kind = m.lastgroup
            self.toks.append((kind, m.group(kind), m.start(kind)))
            pos = m.end()
        self.toks.append(("end", "", len(text)))
        self.i = 0
        self.depth = 0

    def error(self, msg, tok=None):
        tok = tok or self.toks[self.i]
        what = "the end" if tok[0] == "end" else repr(tok[1])
        raise ProgramError(f"formula: {msg} at column {tok[2] + 1} ({what})")

    def peek(self):
        return self.toks[self.i]

    def take(self, value=None):
        tok = self.toks[self.i]
        if value is not None and tok[1] != value:
            self.error(f"expected {value!r}")
        self.i += 1
        return tok

    def nest(self):
        self.depth += 1
        if self.depth > MAX_DEPTH:
            self.error(f"nested deeper than {MAX_DEPTH} levels")

    def _left(self, operand, ops):
        # operand (op operand)*, folded from the left; ops: symbol -> opcode
        v = operand()
        while self.peek()[0] == "op" and self.peek()[1] in ops:
            op = ops[self.take()[1]]
            v = self.b.emit(op, v, operand())
        return v

    def expr(self):
        return self._left(self.term, {"+": ADD, "-": SUB})

    def term(self):
        return self._left(self.unary, {"*": MUL, "/": DIV})

    def unary(self):
        tok = self.peek()
        if tok[0] == "op" and tok[1] in ("-", "+"):
            self.take()
            self.nest()
            v = self.unary()
            self.depth -= 1
            return self.b.emit(NEG, v) if tok[1] == "-" else v
        return self.power()

    def power(self):
        base = self.atom()
        if self.peek()[1] in ("^", "**"):
            tok = self.take()
            self.nest()
            exp = self.unary()                        # right-associative, binds tighter than unary minus on the left
            self.depth -= 1
            return self.pow(base, exp, tok)
        return base

    def pow(self, base, exp, tok):
        row = self.b.rows[exp]
        if row[0] == CONST and float(row[3]).is_integer() and abs(row[3]) <= 64:
            n = int(row[3])
            return self.b.emit(SQUARE, base) if n == 2 else self.b.emit(POWI, base, imm=float(n))
        if row[0] == CONST and row[3] == 0.5:
            return self.b.emit(SQRT, base)
        # a real power: exp(b log a), defined where a > 0
        return self.b.emit(EXP, self.b.emit(MUL, exp, self.b.emit(LOG, base)))

    def atom(self):
        tok = self.take()
        kind, val = tok[0], tok[1]
        if kind == "num":
            return self.b.const(float(val))
        if kind == "op" and val == "(":
            self.nest()
            v = self.expr()
            self.depth -= 1
            self.take(")")
            return v
        if kind == "name":
            if self.peek()[1] == "(":
                return self.call(tok)
            if val in ("x", "y", "z"):
                return self.b.var("xyz".index(val))
            if val in self.params:
                self.used.add(val)
                return self.b.const(self.params[val])
            if val in CONSTANTS:
                return self.b.const(CONSTANTS[val])
            raise ProgramError(f"formula: unknown name {val!r} at column {tok[2] + 1} "
                               f"(x, y, z, the parameters {sorted(self.params)}, pi or e)")
        self.error("expected a number, a name or '('", tok)

    def call(self, tok):
        name = tok[1]
        self.take("(")
        self.nest()
        args = [] if self.peek()[1] == ")" else [self.expr()]
        while self.peek()[1] == ",":
            self.take()
            args.append(self.expr())
        self.depth -= 1
        self.take(")")
        want = (1 if name in _UNARY or name == "tan" else 2 if name in ("atan2", "pow") else None)
        if name not in FUNCTIONS:
            raise ProgramError(f"formula: unknown function {name!r} at column {tok[2] + 1} "
                               f"(one of {', '.join(FUNCTIONS)})")
        if (want is not None and len(args) != want) or (want is None and len(args) < 1):
            raise ProgramError(f"formula: {name}() takes {want or 'at least 1'} argument"
                               f"{'s' if want != 1 else ''}, got {len(args)} at column {tok[2] + 1}")
        if name in _UNARY:
            return self.b.emit(_UNARY[name], args[0])
        if name == "tan":
            return self.b.emit(DIV, self.b.emit(SIN, args[0]), self.b.emit(COS, args[0]))
        if name == "atan2":
            return self.b.emit(ATAN2, args[0], args[1])
        if name == "pow":
            return self.pow(args[0], args[1], tok)
        v = args[0]
        for a in args[1:]:
            v = self.b.emit(_NARY[name], v, a)
        return v


def _short(v):
    """``repr(v)``, cut to 60 characters (a whole number of 400 digits)."""
    r = repr(v)
    return r if len(r) <= 60 else f"{r[:28]}...{r[-28:]} ({len(r)} characters)"


def formula(text: str, bounds: Sequence[ArrayLike] | None = None, **params: float) -> Program:
    """A Shape from a HyperFun-style formula of ``x, y, z``, positive inside.

    Grammar (usual precedence; ``^`` and ``**`` are powers, right-associative)::

        expr  := term (('+' | '-') term)*
        term  := unary (('*' | '/') unary)*
        unary := ('-' | '+') unary | power
        power := atom (('^' | '**') unary)?
        atom  := NUMBER | x | y | z | PARAMETER | pi | e | FUNCTION '(' expr (',' expr)* ')'
               | '(' expr ')'

    Functions: ``sqrt abs exp log ln sin cos tan square atan2 pow`` and n-ary ``min max``.
    The text is parsed, never evaluated by Python.

    Parameters
    ----------
    text : str
        The formula, e.g. ``"1 - sqrt(x*x + y*y + z*z)"`` (a unit ball).
    bounds : pair of (3,) array_like of float, optional
        A box outside which the formula is <= 0; default unbounded (sampling then
        needs ``bounds=``).
    **params : float
        Named parameters the text may use (``formula("r - sqrt(x^2 + y^2)", r=2)``).

    Returns
    -------
    Program

    Raises
    ------
    ProgramError
        With the column, for a malformed text, an unknown name or function, a wrong
        argument count or nesting deeper than 100 levels.
    ParameterError
        For invalid bounds or a parameter that is not a finite number.
    """
    if not isinstance(text, str):
        raise ParameterError(f"formula() takes a string, got {type(text).__name__}")
    if len(text) > MAX_FORMULA:
        raise ProgramError(f"formula: {len(text)} characters, over the limit of {MAX_FORMULA}")
    values = {}
    for k, v in params.items():
        if k in ("x", "y", "z") or k in CONSTANTS or k in FUNCTIONS:
            raise ParameterError(f"formula: parameter {k!r} shadows a built-in name")
        try:
            f = float(v) if not isinstance(v, bool) and isinstance(v, (int, float, np.integer, np.floating)) \
                else math.nan
        except OverflowError:               # a whole number beyond a float's range (10**400)
            f = math.inf
        if not math.isfinite(f):
            raise ParameterError(f"formula: parameter {k!r} must be a finite number, got {_short(v)}")
        values[k] = f
    b = Builder()
    p = _Parser(text, values, b)
    if p.peek()[0] == "end":
        raise ProgramError("formula: the text is empty")
    result = p.expr()
    if p.peek()[0] != "end":
        p.error("expected an operator or the end")
    unused = sorted(set(values) - p.used)
    if unused:
        raise ParameterError(f"formula: parameter {unused[0]!r} is not used by the formula (a misspelt name?)")
    return Program(b.tape(result), _box_bounds(bounds, "formula"), "formula", text.strip())


# -- the SSA text format ----------------------------------------------------------------------

_VM_OPS = {"var-x": VAR_X, "var-y": VAR_Y, "var-z": VAR_Z, "const": CONST, "copy": COPY,
           "neg": NEG, "abs": ABS, "square": SQUARE, "sqrt": SQRT, "exp": EXP, "ln": LOG,
           "log": LOG, "sin": SIN, "cos": COS, "recip": None, "add": ADD, "sub": SUB, "mul": MUL,
           "div": DIV, "min": MIN, "max": MAX, "atan2": ATAN2}
_VM_ARITY = {**{k: OPS[k].arity for k in OPS if k in _VM_OPS}, "log": 1, "recip": 1}
MAX_LINE = 1000          # characters in one line of a program
MAX_PROGRAM_BYTES = 16 * 2 ** 20    # a program file (Prospero's is 0.17 MiB): larger is refused unread


def read_program(lines, name="<program>"):
    """Parse the lines of an SSA program into a :class:`Builder` and its result id.

    Raises
    ------
    ProgramError
        ``name: line N: ...`` for an unknown opcode, a wrong operand count, an operand
        used before it is defined, a bad constant or a line over 1000 characters.
    """
    b = Builder()
    ids = {}
    result = None
    for number, line in enumerate(lines, 1):
        if len(line) > MAX_LINE:
            raise ProgramError(f"{name}: line {number}: over {MAX_LINE} characters")
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        parts = line.split()
        if len(parts) < 2:
            raise ProgramError(f"{name}: line {number}: expected 'NAME OPCODE ARGS...', got {line[:60]!r}")
        out, op, args = parts[0], parts[1], parts[2:]
        if op not in _VM_OPS:
            raise ProgramError(f"{name}: line {number}: unknown opcode {op[:40]!r} "
                               f"(one of {', '.join(sorted(_VM_OPS))})")
        if op == "const":
            if len(args) != 1:
                raise ProgramError(f"{name}: line {number}: const takes one number, got {len(args)} operands")
            try:
                v = float(args[0])
            except ValueError:
                raise ProgramError(f"{name}: line {number}: bad constant {args[0][:40]!r}") from None
            ids[out] = b.const(v)
        else:
            want = _VM_ARITY[op]
            if len(args) != want:
                raise ProgramError(f"{name}: line {number}: {op} takes {want} operand"
                                   f"{'s' if want != 1 else ''}, got {len(args)}")
            try:
                refs = [ids[a] for a in args]
            except KeyError as e:
                raise ProgramError(f"{name}: line {number}: operand {e.args[0][:40]!r} is not defined "
                                   "on an earlier line") from None
            code = _VM_OPS[op]
            if op == "recip":
                ids[out] = b.emit(DIV, b.const(1.0), refs[0])
            elif want == 0:
                ids[out] = b.emit(code)
            else:
                ids[out] = b.emit(code, *refs)
        result = ids[out]
    if result is None:
        raise ProgramError(f"{name}: the program has no instructions")
    return b, result


def _check_program_file(path):
    """Refuse, before opening it, a program that is not a regular file (a FIFO would
    block ``open`` forever, a device never ends) or is over :data:`MAX_PROGRAM_BYTES`."""
    import stat

    from ..io.atomic import kind_of
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise ProgramError(f"{path}: no such file") from None
    if not stat.S_ISREG(st.st_mode):
        raise ProgramError(f"{path}: is {kind_of(st.st_mode)}, not a regular file")
    if st.st_size > MAX_PROGRAM_BYTES:
        raise ProgramError(f"{path}: {st.st_size} bytes, over the {MAX_PROGRAM_BYTES // 2 ** 20} MiB of a "
                           "program file")


def load_program(path: str | os.PathLike, bounds: Sequence[ArrayLike] | None = None) -> Program:
    """A Shape from a field program in the SSA text format of libfive/Fidget's
    Prospero challenge (``_0 const 2.95``, ``_1 var-x``, ``_3 mul _1 _2``, ...; lines
    starting with ``#`` are comments; the last line is the result).

    That format is negative inside; the Shape is its negation (positive inside).

    Parameters
    ----------
    path : str or os.PathLike
    bounds : pair of (3,) array_like of float, optional
        A box outside which the field is outside; default unbounded.

    Returns
    -------
    Program

    Raises
    ------
    ProgramError
        For a malformed line (with its number) or a file that cannot be read.
    """
    path = os.fspath(path)
    name = os.path.basename(path)
    try:
        _check_program_file(path)
        # utf-8-sig: a byte-order mark some editors put first is read as nothing
        with open(path, encoding="utf-8-sig", errors="strict") as f:
            b, result = read_program(iter(lambda: f.readline(MAX_LINE + 2), ""), name)
    except (OSError, UnicodeDecodeError) as e:
        raise ProgramError(f"{path}: cannot read the program: {getattr(e, 'strerror', None) or e}") from None
    neg = b.emit(NEG, result)
    return Program(b.tape(neg), _box_bounds(bounds, "load_program"), "program", name)


# -- lowering CSG to one program ----------------------------------------------------------------

#: exact node type -> lowering ``fn(node, builder, xyz) -> id`` (the built-ins of
#: :mod:`.lowering`, loaded on first use, and the user's :func:`register`-ed types)
LOWERINGS = {}


def register(node_type: type, lowering) -> None:
    """Give a Shape subclass its arithmetic form: one registration, and its trees are
    sampled with tape shortening, sliced and differentiated exactly like the built-ins.

    Parameters
    ----------
    node_type : type
        A :class:`~volcsg.shapes.base.Shape` subclass (matched exactly, not its
        subclasses).
    lowering : callable
        ``lowering(node, b, xyz) -> id``: writes the node's field into the
        :class:`Builder` ``b`` at the coordinates ``xyz`` (three ids) with ``b.add``,
        ``b.sqrt``, ``b.c(constant)``, ... and ``b.lower(child, xyz)`` for its operands;
        returns the id of the value.  Raise ``b.NotLowered`` for a case it cannot write.

    Examples
    --------
    >>> class Slab(Shape):
    ...     def __init__(self, t):
    ...         self.t = t
    ...         super().__init__(([-1e9, -1e9, -t], [1e9, 1e9, t]))
    ...     def _eval(self, p):
    ...         return self.t - np.abs(p[:, 2])
    >>> register(Slab, lambda s, b, xyz: b.sub(b.c(s.t), b.abs(xyz[2])))
    >>> lower(Slab(0.5)) is not None
    True
    """
    if not (isinstance(node_type, type) and issubclass(node_type, Shape)):
        raise ParameterError(f"register() takes a Shape subclass, got {node_type!r}")
    if not callable(lowering):
        raise ParameterError(f"register(): the lowering must be callable, got {lowering!r}")
    LOWERINGS[node_type] = lowering


def _lowerings():
    if not any(t is Transformed for t in LOWERINGS):
        from .lowering import BUILTIN
        for t, fn in BUILTIN.items():
            LOWERINGS.setdefault(t, fn)
    return LOWERINGS


def lower(shape: Shape) -> Program:
    """``shape`` as one :class:`Program`: every node with an arithmetic form (see
    :mod:`.lowering` and :func:`register`) as opcodes, each other node as an external
    call (``extern``: its own numpy value, interval and gradient at the coordinates the
    program hands it), the rest of the tree around it still pruned and shortened.

    The program's bounds, Lipschitz constant and ``distance_outside`` flag are the
    tree's.
    """
    if type(shape) is Program:
        return shape
    b = Builder()
    r = _lower(shape, b, (b.var(0), b.var(1), b.var(2)))
    p = Program(b.tape(r), shape._bounds, "lowered", type(shape).__name__)
    p.lipschitz, p.distance_outside = shape.lipschitz, shape.distance_outside
    return p


def _lower(s, b, xyz):
    t = type(s)
    if t is Program:
        return b.inline(s.tape, xyz)
    fn = _lowerings().get(t)
    if fn is not None:
        try:
            return fn(s, b, xyz)
        except Builder.NotLowered:      # no arithmetic form for this case: the node is called (the
            pass                        # rows the rule wrote stay unread: a tape keeps what it needs)
    return b.extern(s, xyz)


_base.LOWER = lower          # Shape.program() lowers through this module (see base.LOWER)
