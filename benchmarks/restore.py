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

    .venv/bin/python benchmarks/restore.py --family N [--json OUT]

The defect families on the synthetic molar (scenes/drilled_molar.toml's drill, the tilted
wall drill of molar_wall_defect.toml, the plane cut of molar_lost_cusp.toml, the
occlusal-proximal box of molar_box_cavity.toml), each filled by CSRBF and the point blend
(with and without the optimiser), and from models: the mirrored twin and N library molars
drawn with proportions +-5 % per axis, cusp heights +-0.3 mm, turned up to 8 degrees and
shifted up to 0.3 mm (``library_family``).  Per defect and method: median and worst hole
RMS (area-weighted distance to the intact mesh inside the region), its ratio to the CSRBF
fill's, the cusp tip's error, roughness over the intact surface's, folds and seconds.

    .venv/bin/python benchmarks/restore.py --real [--json OUT] [--plot PNG] [--defects ...]

Real teeth (``../shared/data/teeth``, one patient's CBCT molars; skipped with a message
when absent, see benchmarks/teeth.py): the crown of tooth 19 (7.5 mm below its occlusal
end, cut flat) restored for every defect family (the paper's drill, the tilted wall
drill, a lost cusp, an occlusal-proximal box) at 1/256 of the crown by naive RBF, CSRBF,
blend, blend + GA, blend + GA from the mirrored contralateral molar 30, the second molar
18 and the mirrored 31, and by ``method="auto"`` over all of them.  Per run: the true hole
RMS (area-weighted distance to the intact crown inside the region), the predicted error
(from hidden surviving surface, no reference), roughness over the intact crown's,
components, seconds; per defect, auto's choice against the best single candidate and
the CSRBF fill; over all, Spearman's rank correlation of predicted with true error.

    .venv/bin/python benchmarks/restore.py --voxels [--json OUT] [--defects ...]

The same real crown's drill and wall restored by CSRBF and the point blend at 0.9, 0.95,
1, 1.05 and 1.1 times its voxel size (1/256 of the crown), the crown's level set built at
each voxel size (what a scene's mesh object now gets) and at a fixed 0.04 mm: the true
hole RMS and the predicted error at each, and their spread over the five.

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
import math
from pathlib import Path

import numpy as np

import volcsg
from volcsg.io.jsonsafe import dumps_strict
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
                               reference=c["reference"], control_points=c["control_points"],
                               field_base=FIELD_BASE, **extra)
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


DEFECT_SCENES = {"drill": ("drilled_molar", "drill"), "wall": ("molar_wall_defect", "drill"),
                 "lost_cusp": ("molar_lost_cusp", "fracture"), "box": ("molar_box_cavity", "box")}


