"""Scaling past one process: serial sample + mesh against tiles on a Dask LocalCluster.

    .venv/bin/python benchmarks/scale.py [--sizes 256 512 1024] [--workers 2]
                                         [--ceiling 1024 [2048]] [--limit 1GiB] [--json OUT] [--plot PNG]

The drilled molar of scenes/drilled_molar.toml (the damaged tooth) at voxel size
extent / N.  Every configuration runs in a fresh process so that its peak memory is its
own:

* serial: ``sample`` then ``mesh`` in one process (no Dask imported);
* tiles:  ``volcsg.parallel.tiles.extract`` on a LocalCluster of ``--workers`` processes, the grid
  assembled and the mesh welded in the client.  Seconds exclude starting the cluster
  (reported apart); worker memory is each worker's peak resident set, and its resident
  set after a warm-up tile (imports and numba's compiled kernels), measured as
  Linux's VmHWM in the worker (``ru_maxrss`` would carry a parent's peak over fork);
* ceiling: the tiles at ``--ceiling`` with each worker held to ``--limit`` by Dask (a
  worker over 95 % of it is killed and its tiles retried: a run that finishes held under
  the ceiling), the mesh streamed to PLY and no grid kept in the client.

Both paths give the same mesh (checked here: triangles and volume; the tests check it
vertex for vertex).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _shape():
    from volcsg.scene import load_scene
    dm = load_scene(ROOT / "scenes" / "drilled_molar.toml").objects["damaged"]
    lo, hi = dm.bounds
    return dm, float((hi - lo).max())


def _peak():
    from volcsg.parallel.cluster import peak_rss      # VmHWM: not the parent's peak, as ru_maxrss can be
    return peak_rss()


def one(cfg):
    """Run one configuration in this process; return its figures."""
    import numpy as np
    import volcsg
    from volcsg.parallel.tiles import extract

    dm, ext = _shape()
    h = ext / cfg["n"]
    out = {"n": cfg["n"], "mode": cfg["mode"], "voxel_size": h}
    if cfg["mode"] == "serial":
        volcsg.mesh(volcsg.sample(dm, ext / 32))                   # warm-up: numba, imports
        out["client_rss_warm"] = _peak()
        t = time.perf_counter()
        g = volcsg.sample(dm, h)
        m = volcsg.mesh(g)
        out["seconds"] = time.perf_counter() - t
    else:
        from volcsg.parallel.cluster import Cluster
        t = time.perf_counter()
        c = Cluster(workers=cfg["workers"], memory_limit=cfg.get("limit", "auto"))
        out["seconds_cluster_start"] = time.perf_counter() - t
        extract(dm, ext / 32, cluster=c)                          # warm-up on every worker
        out["worker_rss_warm"] = sorted(c.peak_rss().values())
        out["client_rss_warm"] = _peak()
        ply = cfg.get("ply")
        t = time.perf_counter()
        g, m, st = extract(dm, h, cluster=c, grid=ply is None, ply=ply)
        out["seconds"] = time.perf_counter() - t
        out["worker_rss_peak"] = sorted(c.peak_rss().values())
        out["workers"] = c.workers
        out["tiles"] = st["tiles"]
        out["seconds_in_tasks"] = st["seconds_in_tasks"]
        out["processes_used"] = st["processes"]
        if ply is not None:
            out["shared_peak"] = st["shared_peak"]
        c.close()
    out["client_rss_peak"] = _peak()
    if m is not None:
        out["triangles"] = int(len(m.faces))
        out["volume"] = float(m.signed_volume)
    if g is not None:
        out["active_voxels"] = g.active_voxels
    return out


def spawn(cfg):
    r = subprocess.run([sys.executable, __file__, "--one", json.dumps(cfg)], capture_output=True, text=True,
                       cwd=ROOT)
    if r.returncode != 0:
        raise SystemExit(f"{cfg}: failed\n{r.stderr[-3000:]}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def gib(b):
    return f"{b / 2 ** 30:.2f}"


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", type=int, nargs="*", default=[256, 512, 1024])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--ceiling", type=int, nargs="+", default=[1024])
    ap.add_argument("--limit", default="1GiB")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--plot", type=Path, default=None, help="also draw seconds and memory against N (PNG)")
    ap.add_argument("--one", default=None, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.one is not None:
        print(json.dumps(one(json.loads(a.one))))
        return
    rows = []
    print(f"drilled molar, serial against {a.workers} workers, {os.cpu_count()} cores")
    print(f"{'N':>5} {'mode':>7} {'tiles':>5} {'seconds':>8} {'speed-up':>8} {'triangles':>10} "
          f"{'client GiB':>10} {'worker GiB (warm / peak)':>26}")
    for n in a.sizes:
        s = spawn({"mode": "serial", "n": n})
        p = spawn({"mode": "tiles", "n": n, "workers": a.workers})
        same = s["triangles"] == p["triangles"] and abs(s["volume"] - p["volume"]) <= 1e-9 * abs(s["volume"])
        p["same_as_serial"] = same
        p["speedup"] = s["seconds"] / p["seconds"]
        rows += [s, p]
        print(f"{n:>5} {'serial':>7} {'':>5} {s['seconds']:8.2f} {'':>8} {s['triangles']:>10} "
              f"{gib(s['client_rss_peak']):>10}")
        print(f"{n:>5} {'tiles':>7} {p['tiles']:>5} {p['seconds']:8.2f} {p['speedup']:7.2f}x {p['triangles']:>10} "
              f"{gib(p['client_rss_peak']):>10} "
              f"{' '.join(gib(w) for w in p['worker_rss_warm']) + ' / ' + ' '.join(gib(w) for w in p['worker_rss_peak']):>26}"
              f"{'' if same else '  MESH DIFFERS'}")
    for n in a.ceiling:
        with tempfile.TemporaryDirectory(dir=ROOT) as d:
            ply = os.path.join(d, "molar.ply")
            c = spawn({"mode": "tiles", "n": n, "workers": a.workers, "limit": a.limit, "ply": ply})
            import volcsg
            m = volcsg.load_mesh(ply)
            rep = volcsg.validate(m)
            c.update({"ceiling": a.limit, "triangles": len(m.faces), "valid": rep.ok, "genus": rep.genus,
                      "ply_bytes": os.path.getsize(ply)})
            del m
        rows.append(c)
        print(f"ceiling: N = {n}, {a.workers} workers held to {a.limit} each, mesh streamed to PLY: "
              f"{c['seconds']:.2f} s, {c['tiles']} tiles, {c['triangles']} triangles, "
              f"{'valid' if rep.ok else 'INVALID'} genus {rep.genus}; worker peak "
              f"{' '.join(gib(w) for w in c['worker_rss_peak'])} GiB, client peak {gib(c['client_rss_peak'])} GiB, "
              f"at most {c['shared_peak']} tile-face vertices held")
    if a.json:
        a.json.write_text(json.dumps(rows, indent=2))
    if a.plot:
        plot(rows, a.plot)


def plot(rows, path):
    """Seconds and peak memory against N, serial and tiled (docs/scale.png)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 3.6))
    for mode, style, label in (("serial", "o-", "serial"), ("tiles", "s-", "2 workers")):
        rs = sorted((r for r in rows if r["mode"] == mode and "ceiling" not in r), key=lambda r: r["n"])
        if not rs:
            continue
        n = [r["n"] for r in rs]
        ax1.plot(n, [r["seconds"] for r in rs], style, label=label)
        ax2.plot(n, [r["client_rss_peak"] / 2 ** 30 for r in rs], style, label=f"{label}: client")
        if mode == "tiles":
            ax2.plot(n, [max(r["worker_rss_peak"]) / 2 ** 30 for r in rs], "^--", label="2 workers: each worker")
    cs = sorted((r for r in rows if "ceiling" in r), key=lambda r: r["n"])
    if cs:
        n = [r["n"] for r in cs]
        ax1.plot(n, [r["seconds"] for r in cs], "d:", label="2 workers, PLY streamed")
        ax2.plot(n, [r["client_rss_peak"] / 2 ** 30 for r in cs], "d:", label="streamed: client")
        ax2.plot(n, [max(r["worker_rss_peak"]) / 2 ** 30 for r in cs], "v:", label="streamed: each worker")
    for ax, title in ((ax1, "seconds"), (ax2, "peak memory, GiB")):
        ax.set_xscale("log", base=2)
        ax.set_xlabel("voxels across the molar (N)")
        ax.set_title(title)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    ax1.set_yscale("log")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    main()
