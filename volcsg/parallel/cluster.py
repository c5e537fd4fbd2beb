"""Dask clusters for the tile-parallel path (:mod:`volcsg.parallel.tiles`).

This is the only module that imports Dask, and nothing imports it unless a run asks
for workers or a scheduler: the single-process path pays no Dask import cost.

    >>> with Cluster(workers=2) as c:                 # a LocalCluster of 2 processes
    ...     grid, mesh, stats = volcsg.parallel.tiles.extract(shape, 0.01, cluster=c)
    >>> Cluster(scheduler="tcp://10.0.0.5:8786")      # a cluster that already runs

The Shape is scattered to every worker once (``broadcast``), so each tile's task
carries only a reference to it, the Plan and its tile origin (a few hundred bytes)
however large the shape's coefficient arrays are.  A worker that dies mid-run has
its tiles rescheduled by Dask (up to ``distributed.scheduler.allowed-failures``
times); tiles are pure functions of their inputs, so the result is unchanged.
"""
from __future__ import annotations

import logging
import os
import uuid

from ..errors import ParameterError, VolcsgError
from .tiles import TileError, run_tile


def peak_rss():
    """This process's peak resident memory in bytes.

    Linux's ``VmHWM`` from ``/proc/self/status``, which starts afresh at exec
    (``ru_maxrss`` carries the parent's peak over fork and exec); where that file
    cannot be read, ``ru_maxrss`` times 1024.

    Returns
    -------
    int
        Bytes.
    """
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    import resource
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


class Cluster:
    """A Dask cluster to run tiles on.

    Give exactly one of ``workers`` and ``scheduler``.  A local cluster runs one
    thread per worker process, with ``NUMBA_NUM_THREADS`` set to the worker's share of
    the cores and BLAS/OpenMP pools at one thread.  Usable as a context manager
    (closed on exit).

    Parameters
    ----------
    workers : int, optional
        Start a ``LocalCluster`` of this many worker processes (one thread each).
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:8786``) to use instead.
    memory_limit : str or int
        Per-worker memory limit of a local cluster (Dask's "auto": RAM / workers).

    Attributes
    ----------
    client : distributed.Client

    Raises
    ------
    ParameterError
        If both or neither of ``workers`` and ``scheduler`` are given, or ``workers``
        is not a whole number >= 1.
    VolcsgError
        If the scheduler cannot be reached within 10 seconds.
    ImportError
        If Dask's ``distributed`` is not installed.
    """

    def __init__(self, workers=None, scheduler=None, memory_limit="auto"):
        if (workers is None) == (scheduler is None):
            raise ParameterError("give either workers (a local cluster) or scheduler (an address), not "
                                 + ("both" if workers is not None else "neither"))
        if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
            raise ParameterError(f"workers must be a whole number >= 1, got {workers!r}")
        from dask.distributed import Client, LocalCluster

        self._local = None
        if scheduler is not None:
            try:
                self.client = Client(scheduler, timeout="10s")
            except (OSError, TimeoutError, ValueError) as e:
                raise VolcsgError(f"scheduler {scheduler!r}: cannot connect ({e})") from None
        else:
            threads = max(1, (os.cpu_count() or 1) // workers)
            import dask

            # set before each worker process starts: Dask's default MALLOC_TRIM_THRESHOLD_
            # (64 KiB) fixes glibc's mmap threshold at 128 KiB, so every tile's temporaries
            # are fresh pages (tiles ran ~1.5x slower in a worker than here); these keep
            # them in the heap.  One numba thread per worker's share of the cores.
            # The nanny applies pre-spawn-environ to *this* process's os.environ, so only
            # what must be there at exec (glibc's) goes there; the thread counts go to the
            # workers alone (``env=``, set in the child before numba loads): a changed
            # NUMBA_NUM_THREADS here makes numba refuse every later compilation
            malloc = {"MALLOC_TRIM_THRESHOLD_": str(64 << 20), "MALLOC_MMAP_THRESHOLD_": str(16 << 20)}
            threads_env = {"NUMBA_NUM_THREADS": str(threads), "OMP_NUM_THREADS": "1",
                           "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
            with dask.config.set({"distributed.nanny.pre-spawn-environ": malloc}):
                self._local = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                           memory_limit=memory_limit, dashboard_address=":0",
                                           silence_logs=logging.ERROR, env=threads_env)
            self.client = Client(self._local)

    # -- facts -----------------------------------------------------------------------
    @property
    def dashboard_link(self):
        """URL of the Dask dashboard, or None when the scheduler has none."""
        try:
            return self.client.dashboard_link
        except KeyError:     # no dashboard (bokeh missing on the scheduler)
            return None

    @property
    def workers(self):
        """Number of workers the scheduler knows now."""
        return len(self.client.scheduler_info(n_workers=-1)["workers"])

    def describe(self):
        """Plain facts for a run's stats.

        Returns
        -------
        dict
            ``kind`` (``"local"`` or ``"remote"``), ``scheduler`` (its address),
            ``workers`` (their number) and ``dashboard`` (a URL or None).
        """
        return {"kind": "local" if self._local is not None else "remote",
                "scheduler": self.client.scheduler.address, "workers": self.workers,
                "dashboard": self.dashboard_link}

    def worker_pids(self):
        """``{worker address: pid}``.

        Returns
        -------
        dict of str to int
        """
        return self.client.run(os.getpid)

    def peak_rss(self):
        """``{worker address: peak resident memory in bytes}`` of each worker process.

        Returns
        -------
        dict of str to int
            See :func:`peak_rss`.
        """
        return self.client.run(peak_rss)

    # -- work ------------------------------------------------------------------------
    def map_tiles(self, shape, plan, tiles):
        """Run every tile; yield TileResults as they complete (any order).

        The shape is scattered to every worker once; each task carries a reference to
        it, the plan and its tile origin.  Outstanding tasks are cancelled and the
        scattered shape released when the generator finishes or is closed.

        Parameters
        ----------
        shape : Shape
            Must pickle.
        plan : volcsg.parallel.tiles.Plan
        tiles : iterable of (3,) array_like of int
            Tile origins.

        Yields
        ------
        volcsg.parallel.tiles.TileResult

        Raises
        ------
        VolcsgError
            If the shape cannot be sent to the workers (pickling failed).
        TileError
            If a tile failed, or its worker died every time it ran it.
        """
        from dask.distributed import as_completed
        from distributed.scheduler import KilledWorker

        token = uuid.uuid4().hex[:8]
        try:
            remote = self.client.scatter(shape, broadcast=True, hash=False)
        except Exception as e:        # pickling errors come in many types
            raise VolcsgError(f"the shape ({type(shape).__name__}) cannot be sent to the workers: "
                              f"{type(e).__name__}: {e}") from None
        futures = {}
        for o in tiles:
            o = tuple(int(x) for x in o)
            key = f"volcsg-tile-{token}-{o[0]}_{o[1]}_{o[2]}"
            futures[self.client.submit(run_tile, remote, plan, o, key=key, pure=False)] = o
        try:
            for fut in as_completed(list(futures)):
                try:
                    r = fut.result()
                except TileError as e:
                    raise TileError(str(e)) from None
                except KilledWorker:
                    raise TileError(f"tile at voxel {list(futures[fut])}: its worker died every time it "
                                    "ran it (out of memory?)") from None
                fut.release()
                yield r
        finally:
            for fut in futures:
                fut.cancel()
            remote.release()

    def close(self):
        """Close the client and, for a local cluster, the cluster itself."""
        self.client.close()
        if self._local is not None:
            self._local.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False
