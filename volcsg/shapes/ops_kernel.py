"""The numba kernels of field programs: values, intervals with choices, forward-mode
gradients, tape simplification and the pruned walks of :func:`volcsg.slice` and of the
sparse sampler.  The rules of each opcode of :mod:`.ops` are written here once per mode.

A tape is ``code (n, 4)`` int64 rows ``(opcode, out, a, b)`` over registers and
``imm (n,)`` float64 (a constant's value, an integer power's exponent); the result is the
last instruction's ``out``.  An ``extern k`` row reads its values from the input the
caller computed (its node's, at the coordinates the program hands it): column ``3 + k`` of
``ext_values`` for the values, ``(lo, hi)`` columns ``3 + k`` of the boxes, value and gradient columns
``3 + 4k .. 6 + 4k`` for the gradients; the pruned walks take no such row.  Registers are reused (:func:`allocate`), so a shortened
tape -- a subset of the rows, a decided ``min``/``max`` turned into a ``copy`` -- is
still correct with the same register numbers.
"""
from __future__ import annotations

import math

import numba
import numpy as np

from .ops import (ABS, ADD, CONST, COPY, COS, DIV, EXP, EXTERN, FLOOR, HYPOT, IFGE0, LOG, LT, MAX,
                  MIN, MUL, NEG, POWI, SIN, SQRT, SQUARE, SUB, VAR_X, VAR_Y, VAR_Z)

CHUNK = 128          # points per work item of the value kernels


def workers(roots):
    """Work items for a pruned walk over ``roots`` root nodes: 8 per thread (for balance),
    each with one workspace."""
    return max(1, min(int(roots), 8 * numba.get_num_threads()))


def _on_threads(item, nw):
    """``item(w)`` for every work item ``w < nw`` on numba's thread count of threads,
    this one among them (the walks are ``nogil`` kernels).  A ``prange`` over the items
    did the same, but numba compiles a parallel wrapper as a whole gufunc: 6-7 s a
    wrapper at the first run, for a loop of one call.  The helpers are daemon threads
    made per call; an interrupt here stops them taking more items, and is raised only once
    each has finished the item it holds: a helper still in a kernel while the interpreter
    shuts down (``python -c`` with a Ctrl-C) crashed it (exit -11, once in a CI run)."""
    import threading

    threads = min(numba.get_num_threads(), nw)
    if threads <= 1:
        for w in range(nw):
            item(w)
        return
    items = iter(range(nw))
    lock = threading.Lock()
    stop = []
    errors = []

    def run():
        while not stop:
            with lock:
                w = next(items, None)
            if w is None:
                return
            try:
                item(w)
            except BaseException as e:       # noqa: BLE001 -- handed to the caller's thread
                errors.append(e)
                stop.append(True)

    def helper(finished):
        try:
            run()
        finally:
            finished.set()
    # each helper's own event, not Thread.join: a join interrupted by Ctrl-C leaves the
    # thread reported dead while it still runs (CPython 3.11)
    finished = [threading.Event() for _ in range(threads - 1)]
    helpers = [threading.Thread(target=helper, args=(f,), daemon=True, name="volcsg-walk") for f in finished]
    interrupted = None
    try:
        for t in helpers:
            t.start()
        run()
    finally:
        stop.append(True)
        for t, f in zip(helpers, finished):
            while t.ident is not None and not f.is_set():
                try:
                    f.wait()
                except KeyboardInterrupt as e:   # raised once every helper is done
                    interrupted = interrupted or e
        if interrupted is not None:
            raise interrupted
    if errors:
        raise errors[0]


@numba.njit(cache=True, error_model="numpy", inline="always")
def arity(op):
    if op <= EXTERN:
        return 0
    if op < ADD:
        return 1
    return 2


# -- values -------------------------------------------------------------------------------

