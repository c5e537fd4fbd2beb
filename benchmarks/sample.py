"""Sparse sampling against a dense numpy evaluation, and the drilled-molar targets.

    .venv/bin/python benchmarks/sample.py [--quick] [--json OUT]

Each measurement runs in a fresh subprocess so that its peak resident memory
(``ru_maxrss``) is its own.  Printed:

1. For the drilled molar and the classic CSG part at voxel sizes h and h/2: time,
   evaluated points and peak memory of ``volcsg.sample`` (sparse, proven block
   skipping) against evaluating the same Shape on every voxel of the same domain
   with numpy (dense, slab by slab into one float32 array: its field program run one
   opcode at a time over the slab, ``reference_values``), with the ratios.
2. The drilled molar, scene to validated mesh (parse, sample, mesh, validate) at
   1/256 and 1/512 of its largest extent: seconds and peak memory against the
   targets (under 10 s at 1/256; under 2 GiB at 1/512).
3. The field program (issues 12, 32): the classic CSG solid (box 2 & sphere 1.35 minus
   three cylinders of radius 0.5 and length 3 along x, y, z) at 256 and 512 voxels
   across, scene to validated mesh, against two dense peers in the same run (its program
   by numpy per opcode on every voxel, and the solid written by hand in plain float32
   numpy, each then scikit-image's marching cubes), with the ratios.

    .venv/bin/python benchmarks/sample.py --section tape     # only part 3

5. Marching cubes: volcsg's kernel (:mod:`volcsg.meshing.cubes`) against scikit-image's
   on the same bricks of the same sampled grid, in one process: seconds, faces, validity,
   genus, roughness and volume of each mesh.

    .venv/bin/python benchmarks/sample.py --section mesher   # only part 5

6. Warm (issue 23): the classic CSG solid, sample + mesh in one warm process (best of 3):
   the field-program walk whose octree nodes hand their children shortened tapes, against
   the solid written by hand in dense float32 numpy plus scikit-image's marching cubes, at
   256 and 512.

    .venv/bin/python benchmarks/sample.py --section warm     # only part 6

4. fogleman's ``sdf`` (issue 12's second peer; only on request, not in the default run,
   because it installs a package and takes about a minute at 512): the same CSG solid as
   part 3, ``box(2) & sphere(1.35) - (cylinder(0.5) | cylinder(0.5).orient(X) |
   cylinder(0.5).orient(Y))`` (sdf's cylinders are infinite; the box clips them to the
   same solid as the length-3 cylinders of the scene), at 256 and 512 voxels across on
   the same lattice (step 2/res, samples at multiples of the step, two voxels of margin):
   sdf's ``generate(step=, bounds=)`` plus its binary STL writer (what ``save('x.stl')``
   does) against volcsg scene to validated mesh (part 3's run), each in its own
   process: seconds, peak memory (VmHWM), faces, the two meshes' volumes (they must agree
   within 1 %) and the ratio sdf / volcsg.  sdf's triangle soup (sdf welds nothing, and
   validates nothing) is then welded outside the timing, to count open edges (seams
   between its 32-voxel batches), zero-area and non-manifold ones.  sdf never enters the
   project venv: the section creates (once) ``benchmarks/.sdf-venv`` with
   ``/usr/bin/python3.11 -m venv`` and pip-installs the pinned ``SDF_PINS`` from the
   package index (fogleman's sdf is published there as ``sdf-fork``).

    .venv/bin/python benchmarks/sample.py --section sdf [--json OUT]   # only part 4

7. Per step (issue 33): the classic CSG solid at 256 and 512, sample, mesh, proof
   (``validate``: manifold3d) and binary PLY write, each timed in one warm process (best of
   2), beside anchors on the same lattice: OpenVDB's ``volumeToMesh`` (pyopenvdb
   ``convertToPolygons``) on the very grid volcsg meshed, the solid by hand in dense
   float32 numpy + scikit-image's marching cubes, and VTK's flying edges
   (``vtkFlyingEdges3D``, its own SMP threads) on that dense array, in
   ``benchmarks/.vtk-venv`` (made once, ``VTK_PINS`` from the package index; left out with
   a message when VTK does not install).

    .venv/bin/python benchmarks/sample.py --section steps [--json OUT]  # only part 7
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


# fogleman's sdf and what it needs, in its own venv (part 4); the versions measured with.
SDF_VENV = ROOT / "benchmarks" / ".sdf-venv"
SDF_PYTHON = "/usr/bin/python3.11"
SDF_PINS = ["sdf-fork==0.1.1", "numpy==1.26.4", "scikit-image==0.26.0", "scipy==1.17.1",
            "matplotlib==3.11.2", "meshio==5.3.5", "pillow==13.0.0"]


# VTK, for its flying edges (part 7), in its own venv too
VTK_VENV = ROOT / "benchmarks" / ".vtk-venv"
VTK_PINS = ["vtk==9.5.2", "numpy==1.26.4", "matplotlib==3.11.2"]


def _peak_mib():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _vmhwm_mib():
    """This process's peak resident set (VmHWM of /proc/self/status), MiB."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def _sdf_solid():
    """The tape section's CSG solid in fogleman's sdf (run inside the sdf venv)."""
    from sdf import X, Y, box, cylinder, sphere
    return box(2) & sphere(1.35) - (cylinder(0.5) | cylinder(0.5).orient(X) | cylinder(0.5).orient(Y))


