"""Restoring drilled solids: the blend against every simpler way of filling the same hole.

    .venv/bin/python benchmarks/restore.py [--cases molar sphere torus ellipsoid] [--json OUT]

Each case drills a hole into a solid whose intact surface is known (the synthetic molar
of scenes/drilled_molar.toml with its S2 cusp model, a unit sphere, a torus, an
ellipsoid's cusp) and fills it with volcsg.restore's four methods (naive global RBF,
CSRBF, blend, blend + GA) and with MeshLab's two fillers, which get the damaged mesh
with the cavity's faces cut away (an open hole): ``meshing_close_holes`` and screened
Poisson (depth 8).  Figures: error inside the hole against the intact solid
(``|reference(p)|`` at 200k area-weighted samples of the output inside the drill: the exact distance for
the sphere and torus, the field of the ellipsoid and the molar's elevation field), the
largest normal-angle jump across the rim (volcsg methods), folds (faces that turn
against their neighbourhood inside the hole, plus the map's own folds), manifold3d's
verdict, and seconds.  One process, same holes, this machine.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

import volcsg
from volcsg.restoration.fill import surface_samples
from volcsg.meshing.mesh import Mesh
from volcsg.restoration.measures import mesh_folds
from volcsg.scene import load_scene

from fill import meshlab as meshlab_fill      # benchmarks/fill.py: the same MeshLab calls

ROOT = Path(__file__).resolve().parent.parent
METHODS = ("naive_rbf", "csrbf", "blend", "blend_ga")


def cases():
    sc = load_scene(ROOT / "scenes" / "drilled_molar.toml")
    o = sc.objects
    out = {"molar": dict(damaged=o["damaged"], region=o["drill"], s2=o["cusp"], reference=o["tooth"],
                         h=10.0 / 256, control_points=20)}
    ball = volcsg.sphere(1.0)
    d = volcsg.drill((0.3, 0.2, 2.0), (0, 0, -1), 0.8, 1.5)
    out["sphere"] = dict(damaged=ball - d, region=d, s2=None, reference=ball, h=0.02, control_points=20)
    tor = volcsg.torus(1.0, 0.35)
    d = volcsg.drill((1.0, 0.0, 1.0), (0, 0, -1), 0.4, 1.1)
    out["torus"] = dict(damaged=tor - d, region=d, s2=None, reference=tor, h=0.02, control_points=16)
    ell = volcsg.ellipsoid((1.0, 0.7, 0.5))
    d = volcsg.drill((0.0, 0.0, 1.5), (0, 0, -1), 0.6, 1.3)
    out["ellipsoid"] = dict(damaged=ell - d, region=d, s2=None, reference=ell, h=0.02, control_points=20)
    return out


def hole_errors(mesh, region, reference, n=200000):
    """Error inside the hole on area-weighted samples of the output surface (MeshLab's
    close_holes adds faces but no vertices inside the hole, so vertices would not do)."""
    v, _ = surface_samples(mesh, n, seed=3)
    inside = region(v) > 0
    if not inside.any():
        return None, None
    e = np.abs(reference(v[inside]))
    return float(e.max()), float(np.sqrt(np.mean(e ** 2)))


def meshlab(damaged, region, h, which):
    """MeshLab's filler on the damaged mesh with the cavity cut away (an open hole)."""
    m = volcsg.mesh(volcsg.sample(damaged, h))
    c = m.vertices[m.faces].mean(axis=1)
    return meshlab_fill(Mesh(m.vertices, m.faces[region(c) < -2 * h]), which)


def run(names):
    rows = []
    all_cases = cases()
    for name in names:
        c = all_cases[name]
        for method in METHODS:
            r = volcsg.restore(c["damaged"], c["region"], s2=c["s2"], method=method, voxel_size=c["h"],
                               reference=c["reference"], control_points=c["control_points"])
            rep = r.report                      # a RestorationReport
            hm, hr = hole_errors(r.mesh, c["region"], c["reference"])
            row = {"case": name, "method": method, "hole_max": hm, "hole_rms": hr,
                   "rim_angle_max_deg": rep.rim_angle_max_deg,
                   "rim_angle_max_reference_deg": rep.rim_angle_max_reference_deg,
                   "folds": rep.folds, "valid": rep.valid, "genus": rep.genus,
                   "seconds": rep.seconds, "fitness_initial": rep.fitness_initial,
                   "fitness_final": rep.fitness_final}
            rows.append(row)
            _say(row)
        for which in ("close_holes", "poisson"):
            m, secs = meshlab(c["damaged"], c["region"], c["h"], which)
            hm, hr = hole_errors(m, c["region"], c["reference"])
            rep = volcsg.validate(m)
            row = {"case": name, "method": f"meshlab {which}", "hole_max": hm, "hole_rms": hr,
                   "rim_angle_max_deg": None, "folds": mesh_folds(m, c["region"], c["h"]),
                   "valid": rep.ok, "genus": rep.genus, "seconds": secs}
            rows.append(row)
            _say(row)
    return rows


def _say(r):
    f = (lambda x, k: "   -  " if x is None else f"{x:{k}}")
    print(f"{r['case']:10} {r['method']:20} hole max {f(r['hole_max'], '.4f')} rms {f(r['hole_rms'], '.4f')}  "
          f"rim {f(r['rim_angle_max_deg'], '5.1f')} deg  folds {r['folds']:4d}  valid={r['valid']} "
          f"genus={r['genus']}  {r['seconds']:6.2f} s", flush=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="+", default=["molar", "sphere", "torus", "ellipsoid"],
                    choices=["molar", "sphere", "torus", "ellipsoid"])
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    rows = run(args.cases)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
