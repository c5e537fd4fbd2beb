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


def genus_words(genera):
    """Components and their genera in words (see :meth:`Report.genus_words`)."""
    g = [int(x) for x in genera]
    if not g:
        return "genus unknown"
    if len(g) == 1:
        return f"genus {g[0]}"
    if len(set(g)) == 1:
        return f"{len(g)} components, each of genus {g[0]}"
    if len(g) == 2:
        return f"2 components, of genus {g[0]} and {g[1]}"
    counts = sorted(((g.count(v), v) for v in set(g)), key=lambda cv: (-cv[0], cv[1]))
    return f"{len(g)} components: " + ", ".join(f"{c} of genus {v}" for c, v in counts)


class StatusLine:
    """The command's step lines, and on a terminal the current step's elapsed time.

    :meth:`say` prints a line (the step that starts); where the stream is a terminal, a
    thread redraws a status line under the printed ones twice a second once a step has
    taken ``delay`` seconds — ``<step> ... 12 s`` — so that no step is silent however long
    it takes; it yields to tqdm's bars (sampling, meshing) while one is drawn.  Use it as a
    context manager (the status line is cleared on leaving).

    Parameters
    ----------
    stream : file, optional
        Where the lines go (default ``sys.stderr``, looked up when each line is written).
    delay : float
        Seconds a step runs before its time is shown.
    """

    def __init__(self, stream=None, delay=1.0):
        import threading

        self._stream, self.delay = stream, float(delay)
        self._lock = threading.Lock()
        self._step, self._t0, self._drawn = "", time.monotonic(), False
        self._stop = threading.Event()
        self._thread = None
        if self._tty():
            self._thread = threading.Thread(target=self._run, name="volcsg-status", daemon=True)
            self._thread.start()

    def _out(self):
        return self._stream if self._stream is not None else sys.stderr

    def _tty(self):
        try:
            return bool(self._out().isatty())
        except (AttributeError, ValueError):      # replaced or closed
            return False

    def say(self, msg):
        """Print ``msg`` as a line and start timing it as the current step."""
        with self._lock:
            self._clear()
            print(msg, file=self._out(), flush=True)
            self._step, self._t0 = str(msg).splitlines()[-1] if str(msg) else "", time.monotonic()

    __call__ = say

    def _clear(self):
        if self._drawn:
            self._out().write("\r\x1b[K")
            self._drawn = False

    def _run(self):
        while not self._stop.wait(0.5):
            with self._lock:
                busy = bool(getattr(tqdm, "_instances", None))      # a tqdm bar owns the line
                elapsed = time.monotonic() - self._t0
                if busy or elapsed < self.delay or not self._step:
                    continue
                try:
                    width = os.get_terminal_size(self._out().fileno()).columns
                except (AttributeError, ValueError, OSError):
                    width = 80
                tail = f" ... {elapsed:.0f} s"
                self._out().write("\r\x1b[K" + self._step[:max(10, width - len(tail) - 1)] + tail)
                self._out().flush()
                self._drawn = True

    def close(self):
        """Stop the redrawing and clear the status line."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        with self._lock:
            self._clear()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False
