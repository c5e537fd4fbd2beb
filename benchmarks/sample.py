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
3. The tape (issue 12): the classic CSG solid (box 2 & sphere 1.35 minus three
   cylinders of radius 0.5 and length 3 along x, y, z) at 256 and 512 voxels across,
   scene to validated mesh with the tape (``volcsg.shapes.tape``) and without it
   (``VOLCSG_TAPE=0``: numpy per node), against the dense peer in the same run
   (numpy on every voxel, then scikit-image's marching cubes), with the ratios.

    .venv/bin/python benchmarks/sample.py --section tape     # only part 3
"""
from __future__ import annotations

import argparse
import json
import os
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


def _dense(shape, h):
    """``shape`` on every voxel of the sparse run's padded domain, one x-slab at a time
    (the dense peer's fairest form), into one float32 array."""
    import numpy as np
    from volcsg.sampling.octree import active_blocks  # same padded domain as the sparse run
    lo, hi = shape.bounds
    _, (i0, i1) = active_blocks(shape, h, lo, hi, 3, 1 << 62)
    nx, ny, nz = (i1 - i0).tolist()
    out = np.empty((nx, ny, nz), dtype=np.float32)
    ys, zs = np.meshgrid(np.arange(i0[1], i1[1]) * h, np.arange(i0[2], i1[2]) * h, indexing="ij")
    for i in range(nx):
        pts = np.column_stack([np.full(ys.size, (i0[0] + i) * h), ys.ravel(), zs.ravel()])
        out[i] = shape(pts).reshape(ny, nz)
    return out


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
        t = time.perf_counter()
        out = _dense(shape, h)
        secs = time.perf_counter() - t
        return {"seconds": secs, "points": int(out.size), "peak_mib": _peak_mib(),
                "import_mib": base, "voxel_size": h}
    if mode == "peer":   # dense numpy values, then scikit-image's marching cubes
        from skimage.measure import marching_cubes
        t = time.perf_counter()
        out = _dense(shape, h)
        t1 = time.perf_counter()
        verts, faces, _, _ = marching_cubes(out, level=0.0, spacing=(h, h, h))
        t2 = time.perf_counter()
        return {"seconds": t2 - t, "sample_s": t1 - t, "mesh_s": t2 - t1, "faces": int(len(faces)),
                "points": int(out.size), "peak_mib": _peak_mib(), "import_mib": base, "voxel_size": h}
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
                "import_mib": base, "voxel_size": h, "compiled": g.stats.get("compiled")}
    raise SystemExit(f"unknown mode {mode}")


def run_child(mode, scene_name, res, tape=True):
    env = dict(os.environ, VOLCSG_TAPE="1" if tape else "0")
    r = subprocess.run([sys.executable, __file__, "--one", mode, scene_name, str(res)],
                       capture_output=True, text=True, cwd=ROOT, env=env)
    if r.returncode != 0:
        raise SystemExit(f"{mode} {scene_name} {res} failed:\n{r.stderr}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def sparse_section(quick, figures):
    resolutions = [64, 128] if quick else [128, 256, 512]
    rows = []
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


def molar_section(quick, figures):
    print("\ndrilled molar, scene to validated mesh (parse + sample + mesh + validate)")
    for res, target in ([(128, None), (256, None)] if quick else [(256, "< 10 s"), (512, "< 2 GiB peak")]):
        p = run_child("pipeline", "drilled_molar", res)
        figures["pipeline"].append({"res": res, **p})
        print(f"  1/{res}: {p['seconds']:.2f} s (sample {p['sample_s']:.2f}, mesh {p['mesh_s']:.2f}, "
              f"validate {p['validate_s']:.2f}), peak {p['peak_mib']:.0f} MiB, {p['faces']} faces, "
              f"valid={p['ok']}, genus {p['genus']}" + (f"   target {target}" if target else ""))


def tape_section(quick, figures):
    print("\nthe tape (issue 12): csg_classic, scene to validated mesh with and without the tape,"
          "\nand the dense peer (numpy on every voxel + scikit-image marching cubes)")
    print(f"{'res':>5} {'run':>9} {'total s':>8} {'sample s':>9} {'mesh s':>7} {'valid s':>8} "
          f"{'faces':>8} {'MiB':>6}")
    for res in ([64, 128] if quick else [256, 512]):
        runs = {"tape": run_child("pipeline", "csg_classic", res, tape=True),
                "numpy": run_child("pipeline", "csg_classic", res, tape=False),
                "peer": run_child("peer", "csg_classic", res)}
        figures["tape"].append({"res": res, **runs})
        for k, r in runs.items():
            print(f"{res:5d} {k:>9} {r['seconds']:8.2f} {r['sample_s']:9.2f} {r['mesh_s']:7.2f} "
                  f"{r.get('validate_s', 0.0):8.2f} {r['faces']:8d} {r['peak_mib']:6.0f}")
        t, n, pe = runs["tape"], runs["numpy"], runs["peer"]
        print(f"      ratios: sample numpy/tape {n['sample_s'] / t['sample_s']:.1f}x, total numpy/tape "
              f"{n['seconds'] / t['seconds']:.1f}x, peer/tape {pe['seconds'] / t['seconds']:.1f}x, "
              f"peer/numpy {pe['seconds'] / n['seconds']:.1f}x")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--one", nargs=3, metavar=("MODE", "SCENE", "RES"))
    ap.add_argument("--quick", action="store_true", help="smaller resolutions (a smoke run)")
    ap.add_argument("--section", choices=["all", "sparse", "molar", "tape"], default="all")
    ap.add_argument("--json", type=Path, help="also write the figures to this file")
    a = ap.parse_args()
    if a.one:
        print(json.dumps(one(a.one[0], a.one[1], int(a.one[2]))))
        return
    figures = {"sparse_vs_dense": [], "pipeline": [], "tape": []}
    for name, section in (("sparse", sparse_section), ("molar", molar_section), ("tape", tape_section)):
        if a.section in ("all", name):
            section(a.quick, figures)
    if a.json:
        a.json.write_text(json.dumps(figures, indent=2))


if __name__ == "__main__":
    main()
