"""Synthetic, deterministic test objects: a parametric molar crown as elevation data.

``molar()`` builds the paper's kind of data (``z = f(x, y) >= 0`` on a grid) for a
lower first molar-like crown: a rounded super-elliptic footprint, steep rounded walls,
four cusps of unequal height, mesio-distal and bucco-lingual fissures and a central
fossa.  No randomness: the same arguments give the same heights, bit for bit.
"""
from __future__ import annotations

import numpy as np

from ..errors import ParameterError
from .base import positive, vec3
from .data import elevation

# Ceiling of molar_heights' resolution: its work arrays are resolution^2 float64 maps
# (a dozen of them alive at once), so 4097 samples a side is about 1.6 GB at the peak;
# the scene loader builds the molar when it loads, so this is checked before allocating.
MAX_RESOLUTION = 4097


def molar_heights(size=10.0, height=7.0, resolution=161, cusp_height=None, fissure_depth=None,
                  wall_exponent=6.0, cusp_offsets=None):
    """Height map of a synthetic molar crown and its sample spacing.

    The map is ``(resolution, resolution)`` over ``[-size/2, size/2]^2`` (rows are y,
    columns are x).  Heights are 0 outside the super-elliptic footprint.

    Parameters
    ----------
    size : float
        Width of the square map, world units (mm for a tooth; > 0).
    height : float
        Nominal crown height, world units (> 0); cusps and the occlusal dome may rise
        a little above it.
    resolution : int
        Samples per side, from 16 to :data:`MAX_RESOLUTION` (4097).
    cusp_height : float, optional
        Height of the tallest cusp (>= 0); default ``0.23 * height``.
    fissure_depth : float, optional
        Depth of the fissures and fossa (>= 0); default ``0.13 * height``.
    wall_exponent : float
        Steepness of the side walls (larger is steeper); not checked.
    cusp_offsets : (4,) array_like of float, optional
        Added to each cusp's height, world units, in the order mesio-buccal (+x, +y),
        disto-buccal (-x, +y), mesio-lingual (+x, -y), disto-lingual (-x, -y): a
        smooth bump (or dip) of the cusp's own width, for families of library teeth.
        Each must be finite and leave the cusp's height ``>= 0``.

    Returns
    -------
    heights : (resolution, resolution) ndarray of float64
        Non-negative heights, world units.
    spacing : float
        Sample spacing ``size / (resolution - 1)``, world units.

    Raises
    ------
    ParameterError
        If ``size`` or ``height`` is not a finite positive number, ``cusp_height`` or
        ``fissure_depth`` is negative, ``resolution`` is not a whole number from 16 to
        :data:`MAX_RESOLUTION`, ``cusp_height + fissure_depth >= height``, or
        ``cusp_offsets`` is not four finite numbers or lowers a cusp below 0.
    """
    size, height = positive(size, "size"), positive(height, "height")
    ch = 0.23 * height if cusp_height is None else positive(cusp_height, "cusp_height", allow_zero=True)
    fd = 0.13 * height if fissure_depth is None else positive(fissure_depth, "fissure_depth", allow_zero=True)
    if isinstance(resolution, bool) or not isinstance(resolution, (int, np.integer)) \
            or not 16 <= resolution <= MAX_RESOLUTION:
        raise ParameterError(f"resolution must be a whole number from 16 to {MAX_RESOLUTION}, got {resolution!r}")
    if ch + fd >= height:
        raise ParameterError(f"cusp_height + fissure_depth ({ch + fd:g}) must be below height ({height:g})")
    n = int(resolution)
    x = np.linspace(-size / 2, size / 2, n)
    X, Y = np.meshgrid(x, x)               # rows are y, columns are x
    a, b = 0.46 * size, 0.40 * size        # mesio-distal and bucco-lingual half-widths
    s = (np.abs(X / a) ** 2.6 + np.abs(Y / b) ** 2.6) ** (1 / 2.6)
    wall = np.sqrt(np.clip(1.0 - s ** wall_exponent, 0.0, None))   # rounded, steep walls
    body = height - ch
    cusps = [(0.42, 0.40, 1.00), (-0.40, 0.42, 0.90), (0.44, -0.42, 0.82), (-0.38, -0.40, 0.74)]
    off = np.zeros(4) if cusp_offsets is None else np.asarray(cusp_offsets, dtype=np.float64)
    if off.shape != (4,) or not np.all(np.isfinite(off)):
        raise ParameterError(f"cusp_offsets must be four finite numbers, got {cusp_offsets!r}")
    for k, (_, _, w) in enumerate(cusps):
        if ch * w + off[k] < 0:
            raise ParameterError(f"cusp_offsets[{k}] = {off[k]:g} lowers cusp {k} below 0 "
                                 f"(its height is {ch * w:g})")
    occ = np.zeros_like(X)
    sig = 0.24 * b
    for (cx, cy, w), dk in zip(cusps, off):
        occ += (ch * w + dk) * np.exp(-((X - cx * a) ** 2 + (Y - cy * b) ** 2) / (2 * sig ** 2))
    env = np.exp(-(s / 0.75) ** 6)          # fissures fade out before the walls
    fis = (np.exp(-(Y / (0.07 * size)) ** 2) + np.exp(-(X / (0.08 * size)) ** 2)).clip(0, 1.2)
    fossa = np.exp(-(X ** 2 + Y ** 2) / (2 * (0.12 * size) ** 2))
    occ -= fd * env * (0.7 * fis + 0.5 * fossa)
    dome = 0.35 * ch * (1 - np.clip(s, 0, 1) ** 2)  # the occlusal table bulges gently
    h = np.where(s < 1.0, (body + occ + dome) * wall, 0.0)
    return np.clip(h, 0.0, None), x[1] - x[0]


def molar(size=10.0, height=7.0, resolution=161, cusp_height=None, fissure_depth=None,
          wall_exponent=6.0, base=0.4, center=(0.0, 0.0, 0.0), cusp_offsets=None):
    """A synthetic molar crown as an elevation Shape.

    ``size`` wide (mm) and about ``height`` tall, its footprint centred on ``center``
    and its flat bottom at ``center[2] + base``.  Deterministic: the same arguments
    give the same heights.

    Parameters
    ----------
    size, height, resolution, cusp_height, fissure_depth, wall_exponent, cusp_offsets
        As for :func:`molar_heights`.
    base : float
        Height of the flat bottom above ``center[2]``, world units (>= 0).
    center : (3,) array_like of float
        Centre of the footprint; ``center[2]`` is the map's height zero.

    Returns
    -------
    Shape
        An :class:`~volcsg.shapes.data.Elevation`.

    Raises
    ------
    ParameterError
        As for :func:`molar_heights`, and if ``center`` is not three finite numbers,
        ``base`` is negative or the crown never rises above ``base``.
    """
    h, dx = molar_heights(size, height, resolution, cusp_height, fissure_depth, wall_exponent, cusp_offsets)
    c = vec3(center, "center")
    return elevation(h, dx, origin=(c[0] - size / 2, c[1] - size / 2, c[2]), base=base)