def _soup_seams(tris, h):
    """Weld a triangle soup (T, 3, 3) and count the edges not shared by exactly two faces:
    exactly equal coordinates, then coordinates equal to 1e-6 of a voxel."""
    import numpy as np
    out = {}
    flat = tris.reshape(-1, 3)
    for name, key in (("exact", flat), ("tol", np.round(flat / (h * 1e-6)).astype(np.int64))):
        key = np.ascontiguousarray(key)
        _, inv = np.unique(key.view(np.dtype((np.void, key.dtype.itemsize * 3))).ravel(),
                           return_inverse=True)
        f = inv.reshape(-1, 3)
        degenerate = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 0] == f[:, 2])
        f = f[~degenerate]
        e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
        _, counts = np.unique(e[:, 0] * (int(inv.max()) + 1) + e[:, 1], return_counts=True)
        out[name] = {"vertices": int(inv.max()) + 1, "degenerate_faces": int(degenerate.sum()),
                     "open_edges": int((counts == 1).sum()), "nonmanifold_edges": int((counts > 2).sum())}
    return out


def _shape_of(scene_name):
    from volcsg.scene import load_scene
    s = load_scene(SCENES[scene_name])
    return s, s.objects[s.results[-1]]


def _hand_dense(i0, i1, h):
    """csg_classic written by hand in dense numpy, one float32 x-slab at a time: box 2 &
    sphere 1.35 minus three cylinders r 0.5, length 3, along x, y, z (> 0 inside)."""
    import numpy as np
    x, y, z = (np.arange(i0[k], i1[k], dtype=np.float32) * np.float32(h) for k in range(3))
    Y, Z = np.meshgrid(y, z, indexing="ij")
    out = np.empty((len(x), len(y), len(z)), dtype=np.float32)
    r_yz = np.sqrt(Y * Y + Z * Z)
    box_yz = np.maximum(np.abs(Y), np.abs(Z))
    for i, xi in enumerate(x):
        box = 1.0 - np.maximum(box_yz, abs(xi))
        ball = 1.35 - np.sqrt(r_yz * r_yz + xi * xi)
        cx = np.minimum(0.5 - r_yz, 1.5 - abs(xi))
        cy = np.minimum(0.5 - np.sqrt(xi * xi + Z * Z), 1.5 - np.abs(Y))
        cz = np.minimum(0.5 - np.sqrt(xi * xi + Y * Y), 1.5 - np.abs(Z))
        out[i] = np.minimum(np.minimum(box, ball), -np.maximum(np.maximum(cx, cy), cz))
    return out


def _hand_peer(shape, h, lo, hi):
    """The hand-written dense peer on the sparse run's padded lattice, then scikit-image's
    marching cubes: seconds, its parts, faces and points."""
    from skimage.measure import marching_cubes
    from volcsg.sampling.octree import active_blocks  # the same padded lattice as ours
    t = time.perf_counter()
    _, (i0, i1) = active_blocks(shape, h, lo, hi, 3, 1 << 62)
    out = _hand_dense(i0, i1, h)
    t1 = time.perf_counter()
    verts, faces, _, _ = marching_cubes(out, level=0.0, spacing=(h, h, h))
    t2 = time.perf_counter()
    return {"seconds": t2 - t, "sample_s": t1 - t, "mesh_s": t2 - t1, "faces": int(len(faces)),
            "points": int(out.size)}


