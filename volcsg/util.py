"""Small helpers shared by every stage: progress bars, memory figures, unit vectors.

Nothing here knows about Shapes, grids or meshes.
"""
import os
import sys
import time

import numpy as np
from tqdm import tqdm

DEFAULT_RESOLUTION = 128   # voxels along the largest extent when no voxel size is given


def progress_bar(items, desc, enabled=True, total=None):
    """Wrap ``items`` in a tqdm bar on stderr that appears only after one second of work,
    and only when stderr is a terminal (in a log a bar's carriage returns are noise; the
    command prints its steps as lines).

    Parameters
    ----------
    items : iterable
    desc : str
        Label of the bar.
    enabled : bool
        False gives a disabled bar (iterates silently).
    total : int, optional
        Number of items, for iterables without ``len``.

    Returns
    -------
    tqdm.tqdm
        Iterate over it as over ``items``; the bar is removed when done.
    """
    try:
        tty = sys.stderr.isatty()
    except (AttributeError, ValueError):      # replaced or closed
        tty = False
    return tqdm(items, desc=desc, disable=not (enabled and tty), delay=1.0, file=sys.stderr, total=total,
                leave=False, dynamic_ncols=True)


def default_budget():
    """Half of this machine's physical memory, in bytes.

    Returns
    -------
    int
    """
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") // 2


def gib(n):
    """``n`` bytes as a string in GiB with two decimals (``"1.50 GiB"``).

    Parameters
    ----------
    n : int or float
        Bytes.

    Returns
    -------
    str

    Examples
    --------
    >>> gib(3 * 2 ** 29)
    '1.50 GiB'
    """
    return f"{n / 2 ** 30:.2f} GiB"


def unit(v):
    """``v`` scaled to unit length along its last axis (zero vectors stay zero).

    Parameters
    ----------
    v : (..., 3) array_like of float

    Returns
    -------
    (..., 3) ndarray of float64
    """
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-300)


def default_voxel_size(lo, hi):
    """The voxel size used when none is given: the largest extent of the box
    ``lo..hi`` over :data:`DEFAULT_RESOLUTION` (128).

    Parameters
    ----------
    lo, hi : (3,) array_like of float
        Corners of a bounding box, world units.

    Returns
    -------
    float
        Voxel size in world units.
    """
    return float((np.asarray(hi, dtype=np.float64) - np.asarray(lo, dtype=np.float64)).max()) \
        / DEFAULT_RESOLUTION


PIECE_SECONDS = 0.2     # one piece of a long kernel: the answer time to a signal


def in_pieces(n, first, run):
    """``run(s, e)`` over ``[0, n)`` in consecutive slices, the first ``first`` long, each
    next one sized from the last one's time to take about :data:`PIECE_SECONDS`: a
    kernel that cannot be interrupted returns often enough for Python to answer a
    signal (raised between two pieces)."""
    s, k = 0, max(1, int(first))
    while s < n:
        e = min(n, s + k)
        t = time.perf_counter()
        run(s, e)
        dt = time.perf_counter() - t
        s = e
        k = max(1, int(k * min(4.0, max(0.25, PIECE_SECONDS / max(dt, 1e-6)))))
