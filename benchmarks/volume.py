"""Meshes and volumes as Shapes (issue 14), against manifold3d and OpenVDB in the same run.

    .venv/bin/python benchmarks/volume.py [--json OUT] [--triangles N]

1. Closed meshes made by manifold3d, drilled in volcsg (``from_mesh(mesh) - cylinder``)
   at voxel 1/250 of the extent, against manifold3d's own boolean of the same meshes
   (its cylinder at 256 segments): volume error, genus, and seconds of each.
2. A ``.vdb`` level set (OpenVDB's sphere) read back: largest difference from the grid
   inside its band.  A fog volume (density 0..1 across 3 voxels) meshed at its iso
   0.5 against the analytic sphere.
3. A mesh of about ``--triangles`` (1 M) triangles to a Shape: seconds (OpenVDB's
   converter alone, then the whole ``from_mesh``), and the Volume's memory against
   the OpenVDB grid's own ``memUsage``, at 1/128, 1/250 and 1/512 of the extent.
4. Sampling a Volume against sampling the analytic Shape of the same solid, same
   voxel, same run.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import manifold3d as m3
import numpy as np
import pyopenvdb

import volcsg
from volcsg.sampling import vdb

ROOT = Path(__file__).resolve().parent.parent


def mesh_of(man):
    mm = man.to_mesh()
    return volcsg.Mesh(mm.vert_properties[:, :3], mm.tri_verts)


def parts():
    dome = m3.Manifold.cube((2, 2, 1.2), center=True) + m3.Manifold.sphere(0.8, 256).translate((0, 0, 0.6))
    ring = m3.Manifold.cylinder(1.0, 1.0, 1.0, 256, center=True) - m3.Manifold.cylinder(2, 0.5, 0.5, 256, center=True)
    bolt = (m3.Manifold.cylinder(2.0, 0.45, 0.45, 256, center=True)
            + m3.Manifold.cylinder(0.5, 0.8, 0.8, 6).translate((0, 0, 1.0)))
    return {"dome": dome, "ring": ring.rotate((90, 0, 0)), "bolt": bolt}


def drilled():
    rows = []
    for name, man in parts().items():
        box = np.array(man.bounding_box())
        lo, hi = box[:3], box[3:]
        ext = float((hi - lo).max())
        h = ext / 250
        r = 0.2 * ext
        t = time.perf_counter()
        ref = man - m3.Manifold.cylinder(4 * ext, r, r, 256, center=True).translate((0.15 * ext, 0, 0))
        ref_volume = ref.volume()
        t_m3 = time.perf_counter() - t
        t = time.perf_counter()
        shape = volcsg.from_mesh(mesh_of(man), voxel_size=h) - volcsg.cylinder(r, 4 * ext, center=(0.15 * ext, 0, 0))
        m = volcsg.mesh(volcsg.sample(shape, voxel_size=h))
        rep = volcsg.validate(m)
        t_v = time.perf_counter() - t
        rows.append({"part": name, "voxel": h, "volume": rep.volume, "manifold3d_volume": ref_volume,
                     "error_pct": 100 * (rep.volume / ref_volume - 1), "genus": rep.genus,
                     "manifold3d_genus": ref.genus(), "valid": rep.ok, "seconds": t_v, "manifold3d_seconds": t_m3})
        print(f"{name:5s} h={h:.4f}: volume {rep.volume:.5f} vs manifold3d {ref_volume:.5f} "
              f"({rows[-1]['error_pct']:+.3f} %), genus {rep.genus} vs {ref.genus()}, "
              f"{t_v:.2f} s vs manifold3d {t_m3:.3f} s")
    return rows


def files(tmp):
    ls = pyopenvdb.createLevelSetSphere(radius=1.0, center=(0.1, 0.2, 0.3), voxelSize=0.02, halfWidth=3.0)
    pyopenvdb.write(str(tmp / "ls.vdb"), grids=[ls])
    shape = volcsg.load_volume(tmp / "ls.vdb")
    acc = ls.getConstAccessor()
    lo, hi = ls.evalActiveVoxelBoundingBox()
    ijk = np.random.default_rng(0).integers(lo, np.array(hi) + 1, (40000, 3))
    on = np.array([acc.isValueOn(tuple(map(int, c))) for c in ijk])
    want = np.array([-acc.getValue(tuple(map(int, c))) for c in ijk[on]])
    diff = float(np.abs(shape(ijk[on] * 0.02) - want).max())
    n, h = 120, 0.02
    x = (np.arange(n) - n / 2) * h
    r = np.sqrt(sum(c ** 2 for c in np.meshgrid(x, x, x, indexing="ij")))
    d = np.clip((0.9 - r) / (3 * h) + 0.5, 0, 1).astype(np.float32)
    g = pyopenvdb.FloatGrid(0.0)
    g.copyFromArray(d, ijk=(-n // 2,) * 3, tolerance=0.0)
    g.gridClass = pyopenvdb.GridClass.FOG_VOLUME
    g.transform = pyopenvdb.createLinearTransform(voxelSize=h)
    pyopenvdb.write(str(tmp / "fog.vdb"), grids=[g])
    m = volcsg.mesh(volcsg.sample(volcsg.load_volume(tmp / "fog.vdb", iso=0.5), voxel_size=h))
    fog_err = 100 * (m.signed_volume / (4 / 3 * np.pi * 0.9 ** 3) - 1)
    print(f"vdb level set read back: largest difference in the band {diff:.2e} ({on.sum()} voxels)")
    print(f"fog volume at iso 0.5: volume error {fog_err:+.3f} % of the analytic sphere")
    return {"level_set_band_max_diff": diff, "level_set_voxels_checked": int(on.sum()), "fog_volume_error_pct": fog_err}


def big_mesh(triangles):
    seg = int(np.sqrt(triangles / 0.5))
    man = m3.Manifold.sphere(1.0, seg) + m3.Manifold.cube((1, 1, 1)).translate((0.5, 0, 0))
    mesh = mesh_of(man)
    rows = []
    ext = float((mesh.bounds[1] - mesh.bounds[0]).max())
    for k in (128, 250, 512):
        h = ext / k
        t = time.perf_counter()
        grid = vdb.level_set_from_mesh(mesh.vertices, mesh.faces, h, 3)
        t_vdb = time.perf_counter() - t
        t = time.perf_counter()
        shape = volcsg.from_mesh(mesh, voxel_size=h)
        t_all = time.perf_counter() - t
        rows.append({"triangles": len(mesh.faces), "resolution": k, "openvdb_seconds": t_vdb, "seconds": t_all,
                     "volume_bytes": shape.nbytes, "grid_bytes": int(grid.memUsage()),
                     "memory_ratio": shape.nbytes / grid.memUsage()})
        print(f"{len(mesh.faces)} triangles at 1/{k}: from_mesh {t_all:.2f} s (OpenVDB's converter {t_vdb:.2f} s), "
              f"Volume {shape.nbytes / 2**20:.1f} MiB vs grid {grid.memUsage() / 2**20:.1f} MiB "
              f"({rows[-1]['memory_ratio']:.2f}x)")
    return rows


def sampling():
    man = parts()["dome"]
    h = 2.0 / 250
    shape = volcsg.from_mesh(mesh_of(man), voxel_size=h)
    analytic = volcsg.box((2, 2, 1.2)) | volcsg.sphere(0.8, center=(0, 0, 0.6))
    volcsg.sample(shape, voxel_size=8 * h)
    volcsg.sample(analytic, voxel_size=8 * h)                  # compile both first
    out = {}
    for name, s in (("volume", shape), ("analytic", analytic)):
        t = time.perf_counter()
        g = volcsg.sample(s, voxel_size=h)
        out[name] = {"seconds": time.perf_counter() - t, "active_voxels": g.active_voxels}
    ratio = out["volume"]["seconds"] / out["analytic"]["seconds"]
    print(f"sampling at 1/250: Volume {out['volume']['seconds']:.2f} s ({out['volume']['active_voxels']} voxels), "
          f"analytic {out['analytic']['seconds']:.2f} s ({out['analytic']['active_voxels']}): {ratio:.2f}x")
    out["ratio"] = ratio
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", type=Path)
    ap.add_argument("--triangles", type=int, default=1_000_000)
    args = ap.parse_args()
    import tempfile
    with tempfile.TemporaryDirectory() as tmp:
        result = {"drilled": drilled(), "files": files(Path(tmp)), "big_mesh": big_mesh(args.triangles),
                  "sampling": sampling()}
    if args.json:
        args.json.write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