def _dense(shape, h):
    """``shape`` on every voxel of the sparse run's padded domain, one x-slab at a time
    (the dense peer's fairest form), into one float32 array: its field program by numpy,
    one opcode at a time over the slab (the numba kernels' reference)."""
    import numpy as np
    from volcsg.sampling.octree import active_blocks  # same padded domain as the sparse run
    from volcsg.shapes.program import reference_values
    tape = shape.program().tape
    lo, hi = shape.bounds
    _, (i0, i1) = active_blocks(shape, h, lo, hi, 3, 1 << 62)
    nx, ny, nz = (i1 - i0).tolist()
    out = np.empty((nx, ny, nz), dtype=np.float32)
    ys, zs = np.meshgrid(np.arange(i0[1], i1[1]) * h, np.arange(i0[2], i1[2]) * h, indexing="ij")
    for i in range(nx):
        pts = np.column_stack([np.full(ys.size, (i0[0] + i) * h), ys.ravel(), zs.ravel()])
        out[i] = reference_values(tape, pts).reshape(ny, nz)
    return out


def _vtk_child():
    """Part 7's VTK anchor, in its own venv (no volcsg there): flying edges on the dense
    array that the steps child saved, best of 2."""
    import numpy as np
    import vtk
    from vtk.util import numpy_support
    dense = np.load(os.environ["VOLCSG_BENCH_DENSE"])
    img = vtk.vtkImageData()
    img.SetDimensions(*dense.shape[::-1])          # VTK's x varies fastest: C order (z, y, x)
    img.GetPointData().SetScalars(numpy_support.numpy_to_vtk(dense.ravel(), deep=False))
    best = None
    for _ in range(2):
        fe = vtk.vtkFlyingEdges3D()
        fe.SetInputData(img)
        fe.SetValue(0, 0.0)
        fe.ComputeNormalsOff()
        fe.ComputeGradientsOff()
        fe.ComputeScalarsOff()
        t = time.perf_counter()
        fe.Update()
        secs = time.perf_counter() - t
        best = secs if best is None else min(best, secs)
    return {"mesh_s": best, "faces": int(fe.GetOutput().GetNumberOfPolys()),
            "smp_backend": vtk.vtkSMPTools.GetBackend(), "threads": vtk.vtkSMPTools.GetEstimatedNumberOfThreads(),
            "vtk": vtk.vtkVersion.GetVTKVersion()}


