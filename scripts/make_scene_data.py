"""Make the data files of the shipped mesh and volume scenes (deterministic).

    .venv/bin/python scripts/make_scene_data.py

* ``scenes/data/molar_scan.3mf``: the synthetic molar crown meshed at 0.08 mm and
  decimated to 16k triangles (a stand-in for an intra-oral scan), a closed solid.
* ``scenes/data/molar_crown_open.ply``: the same 16k-triangle crown cut open at a wavy
  cervical margin 1.6-2.2 mm above its base (as library crowns and intra-oral scans
  come: an open surface), for scenes that close it on load (``close = true``).
* ``scenes/data/molar_ct.nrrd``: the same crown as a CT-like uint8 density volume on a
  0.125 mm lattice (enamel ~200, air ~20, blurred by the scanner's point spread and
  with noise), gzip NRRD with its spacing and origin.
"""
from pathlib import Path

import numpy as np
import pymeshlab
from scipy import ndimage

import volcsg
from volcsg.io.nrrd import write_nrrd

OUT = Path(__file__).resolve().parent.parent / "scenes" / "data"


def scan(tooth):
    m = volcsg.mesh(volcsg.sample(tooth, voxel_size=0.08))
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(m.vertices, m.faces))
    ms.meshing_decimation_quadric_edge_collapse(targetfacenum=16000, preservetopology=True,
                                                preservenormal=True, qualitythr=0.5)
    c = ms.current_mesh()
    out = volcsg.Mesh(c.vertex_matrix(), c.face_matrix())
    assert volcsg.validate(out).ok
    out.save(OUT / "molar_scan.3mf")
    return out


def open_crown(closed):
    """The crown cut open below a wavy cervical margin: faces whose centre lies below
    ``1.9 + 0.3 sin(2 angle)`` mm are dropped, and the largest piece kept."""
    v, f = closed.vertices, closed.faces
    c = v[f].mean(axis=1)
    margin = 1.9 + 0.3 * np.sin(2.0 * np.arctan2(c[:, 1], c[:, 0]))
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(v, f[c[:, 2] > margin].astype(np.int32)))
    ms.meshing_remove_unreferenced_vertices()
    ms.meshing_remove_connected_component_by_face_number(mincomponentsize=1000)
    m = ms.current_mesh()
    volcsg.Mesh(m.vertex_matrix(), m.face_matrix()).save(OUT / "molar_crown_open.ply")


def ct(tooth, h=0.125):
    lo, hi = tooth.bounds
    lo, hi = lo - 1.0, hi + 1.0
    lo[2] = 0.0
    axes = [np.arange(a, b + h / 2, h) for a, b in zip(lo, hi)]
    p = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    inside = (tooth(p) > 0).reshape([len(a) for a in axes]).astype(np.float64)
    density = ndimage.gaussian_filter(20.0 + 180.0 * inside, 0.8)
    density += np.random.default_rng(0).normal(0.0, 4.0, density.shape)
    write_nrrd(OUT / "molar_ct.nrrd", np.clip(np.round(density), 0, 255).astype(np.uint8),
               spacing=(h, h, h), origin=lo)


if __name__ == "__main__":
    OUT.mkdir(exist_ok=True)
    tooth = volcsg.models.molar(size=10.0, height=7.0, resolution=161)
    open_crown(scan(tooth))
    ct(tooth)
    for f in sorted(OUT.iterdir()):
        print(f"{f.relative_to(OUT.parent.parent)}: {f.stat().st_size} bytes")
