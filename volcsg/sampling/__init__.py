"""Shape to Grid: the octree proof of which blocks to evaluate (:mod:`.octree`), the
Grid and :func:`sample` (:mod:`.grid`), and the only OpenVDB adapter (:mod:`.vdb`)."""
from .grid import Grid, load_grid, sample

__all__ = ["Grid", "load_grid", "sample"]