@numba.njit(cache=True, error_model="numpy")
def exec_points(code, imm, n, xs, ys, zs, ext, r, m):
    """Run the first ``n`` rows of a tape on ``m`` points; registers ``r (R, >= m)``;
    ``ext (E, >= m)`` the values of the ``extern`` rows."""
    for j in range(n):
        op, o, a, b = code[j, 0], code[j, 1], code[j, 2], code[j, 3]
        if op == VAR_X:
            for i in range(m):
                r[o, i] = xs[i]
        elif op == VAR_Y:
            for i in range(m):
                r[o, i] = ys[i]
        elif op == VAR_Z:
            for i in range(m):
                r[o, i] = zs[i]
        elif op == CONST:
            c = imm[j]
            for i in range(m):
                r[o, i] = c
        elif op == EXTERN:
            k = int(imm[j])
            for i in range(m):
                r[o, i] = ext[k, i]
        elif op == COPY:
            for i in range(m):
                r[o, i] = r[a, i]
        elif op == NEG:
            for i in range(m):
                r[o, i] = -r[a, i]
        elif op == ABS:
            for i in range(m):
                r[o, i] = abs(r[a, i])
        elif op == SQUARE:
            for i in range(m):
                r[o, i] = r[a, i] * r[a, i]
        elif op == SQRT:
            for i in range(m):
                r[o, i] = np.sqrt(r[a, i])
        elif op == EXP:
            for i in range(m):
                r[o, i] = np.exp(r[a, i])
        elif op == LOG:
            for i in range(m):
                r[o, i] = np.log(r[a, i])
        elif op == SIN:
            for i in range(m):
                r[o, i] = np.sin(r[a, i])
        elif op == COS:
            for i in range(m):
                r[o, i] = np.cos(r[a, i])
        elif op == POWI:
            e = int(imm[j])
            for i in range(m):
                r[o, i] = _powi(r[a, i], e)
        elif op == FLOOR:
            for i in range(m):
                r[o, i] = math.floor(r[a, i])
        elif op == ADD:
            for i in range(m):
                r[o, i] = r[a, i] + r[b, i]
        elif op == SUB:
            for i in range(m):
                r[o, i] = r[a, i] - r[b, i]
        elif op == MUL:
            for i in range(m):
                r[o, i] = r[a, i] * r[b, i]
        elif op == DIV:
            for i in range(m):
                r[o, i] = r[a, i] / r[b, i]
        elif op == MIN:
            for i in range(m):
                r[o, i] = min(r[a, i], r[b, i])
        elif op == MAX:
            for i in range(m):
                r[o, i] = max(r[a, i], r[b, i])
        elif op == HYPOT:
            for i in range(m):
                r[o, i] = math.hypot(r[a, i], r[b, i])
        elif op == IFGE0:
            for i in range(m):
                r[o, i] = r[a, i] if r[a, i] >= 0 else r[b, i]
        elif op == LT:
            for i in range(m):
                r[o, i] = 1.0 if r[a, i] < r[b, i] else 0.0
        else:                                   # ATAN2
            for i in range(m):
                r[o, i] = math.atan2(r[a, i], r[b, i])


@numba.njit(cache=True, error_model="numpy")
def _powi(a, e):
    # a ** e for a whole e by repeated squaring (as numpy's float ** int for small |e|)
    neg = e < 0
    if neg:
        e = -e
    out, base = 1.0, a
    while e:
        if e & 1:
            out *= base
        base *= base
        e >>= 1
    return 1.0 / out if neg else out