def library_family(count, seed=0):
    """``count`` library molars of the patient's kind (the default synthetic molar), each
    with its own proportions (+-5 % per axis), cusp heights (+-0.3 mm, smooth bumps),
    turn (up to 8 degrees about a random axis through the crown) and shift (up to
    0.3 mm), and the parameters that made them."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        stretch = 1.0 + rng.uniform(-0.05, 0.05, 3)
        offsets = rng.uniform(-0.3, 0.3, 4)
        axis = rng.normal(size=3)
        degrees = float(rng.uniform(-8.0, 8.0))
        shift = rng.normal(size=3)
        shift *= rng.uniform(0.0, 0.3) / np.linalg.norm(shift)
        shape = (volcsg.models.molar(cusp_offsets=offsets).scale(stretch)
                 .rotate(axis, degrees, about=(0.0, 0.0, 3.0)).translate(shift))
        out.append((shape, {"stretch": stretch.tolist(), "cusp_offsets": offsets.tolist(),
                            "axis": axis.tolist(), "degrees": degrees, "shift": shift.tolist()}))
    return out


def family(count=6, defects=tuple(DEFECT_SCENES), h=10.0 / 256):
    """Every defect family on the synthetic molar x each method, the template methods
    over a family of ``count`` library molars and the mirrored twin (the patient's own
    shape, misplaced by 3 degrees and 0.15 mm: a contralateral tooth mirrored)."""
    patient = volcsg.models.molar()
    twin = patient.rotate((0.3, -0.2, 1.0), 3.0, about=(0.0, 0.0, 3.0)).translate((0.1, -0.1, 0.05))
    libs = library_family(count)
    rows = []
    for name in defects:
        scene, obj = DEFECT_SCENES[name]
        region = load_scene(ROOT / "scenes" / f"{scene}.toml").objects[obj]
        damaged = patient - region
        runs = [(m, None, None) for m in ("csrbf", "blend", "blend_ga")]
        runs += [("blend_ga", twin, "twin")]
        runs += [(m, lib, f"library {i}") for i, (lib, _) in enumerate(libs) for m in ("blend", "blend_ga")]
        for method, template, which in runs:
            try:
                r = volcsg.restore(damaged, region, method=method, voxel_size=h, reference=patient,
                                   template=template, control_points=20, generations=40, field_base=FIELD_BASE)
            except volcsg.TemplateError as e:
                rows.append({"defect": name, "method": method, "model": which, "refused": str(e)})
                print(f"{name:10} {method:9} {which or '':11} refused: {e}", flush=True)
                continue
            rep = r.report
            al = (rep.template or {}).get("alignment") or {}
            row = {"defect": name, "method": method, "model": which,
                   "hole_rms": rep.hole_surface_rms, "hole_max": rep.hole_surface_max,
                   "top_error": rep.top_error, "roughness": rep.roughness_deg["mean"],
                   "roughness_reference": rep.roughness_reference_deg["mean"], "folds": rep.folds,
                   "valid": rep.valid, "seconds": rep.seconds, "stages": al.get("stages")}
            rows.append(row)
            st = row["stages"] or {}
            reg = (f"  registration {st['similarity']['rms']:.3f} -> {st['affine']['rms']:.3f} -> "
                   f"{st['nonrigid']['rms_after']:.4f}" if st else "")
            print(f"{name:10} {method:9} {which or '':11} hole RMS {row['hole_rms']:.4f} max {row['hole_max']:.3f}  "
                  f"tip {row['top_error']:+.3f}  rough {row['roughness']:.3f} (intact {row['roughness_reference']:.3f})"
                  f"  folds {row['folds']}  {row['seconds']:.1f} s{reg}", flush=True)
    return {"voxel_size": h, "libraries": [p for _, p in libs], "rows": rows, "summary": family_summary(rows)}


def family_summary(rows):
    """Per defect and method (template runs over the library family pooled): median and
    worst hole RMS, its ratio to the CSRBF fill's on the same hole, |cusp tip error|,
    roughness over the intact surface's, folds, seconds."""
    out = []
    for name in dict.fromkeys(r["defect"] for r in rows):
        mine = [r for r in rows if r["defect"] == name and "refused" not in r]
        base = next((r["hole_rms"] for r in mine if r["method"] == "csrbf"), None)
        groups = {}
        for r in mine:
            kind = r["method"] + ("" if r["model"] is None else " +twin" if r["model"] == "twin" else " +library")
            groups.setdefault(kind, []).append(r)
        for kind, rs in groups.items():
            rms = np.array([r["hole_rms"] for r in rs])
            tip = np.abs([r["top_error"] for r in rs])
            rough = np.array([r["roughness"] / r["roughness_reference"] for r in rs])
            out.append({"defect": name, "method": kind, "runs": len(rs),
                        "refused": sum(1 for r in rows if r["defect"] == name and "refused" in r
                                       and kind.startswith(r["method"])),
                        "hole_rms_median": float(np.median(rms)), "hole_rms_worst": float(rms.max()),
                        "vs_csrbf_median": float(np.median(rms) / base), "vs_csrbf_worst": float(rms.max() / base),
                        "tip_median": float(np.median(tip)), "tip_worst": float(tip.max()),
                        "roughness_ratio_median": float(np.median(rough)), "roughness_ratio_worst": float(rough.max()),
                        "folds_worst": int(max(r["folds"] for r in rs)),
                        "seconds_worst": float(max(r["seconds"] for r in rs))})
    print(f"\n{'defect':10} {'method':18} runs  hole RMS median / worst (x CSRBF)     tip median / worst  "
          f"rough/intact median / worst  folds  worst s")
    for r in out:
        print(f"{r['defect']:10} {r['method']:18} {r['runs']:4}  {r['hole_rms_median']:.4f} / {r['hole_rms_worst']:.4f} "
              f"({r['vs_csrbf_median']:.2f} / {r['vs_csrbf_worst']:.2f})   {r['tip_median']:.3f} / {r['tip_worst']:.3f}"
              f"        {r['roughness_ratio_median']:.2f} / {r['roughness_ratio_worst']:.2f}           "
              f"{r['folds_worst']:3}  {r['seconds_worst']:5.1f}")
    return out