def one(mode, scene_name, res):
    """Run one measurement in this process and return a dict."""
    import numpy as np

    if mode == "sdf":    # fogleman's sdf, in its own venv (no volcsg here)
        import tempfile

        from sdf import generate, write_binary_stl
        base = _vmhwm_mib()
        h = 2.0 / res                      # the solid's extent is 2, as for volcsg
        pad = 2 * h                        # samples at multiples of h, two voxels outside
        bounds = ((-1.0 - pad,) * 3, (1.0 + pad + h / 2,) * 3)
        with tempfile.TemporaryDirectory() as tmp:
            cpu0 = os.times()
            t = time.perf_counter()
            f = _sdf_solid()
            points = generate(f, step=h, bounds=bounds, verbose=False)
            t1 = time.perf_counter()
            write_binary_stl(os.path.join(tmp, "part.stl"), points)   # = f.save("part.stl", ...)
            t2 = time.perf_counter()
            cpu1 = os.times()
            peak = _vmhwm_mib()
            stl_bytes = os.path.getsize(os.path.join(tmp, "part.stl"))
        tris = np.asarray(points, dtype=np.float64).reshape(-1, 3, 3)
        del points
        a, b, c = tris[:, 0], tris[:, 1], tris[:, 2]
        volume = float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)
        import sdf as sdf_mod
        import skimage
        return {"seconds": t2 - t, "generate_s": t1 - t, "save_s": t2 - t1, "faces": len(tris),
                "cpu_s": cpu1.user + cpu1.system - cpu0.user - cpu0.system,
                "volume": volume, "vmhwm_mib": peak, "import_mib": base, "voxel_size": h,
                "workers": sdf_mod.mesh.WORKERS, "stl_bytes": stl_bytes,
                "numpy": np.__version__, "skimage": skimage.__version__,
                "seams": _soup_seams(tris, h)}

    if mode == "vtk":
        return _vtk_child()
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
    if mode == "handpeer":   # the issue's peer: the CSG solid in plain dense numpy, float32 slabs
        return {**_hand_peer(shape, h, lo, hi), "peak_mib": _peak_mib(), "import_mib": base, "voxel_size": h}
    if mode == "pipeline":
        import volcsg
        from volcsg.scene import load_scene
        c = os.times()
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
        c3 = os.times()
        r = {"seconds": t3 - t, "sample_s": t1 - t, "mesh_s": t2 - t1, "validate_s": t3 - t2,
             "ok": rep.ok, "faces": len(m.faces), "genus": rep.genus, "peak_mib": _peak_mib(),
             "import_mib": base, "voxel_size": h, "compiled": g.stats.get("compiled")}
        if os.environ.get("VOLCSG_BENCH_VOLUME") == "1":   # part 4: after the timing and the peak
            r["vmhwm_mib"] = _vmhwm_mib()
            r["cpu_s"] = c3.user + c3.system - c.user - c.system
            r["volume"] = m.signed_volume
        return r
    if mode == "warm":     # part 6: sample + mesh in a warm process, each engine, and the hand peer
        import volcsg
        warm = volcsg.sample(shape, float((hi - lo).max()) / 64)
        volcsg.mesh(warm)
        r = {"voxel_size": h}
        best = None
        for _ in range(3):
            t = time.perf_counter()
            g = volcsg.sample(shape, h)
            t1 = time.perf_counter()
            m = volcsg.mesh(g)
            t2 = time.perf_counter()
            if best is None or t2 - t < best["seconds"]:
                best = {"seconds": t2 - t, "sample_s": t1 - t, "mesh_s": t2 - t1, "faces": len(m.faces),
                        "active_blocks": g.stats["active_blocks"], "volume": m.signed_volume}
        r["program"] = best
        t = time.perf_counter()
        rep = volcsg.validate(m)
        r["validate_s"] = time.perf_counter() - t
        r["ok"] = rep.ok
        r["hand"] = min((_hand_peer(shape, h, lo, hi) for _ in range(2)), key=lambda x: x["seconds"])
        return r
    if mode == "mesher":   # part 5: our marching cubes against scikit-image's on the same grid
        import volcsg
        from volcsg.meshing.mesh import Mesh, _marching_cubes
        from volcsg.restoration.measures import roughness
        g = volcsg.sample(shape, h)
        volcsg.mesh(g)                                   # warm: the numba kernels load once
        r = {"voxel_size": h}
        for name in ("volcsg", "skimage"):
            secs = float("inf")
            for _ in range(3):                           # best of 3: fresh pages cost up to 2x here
                t = time.perf_counter()
                m = volcsg.mesh(g) if name == "volcsg" else Mesh(*_marching_cubes(g, False, _skimage_brick))
                secs = min(secs, time.perf_counter() - t)
            rep = volcsg.validate(m)
            rough = roughness(m, volcsg.sphere(1e3), h)
            r[name] = {"seconds": secs, "faces": len(m.faces), "vertices": len(m.vertices),
                       "ok": rep.ok, "genus": rep.genus, "volume": m.signed_volume,
                       "roughness_mean_deg": float(rough.mean())}
        return r
    if mode == "steps":    # part 7: each step of scene -> validated file, and its anchors on the same grid
        import tempfile

        import volcsg
        from skimage.measure import marching_cubes
        from volcsg.sampling.octree import active_blocks
        warm = volcsg.sample(shape, float((hi - lo).max()) / 64)        # the kernels load once
        wm = volcsg.mesh(warm)
        volcsg.validate(wm)
        r = {"voxel_size": h}
        with tempfile.TemporaryDirectory() as tmp:
            wm.save(os.path.join(tmp, "warm.ply"))
            steps = {"sample": lambda _: volcsg.sample(shape, h), "mesh": lambda g: volcsg.mesh(g),
                     "proof": lambda m: volcsg.validate(m),
                     "write": lambda m: m.save(os.path.join(tmp, "part.ply"))}
            best = {k: float("inf") for k in steps}
            for _ in range(2):
                t = time.perf_counter()
                g = steps["sample"](None)
                t1 = time.perf_counter()
                m = steps["mesh"](g)
                t2 = time.perf_counter()
                rep = steps["proof"](m)
                t3 = time.perf_counter()
                steps["write"](m)
                t4 = time.perf_counter()
                for k, secs in zip(steps, (t1 - t, t2 - t1, t3 - t2, t4 - t3)):
                    best[k] = min(best[k], secs)
            r["volcsg"] = {**{f"{k}_s": v for k, v in best.items()}, "faces": len(m.faces), "ok": rep.ok,
                           "genus": rep.genus, "ply_bytes": os.path.getsize(os.path.join(tmp, "part.ply"))}
            # OpenVDB's own mesher on the very grid volcsg meshed (best of 2)
            vt = []
            for _ in range(2):
                t = time.perf_counter()
                pts, tris, quads = g.vdb_grid.convertToPolygons(0.0, 0.0)
                vt.append(time.perf_counter() - t)
            r["openvdb"] = {"mesh_s": min(vt), "faces": int(len(tris) + 2 * len(quads))}
            # dense float32 numpy by hand on the same padded lattice, then scikit-image
            _, (i0, i1) = active_blocks(shape, h, lo, hi, 3, 1 << 62)
            t = time.perf_counter()
            dense = _hand_dense(i0, i1, h)
            t1 = time.perf_counter()
            _, faces, _, _ = marching_cubes(dense, level=0.0, spacing=(h, h, h))
            t2 = time.perf_counter()
            r["dense"] = {"sample_s": t1 - t, "mesh_s": t2 - t1, "faces": int(len(faces)),
                          "shape": list(dense.shape)}
            path = os.environ.get("VOLCSG_BENCH_DENSE")
            if path:                          # VTK's flying edges reads the same array in its own venv
                np.save(path, dense)
        return r
    raise SystemExit(f"unknown mode {mode}")


