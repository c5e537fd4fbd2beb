"""Restoring drilled solids: the blend against every simpler way of filling the same hole.

    .venv/bin/python benchmarks/restore.py [--cases molar sphere torus ellipsoid] [--json OUT]

Each case drills a hole into a solid whose intact surface is known (the synthetic molar
of scenes/drilled_molar.toml with its S2 cusp model, a unit sphere, a torus, an
ellipsoid's cusp) and fills it with volcsg.restore's four methods (naive global RBF,
CSRBF, blend, blend + GA) and with MeshLab's two fillers, which get the damaged mesh
with the cavity's faces cut away (an open hole): ``meshing_close_holes`` and screened
Poisson (depth 8).  The template cases restore a patient molar from a misplaced library molar
(``restore(template=...)``): the pair of scenes/molar_from_template.toml, and a pair the
defaults were not tuned on (other cusp heights and fissures, another cusp drilled, the
model turned the other way, smaller, offset elsewhere); csrbf there ignores the template.
Figures: error inside the hole against the intact solid
(``|reference(p)|`` at 200k area-weighted samples of the output inside the drill: the exact distance for
the sphere and torus, the field of the ellipsoid and the molar's elevation field), the
largest normal-angle jump across the rim (volcsg methods), folds (faces that turn
against their neighbourhood inside the hole, plus the map's own folds), the roughness
inside the hole (mean angle between a face's normal and its 3-voxel neighbourhood's,
degrees, measured on the mesh alone; the intact surface's at the same faces beside it),
the area-weighted RMS distance to the intact mesh (``surface``), manifold3d's verdict,
and seconds.  For blend_ga with a template: the rank correlation (Spearman) between
fitness and the patch's quality over the optimiser's first and last populations; for the
point blend (blend_ga without a template) the same per stretching step, on the quality of
the new synthetic points each creature makes, averaged over the steps.  One process, same
holes, this machine.

    .venv/bin/python benchmarks/restore.py --noise [--json OUT]

The figures' own noise, against which a change to them is judged: the hole RMS and
surface RMS of each method on the analytic cases and the molar (1) over seeds 0-4 (the
seeded methods: the naive RBF's point subset, the optimiser), (2) with the whole case
(damaged solid, drill, cusp model and reference) translated by a fraction of a voxel
(0; 0.25, 0, 0; 0.5, 0.5, 0; 0.33, 0.17, 0.41; 0.71, 0.29, 0.6 voxels): the same
object, other samples and triangles.  Standard deviation and range of each.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

import volcsg
from volcsg.restoration.fill import surface_samples
from volcsg.meshing.mesh import Mesh
from volcsg.restoration.measures import mesh_folds, roughness
from volcsg.scene import load_scene

from fill import meshlab as meshlab_fill      # benchmarks/fill.py: the same MeshLab calls

ROOT = Path(__file__).resolve().parent.parent
METHODS = ("naive_rbf", "csrbf", "blend", "blend_ga")
CASES = ("molar", "sphere", "torus", "ellipsoid", "molar_template", "molar_template_new")


def template_cases():
    """Patient/library molar pairs: the shipped scene's, and one the defaults never saw."""
    sc = load_scene(ROOT / "scenes" / "molar_from_template.toml")
    o = sc.objects
    out = {"molar_template": dict(damaged=o["damaged"], region=o["drill"], s2=None, reference=o["patient"],
                                  template=o["library"], h=10.0 / 256, control_points=20, generations=200)}
    patient = volcsg.models.molar(cusp_height=1.5, fissure_depth=1.0)
    library = (volcsg.models.molar(cusp_height=1.85, fissure_depth=0.75).scale(0.98)
               .rotate((-0.3, 0.2, 1.0), -4.0, about=(0.0, 0.0, 3.0)).translate((-0.12, 0.18, -0.04)))
    d = volcsg.drill(entry=(-1.5, 1.5, 9.0), direction=(0, 0, -1), diameter=2.4, depth=5.0, tip="ball")
    out["molar_template_new"] = dict(damaged=patient - d, region=d, s2=None, reference=patient, template=library,
                                     h=10.0 / 256, control_points=20, generations=200)
    return out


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
    out.update(template_cases())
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
        extra = {k: c[k] for k in ("template", "generations") if k in c}
        for method in (("csrbf", "blend", "blend_ga") if "template" in c else METHODS):
            r = volcsg.restore(c["damaged"], c["region"], s2=c["s2"], method=method, voxel_size=c["h"],
                               reference=c["reference"], control_points=c["control_points"], **extra)
            rep = r.report                      # a RestorationReport
            hm, hr = hole_errors(r.mesh, c["region"], c["reference"])
            tm = rep.template or {}
            row = {"case": name, "method": method + (" +template" if tm and not tm["ignored"] else ""),
                   "hole_max": hm, "hole_rms": hr,
                   "surface_rms": rep.hole_surface_rms, "top_error": rep.top_error,
                   "roughness": rep.roughness_deg["mean"], "roughness_p99": rep.roughness_deg["p99"],
                   "roughness_reference": rep.roughness_reference_deg["mean"],
                   "rim_angle_max_deg": rep.rim_angle_max_deg,
                   "rim_angle_max_reference_deg": rep.rim_angle_max_reference_deg,
                   "folds": rep.folds, "valid": rep.valid, "genus": rep.genus,
                   "seconds": rep.seconds, "fitness_initial": rep.fitness_initial,
                   "fitness_final": rep.fitness_final, "rank_correlation": rep.rank_correlation}
            rows.append(row)
            _say(row)
        for which in ("close_holes", "poisson"):
            m, secs = meshlab(c["damaged"], c["region"], c["h"], which)
            hm, hr = hole_errors(m, c["region"], c["reference"])
            rep = volcsg.validate(m)
            rough = roughness(m, c["region"], c["h"])
            row = {"case": name, "method": f"meshlab {which}", "hole_max": hm, "hole_rms": hr,
                   "surface_rms": None, "top_error": None,
                   "roughness": float(rough.mean()) if len(rough) else None,
                   "roughness_p99": float(np.percentile(rough, 99)) if len(rough) else None,
                   "roughness_reference": None,
                   "rim_angle_max_deg": None, "folds": mesh_folds(m, c["region"], c["h"]),
                   "valid": rep.ok, "genus": rep.genus, "seconds": secs}
            rows.append(row)
            _say(row)
    return rows


