"""Shape -> (Grid, Mesh): the one way from a solid to its proven mesh."""
from __future__ import annotations

from typing import TYPE_CHECKING
from collections.abc import Sequence

from numpy.typing import ArrayLike

from .meshing.mesh import check_proof_budget, mesh
from .sampling.grid import sample

if TYPE_CHECKING:        # for the annotations only
    from .meshing.mesh import Mesh
    from .sampling.grid import Grid
    from .shapes.base import Shape


def sample_mesh(shape: Shape, voxel_size: float, bounds: Sequence[ArrayLike] | None = None, band: int = 3,
                cluster: object | None = None, method: str = "marching_cubes", adaptivity: float = 0.0,
                memory_budget: int | None = None, progress: bool = False) -> tuple[Grid, Mesh]:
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
        from .sampling.grid import estimated_blocks
        from .sampling.octree import BLOCK
        blocks = estimated_blocks(shape, voxel_size, bounds, band)    # a large domain: before the long part
        if blocks is not None:
            check_proof_budget(blocks * BLOCK ** 3 / max(2 * band, 1), memory_budget)
        g = sample(shape, voxel_size, bounds=bounds, band=band, memory_budget=memory_budget, progress=progress)
        check_proof_budget(g.active_voxels / max(2 * g.band, 1), memory_budget)     # every mesh is proved
        return g, mesh(g, method, adaptivity, progress=progress, memory_budget=memory_budget)
    from .parallel.tiles import extract

    g, m, _ = extract(shape, voxel_size, bounds=bounds, band=band, cluster=cluster, progress=progress)
    if method != "marching_cubes":
        m = mesh(g, method, adaptivity, progress=progress, memory_budget=memory_budget)
    return g, m
