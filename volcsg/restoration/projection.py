"""Points onto a Shape's surface by Newton steps: the one projection of restoration/.

The rim angles and the reference-free roughness project along the field's gradient,
the template's nodes along the patient's normals (so that a node lands on the model's
surface opposite it, not wherever the gradient leads), and the fill's patches along
the gradient of forward differences (one evaluation of ``3 N`` points a step, the
field being an RBF sum) with a stop at a residual.
"""
from __future__ import annotations

import numpy as np


def project(shape, points, h, *, along=None, iters=4, max_step=None, gradient="central", tol=None):
    """Move ``points`` onto the zero set of ``shape`` by Newton steps.

    Parameters
    ----------
    shape : Shape
        The field (``f > 0`` inside).
    points : (N, 3) ndarray of float64
        Start points, world units (not changed).
    h : float
        Voxel size, world units: the gradient's finite-difference step is ``h / 4``
        (central) or ``1e-3 h`` (forward).
    along : (N, 3) ndarray of float64, optional
        Unit directions to move along (each step ``f / (grad f . n)``, the derivative
        kept at least 1e-3 in size); default: along the gradient (``f grad f / |grad f|^2``).
    iters : int
        Newton steps at most.
    max_step : float, optional
        Longest step, world units (along: each step clipped to it; along the gradient:
        each step scaled down to it).  Default: unlimited.
    gradient : {"central", "forward"}
        ``shape.gradient`` (six evaluations a point), or forward differences in one
        call of ``3 N`` points.
    tol : float, optional
        Stop once the largest ``|f| / |grad f|`` is below it (along the gradient only).

    Returns
    -------
    points : (N, 3) ndarray of float64
        The moved points.
    residual : float
        The largest ``|f| / |grad f|`` before the last step (``inf`` along directions,
        or when no step was taken).
    """
    x = points.copy()
    res = np.inf
    for _ in range(iters):
        f = shape(x)
        g = _gradient(shape, x, f, h, gradient)
        if along is not None:
            gn = np.sum(g * along, axis=1)
            step = f / np.where(np.abs(gn) > 1e-3, gn, np.copysign(1e-3, gn + 1e-300))
            if max_step is not None:
                step = np.clip(step, -max_step, max_step)
            x = x - step[:, None] * along
            continue
        gg = np.sum(g * g, axis=1)
        # no direction where the gradient vanishes (a field flat there) or the value is
        # not finite: such a point stays (f / 1e-300 sent it to infinity, with warnings)
        flat = ~((gg > 1e-200) & np.isfinite(f) & np.all(np.isfinite(g), axis=1))
        gg = np.where(flat, 1.0, gg)
        step = (np.where(flat, 0.0, f) / gg)[:, None] * np.where(flat[:, None], 0.0, g)
        if tol is not None:
            res = float(np.max(np.where(flat, np.inf, np.abs(f) / np.sqrt(gg))))
            if res < tol:
                break
        if max_step is not None:
            ln = np.linalg.norm(step, axis=1, keepdims=True)
            step = step * np.minimum(1.0, max_step / np.maximum(ln, 1e-300))
        x = x - step
    return x, res


def _gradient(shape, x, f, h, kind):
    """``grad f`` at ``x``: exact where the shape's field program is all opcodes (forward
    mode), else central differences of ``h / 4`` or forward ones of ``1e-3 h``."""
    if kind == "central" or shape.program().arithmetic:
        return shape.gradient(x, eps=0.25 * h)
    eps = 1e-3 * h
    return (shape(np.concatenate([x + eps * e for e in np.eye(3)])).reshape(3, -1).T - f[:, None]) / eps