def _say(r):
    f = (lambda x, k: "   -  " if x is None else f"{x:{k}}")
    print(f"{r['case']:18} {r['method']:20} hole max {f(r['hole_max'], '.4f')} rms {f(r['hole_rms'], '.4f')} "
          f"surface {f(r['surface_rms'], '.4f')}  rough {f(r['roughness'], '5.2f')} "
          f"(intact {f(r['roughness_reference'], '4.2f')}) p99 {f(r['roughness_p99'], '5.1f')}  "
          f"rim {f(r['rim_angle_max_deg'], '5.1f')} deg  top {f(r['top_error'], '+.3f')}  folds {r['folds']:4d}  "
          f"valid={r['valid']} genus={r['genus']}  {r['seconds']:6.2f} s", flush=True)
    if r.get("rank_correlation"):
        print(f"{'':18} fitness vs quality, Spearman: {r['rank_correlation']}", flush=True)


NOISE_SHIFTS = ((0, 0, 0), (0.25, 0, 0), (0.5, 0.5, 0), (0.33, 0.17, 0.41), (0.71, 0.29, 0.6))


def noise(names=("molar", "torus", "sphere", "ellipsoid")):
    """The hole and surface RMS of each method over seeds 0-4 (the seeded methods) and
    over sub-voxel translations of the whole case (the deterministic ones too)."""
    rows = []
    all_cases = cases()
    for name in names:
        c = all_cases[name]
        for method in METHODS:
            for kind, runs in (("seed", [(s, (0, 0, 0)) for s in range(5)] if method in ("naive_rbf", "blend_ga") else []),
                               ("shift", [(0, s) for s in NOISE_SHIFTS])):
                if not runs:
                    continue
                got = []
                for seed, shift in runs:
                    t = tuple(float(x) * c["h"] for x in shift)
                    moved = {k: (None if c[k] is None else c[k].translate(t)) for k in ("damaged", "region", "s2", "reference")}
                    r = volcsg.restore(moved["damaged"], moved["region"], s2=moved["s2"], method=method,
                                       voxel_size=c["h"], reference=moved["reference"],
                                       control_points=c["control_points"], seed=seed)
                    got.append((hole_errors(r.mesh, moved["region"], moved["reference"])[1], r.report.hole_surface_rms))
                a = np.array(got)
                row = {"case": name, "method": method, "over": kind, "hole_rms": a[:, 0].tolist(),
                       "surface_rms": a[:, 1].tolist(), "hole_rms_std": float(a[:, 0].std(ddof=1)),
                       "hole_rms_range": float(np.ptp(a[:, 0])), "surface_rms_std": float(a[:, 1].std(ddof=1))}
                rows.append(row)
                print(f"{name:10} {method:10} over {kind:5}: hole RMS {' '.join(f'{x:.4f}' for x in a[:, 0])}  "
                      f"std {row['hole_rms_std']:.4f} range {row['hole_rms_range']:.4f}; surface RMS std "
                      f"{row['surface_rms_std']:.4f}", flush=True)
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--noise", action="store_true",
                    help="the figures' noise over seeds and sub-voxel translations instead of the table")
    args = ap.parse_args()
    rows = noise() if args.noise else run(args.cases)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