def family_plot(result, path):
    """``path`` (PNG): each defect's hole RMS per method, one dot per run (the template
    methods one per library molar), log scale."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for r in result["rows"] if "refused" not in r]
    defects = list(dict.fromkeys(r["defect"] for r in rows))
    kinds = ["csrbf", "blend", "blend_ga", "blend +library", "blend_ga +library", "blend_ga +twin"]
    fig, axes = plt.subplots(1, len(defects), figsize=(3.2 * len(defects), 3.6), dpi=110, sharey=True,
                             squeeze=False)
    for ax, name in zip(axes[0], defects):
        for i, kind in enumerate(kinds):
            ys = [r["hole_rms"] for r in rows if r["defect"] == name and
                  r["method"] + ("" if r["model"] is None else " +twin" if r["model"] == "twin" else " +library") == kind]
            ax.plot(np.full(len(ys), i) + np.linspace(-0.15, 0.15, len(ys)) if len(ys) > 1 else [i] * len(ys),
                    ys, "o", ms=4, color=f"C{i}")
        ax.set_yscale("log")
        ax.set_xticks(range(len(kinds)), kinds, rotation=60, ha="right", fontsize=7)
        ax.set_title(name.replace("_", " "), fontsize=10)
        ax.grid(alpha=0.3, which="both", axis="y")
    axes[0, 0].set_ylabel("hole RMS (mm)")
    fig.suptitle(f"Restoring the synthetic molar: {len(result['libraries'])} library molars per defect "
                 f"(voxel {result['voxel_size']:.4g} mm)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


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


def real(defects=None):
    """Tooth 19 of ``../shared/data/teeth`` for every defect family, each candidate and auto."""
    from scipy.stats import spearmanr

    import teeth

    missing = teeth.available()
    if missing:
        print(f"skipped: {missing}")
        return None
    patient, _ = teeth.crown(teeth.PATIENT)
    marks = teeth.landmarks(teeth.PATIENT)
    h = float(np.ptp(np.array(patient.bounds), axis=0).max()) / 256
    models = {name: teeth.crown(t, mirror)[0] for name, (t, mirror) in teeth.MODELS.items()}
    rows = []
    for name in defects or teeth.DEFECTS:
        region = teeth.defect(name, marks)
        damaged = patient - region
        runs = [(m, None) for m in METHODS] + [("blend_ga", n) for n in models] + [("auto", None)]
        for method, model in runs:
            kw = {"templates": models if method == "auto" else {model: models[model]} if model else None}
            try:
                r = volcsg.restore(damaged, region, method=method, voxel_size=h, reference=patient,
                                   field_base=FIELD_BASE, **kw)
            except volcsg.TemplateError as e:
                rows.append({"defect": name, "candidate": f"{method} + {model}", "refused": str(e)})
                print(f"{name:10} {method} + {model}: refused: {e}", flush=True)
                continue
            rep = r.report
            row = {"defect": name, "candidate": r.method if method != "auto" else "auto", "chosen": rep.chosen,
                   "hole_rms": rep.hole_surface_rms, "hole_max": rep.hole_surface_max,
                   "predicted_rms": (rep.predicted_error or {}).get("rms"),
                   "predicted_max": (rep.predicted_error or {}).get("max"),
                   "roughness_ratio": (None if rep.roughness_deg["mean"] is None else      # no face inside
                                       rep.roughness_deg["mean"] / rep.roughness_reference_deg["mean"]),
                   "components": rep.components, "valid": rep.valid, "seconds": rep.seconds,
                   "ranking": rep.ranking,
                   # the optimiser's fitness against the truth over its last population
                   # (Spearman; the point blend's averaged over its steps): does a fitter
                   # creature make a patch nearer the intact crown?
                   "fitness_vs_truth": ((rep.rank_correlation or {}).get("last") or {}).get("hole_rms")}
            rows.append(row)
            print(f"{name:10} {row['candidate']:24} hole RMS {row['hole_rms']:.4f}  predicted "
                  f"{row['predicted_rms'] if row['predicted_rms'] is None else round(row['predicted_rms'], 4)}  "
                  f"rough x{row['roughness_ratio'] or float('nan'):.2f}  components {row['components']}  valid={row['valid']}  "
                  f"{row['seconds']:.1f} s" + (f"  chose {rep.chosen}" if rep.chosen else "")
                  + ("" if row["fitness_vs_truth"] is None else
                     f"  fitness vs true error, Spearman {row['fitness_vs_truth']:+.2f}"), flush=True)
    return real_summary(h, rows)


FIELD_BASE = 0            # every restoration's field_base= (--field-base)


def voxels(defects=None, factors=(0.9, 0.95, 1.0, 1.05, 1.1), methods=("csrbf", "blend")):
    """The real molar's restorations at 0.9-1.1x its voxel size: the crown's level set
    built at each voxel size (what a scene's mesh object gets) and at one fixed voxel
    size (its own lattice, resampled); hole RMS and predicted error of each, and their
    spread (max - min over the median)."""
    import teeth

    missing = teeth.available()
    if missing:
        print(f"skipped: {missing}")
        return None
    truth, _ = teeth.crown(teeth.PATIENT)                 # 1/256's voxel (0.04 mm): one truth for all
    marks = teeth.landmarks(teeth.PATIENT)
    h0 = float(np.ptp(np.array(truth.bounds), axis=0).max()) / 256
    rows = []
    for lattice in ("at the voxel size", "fixed 0.04"):
        for f in factors:
            h = h0 * f
            patient, _ = teeth.crown(teeth.PATIENT, voxel_size=h if lattice != "fixed 0.04" else 0.04)
            for name in defects or ("drill", "wall"):
                region = teeth.defect(name, marks)
                for method in methods:
                    r = volcsg.restore(patient - region, region, method=method, voxel_size=h, reference=truth,
                                       field_base=FIELD_BASE,
                                       predict=True)
                    rep = r.report
                    rows.append({"lattice": lattice, "factor": f, "voxel_size": h, "defect": name, "method": method,
                                 "hole_rms": rep.hole_surface_rms, "predicted_rms": rep.predicted_error["rms"],
                                 "seconds": rep.seconds})
                    print(f"level set {lattice:17} x{f:.2f} ({h:.4f}) {name:6} {method:6} hole RMS "
                          f"{rep.hole_surface_rms:.4f}  predicted {rep.predicted_error['rms']:.4f}  "
                          f"{rep.seconds:.1f} s", flush=True)
    summary = []
    for lattice in dict.fromkeys(r["lattice"] for r in rows):
        for name in dict.fromkeys(r["defect"] for r in rows):
            for method in methods:
                mine = [r for r in rows if (r["lattice"], r["defect"], r["method"]) == (lattice, name, method)]
                true, pred = (np.array([r[k] for r in mine]) for k in ("hole_rms", "predicted_rms"))
                summary.append({"lattice": lattice, "defect": name, "method": method,
                                "true_spread": float(np.ptp(true) / np.median(true)),
                                "predicted_spread": float(np.ptp(pred) / np.median(pred)),
                                "true_range": [float(true.min()), float(true.max())]})
                print(f"level set {lattice:17} {name:6} {method:6} hole RMS {true.min():.4f}-{true.max():.4f} "
                      f"(spread {summary[-1]['true_spread']:.0%} of the median), predicted spread "
                      f"{summary[-1]['predicted_spread']:.0%}  (target 15 %)")
    return {"voxel_size": h0, "factors": list(factors), "field_base": FIELD_BASE, "rows": rows, "summary": summary}


def real_summary(h, rows):
    """The per-defect summary of :func:`real`'s rows and the rank correlation, printed.
    A candidate whose fill has no face in the hole (hole RMS NaN) is left out of the
    correlations and said."""
    from scipy.stats import spearmanr

    for r in rows:
        if r.get("hole_rms") is not None and not math.isfinite(r["hole_rms"]):
            print(f"{r['defect']:10} {r['candidate']}: no face of its fill in the hole; left out of the figures")
    singles = [r for r in rows if "refused" not in r and r["candidate"] != "auto" and r["predicted_rms"] is not None
               and math.isfinite(r["hole_rms"])]
    rho = float(spearmanr([r["predicted_rms"] for r in singles], [r["hole_rms"] for r in singles])[0])
    summary = []
    for name in dict.fromkeys(r["defect"] for r in rows):
        mine = [r for r in singles if r["defect"] == name]
        auto = next((r for r in rows if r["defect"] == name and r["candidate"] == "auto"), None)
        best = min(mine, key=lambda r: r["hole_rms"])
        base = next(r["hole_rms"] for r in mine if r["candidate"] == "csrbf")
        within = float(spearmanr([r["predicted_rms"] for r in mine], [r["hole_rms"] for r in mine])[0])
        summary.append({"defect": name, "auto": auto and auto["chosen"], "auto_rms": auto and auto["hole_rms"],
                        "auto_seconds": auto and auto["seconds"], "best": best["candidate"],
                        "best_rms": best["hole_rms"], "csrbf_rms": base, "rank_correlation": within})
        print(f"{name:10} auto chose {summary[-1]['auto']} {summary[-1]['auto_rms']:.4f} "
              f"({summary[-1]['auto_rms'] / best['hole_rms']:.2f}x the best, {best['candidate']} {best['hole_rms']:.4f}; "
              f"{summary[-1]['auto_rms'] / base:.2f}x CSRBF {base:.4f}) in {summary[-1]['auto_seconds']:.1f} s; "
              f"predicted vs true rank correlation {within:.2f}")
    print(f"predicted vs true error, Spearman over {len(singles)} candidates x defects: {rho:.3f}")
    ga = [r["fitness_vs_truth"] for r in rows if r.get("fitness_vs_truth") is not None]
    if ga:
        print(f"the optimiser's fitness vs the true hole error over its last population, Spearman: "
              f"median {np.median(ga):+.2f}, range {min(ga):+.2f} .. {max(ga):+.2f} over {len(ga)} runs")
    return {"voxel_size": h, "rows": rows, "summary": summary, "rank_correlation": rho,
            "fitness_vs_truth": ga}


def real_plot(result, path):
    """``path`` (PNG): predicted against true hole RMS of every candidate on every
    defect (log-log), auto's choice ringed."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for r in result["rows"] if "refused" not in r and r["predicted_rms"] is not None]
    defects = list(dict.fromkeys(r["defect"] for r in rows))
    fig, ax = plt.subplots(figsize=(6.4, 4.8), dpi=110)
    for i, name in enumerate(defects):
        mine = [r for r in rows if r["defect"] == name and r["candidate"] != "auto"]
        ax.scatter([r["predicted_rms"] for r in mine], [r["hole_rms"] for r in mine], color=f"C{i}", s=22,
                   label=name.replace("_", " "))
        auto = next((r for r in rows if r["defect"] == name and r["candidate"] == "auto"), None)
        if auto:
            ax.scatter([auto["predicted_rms"]], [auto["hole_rms"]], s=140, facecolors="none", edgecolors=f"C{i}")
    lo = min(min(r["predicted_rms"], r["hole_rms"]) for r in rows) * 0.8
    hi = max(max(r["predicted_rms"], r["hole_rms"]) for r in rows) * 1.25
    ax.plot([lo, hi], [lo, hi], color="0.7", lw=1, zorder=0)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("predicted error: RMS on hidden surviving surface (mm)")
    ax.set_ylabel("true hole RMS against the intact crown (mm)")
    ax.set_title(f"Real molar 19, 7 candidates x {len(defects)} defects (ringed: auto's choice); "
                 f"Spearman {result['rank_correlation']:.2f}", fontsize=9)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--noise", action="store_true",
                    help="the figures' noise over seeds and sub-voxel translations instead of the table")
    ap.add_argument("--family", type=int, default=None, metavar="N",
                    help="the defect families x N library molars (and the mirrored twin) instead of the table")
    ap.add_argument("--real", action="store_true",
                    help="the real molar of ../shared/data/teeth, every defect, candidate and auto")
    ap.add_argument("--voxels", action="store_true",
                    help="the real molar's drill and wall restored at 0.9-1.1x its voxel size (the figures' stability)")
    ap.add_argument("--defects", nargs="+", default=None, help="with --real or --voxels: the defects to run")
    ap.add_argument("--plot", type=Path, default=None, help="with --family or --real: a PNG of the figures")
    ap.add_argument("--field-base", type=int, default=0, metavar="N",
                    help="restore(field_base=N) in every restoration: a global base under the field")
    args = ap.parse_args()
    global FIELD_BASE
    FIELD_BASE = args.field_base
    if args.voxels:
        rows = voxels(args.defects)
        if rows is None:
            return
    elif args.real:
        rows = real(args.defects)
        if rows is None:
            return
        if args.plot:
            real_plot(rows, args.plot)
    else:
        rows = noise() if args.noise else family(args.family) if args.family else run(args.cases)
    if args.json:
        args.json.write_text(dumps_strict(rows, indent=2))          # NaN -> null, said beside
    if args.plot and args.family:
        family_plot(rows, args.plot)


if __name__ == "__main__":
    main()
