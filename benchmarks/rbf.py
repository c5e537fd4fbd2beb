"""CSRBF fields at 2k..1M constraints against scipy's RBFInterpolator, in one run.

    .venv/bin/python benchmarks/rbf.py [--sizes 2000 10000 ...] [--json OUT]

Data: points on the unit sphere (uniform, seeded) with exact normals; the number of
points is chosen so that the fit's constraint count (surface + off-surface, all
levels) is about N.  Each N runs in its own subprocess (peak memory is its own):

* volcsg: ``rbf.fit`` time and levels; ``volcsg.sample`` of the field on the narrow
  band at 256^3 and 512^3 (voxel = 2.4 / res: the sphere's box), seconds and points;
  surface error of the 256^3 mesh against the sphere (max and RMS of | |v| - 1 |);
  evaluation of the field on a dense 64^3 grid.
* scipy ``RBFInterpolator`` on the same constraints (``kernel="linear"``, degree 1:
  the biharmonic spline): global up to 10k constraints, ``neighbors=50`` beyond;
  fit seconds and seconds to evaluate the same dense 64^3 grid.

    .venv/bin/python benchmarks/rbf.py --busy

The fit beside other work: 5 000 oriented points on the unit sphere fitted and the
field evaluated on a dense 48^3 grid, alone and with the other core kept busy (a
spinning process), against scipy's ``RBFInterpolator(neighbors=50)`` (thin-plate, on
the points and their +-0.05 offsets along the normals, the usual way to give it
normals) on the same grid in the same conditions; median of 3.
"""
from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def sphere_points(n, seed=0):
    v = np.random.default_rng(seed).normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def one(n_constraints, peer):
    import volcsg
    from volcsg.fields import rbf

    out = {"target_constraints": n_constraints}
    pts = sphere_points(max(int(n_constraints / 4.6), 50))   # ~4.6 constraints per point, all levels
    rbf.fit(pts[:500], normals=pts[:500])                 # load the numba cache outside the timing
    t = time.perf_counter()
    f = rbf.fit(pts, normals=pts)
    out["fit_s"] = time.perf_counter() - t
    out["points"] = len(pts)
    out["constraints"] = f.report["constraints"]
    out["levels"] = len(f.report["levels"])
    out["cg_iterations"] = [lv["cg_iterations"] for lv in f.report["levels"]]
    for res in (256, 512):
        t = time.perf_counter()
        g = volcsg.sample(f, 2.4 / res)
        out[f"band{res}_s"] = time.perf_counter() - t
        out[f"band{res}_points"] = g.stats["evaluated_points"]
        if res == 256:
            m = volcsg.mesh(g)
            r = np.linalg.norm(m.vertices, axis=1)
            out["surface_err_max"] = float(np.abs(r - 1).max())
            out["surface_err_rms"] = float(np.sqrt(np.mean((r - 1) ** 2)))
            out["valid"] = volcsg.validate(m).ok
        del g
    x = np.linspace(-1.2, 1.2, 64)
    dense = np.stack(np.meshgrid(x, x, x, indexing="ij"), -1).reshape(-1, 3)
    t = time.perf_counter()
    f(dense)
    out["dense64_s"] = time.perf_counter() - t
    out["peak_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    if peer:
        from scipy.interpolate import RBFInterpolator
        level = f.levels[-1]                                # the finest level's constraints
        c = level.centers
        vals = np.zeros(len(c))
        # the same data for the peer: the finest constraints and their targets (+-eps, 0)
        d = np.linalg.norm(c, axis=1) - 1.0
        vals = -d
        kw = {} if len(c) <= 10000 else {"neighbors": 50}
        out["peer_mode"] = "global" if not kw else "neighbors=50"
        out["peer_constraints"] = int(len(c))
        t = time.perf_counter()
        interp = RBFInterpolator(c, vals, kernel="linear", degree=1, **kw)
        out["peer_fit_s"] = time.perf_counter() - t
        t = time.perf_counter()
        probe = dense if not kw else dense[:: max(1, len(dense) // 20000)]
        interp(probe)
        out["peer_dense64_s"] = (time.perf_counter() - t) * len(dense) / len(probe)
        out["peer_dense64_extrapolated"] = len(probe) != len(dense)
    return out


def busy(n=5000, res=48, repeats=3):
    """The 5 000-point fit + 48^3 evaluation, alone and beside a spinning process,
    against scipy's RBFInterpolator(neighbors=50); printed, and returned as a dict."""
    import os

    from scipy.interpolate import RBFInterpolator

    from volcsg.fields import rbf

    pts = sphere_points(n)
    rbf.fit(pts[:500], normals=pts[:500])                 # the numba cache loaded outside the timing
    x = np.linspace(-1.2, 1.2, res)
    grid = np.stack(np.meshgrid(x, x, x, indexing="ij"), -1).reshape(-1, 3)

    def ours():
        t = time.perf_counter()
        rbf.fit(pts, normals=pts)(grid)
        return time.perf_counter() - t

    def peer():
        t = time.perf_counter()
        c = np.vstack([pts, 1.05 * pts, 0.95 * pts])
        v = np.r_[np.zeros(n), np.full(n, 0.05), np.full(n, -0.05)]
        RBFInterpolator(c, v, neighbors=50)(grid)
        return time.perf_counter() - t

    out = {}
    for cond in ("alone", "busy"):
        spin = None
        if cond == "busy":
            spin = subprocess.Popen([sys.executable, "-c", "while True: pass"])
        try:
            a = sorted(ours() for _ in range(repeats))[repeats // 2]
            b = sorted(peer() for _ in range(repeats))[repeats // 2]
        finally:
            if spin is not None:
                spin.kill()
                spin.wait()
        out[cond] = {"volcsg_s": a, "scipy_s": b, "ratio": b / a}
        print(f"{cond:6} {n} oriented points, fit + {res}^3: volcsg {a:.3f} s, scipy RBFInterpolator"
              f"(neighbors=50) {b:.2f} s: x{b / a:.1f}  ({os.cpu_count()} cores)", flush=True)
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--one", nargs=2)
    ap.add_argument("--busy", action="store_true", help="the 5 000-point fit alone and beside a busy core")
    ap.add_argument("--sizes", type=int, nargs="*", default=[2000, 10000, 100000, 300000, 1000000])
    ap.add_argument("--json", type=Path)
    a = ap.parse_args()
    if a.busy:
        res = busy()
        if a.json:
            a.json.write_text(json.dumps(res, indent=2))
        return
    if a.one:
        print(json.dumps(one(int(a.one[0]), a.one[1] == "1")))
        return
    rows = []
    print(f"{'N':>8} {'constr':>8} {'lv':>3} {'fit s':>7} {'band256 s':>9} {'band512 s':>9} {'pts512':>10} "
          f"{'err max':>8} {'err rms':>8} {'MiB':>6} {'d64 s':>6} | {'scipy':>13} {'fit s':>7} {'d64 s':>8} {'d64 ratio':>9}")
    for n in a.sizes:
        peer = n <= 300000
        r = subprocess.run([sys.executable, __file__, "--one", str(n), "1" if peer else "0"],
                           capture_output=True, text=True, cwd=ROOT)
        if r.returncode != 0:
            print(f"{n:8d} failed: {r.stderr[-500:]}")
            continue
        row = json.loads(r.stdout.strip().splitlines()[-1])
        rows.append(row)
        peer_txt = ""
        if peer:
            peer_txt = (f"{row['peer_mode']:>13} {row['peer_fit_s']:7.2f} {row['peer_dense64_s']:8.1f}"
                        f"{'*' if row['peer_dense64_extrapolated'] else ' '} "
                        f"x{row['peer_dense64_s'] / row['dense64_s']:7.1f}")
        print(f"{n:8d} {row['constraints']:8d} {row['levels']:3d} {row['fit_s']:7.2f} {row['band256_s']:9.2f} "
              f"{row['band512_s']:9.2f} {row['band512_points']:10d} {row['surface_err_max']:8.5f} "
              f"{row['surface_err_rms']:8.5f} {row['peak_mib']:6.0f} {row['dense64_s']:6.2f} | {peer_txt}", flush=True)
    print("* extrapolated from a 20k-point subset of the 64^3 grid")
    if a.json:
        a.json.write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
