"""A binary PLY written tile by tile, for meshes too large to hold (``volcsg extract``)."""
from __future__ import annotations

import os
import tempfile

import numpy as np

from ..meshing.bricks import MC_BRICK, on_brick_faces
from .atomic import atomic_path


class StreamAborted(RuntimeError):
    """Raised into the atomic write of an aborted stream, so it leaves nothing behind."""


class PlyStream:
    """Write a binary PLY mesh tile by tile.

    Vertices inside a tile are written at once; those on a tile's faces are kept
    (position -> index) until every tile that shares them has come.  ``close()`` writes
    the header and joins the parts, atomically.  Vertices go to temporary files beside
    ``path`` as little-endian float32 (world units), faces as int32.

    Parameters
    ----------
    path : str or Path
        The PLY file; a temporary file beside it is created at once.
    voxel_size : float
        World units per voxel (vertices arrive in index units).

    Attributes
    ----------
    nv, nf : int
        Vertices and faces written so far.
    shared_peak : int
        Most tile-face vertices held at once.

    Notes
    -----
    Call exactly one of :meth:`close` and :meth:`abort`; if ``close`` raises, call
    ``abort`` to remove the temporary file.
    """

    def __init__(self, path, voxel_size):
        self.path, self.h = path, voxel_size
        self._atomic = atomic_path(path)
        self._tmp = self._atomic.__enter__()
        folder = os.path.dirname(os.path.abspath(path))
        self._v = tempfile.TemporaryFile(dir=folder)
        self._f = tempfile.TemporaryFile(dir=folder)
        self.nv = self.nf = 0
        self._shared = {}
        self.shared_peak = 0

    def add(self, origin, vertices, faces):
        """Append one tile's triangles.

        Parameters
        ----------
        origin : (3,) array_like of int
            The tile's origin, on the lattice of multiples of ``MC_BRICK``.
        vertices : (V, 3) ndarray of float64
            Vertices in index units (after :func:`volcsg.meshing.bricks.place`).
        faces : (F, 3) ndarray of int
            Indices into ``vertices``, wound as marching cubes winds them (inward); they
            are reversed to outward, and faces that collapse after sharing are dropped.

        Notes
        -----
        A vertex on ``k`` tile planes is expected from exactly ``2^k`` tiles; it is
        forgotten after the last of them has been added.
        """
        on_face = on_brick_faces(origin, vertices)
        ids = np.empty(len(vertices), dtype=np.int64)
        inner = np.flatnonzero(~on_face)
        ids[inner] = self.nv + np.arange(len(inner))
        new = [vertices[inner]]
        n = self.nv + len(inner)
        # a vertex on k tile planes (k = 1 or 2: vertices lie inside grid edges) is made
        # by exactly 2^k tiles, all of which have work; forget it after the last one
        sharers = 1 << np.count_nonzero(vertices[on_face] % MC_BRICK == 0, axis=1)
        for i, m in zip(np.flatnonzero(on_face), sharers):
            key = vertices[i].tobytes()
            entry = self._shared.get(key)
            if entry is None:
                self._shared[key] = [n, m - 1]
                ids[i] = n
                n += 1
                new.append(vertices[i:i + 1])
                continue
            ids[i] = entry[0]
            entry[1] -= 1
            if entry[1] == 0:
                del self._shared[key]
        self.shared_peak = max(self.shared_peak, len(self._shared))
        self._v.write((np.vstack(new) * self.h).astype("<f4").tobytes())
        self.nv = n
        f = ids[faces][:, ::-1]
        f = f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])]
        rec = np.empty(len(f), dtype=[("n", "u1"), ("i", "<i4", (3,))])
        rec["n"], rec["i"] = 3, f
        self._f.write(rec.tobytes())
        self.nf += len(f)

    def close(self):
        """Write the header and the parts, then rename the file onto ``path``.

        The temporary vertex and face files are closed in every case.
        """
        try:
            with open(self._tmp, "wb") as out:
                out.write((f"ply\nformat binary_little_endian 1.0\ncomment volcsg tiled mesh\n"
                           f"element vertex {self.nv}\nproperty float x\nproperty float y\nproperty float z\n"
                           f"element face {self.nf}\nproperty list uchar int vertex_indices\n"
                           "end_header\n").encode())
                for part in (self._v, self._f):
                    part.seek(0)
                    while chunk := part.read(1 << 24):
                        out.write(chunk)
            self._atomic.__exit__(None, None, None)
        finally:
            self._v.close()
            self._f.close()

    def abort(self):
        """Drop everything written so far; an earlier file at ``path`` is kept."""
        self._v.close()
        self._f.close()
        self._atomic.__exit__(StreamAborted, StreamAborted("aborted"), None)
