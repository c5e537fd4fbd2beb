"""Interval arithmetic on arrays of intervals ``(lo, hi)``: the few operations the space
maps of :mod:`.modelling` and :mod:`.warps` need to bound a child's argument box.

Every function takes and returns ``(B,)`` float arrays and is conservative: the true
range of the operation over the inputs' intervals lies within the result.
"""
from __future__ import annotations

import numpy as np

TWO_PI = 2.0 * np.pi


def mul(a, b):
    """The product of intervals ``a = (alo, ahi)`` and ``b = (blo, bhi)``.

    Parameters
    ----------
    a, b : pair of (B,) ndarray of float
        Finite intervals with ``lo <= hi``.

    Returns
    -------
    lo, hi : (B,) ndarray of float64
        The smallest and largest of the four end products.
    """
    p = np.stack([a[0] * b[0], a[0] * b[1], a[1] * b[0], a[1] * b[1]])
    return p.min(axis=0), p.max(axis=0)


def abs_range(lo, hi):
    """The range of ``|x|`` for ``x`` in ``[lo, hi]``.

    Parameters
    ----------
    lo, hi : (B,) ndarray of float

    Returns
    -------
    lo, hi : (B,) ndarray of float64
    """
    top = np.maximum(np.abs(lo), np.abs(hi))
    bottom = np.where((lo <= 0) & (hi >= 0), 0.0, np.minimum(np.abs(lo), np.abs(hi)))
    return bottom, top


def cos_range(lo, hi):
    """The range of ``cos t`` for ``t`` in ``[lo, hi]`` (radians).

    Parameters
    ----------
    lo, hi : (B,) ndarray of float
        Finite angles, ``lo <= hi``.

    Returns
    -------
    lo, hi : (B,) ndarray of float64
        ``1`` is the top where the interval holds a multiple of ``2 pi``, ``-1`` the
        bottom where it holds an odd multiple of ``pi``; else the end values.
    """
    a, b = np.cos(lo), np.cos(hi)
    has_top = np.floor(hi / TWO_PI) >= np.ceil(lo / TWO_PI)
    has_bottom = np.floor((hi - np.pi) / TWO_PI) >= np.ceil((lo - np.pi) / TWO_PI)
    return np.where(has_bottom, -1.0, np.minimum(a, b)), np.where(has_top, 1.0, np.maximum(a, b))


def sin_range(lo, hi):
    """The range of ``sin t = cos(t - pi/2)`` for ``t`` in ``[lo, hi]`` (radians).

    Parameters
    ----------
    lo, hi : (B,) ndarray of float
        Finite angles, ``lo <= hi``.

    Returns
    -------
    lo, hi : (B,) ndarray of float64
    """
    return cos_range(lo - 0.5 * np.pi, hi - 0.5 * np.pi)