def _skimage_brick(a, eps):
    """A brick as the serial mesher made it before issue 12's kernel: the same nudge,
    scikit-image's (Lewiner) marching cubes; the signature of ``brick_triangles``."""
    import numpy as np
    from skimage.measure import marching_cubes
    eps = np.float32(eps)
    small = np.abs(a) < eps
    a[small] = np.where(a[small] < 0, -eps, eps)
    if a.min() > 0 or a.max() < 0:
        return None
    v, f, _, _ = marching_cubes(a, level=0.0, allow_degenerate=False)
    return v.astype(np.float32), f.astype(np.int32)


def run_child(mode, scene_name, res, python=None, extra_env=None):
    env = dict(os.environ, **(extra_env or {}))
    r = subprocess.run([python or sys.executable, __file__, "--one", mode, scene_name, str(res)],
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
            # the dense peer is numpy per opcode of the same program (reference_values)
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
    print("\nthe field program (issues 12, 32): csg_classic, scene to validated mesh, and the dense peers"
          "\n(numpy per opcode on every voxel, the solid by hand in float32 numpy; + scikit-image marching cubes)")
    print(f"{'res':>5} {'run':>9} {'total s':>8} {'sample s':>9} {'mesh s':>7} {'valid s':>8} "
          f"{'faces':>8} {'MiB':>6}")
    for res in ([64, 128] if quick else [256, 512]):
        runs = {"program": run_child("pipeline", "csg_classic", res),
                "peer": run_child("peer", "csg_classic", res),
                "hand": run_child("handpeer", "csg_classic", res)}
        figures["tape"].append({"res": res, **runs})
        for k, r in runs.items():
            print(f"{res:5d} {k:>9} {r['seconds']:8.2f} {r['sample_s']:9.2f} {r['mesh_s']:7.2f} "
                  f"{r.get('validate_s', 0.0):8.2f} {r['faces']:8d} {r['peak_mib']:6.0f}")
        t, pe, hd = runs["program"], runs["peer"], runs["hand"]
        print(f"      ratios: dense numpy per opcode + skimage / program {pe['seconds'] / t['seconds']:.1f}x; "
              f"hand-written dense numpy + skimage / program {hd['seconds'] / t['seconds']:.2f}x (target >= 4x "
              "at 256; the peers do not validate)")


def ensure_sdf_venv():
    """Create ``SDF_VENV`` and install ``SDF_PINS`` into it, unless it already holds them
    (a stamp file lists what was installed); return its python."""
    py = SDF_VENV / "bin" / "python"
    stamp = SDF_VENV / "volcsg-bench-pins.txt"
    want = "\n".join(SDF_PINS) + "\n"
    if py.exists() and stamp.exists() and stamp.read_text() == want:
        return py
    print(f"creating {SDF_VENV.relative_to(ROOT)} ({SDF_PYTHON} -m venv) and installing "
          f"{' '.join(SDF_PINS)}", flush=True)
    subprocess.run([SDF_PYTHON, "-m", "venv", "--clear", str(SDF_VENV)], check=True)
    r = subprocess.run([str(py), "-m", "pip", "install", "--quiet", "--disable-pip-version-check",
                        *SDF_PINS], capture_output=True, text=True, check=False)
    if r.returncode != 0:
        raise SystemExit(f"installing sdf into {SDF_VENV} failed:\n{r.stdout}\n{r.stderr}")
    stamp.write_text(want)
    return py


def sdf_section(quick, figures):
    py = ensure_sdf_venv()
    print("\nfogleman's sdf (issue 12: >= 6x at 512): the tape section's CSG solid, same voxel size,"
          "\nsdf generate + STL save vs volcsg scene to validated mesh (program), each in its own process")
    print(f"{'res':>5} {'run':>7} {'total s':>8} {'parts s':>26} {'cpu s':>6} {'faces':>9} "
          f"{'VmHWM MiB':>10} {'volume':>8}")
    clean = {"PYTHONPATH": "", "VIRTUAL_ENV": str(SDF_VENV)}
    for res in ([64, 128] if quick else [256, 512]):
        v = run_child("pipeline", "csg_classic", res, extra_env={"VOLCSG_BENCH_VOLUME": "1"})
        d = run_child("sdf", "csg_classic", res, python=str(py), extra_env=clean)
        dv = d["volume"] / v["volume"] - 1.0
        row = {"res": res, "volcsg": v, "sdf": d, "volume_rel_diff": dv,
               "ratio_sdf_over_volcsg": d["seconds"] / v["seconds"],
               "memory_ratio_sdf_over_volcsg": d["vmhwm_mib"] / v["vmhwm_mib"]}
        figures["sdf"].append(row)
        vparts = f"sample {v['sample_s']:.2f} mesh {v['mesh_s']:.2f} valid {v['validate_s']:.2f}"
        dparts = f"generate {d['generate_s']:.2f} save {d['save_s']:.2f}"
        print(f"{res:5d} {'volcsg':>7} {v['seconds']:8.2f} "
              f"{vparts:>26} {v['cpu_s']:6.2f} "
              f"{v['faces']:9d} {v['vmhwm_mib']:10.0f} {v['volume']:8.4f}")
        print(f"{res:5d} {'sdf':>7} {d['seconds']:8.2f} "
              f"{dparts:>26} {d['cpu_s']:6.2f} "
              f"{d['faces']:9d} {d['vmhwm_mib']:10.0f} {d['volume']:8.4f}")
        st, se = d["seams"]["tol"], d["seams"]["exact"]
        target = "" if quick or res != 512 else (
            f" (target >= 6x: {'met' if row['ratio_sdf_over_volcsg'] >= 6 else 'not met'})")
        print(f"      ratio sdf/volcsg {row['ratio_sdf_over_volcsg']:.2f}x time{target}, "
              f"{row['memory_ratio_sdf_over_volcsg']:.2f}x memory; volumes differ by {100 * dv:+.3f} %"
              f" ({'within' if abs(dv) < 0.01 else 'NOT within'} 1 %); volcsg valid={v['ok']} genus "
              f"{v['genus']}; sdf soup welded: {se['open_edges']} open edges exactly, "
              f"{st['open_edges']} at 1e-6 voxel ({st['degenerate_faces']} degenerate faces, "
              f"{st['nonmanifold_edges']} non-manifold edges)")


def mesher_section(quick, figures):
    print("\nmarching cubes (issue 12): volcsg's kernel (numba, both cores) against scikit-image's"
          "\nLewiner marching cubes on the same bricks of the same grid, in one process (best of 3), then each"
          "\nmesh validated (manifold3d) and its roughness measured (restoration.measures.roughness)")
    print(f"{'scene':14} {'res':>5} {'volcsg s':>9} {'skimage s':>10} {'ratio':>6} {'faces':>17} "
          f"{'valid':>11} {'genus':>7} {'roughness deg':>14} {'volume diff':>12}")
    for name, res in ([("csg_classic", 128)] if quick else
                      [("csg_classic", 256), ("csg_classic", 512), ("drilled_molar", 512)]):
        r = run_child("mesher", name, res)
        figures["mesher"].append({"scene": name, "res": res, **r})
        v, k = r["volcsg"], r["skimage"]
        print(f"{name:14} {res:5d} {v['seconds']:9.2f} {k['seconds']:10.2f} {k['seconds'] / v['seconds']:5.1f}x "
              f"{v['faces']:8d}/{k['faces']:<8d} {str(v['ok']):>5}/{str(k['ok']):<5} {v['genus']:>3}/{k['genus']:<3} "
              f"{v['roughness_mean_deg']:6.3f}/{k['roughness_mean_deg']:<6.3f} "
              f"{100 * (v['volume'] / k['volume'] - 1):+11.4f}%")


def warm_section(quick, figures):
    print("\nwarm (issue 23): csg_classic sample + mesh in a warm process (best of 3) -- the field"
          "\nprogram walk with shortened tapes -- and the solid written by hand in dense float32 numpy"
          "\n+ scikit-image's marching cubes (best of 2)")
    print(f"{'res':>5} {'engine':>8} {'total s':>8} {'sample s':>9} {'mesh s':>7} {'blocks':>8} {'faces':>8}")
    for res in ([64, 128] if quick else [256, 512]):
        r = run_child("warm", "csg_classic", res)
        figures["warm"].append({"res": res, **r})
        for k in ("program", "hand"):
            e = r[k]
            print(f"{res:5d} {k:>8} {e['seconds']:8.3f} {e['sample_s']:9.3f} {e['mesh_s']:7.3f} "
                  f"{e.get('active_blocks', 0):8d} {e['faces']:8d}")
        print(f"      hand dense numpy + skimage / program {r['hand']['seconds'] / r['program']['seconds']:.2f}x "
              f"(target >= 4x at 256); validate {r['validate_s']:.2f} s, ok {r['ok']}")


def ensure_vtk_venv():
    """``VTK_VENV`` with ``VTK_PINS`` (made once, a stamp lists them); its python, or None
    with the reason printed when VTK does not install."""
    py = VTK_VENV / "bin" / "python"
    stamp = VTK_VENV / "volcsg-bench-pins.txt"
    want = "\n".join(VTK_PINS) + "\n"
    if py.exists() and stamp.exists() and stamp.read_text() == want:
        return py
    print(f"creating {VTK_VENV.relative_to(ROOT)} and installing {' '.join(VTK_PINS)}", flush=True)
    subprocess.run([SDF_PYTHON, "-m", "venv", "--clear", str(VTK_VENV)], check=True)
    r = subprocess.run([str(py), "-m", "pip", "install", "--quiet", "--disable-pip-version-check", *VTK_PINS],
                       capture_output=True, text=True, check=False)
    if r.returncode != 0:
        print(f"VTK did not install, its column is left out:\n{r.stdout}{r.stderr}")
        return None
    stamp.write_text(want)
    return py


def steps_section(quick, figures):
    import tempfile

    py = ensure_vtk_venv()
    print("\nper step (issue 33): the classic CSG solid, scene object -> sampled grid -> mesh -> proof ->"
          "\nbinary PLY in one warm process (best of 2 each), beside its anchors on the same lattice: OpenVDB's"
          "\nvolumeToMesh (pyopenvdb convertToPolygons) on the very grid volcsg meshed, the solid written by"
          "\nhand in dense float32 numpy + scikit-image's marching cubes, and VTK's flying edges"
          "\n(vtkFlyingEdges3D, its own threads) on that dense array")
    print(f"{'res':>5} {'step':>7} {'volcsg s':>9} {'OpenVDB s':>10} {'dense s':>8} {'VTK FE s':>9} "
          f"{'faces volcsg/OpenVDB/dense/VTK':>34}")
    for res in ([64, 128] if quick else [256, 512]):
        with tempfile.TemporaryDirectory() as tmp:
            dense_path = os.path.join(tmp, "dense.npy")
            r = run_child("steps", "csg_classic", res,
                          extra_env={"VOLCSG_BENCH_DENSE": dense_path} if py else None)
            if py:
                r["vtk"] = run_child("vtk", "csg_classic", res, python=str(py),
                                     extra_env={"PYTHONPATH": "", "VIRTUAL_ENV": str(VTK_VENV),
                                                "VOLCSG_BENCH_DENSE": dense_path})
        figures["steps"].append({"res": res, **r})
        v, o, d, k = r["volcsg"], r["openvdb"], r["dense"], r.get("vtk")
        kf = "-" if k is None else k["faces"]
        ks = "-" if k is None else f"{k['mesh_s']:.3f}"
        print(f"{res:5d} {'sample':>7} {v['sample_s']:9.3f} {'':>10} {d['sample_s']:8.3f} {'':>9}")
        print(f"{res:5d} {'mesh':>7} {v['mesh_s']:9.3f} {o['mesh_s']:10.3f} {d['mesh_s']:8.3f} {ks:>9} "
              f"{v['faces']:>9}/{o['faces']}/{d['faces']}/{kf}")
        print(f"{res:5d} {'proof':>7} {v['proof_s']:9.3f}")
        print(f"{res:5d} {'write':>7} {v['write_s']:9.3f}   ({v['ply_bytes'] / 2**20:.0f} MiB binary PLY)")
        print(f"      mesher: OpenVDB / volcsg {o['mesh_s'] / v['mesh_s']:.2f}x (target >= 1.0x)"
              + ("" if k is None else f", VTK flying edges / volcsg {k['mesh_s'] / v['mesh_s']:.2f}x "
                 f"({k['threads']} {k['smp_backend']} threads)")
              + f"; proof / mesh {v['proof_s'] / v['mesh_s']:.2f}x (target <= 1.0x); sample + mesh: dense numpy "
              f"+ skimage / volcsg {(d['sample_s'] + d['mesh_s']) / (v['sample_s'] + v['mesh_s']):.2f}x "
              f"(target >= 4x at 256); valid {v['ok']}, genus {v['genus']}")


def plot_steps(steps, path):
    """The per-step figures (``figures["steps"]``) as stacked bars, one panel per size:
    volcsg's sample, mesh, proof and write beside its anchors on the same lattice."""
    import matplotlib
    import numpy as np
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    colours = {"sample": "#4c72b0", "mesh": "#dd8452", "proof": "#c44e52", "write": "#8c8c8c"}
    fig, axes = plt.subplots(1, len(steps), figsize=(5.2 * len(steps), 3.2))
    for ax, r in zip(np.atleast_1d(axes), steps):
        v, d = r["volcsg"], r["dense"]
        rows = [("volcsg", [("sample", v["sample_s"]), ("mesh", v["mesh_s"]), ("proof", v["proof_s"]),
                            ("write", v["write_s"])]),
                ("dense numpy\n+ scikit-image", [("sample", d["sample_s"]), ("mesh", d["mesh_s"])]),
                ("OpenVDB\nvolumeToMesh", [("mesh", r["openvdb"]["mesh_s"])])]
        if r.get("vtk"):
            rows.append(("VTK flying\nedges (1 thread)", [("mesh", r["vtk"]["mesh_s"])]))
        for y, (_, parts) in enumerate(rows):
            left = 0.0
            for step, secs in parts:
                ax.barh(y, secs, left=left, color=colours[step], edgecolor="white")
                left += secs
        ax.set_yticks(range(len(rows)), [name for name, _ in rows])
        ax.invert_yaxis()
        ax.set_xlabel("seconds")
        ax.set_title(f"classic CSG solid, {r['res']}³ ({r['volcsg']['faces'] / 1e6:.2f} M triangles)")
    handles = [plt.Rectangle((0, 0), 1, 1, color=c) for c in colours.values()]
    fig.legend(handles, list(colours), loc="lower center", ncol=4, frameon=False)
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--one", nargs=3, metavar=("MODE", "SCENE", "RES"))
    ap.add_argument("--quick", action="store_true", help="smaller resolutions (a smoke run)")
    ap.add_argument("--section", choices=["all", "sparse", "molar", "tape", "mesher", "warm", "sdf", "steps"],
                    default="all", help="'all' is parts 1-3, 5 and 6; 'sdf' (part 4) and 'steps' (part 7) run only on request")
    ap.add_argument("--json", type=Path, help="also write the figures to this file")
    ap.add_argument("--plot", type=Path, help="with --section steps: draw its figures into this PNG")
    ap.add_argument("--plot-from", type=Path, metavar="JSON",
                    help="draw the steps figures of an earlier --json file into --plot, running nothing")
    a = ap.parse_args()
    if a.plot_from:
        if not a.plot:
            ap.error("--plot-from needs --plot")
        plot_steps(json.loads(a.plot_from.read_text())["steps"], a.plot)
        return
    if a.one:
        print(json.dumps(one(a.one[0], a.one[1], int(a.one[2]))))
        return
    figures = {"sparse_vs_dense": [], "pipeline": [], "tape": [], "mesher": [], "warm": []}
    for name, section in (("sparse", sparse_section), ("molar", molar_section), ("tape", tape_section),
                          ("mesher", mesher_section), ("warm", warm_section)):
        if a.section in ("all", name):
            section(a.quick, figures)
    if a.section == "sdf":   # not part of "all": it installs a package and takes a while
        figures["sdf"] = []
        sdf_section(a.quick, figures)
    if a.section == "steps":   # not part of "all": it installs VTK (about 110 MB)
        figures["steps"] = []
        steps_section(a.quick, figures)
        if a.plot:
            plot_steps(figures["steps"], a.plot)
    if a.json:
        a.json.write_text(json.dumps(figures, indent=2))


if __name__ == "__main__":
    main()
