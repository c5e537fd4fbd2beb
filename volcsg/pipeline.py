"""Shape -> (Grid, Mesh): the one way from a solid to its proven mesh."""
from __future__ import annotations

from .meshing.mesh import mesh
from .sampling.grid import sample


def sample_mesh(shape, voxel_size, bounds=None, band=3, cluster=None, method="marching_cubes",
                adaptivity=0.0, memory_budget=None, progress=False):
    """``(grid, mesh)`` of ``shape``: :func:`sample` then :func:`mesh` in this process when
    ``cluster`` is None (Dask is not imported), else the tiles on ``cluster``.

    The one Shape -> (Grid, Mesh) entry point: scenes, restorations, ``s2``, fills and
    ``volcsg extract`` all come through here, so a cluster serves every one of them.
    The mesh is the same either way; ``method="vdb"`` meshes the assembled grid here.

    Parameters
    ----------
    shape : Shape
    voxel_size : float
        Voxel edge length, world units.
    bounds, band, memory_budget, progress
        As for :func:`volcsg.sample`.
    cluster : volcsg.parallel.cluster.Cluster, optional
        Sample and mesh tile by tile on it.
    method, adaptivity
        As for :func:`volcsg.mesh`.

    Returns
    -------
    grid : Grid
    mesh : Mesh
    """
    if cluster is None:
        g = sample(shape, voxel_size, bounds=bounds, band=band, memory_budget=memory_budget, progress=progress)
        return g, mesh(g, method, adaptivity, progress=progress, memory_budget=memory_budget)
    from .parallel.tiles import extract

    g, m, _ = extract(shape, voxel_size, bounds=bounds, band=band, cluster=cluster, progress=progress)
    if method != "marching_cubes":
        m = mesh(g, method, adaptivity, progress=progress, memory_budget=memory_budget)
    return g, m