@numba.njit(cache=True, error_model="numpy", parallel=True)
def run_values(points, ext_values, code, imm, nreg, out):
    """``out[k, i]`` = the tape's result ``k`` (register k) at ``points[i]``;
    ``ext_values (E, N)`` the values of the E ``extern`` rows there."""
    n = code.shape[0]
    nout = out.shape[0]
    npts = points.shape[0]
    ne = ext_values.shape[0]
    for c in numba.prange((npts + CHUNK - 1) // CHUNK):
        i0 = c * CHUNK
        m = min(npts, i0 + CHUNK) - i0
        r = np.empty((nreg, CHUNK))
        xs, ys, zs = np.empty(CHUNK), np.empty(CHUNK), np.empty(CHUNK)
        ext = np.empty((ne, CHUNK))
        for i in range(m):
            xs[i], ys[i], zs[i] = points[i0 + i, 0], points[i0 + i, 1], points[i0 + i, 2]
            for k in range(ne):
                ext[k, i] = ext_values[k, i0 + i]
        exec_points(code, imm, n, xs, ys, zs, ext, r, np.int64(m))
        for k in range(nout):
            for i in range(m):
                out[k, i0 + i] = r[k, i]


# -- gradients (forward mode) ------------------------------------------------------------------

@numba.njit(cache=True, error_model="numpy")
def _exec_grad(code, imm, n, p, v, d):
    # one point: value v[r] and derivative d[r, 0:3] of every register; an extern k's
    # value and gradient are p[3 + 4k], p[4 + 4k : 7 + 4k]
    for j in range(n):
        op, o, a, b = code[j, 0], code[j, 1], code[j, 2], code[j, 3]
        if op <= VAR_Z:
            v[o] = p[op]
            for k in range(3):
                d[o, k] = 1.0 if k == op else 0.0
            continue
        if op == EXTERN:
            e = 3 + 4 * int(imm[j])
            v[o] = p[e]
            for k in range(3):
                d[o, k] = p[e + 1 + k]
            continue
        if op == CONST:
            v[o] = imm[j]
            for k in range(3):
                d[o, k] = 0.0
            continue
        x = v[a]
        if op < ADD:                            # unary: f(x), f'(x)
            if op == COPY:
                f, g = x, 1.0
            elif op == NEG:
                f, g = -x, -1.0
            elif op == ABS:
                f, g = abs(x), (1.0 if x > 0 else (-1.0 if x < 0 else 0.0))
            elif op == SQUARE:
                f, g = x * x, 2.0 * x
            elif op == SQRT:
                f = np.sqrt(x)
                g = 0.5 / f if f > 0 else 0.0
            elif op == EXP:
                f = np.exp(x)
                g = f
            elif op == LOG:
                f, g = np.log(x), 1.0 / x
            elif op == SIN:
                f, g = np.sin(x), np.cos(x)
            elif op == COS:
                f, g = np.cos(x), -np.sin(x)
            elif op == FLOOR:
                f, g = math.floor(x), 0.0
            else:                               # POWI
                e = int(imm[j])
                f, g = _powi(x, e), e * _powi(x, e - 1)
            for k in range(3):
                d[o, k] = g * d[a, k]
            v[o] = f
            continue
        y = v[b]
        if op == ADD:
            ga, gb, f = 1.0, 1.0, x + y
        elif op == SUB:
            ga, gb, f = 1.0, -1.0, x - y
        elif op == MUL:
            ga, gb, f = y, x, x * y
        elif op == DIV:
            ga, gb, f = 1.0 / y, -x / (y * y), x / y
        elif op == MIN:
            f = min(x, y)
            ga, gb = (1.0, 0.0) if x <= y else (0.0, 1.0)
        elif op == MAX:
            f = max(x, y)
            ga, gb = (1.0, 0.0) if x >= y else (0.0, 1.0)
        elif op == HYPOT:
            f = math.hypot(x, y)
            ga, gb = (x / f, y / f) if f > 0 else (0.0, 0.0)
        elif op == IFGE0:
            f = x if x >= 0 else y
            ga, gb = (1.0, 0.0) if x >= 0 else (0.0, 1.0)
        elif op == LT:
            f, ga, gb = (1.0 if x < y else 0.0), 0.0, 0.0
        else:                                   # ATAN2(x, y) = atan(x / y) by quadrant
            q = x * x + y * y
            f = math.atan2(x, y)
            ga, gb = (y / q, -x / q) if q > 0 else (0.0, 0.0)
        for k in range(3):
            d[o, k] = ga * d[a, k] + gb * d[b, k]
        v[o] = f


@numba.njit(cache=True, error_model="numpy", parallel=True)
def run_gradients(points, code, imm, nreg, val, grad):
    """Values ``val (K, N)`` and exact gradients ``grad (K, N, 3)`` (forward mode) of the
    tape's K results at ``points`` (``(N, 3 + 4E)``: x, y, z and each ``extern`` row's
    value and gradient)."""
    n = code.shape[0]
    for i in numba.prange(points.shape[0]):
        v = np.empty(nreg)
        d = np.empty((nreg, 3))
        _exec_grad(code, imm, n, points[i], v, d)
        for r in range(val.shape[0]):
            val[r, i] = v[r]
            for k in range(3):
                grad[r, i, k] = d[r, k]


# -- intervals ----------------------------------------------------------------------------

@numba.njit(cache=True, error_model="numpy", inline="always")
def _sq(lo, hi):
    a, b = lo * lo, hi * hi
    if lo <= 0.0 <= hi:
        return 0.0, max(a, b)
    return min(a, b), max(a, b)


@numba.njit(cache=True, error_model="numpy", inline="always")
def _abs_range(lo, hi):
    if lo >= 0:
        return lo, hi
    if hi <= 0:
        return -hi, -lo
    return 0.0, max(-lo, hi)


@numba.njit(cache=True, error_model="numpy")
def _trig(lo, hi, phase):
    # the range of sin(t + phase) over [lo, hi]
    if not (hi - lo < 2 * math.pi):
        return -1.0, 1.0
    a, b = math.sin(lo + phase), math.sin(hi + phase)
    flo, fhi = min(a, b), max(a, b)
    # a maximum at t + phase = pi/2 + 2 k pi, a minimum at -pi/2 + 2 k pi
    k = math.ceil((lo + phase - 0.5 * math.pi) / (2 * math.pi))
    if 0.5 * math.pi + 2 * math.pi * k <= hi + phase:
        fhi = 1.0
    k = math.ceil((lo + phase + 0.5 * math.pi) / (2 * math.pi))
    if -0.5 * math.pi + 2 * math.pi * k <= hi + phase:
        flo = -1.0
    return flo, fhi


@numba.njit(cache=True, error_model="numpy")
def interval_box(code, imm, n, box, lo, hi, choice):
    """Interval of the first ``n`` rows over ``box`` = (xlo, xhi, ylo, yhi, zlo, zhi,
    then each ``extern`` row's lo, hi);
    registers ``lo, hi (R,)``; ``choice[j]`` = 1 where row j (a min/max) takes its first
    operand throughout the box, 2 its second, 0 where it is undecided (or not a min/max).
    Returns the result's (lo, hi)."""
    for j in range(n):
        op, o, a, b = code[j, 0], code[j, 1], code[j, 2], code[j, 3]
        choice[j] = 0
        if op <= VAR_Z:
            lo[o], hi[o] = box[2 * op], box[2 * op + 1]
            continue
        if op == CONST:
            lo[o] = hi[o] = imm[j]
            continue
        if op == EXTERN:
            e = 6 + 2 * int(imm[j])
            lo[o], hi[o] = box[e], box[e + 1]
            continue
        al, ah = lo[a], hi[a]
        if op < ADD:
            if op == COPY:
                fl, fh = al, ah
            elif op == NEG:
                fl, fh = -ah, -al
            elif op == ABS:
                if al >= 0:
                    fl, fh = al, ah
                elif ah <= 0:
                    fl, fh = -ah, -al
                else:
                    fl, fh = 0.0, max(-al, ah)
            elif op == SQUARE:
                fl, fh = _sq(al, ah)
            elif op == SQRT:
                if ah < 0:
                    fl, fh = np.nan, np.nan
                else:
                    fl, fh = np.sqrt(max(al, 0.0)), np.sqrt(ah)
            elif op == EXP:
                fl, fh = np.exp(al), np.exp(ah)
            elif op == LOG:
                if ah < 0:
                    fl, fh = np.nan, np.nan
                else:
                    fl = np.log(al) if al > 0 else -np.inf
                    fh = np.log(ah)
            elif op == SIN:
                fl, fh = _trig(al, ah, 0.0)
            elif op == COS:
                fl, fh = _trig(al, ah, 0.5 * math.pi)
            elif op == FLOOR:
                fl, fh = math.floor(al), math.floor(ah)
            else:                               # POWI
                e = int(imm[j])
                if e == 0:
                    fl, fh = 1.0, 1.0
                elif e < 0:
                    if al <= 0.0 <= ah:
                        fl, fh = -np.inf, np.inf
                    else:
                        u, w = _powi(al, e), _powi(ah, e)      # monotone on either side of 0
                        fl, fh = min(u, w), max(u, w)
                elif e % 2 == 1:
                    fl, fh = _powi(al, e), _powi(ah, e)
                else:
                    u, w = _powi(al, e), _powi(ah, e)
                    fl, fh = (0.0 if al <= 0.0 <= ah else min(u, w)), max(u, w)
            lo[o], hi[o] = fl, fh
            continue
        bl, bh = lo[b], hi[b]
        if op == ADD:
            fl, fh = al + bl, ah + bh
        elif op == SUB:
            fl, fh = al - bh, ah - bl
        elif op == MUL:
            p1, p2, p3, p4 = al * bl, al * bh, ah * bl, ah * bh
            fl, fh = min(min(p1, p2), min(p3, p4)), max(max(p1, p2), max(p3, p4))
            if math.isnan(fl) or math.isnan(fh):      # 0 * inf: nothing proven
                fl, fh = -np.inf, np.inf
        elif op == DIV:
            if bl <= 0.0 <= bh:
                fl, fh = -np.inf, np.inf
            else:
                p1, p2, p3, p4 = al / bl, al / bh, ah / bl, ah / bh
                fl, fh = min(min(p1, p2), min(p3, p4)), max(max(p1, p2), max(p3, p4))
        elif op == MIN:
            fl, fh = min(al, bl), min(ah, bh)
            if ah < bl:
                choice[j] = 1
            elif bh < al:
                choice[j] = 2
        elif op == MAX:
            fl, fh = max(al, bl), max(ah, bh)
            if al > bh:
                choice[j] = 1
            elif bl > ah:
                choice[j] = 2
        elif op == HYPOT:
            ml, mh = _abs_range(al, ah)
            nl, nh = _abs_range(bl, bh)
            fl, fh = math.hypot(ml, nl), math.hypot(mh, nh)
        elif op == IFGE0:
            if al >= 0:
                fl, fh = al, ah
                choice[j] = 1
            elif ah < 0:
                fl, fh = bl, bh
                choice[j] = 2
            else:
                fl, fh = min(0.0, bl), max(ah, bh)
        elif op == LT:
            if ah < bl:
                fl, fh = 1.0, 1.0
            elif al >= bh:
                fl, fh = 0.0, 0.0
            else:
                fl, fh = 0.0, 1.0
        else:                                   # ATAN2(y, x): decided where x > 0
            if bl > 0:
                c1, c2 = math.atan2(al, bl), math.atan2(al, bh)
                c3, c4 = math.atan2(ah, bl), math.atan2(ah, bh)
                fl, fh = min(min(c1, c2), min(c3, c4)), max(max(c1, c2), max(c3, c4))
            else:
                fl, fh = -math.pi, math.pi
        lo[o], hi[o] = fl, fh
    res = code[n - 1, 1]
    return lo[res], hi[res]


@numba.njit(cache=True, error_model="numpy", parallel=True)
def run_intervals(blo, bhi, code, imm, nreg, flo, fhi):
    """Intervals over boxes ``[blo[i], bhi[i]]`` (``(B, 3 + E)``: the box, then each
    ``extern`` row's bounds) with the whole register-form tape: ``flo, fhi (K, B)`` for
    its K results (registers 0 .. K-1)."""
    n = code.shape[0]
    nb = blo.shape[0]
    nc = blo.shape[1]
    nout = flo.shape[0]
    for c in numba.prange((nb + CHUNK - 1) // CHUNK):
        lo, hi = np.empty(nreg), np.empty(nreg)
        choice = np.empty(n, np.int8)
        box = np.empty(2 * nc)
        for i in range(c * CHUNK, min(nb, c * CHUNK + CHUNK)):
            for k in range(nc):
                box[2 * k], box[2 * k + 1] = blo[i, k], bhi[i, k]
            interval_box(code, imm, n, box, lo, hi, choice)
            for k in range(nout):
                flo[k, i], fhi[k, i] = lo[k], hi[k]


# -- simplification and register allocation ----------------------------------------------
# A tape in SSA form has rows (opcode, j, a, b): row j's value is its own number j, its
# operands earlier rows' numbers.  Intervals run on it directly (one (lo, hi) per row);
# values run on its register form (:func:`allocate`).

@numba.njit(cache=True, error_model="numpy")
def shorten(code, imm, n, choice, need, rep, dcode, dimm):
    """The SSA tape of ``code[:n]`` given each row's ``choice``: a decided min/max (and
    a copy) is replaced by its winner everywhere it is read, rows the result no longer
    needs are dropped, the rest renumbered in order into ``dcode, dimm``.  ``need``,
    ``rep`` (n,) scratch.  Returns the new length; its last row is the result."""
    for j in range(n):
        need[j] = False
    need[n - 1] = True
    for j in range(n - 1, -1, -1):
        if not need[j]:
            continue
        c = choice[j]
        op = code[j, 0]
        if c == 1 or op == COPY:
            need[code[j, 2]] = True
        elif c == 2:
            need[code[j, 3]] = True
        else:
            k = arity(op)
            if k >= 1:
                need[code[j, 2]] = True
            if k == 2:
                need[code[j, 3]] = True
    m = 0
    for j in range(n):
        if not need[j]:
            continue
        c = choice[j]
        op = code[j, 0]
        if c == 1 or op == COPY:
            rep[j] = rep[code[j, 2]]
            continue
        if c == 2:
            rep[j] = rep[code[j, 3]]
            continue
        k = arity(op)
        dcode[m, 0], dcode[m, 1] = op, m
        dcode[m, 2] = rep[code[j, 2]] if k >= 1 else 0
        dcode[m, 3] = rep[code[j, 3]] if k == 2 else 0
        dimm[m] = imm[j]
        rep[j] = m
        m += 1
    if rep[n - 1] != m - 1:                     # the result is an earlier row: read it last
        dcode[m, 0], dcode[m, 1], dcode[m, 2], dcode[m, 3] = COPY, m, rep[n - 1], 0
        dimm[m] = 0.0
        m += 1
    return m


@numba.njit(cache=True, error_model="numpy")
def allocate(code, n, reg, free, dcode):
    """Registers for the SSA tape ``code[:n]`` by one backward linear scan: a value's
    register is taken at its last use and given back at its definition, so a row may
    write the register of an operand it reads for the last time.  Writes the register
    form ``(opcode, out, a, b)`` into ``dcode``; ``reg``, ``free`` (n,) scratch.
    Returns the number of registers (the result is register 0)."""
    for j in range(n):
        reg[j] = -1
    reg[n - 1] = 0
    return _scan(code, n, reg, free, dcode, 1)


@numba.njit(cache=True, error_model="numpy")
def allocate_outputs(code, n, outs, reg, free, dcode):
    """:func:`allocate` for a tape with several results, the rows ``outs`` (distinct):
    result ``k`` in register ``k``, each live to the end."""
    for j in range(n):
        reg[j] = -1
    for k in range(outs.shape[0]):
        reg[outs[k]] = k
    return _scan(code, n, reg, free, dcode, outs.shape[0])


@numba.njit(cache=True, error_model="numpy")
def _scan(code, n, reg, free, dcode, count):
    # the backward scan of allocate: reg holds the results' registers, count how many
    nfree = 0
    for j in range(n - 1, -1, -1):
        r = reg[j]
        if r < 0:                               # never read (not in a shortened tape)
            if nfree:
                nfree -= 1
                r = free[nfree]
            else:
                r = count
                count += 1
        free[nfree] = r
        nfree += 1
        op = code[j, 0]
        k = arity(op)
        ra, rb = 0, 0
        if k >= 1:
            a = code[j, 2]
            if reg[a] < 0:
                if nfree:
                    nfree -= 1
                    reg[a] = free[nfree]
                else:
                    reg[a] = count
                    count += 1
            ra = reg[a]
        if k == 2:
            b = code[j, 3]
            if reg[b] < 0:
                if nfree:
                    nfree -= 1
                    reg[b] = free[nfree]
                else:
                    reg[b] = count
                    count += 1
            rb = reg[b]
        dcode[j, 0], dcode[j, 1], dcode[j, 2], dcode[j, 3] = op, r, ra, rb
    return count


# -- pruned walks ---------------------------------------------------------------------------

@numba.njit(cache=True, error_model="numpy", nogil=True)
def _walk_tiles(code, imm, w, nw, levels, npix, x0, dx, y0, dy, z, img, counts):
    # root tiles w, w + nw, ... of the quadtree: depth-first, a shortened SSA tape per
    # depth, in one workspace
    n = code.shape[0]
    depth = levels.shape[0]
    top = levels[0]
    nt = (npix + top - 1) // top
    tcode = np.empty((depth + 1, n + 1, 4), np.int64)
    timm = np.empty((depth + 1, n + 1))
    tlen = np.empty(depth + 1, np.int64)
    tlen[0] = n          # depth 0 reads code, imm themselves (no copy per root)
    lo, hi = np.empty(n + 1), np.empty(n + 1)
    choice = np.empty(n + 1, np.int8)
    need = np.empty(n + 1, np.bool_)
    rep = np.empty(n + 1, np.int64)
    rcode = np.empty((n + 1, 4), np.int64)
    free = np.empty(n + 1, np.int64)
    leaf = levels[depth - 1]
    r = np.empty((n + 1, leaf * leaf))
    xs, ys, zs = np.empty(leaf * leaf), np.empty(leaf * leaf), np.empty(leaf * leaf)
    ext = np.empty((0, leaf * leaf))                   # the walks take no extern row
    box = np.empty(6)
    cap = 1
    for d in range(1, depth):
        cap += (levels[d - 1] // levels[d]) ** 2
    stack = np.empty((cap + 1, 3), np.int64)          # (depth, column, row) in pixels
    for t in range(w, nt * nt, nw):
        stack[0, 0], stack[0, 1], stack[0, 2] = 0, (t % nt) * top, (t // nt) * top
        _walk_tile(code, imm, levels, npix, x0, dx, y0, dy, z, img, counts[t], tcode, timm, tlen,
                   lo, hi, choice, need, rep, rcode, free, r, xs, ys, zs, ext, box, stack)


@numba.njit(cache=True, error_model="numpy")
def _walk_tile(code, imm, levels, npix, x0, dx, y0, dy, z, img, counts, tcode, timm, tlen,
               lo, hi, choice, need, rep, rcode, free, r, xs, ys, zs, ext, box, stack):
    depth = levels.shape[0]
    sp = 1
    while sp:
        sp -= 1
        d, c0, r0 = stack[sp, 0], stack[sp, 1], stack[sp, 2]
        size = levels[d]
        c1, r1 = min(c0 + size, npix), min(r0 + size, npix)
        box[0], box[1] = x0 + c0 * dx, x0 + (c1 - 1) * dx
        box[2], box[3] = y0 - (r1 - 1) * dy, y0 - r0 * dy
        box[4], box[5] = z, z
        tc, ti = (code, imm) if d == 0 else (tcode[d], timm[d])
        flo, fhi = interval_box(tc, ti, tlen[d], box, lo, hi, choice)
        if flo > 0 or fhi <= 0:                      # decided: every pixel in, or out
            inside = flo > 0
            for rr in range(r0, r1):
                for cc in range(c0, c1):
                    img[rr, cc] = inside
            continue
        m = shorten(tc, ti, tlen[d], choice, need, rep, tcode[d + 1], timm[d + 1])
        tlen[d + 1] = m
        counts[d] += m
        counts[depth + d] += 1
        if d == depth - 1:
            allocate(tcode[d + 1], m, rep, free, rcode)
            k = 0
            for rr in range(r0, r1):
                for cc in range(c0, c1):
                    xs[k], ys[k], zs[k] = x0 + cc * dx, y0 - rr * dy, z
                    k += 1
            exec_points(rcode, timm[d + 1], m, xs, ys, zs, ext, r, np.int64(k))
            k = 0
            for rr in range(r0, r1):
                for cc in range(c0, c1):
                    img[rr, cc] = r[0, k] > 0
                    k += 1
            continue
        sub = levels[d + 1]
        for rr in range(r0, r1, sub):
            for cc in range(c0, c1, sub):
                stack[sp, 0], stack[sp, 1], stack[sp, 2] = d + 1, cc, rr
                sp += 1


def run_slice(code, imm, levels, npix, x0, dx, y0, dy, z, img, counts, nw):
    """The inside of the z-section on ``npix x npix`` pixel centres (column c at
    ``x0 + c dx``, row r at ``y0 - r dy``) for the SSA tape ``code, imm``, by a quadtree
    of tile edges ``levels`` (pixels, each dividing the one before), each tile's tape
    shortened by its interval.  ``counts (T, 2 * len(levels))``: per root tile, the
    summed lengths of the tapes each level hands on, then its undecided tiles; ``nw``
    work items (each walks every nw-th root tile in one workspace)."""
    x0, dx, y0, dy, z = float(x0), float(dx), float(y0), float(dy), float(z)
    _on_threads(lambda w: _walk_tiles(code, imm, w, nw, levels, npix, x0, dx, y0, dy, z, img, counts), nw)


@numba.njit(cache=True, error_model="numpy", nogil=True)
def _walk_nodes(code, imm, w, nw, roots, size, stop, i1, h, margin, found, start, blocks, vals, counts, fill):
    # roots w, w + nw, ... in one workspace
    n = code.shape[0]
    depth = 1
    s = size
    while s > stop:
        s //= 2
        depth += 1
    tcode = np.empty((depth + 1, n + 1, 4), np.int64)
    timm = np.empty((depth + 1, n + 1))
    tlen = np.empty(depth + 1, np.int64)
    tlen[0] = n
    lo, hi = np.empty(n + 1), np.empty(n + 1)
    choice = np.empty(n + 1, np.int8)
    need = np.empty(n + 1, np.bool_)
    rep = np.empty(n + 1, np.int64)
    rcode = np.empty((n + 1, 4), np.int64)
    free = np.empty(n + 1, np.int64)
    e3 = stop * stop * stop
    r = np.empty((n + 1, e3))
    xs, ys, zs = np.empty(e3), np.empty(e3), np.empty(e3)
    ext = np.empty((0, e3))                            # the walks take no extern row
    box = np.empty(6)
    stack = np.empty((8 * depth + 1, 4), np.int64)
    for k in range(w, roots.shape[0], nw):
        origin = roots[k]
        stack[0, 0], stack[0, 1], stack[0, 2], stack[0, 3] = 0, origin[0], origin[1], origin[2]
        s0 = start[k] if fill else 0
        found[k] = _walk_node(code, imm, size, stop, i1, h, margin, blocks[s0:], vals[s0:], counts[k], fill,
                              depth, tcode, timm, tlen, lo, hi, choice, need, rep, rcode, free, r,
                              xs, ys, zs, ext, box, stack)


@numba.njit(cache=True, error_model="numpy")
def _walk_node(code, imm, size, stop, i1, h, margin, out_blocks, out_vals, counts, fill,
               depth, tcode, timm, tlen, lo, hi, choice, need, rep, rcode, free, r, xs, ys, zs, ext, box, stack):
    # one octree root (stack[0]): depth-first, a shortened SSA tape per depth; counts its
    # stop^3 leaves (fill False) or writes their origins and values from out_blocks' first row
    e3 = stop * stop * stop
    sp = 1
    found = 0
    while sp:
        sp -= 1
        d = stack[sp, 0]
        o0, o1, o2 = stack[sp, 1], stack[sp, 2], stack[sp, 3]
        sz = size >> d
        box[0], box[1] = o0 * h - margin, (o0 + sz - 1) * h + margin
        box[2], box[3] = o1 * h - margin, (o1 + sz - 1) * h + margin
        box[4], box[5] = o2 * h - margin, (o2 + sz - 1) * h + margin
        tc, ti = (code, imm) if d == 0 else (tcode[d], timm[d])
        flo, fhi = interval_box(tc, ti, tlen[d], box, lo, hi, choice)
        if flo > 0 or fhi < 0:          # proven one side; a NaN bound proves nothing
            continue
        if sz <= stop:
            if fill:
                m = shorten(tc, ti, tlen[d], choice, need, rep, tcode[d + 1], timm[d + 1])
                counts[d] += m
                counts[depth + d] += 1
                allocate(tcode[d + 1], m, rep, free, rcode)
                k = 0
                for i in range(stop):
                    for j in range(stop):
                        for l in range(stop):
                            xs[k], ys[k], zs[k] = (o0 + i) * h, (o1 + j) * h, (o2 + l) * h
                            k += 1
                exec_points(rcode, timm[d + 1], m, xs, ys, zs, ext, r, np.int64(e3))
                out_blocks[found, 0], out_blocks[found, 1], out_blocks[found, 2] = o0, o1, o2
                for k in range(e3):
                    out_vals[found, k] = r[0, k]
            found += 1
            continue
        m = shorten(tc, ti, tlen[d], choice, need, rep, tcode[d + 1], timm[d + 1])
        tlen[d + 1] = m
        if fill:
            counts[d] += m
            counts[depth + d] += 1
        half = sz // 2
        for c in range(7, -1, -1):
            a0 = o0 + half * ((c >> 2) & 1)
            a1 = o1 + half * ((c >> 1) & 1)
            a2 = o2 + half * (c & 1)
            if a0 < i1[0] and a1 < i1[1] and a2 < i1[2]:
                stack[sp, 0], stack[sp, 1], stack[sp, 2], stack[sp, 3] = d + 1, a0, a1, a2
                sp += 1
    return found


def count_blocks(code, imm, roots, size, stop, i1, h, margin, found, nw):
    """``found[k]``: the ``stop^3`` blocks under root ``k`` (edge ``size`` voxels) whose
    box grown by ``margin`` has an interval holding 0 -- the octree proof of
    :func:`volcsg.sampling.octree.refine`, on the SSA tape ``code, imm``."""
    start = np.zeros(1, np.int64)
    blocks = np.empty((1, 3), np.int64)
    vals = np.empty((1, 1))
    counts = np.empty((roots.shape[0], 1), np.int64)
    h, margin = float(h), float(margin)
    _on_threads(lambda w: _walk_nodes(code, imm, w, nw, roots, size, stop, i1, h, margin, found, start, blocks,
                                      vals, counts, False), nw)


def fill_blocks(code, imm, roots, size, stop, i1, h, margin, start, blocks, vals, counts, nw):
    """The blocks of :func:`count_blocks` and their voxel values (x-major within a block,
    as :func:`volcsg.sampling._leaves.block_points`), root ``k``'s from row ``start[k]``;
    ``counts (R, 2 depth)`` as in :func:`run_slice`."""
    found = np.empty(roots.shape[0], np.int64)
    h, margin = float(h), float(margin)
    _on_threads(lambda w: _walk_nodes(code, imm, w, nw, roots, size, stop, i1, h, margin, found, start, blocks,
                                      vals, counts, True), nw)
