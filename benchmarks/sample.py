"""Sparse sampling against a dense numpy evaluation, and the drilled-molar targets.

    .venv/bin/python benchmarks/sample.py [--quick] [--json OUT]

Each measurement runs in a fresh subprocess so that its peak resident memory
(``ru_maxrss``) is its own.  Printed:

1. For the drilled molar and the classic CSG part at voxel sizes h and h/2: time,
   evaluated points and peak memory of ``volcsg.sample`` (sparse, proven block
   skipping) against evaluating the same Shape on every voxel of the same domain
   with numpy (dense, slab by slab into one float32 array), with the ratios.
2. The drilled molar, scene to validated mesh (parse, sample, mesh, validate) at
   1/256 and 1/512 of its largest extent: seconds and peak memory against the
   targets (under 10 s at 1/256; under 2 GiB at 1/512).
"""
from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SCENES = {"drilled_molar": ROOT / "scenes" / "drilled_molar.toml",
          "csg_classic": ROOT / "scenes" / "csg_classic.toml"}


def _peak_mib():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _shape_of(scene_name):
    from volcsg.scene import load_scene
    s = load_scene(SCENES[scene_name])
    return s, s.objects[s.results[-1]]


def one(mode, scene_name, res):
    """Run one measurement in this process and return a dict."""
    import numpy as np

    t0 = time.perf_counter()
    scene, shape = _shape_of(scene_name)
    lo, hi = shape.bounds
    h = float((hi - lo).max()) / res
    base = _peak_mib()
    if mode == "sparse":
        import volcsg
        t = time.perf_counter()
        g = volcsg.sample(shape, h)
        secs = time.perf_counter() - t
        return {"seconds": secs, "points": g.stats["evaluated_points"], "peak_mib": _peak_mib(),
                "import_mib": base, "voxel_size": h}
    if mode == "dense":
        from volcsg.sampling.octree import active_blocks  # same padded domain as the sparse run
        t = time.perf_counter()
        _, (i0, i1) = active_blocks(shape, h, lo, hi, 3, 1 << 62)
        nx, ny, nz = (i1 - i0).tolist()
        out = np.empty((nx, ny, nz), dtype=np.float32)
        ys, zs = np.meshgrid(np.arange(i0[1], i1[1]) * h, np.arange(i0[2], i1[2]) * h, indexing="ij")
        for i in range(nx):   # one x-slab at a time: the dense peer's fairest form
            pts = np.column_stack([np.full(ys.size, (i0[0] + i) * h), ys.ravel(), zs.ravel()])
            out[i] = shape(pts).reshape(ny, nz)
        secs = time.perf_counter() - t
        return {"seconds": secs, "points": int(out.size), "peak_mib": _peak_mib(),
                "import_mib": base, "voxel_size": h}
    if mode == "pipeline":
        import volcsg
        from volcsg.scene import load_scene
        t = time.perf_counter()
        s = load_scene(SCENES[scene_name])
        shape = s.objects[s.results[-1]]
        lo, hi = shape.bounds
        h = float((hi - lo).max()) / res
        g = volcsg.sample(shape, h)
        t1 = time.perf_counter()
        m = volcsg.mesh(g)
        t2 = time.perf_counter()
        rep = volcsg.validate(m)
        t3 = time.perf_counter()
        return {"seconds": t3 - t, "sample_s": t1 - t, "mesh_s": t2 - t1, "validate_s": t3 - t2,
                "ok": rep.ok, "faces": len(m.faces), "genus": rep.genus, "peak_mib": _peak_mib(),
                "import_mib": base, "voxel_size": h}
    raise SystemExit(f"unknown mode {mode}")


def run_child(mode, scene_name, res):
    r = subprocess.run([sys.executable, __file__, "--one", mode, scene_name, str(res)],
                       capture_output=True, text=True, cwd=ROOT)
    if r.returncode != 0:
        raise SystemExit(f"{mode} {scene_name} {res} failed:\n{r.stderr}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--one", nargs=3, metavar=("MODE", "SCENE", "RES"))
    ap.add_argument("--quick", action="store_true", help="smaller resolutions (a smoke run)")
    ap.add_argument("--json", type=Path, help="also write the figures to this file")
    a = ap.parse_args()
    if a.one:
        print(json.dumps(one(a.one[0], a.one[1], int(a.one[2]))))
        return
    resolutions = [64, 128] if a.quick else [128, 256, 512]
    rows, figures = [], {"sparse_vs_dense": [], "pipeline": []}
    print("sparse sampling (volcsg.sample) vs dense numpy evaluation, same shape, same voxels")
    print(f"{'scene':14} {'res':>5} {'sparse s':>9} {'dense s':>9} {'speed-up':>9} "
          f"{'sparse pts':>11} {'dense pts':>11} {'sparse MiB':>10} {'dense MiB':>10}")
    for name in SCENES:
        for res in resolutions:
            sp, de = run_child("sparse", name, res), run_child("dense", name, res)
            row = {"scene": name, "res": res, "sparse": sp, "dense": de}
            figures["sparse_vs_dense"].append(row)
            print(f"{name:14} {res:5d} {sp['seconds']:9.2f} {de['seconds']:9.2f} "
                  f"{de['seconds'] / sp['seconds']:8.1f}x {sp['points']:11d} {de['points']:11d} "
                  f"{sp['peak_mib']:10.0f} {de['peak_mib']:10.0f}")
            rows.append(row)
    print("\ngrowth per halving of the voxel size (area ~4x, volume ~8x):")
    for name in SCENES:
        mine = [r for r in rows if r["scene"] == name]
        for x, y in zip(mine, mine[1:]):
            print(f"  {name:14} {x['res']}->{y['res']}: sparse time x{y['sparse']['seconds'] / x['sparse']['seconds']:.2f}, "
                  f"points x{y['sparse']['points'] / x['sparse']['points']:.2f}; dense time "
                  f"x{y['dense']['seconds'] / x['dense']['seconds']:.2f}, points x{y['dense']['points'] / x['dense']['points']:.2f}")
    print("\ndrilled molar, scene to validated mesh (parse + sample + mesh + validate)")
    for res, target in ([(128, None), (256, None)] if a.quick else [(256, "< 10 s"), (512, "< 2 GiB peak")]):
        p = run_child("pipeline", "drilled_molar", res)
        figures["pipeline"].append({"res": res, **p})
        print(f"  1/{res}: {p['seconds']:.2f} s (sample {p['sample_s']:.2f}, mesh {p['mesh_s']:.2f}, "
              f"validate {p['validate_s']:.2f}), peak {p['peak_mib']:.0f} MiB, {p['faces']} faces, "
              f"valid={p['ok']}, genus {p['genus']}" + (f"   target {target}" if target else ""))
    if a.json:
        a.json.write_text(json.dumps(figures, indent=2))


if __name__ == "__main__":
    main()
