"""Tiles of 128^3 voxels sampled and meshed on their own (:mod:`.tiles`, no Dask), and
the Dask cluster that runs them (:mod:`.cluster`, the only Dask import)."""
