"""Hole filling against MeshLab's fillers on shapes whose intact surface is known.

    .venv/bin/python benchmarks/fill.py [--quick] [--json OUT] [--png OUT.png] [--config k=v ...]
    .venv/bin/python benchmarks/fill.py --small [--json OUT]    # volcsg fill vs Poisson, a process each

Each case meshes an analytic solid (volcsg, voxel 0.02), cuts a hole into it and
fills it with: ``volcsg fill`` (the default ``mode="patch"``: the input kept, the hole
patched on the multi-level CSRBF field), the same field remeshed whole
(``mode="remesh"``, what ``volcsg fill`` did before issue 14), the patch on volcsg's
global RBF baseline, pymeshlab ``meshing_close_holes`` and pymeshlab
``generate_surface_reconstruction_screened_poisson`` (depth 8).  Errors are measured on
200k area-weighted samples of each output surface against the exact surface: inside
the hole (max and RMS) and away from it (RMS); ``away_hd`` is the Hausdorff distance
between the output and the input away from the hole (both ways, over the vertices
more than 3 voxels from the rim), in voxels; ``genus`` is the output's and ``valid``
manifold3d's verdict.  The ``figure`` case (:func:`figure`) stands for a character
scan: several components, a thin open tube, a speck; it reports genus, components,
specks and the shape of the tube's closed tip.
"""
from __future__ import annotations

import argparse
import json
import time
import warnings
from pathlib import Path

import numpy as np

import volcsg
from volcsg.restoration.fill import distance_away_from_holes, distance_to, fill_mesh, surface_samples
from volcsg.restoration.holes import compact
from volcsg.meshing.topology import boundary_loops
from volcsg.meshing.mesh import Mesh

R_TORUS, r_TORUS = 1.0, 0.35
RADII = np.array([1.0, 0.7, 0.5])


def ellipsoid_foot(p):
    """Nearest point on the ellipsoid of radii ``RADII`` (Newton iterations on the
    foot-point equation).

    Parameters
    ----------
    p : (N, 3) ndarray
        Points, world units.

    Returns
    -------
    (N, 3) ndarray
        Their nearest points on the ellipsoid.
    """
    q = np.abs(p)
    t = np.zeros(len(p))
    r2 = RADII ** 2
    for _ in range(60):  # solve sum (r_i q_i / (t + r_i^2))^2 = 1 for t (Eberly)
        d = t[:, None] + r2
        g = np.sum((RADII * q / d) ** 2, axis=1) - 1
        dg = -2 * np.sum((RADII * q) ** 2 / d ** 3, axis=1)
        t = np.maximum(t - g / dg, -r2.min() + 1e-12)
    return np.sign(p) * r2 * q / (t[:, None] + r2)


def sphere_foot(p):
    """Nearest point on the unit sphere.

    Parameters
    ----------
    p : (N, 3) ndarray
        Points (not the centre), world units.

    Returns
    -------
    (N, 3) ndarray
        Their nearest points on the sphere.
    """
    return p / np.linalg.norm(p, axis=1, keepdims=True)


def torus_foot(p):
    """Nearest point on the torus of radii ``R_TORUS``, ``r_TORUS`` about z.

    Parameters
    ----------
    p : (N, 3) ndarray
        Points (off the z axis and the ring), world units.

    Returns
    -------
    (N, 3) ndarray
        Their nearest points on the torus.
    """
    rho = np.hypot(p[:, 0], p[:, 1])
    ring = np.column_stack([p[:, 0] / rho * R_TORUS, p[:, 1] / rho * R_TORUS, np.zeros(len(p))])
    d = p - ring
    return ring + r_TORUS * d / np.linalg.norm(d, axis=1, keepdims=True)


BOX = np.array([1.6, 1.2, 1.0])


def box_foot(p):
    """Nearest point on the surface of the box of edges ``BOX`` about the origin.

    Parameters
    ----------
    p : (N, 3) ndarray
        Points, world units.

    Returns
    -------
    (N, 3) ndarray
        Their nearest points on the box's surface.
    """
    half = BOX / 2
    q = np.clip(p, -half, half)
    inside = np.all(np.abs(p) < half, axis=1)
    k = np.argmin(half - np.abs(p[inside]), axis=1)
    qi = q[inside]
    qi[np.arange(len(k)), k] = np.sign(p[inside][np.arange(len(k)), k]) * half[k]
    q[inside] = qi
    return q


# case -> (solid, hole predicate on points of the true surface, nearest point on the true surface)
CASES = {
    "sphere_cap": (volcsg.sphere(1.0), lambda f: f[:, 2] > 0.6, sphere_foot),
    "torus_patch": (volcsg.torus(R_TORUS, r_TORUS),
                    lambda f: (np.abs(np.arctan2(f[:, 1], f[:, 0])) < np.radians(35))
                    & (np.hypot(f[:, 0], f[:, 1]) > R_TORUS), torus_foot),
    "ellipsoid_cusp": (volcsg.ellipsoid(RADII), lambda f: f[:, 2] > 0.3, ellipsoid_foot),
    "box_face": (volcsg.box(BOX), lambda f: (np.abs(f[:, 0]) < 0.4) & (np.abs(f[:, 1]) < 0.3)
                 & (f[:, 2] > BOX[2] / 2 - 1e-9), box_foot),
}


def holed(case, h=0.02):
    """The case's solid meshed at voxel ``h`` with its hole cut out.

    Parameters
    ----------
    case : str
        A key of ``CASES``.
    h : float
        Voxel size, world units.

    Returns
    -------
    holey : Mesh
        The mesh without the faces whose centres' feet lie in the hole (and without
        the vertices only they used).
    whole : Mesh
        The intact mesh.
    """
    shape, in_hole, foot = CASES[case]
    m = volcsg.mesh(volcsg.sample(shape, h))
    c = m.vertices[m.faces].mean(axis=1)
    return compact(m.vertices, m.faces[~in_hole(foot(c))]), m


def errors(case, mesh):
    """Distance from 200k area-weighted samples of ``mesh`` to the case's exact surface.

    Parameters
    ----------
    case : str
        A key of ``CASES``.
    mesh : Mesh
        A filled mesh.

    Returns
    -------
    dict
        ``hole_max``, ``hole_rms`` (inside the hole; None when no sample falls there)
        and ``away_rms`` (outside it), world units.
    """
    _, in_hole, foot = CASES[case]
    p, _ = surface_samples(mesh, 200000, seed=3)
    f = foot(p)
    d = np.linalg.norm(p - f, axis=1)
    hole = in_hole(f)
    out = {"hole_max": float(d[hole].max()) if hole.any() else None,
           "hole_rms": float(np.sqrt(np.mean(d[hole] ** 2))) if hole.any() else None,
           "away_rms": float(np.sqrt(np.mean(d[~hole] ** 2)))}
    return out


def meshlab(mesh, which):
    """Fill ``mesh`` with one of MeshLab's fillers (pymeshlab).

    Parameters
    ----------
    mesh : Mesh
        The mesh with a hole.
    which : {"close_holes", "poisson"}
        ``meshing_close_holes``, or screened Poisson reconstruction at depth 8.

    Returns
    -------
    Mesh
        The filled mesh.
    float
        The filler's seconds.
    """
    import pymeshlab
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(mesh.vertices, mesh.faces.astype(np.int32)))
    ms.meshing_remove_unreferenced_vertices()
    t = time.perf_counter()
    if which == "close_holes":
        ms.meshing_close_holes(maxholesize=1000000)
    else:
        ms.generate_surface_reconstruction_screened_poisson(depth=8, preclean=True)
    secs = time.perf_counter() - t
    cm = ms.current_mesh()
    return Mesh(cm.vertex_matrix(), cm.face_matrix()), secs


METHODS = ("volcsg patch", "volcsg remesh", "volcsg global", "meshlab close_holes", "meshlab poisson")
H = 0.02          # the cases' voxel size, world units


def away_hausdorff(out, holey):
    """The Hausdorff distance between ``out`` and ``holey`` away from the hole, in voxels.

    Parameters
    ----------
    out : Mesh
        A filled mesh.
    holey : Mesh
        The input, with its hole.

    Returns
    -------
    float
        The larger of: the distance from ``out``'s vertices more than 3 voxels from the
        rim to ``holey`` (:func:`volcsg.restoration.fill.distance_away_from_holes`), and
        the distance from ``holey``'s vertices more than 3 voxels from the rim to
        ``out`` (but those of specks, components under 32 faces, which a fill may
        drop); in units of :data:`H`.
    """
    from scipy.spatial import cKDTree
    from volcsg.meshing.topology import components
    loops = boundary_loops(holey)
    lab = components(holey)
    small = np.bincount(lab)[lab] < 32
    speck = np.zeros(len(holey.vertices), dtype=bool)
    speck[holey.faces[small].reshape(-1)] = True
    # which output vertices are the fill's: judged against the input without its specks
    # (a patch's nearest input point may be a speck), their distance to the whole input
    there = distance_away_from_holes(out, compact(holey.vertices, holey.faces[~small]), loops, H,
                                     dist=distance_to(out, holey))["hausdorff"]
    rim = holey.vertices[np.concatenate(loops)]
    far = cKDTree(rim).query(holey.vertices)[0] > 3 * H
    back = distance_to(holey, out)[far & ~speck].max()
    return float(max(there, back) / H)


def volcsg_fill(holey, method, config):
    """``fill_mesh`` as the benchmark runs it: ``method`` is a name of :data:`METHODS`."""
    kind = method.split()[1]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if kind == "remesh":
            return fill_mesh(holey, voxel_size=H, mode="remesh", fit_options=config)
        if kind == "global":
            return fill_mesh(holey, voxel_size=H, method="global")
        return fill_mesh(holey, voxel_size=H, fit_options=config)


def run(cases, config, methods=METHODS):
    """Fill every case with every method, printing a line per fill.

    Parameters
    ----------
    cases : sequence of str
        Keys of ``CASES``.
    config : dict
        More :func:`volcsg.fields.rbf.fit` options for the CSRBF fields.
    methods : sequence of str
        Names from ``METHODS``.

    Returns
    -------
    list of dict
        Per fill: ``case``, ``method``, ``seconds``, ``valid``, ``genus``, ``away_hd``
        (:func:`away_hausdorff`) and the :func:`errors`.
    """
    rows = []
    for case in cases:
        holey, _ = holed(case)
        for method in methods:
            if method.startswith("volcsg"):
                out, _, rep = volcsg_fill(holey, method, config)
                secs = rep.seconds["total"]
            else:
                out, secs = meshlab(holey, method.split()[1])
            e = errors(case, out)
            val = volcsg.validate(out)
            rows.append({"case": case, "method": method, "seconds": secs, "valid": val.ok, "genus": val.genus,
                         "away_hd": away_hausdorff(out, holey), **e})
            r = rows[-1]
            print(f"{case:15} {method:20} hole max {e['hole_max']:.4f} rms {e['hole_rms']:.4f} "
                  f"away rms {e['away_rms']:.5f} away_hd {r['away_hd']:.3f} vox  genus {r['genus']}  "
                  f"{secs:6.2f} s  valid={val.ok}", flush=True)
    return rows


TUBE_RADIUS, TUBE_END = 0.06, 2.0     # the figure's thin tube (3 voxels), cut open at x = TUBE_END


def figure():
    """A scan-like figure: a body with a hole, a thin open tube pushed into it, a speck.

    The body is the unit sphere without its cap ``z > 0.75``; the tube (radius
    :data:`TUBE_RADIUS`, its own component, as a scan's limb is) runs along x from
    inside the body and is cut open at ``x = TUBE_END``; the speck is a ball of radius
    0.015 (a few faces).  All meshed at voxel :data:`H`.

    Returns
    -------
    Mesh
    """
    def cut(shape, keep):
        m = volcsg.mesh(volcsg.sample(shape, H))
        c = m.vertices[m.faces].mean(axis=1)
        return compact(m.vertices, m.faces[keep(c)])
    parts = [cut(volcsg.sphere(1.0), lambda c: c[:, 2] < 0.75),
             cut(volcsg.cylinder(TUBE_RADIUS, 1.4, center=(1.5, 0, 0), axis=(1, 0, 0)), lambda c: c[:, 0] < TUBE_END),
             volcsg.mesh(volcsg.sample(volcsg.sphere(0.015, (0, 0, 1.6)), H))]
    at = np.cumsum([0] + [len(p.vertices) for p in parts])
    return Mesh(np.vstack([p.vertices for p in parts]), np.vstack([p.faces + o for p, o in zip(parts, at)]))


def run_figure(methods=METHODS, png=None):
    """Fill :func:`figure` with every method, printing a line per fill.

    Parameters
    ----------
    methods : sequence of str
        Names from ``METHODS``.
    png : Path, optional
        Also render the input and the fills of ``volcsg remesh`` and ``volcsg patch``.

    Returns
    -------
    list of dict
        Per fill: ``case`` ("figure"), ``method``, ``seconds``, ``valid``, ``genus`` (the
        surface genus summed over components; the input's is 0), ``components``,
        ``specks`` (components under 32 faces), ``tip_length`` and ``tip_radius`` (how
        far the closed tube reaches past its cut and from its axis near the tip, in tube
        radii: a flat cap is 0 and 1, a hemisphere 1 and 1) and ``away_hd``.
    """
    from volcsg.meshing.topology import components, surface_genus
    fig = figure()
    rows, shown = [], [("input", fig)]
    for method in methods:
        if method.startswith("volcsg"):
            out, _, rep = volcsg_fill(fig, method, {})
            secs = rep.seconds["total"]
        else:
            out, secs = meshlab(fig, method.split()[1])
        count = np.bincount(components(out))
        tip = out.vertices[out.vertices[:, 0] > TUBE_END - 2 * H]
        rows.append({"case": "figure", "method": method, "seconds": secs, "valid": volcsg.validate(out).ok,
                     "genus": surface_genus(out), "components": int(len(count)), "specks": int((count < 32).sum()),
                     "tip_length": float((tip[:, 0].max() - TUBE_END) / TUBE_RADIUS),
                     "tip_radius": float(np.hypot(tip[:, 1], tip[:, 2]).max() / TUBE_RADIUS),
                     "away_hd": away_hausdorff(out, fig)})
        r = rows[-1]
        print(f"figure          {method:20} genus {r['genus']} components {r['components']} specks {r['specks']} "
              f"tip {r['tip_length']:.2f} x {r['tip_radius']:.2f} radii  away_hd {r['away_hd']:.3f} vox  "
              f"{secs:6.2f} s  valid={r['valid']}", flush=True)
        if method in ("volcsg remesh", "volcsg patch"):
            label = "before: remesh" if method.endswith("remesh") else "now: patch"
            shown.append((f"{label} (genus {r['genus']})", out))
    if png is not None:
        from volcsg.io.preview import render
        render(sorted(shown, key=lambda p: ("input", "before", "now").index(p[0].split(":")[0])), png)
    return rows


POISSON_PROCESS = """
import sys, time
import pymeshlab
ms = pymeshlab.MeshSet()
ms.load_new_mesh(sys.argv[1])
t = time.perf_counter()
ms.generate_surface_reconstruction_screened_poisson(depth=8, preclean=True)
print(time.perf_counter() - t)
ms.save_current_mesh(sys.argv[2])
"""


def small_section(segments=(24, 100, 140), repeats=2):
    """``volcsg fill`` of small meshes (issue 12: <= 2x MeshLab's screened Poisson time,
    under 3 s) as a user runs it, a process per fill at the default voxel, against
    screened Poisson (depth 8) in a process of its own on the same file; the hole errors
    of both against the unit sphere.  The meshes are manifold3d's spheres of
    ``segments`` segments with the cap z > 0.6 cut off (their vertices lie on the
    sphere, their faces up to the polygon's sagitta inside it).

    Returns
    -------
    list of dict
        Per mesh and method: ``faces``, ``method``, ``seconds`` (the fastest of
        ``repeats`` process runs, wall clock), ``call_s`` (Poisson's own call), errors.
    """
    import subprocess
    import sys
    import tempfile

    import manifold3d as m3d

    # the console script a user runs (it leaves without the interpreter's finalization)
    script = Path(sys.executable).parent / "volcsg"
    command = [str(script)] if script.is_file() else [sys.executable, "-m", "volcsg.cli"]
    rows = []
    print("\nsmall meshes, a process per fill (volcsg fill at its default voxel; MeshLab's "
          "screened Poisson, depth 8):")
    with tempfile.TemporaryDirectory() as tmp:
        for seg in segments:
            s = m3d.Manifold.sphere(1.0, seg).to_mesh()
            v = np.asarray(s.vert_properties)[:, :3].astype(np.float64)
            f = np.asarray(s.tri_verts).astype(np.int64)
            holey = compact(v, f[v[f].mean(axis=1)[:, 2] < 0.6])
            src = Path(tmp) / f"sphere{seg}.ply"
            holey.save(src)
            runs = {"volcsg fill": [*command, "fill", str(src), "-o",
                                    str(Path(tmp) / "volcsg.ply"), "-q", "--report", str(Path(tmp) / "r.json")],
                    "meshlab poisson": [sys.executable, "-c", POISSON_PROCESS, str(src),
                                        str(Path(tmp) / "poisson.ply")]}
            got = {}
            for method, cmd in runs.items():
                best, call = np.inf, None
                for _ in range(repeats):
                    t = time.perf_counter()
                    r = subprocess.run(cmd, capture_output=True, text=True)
                    secs = time.perf_counter() - t
                    if r.returncode != 0:
                        raise SystemExit(f"{method} failed: {r.stderr[-800:]}")
                    if secs < best:
                        best = secs
                        call = float(r.stdout.split()[0]) if method.startswith("meshlab") else None
                out = volcsg.load_mesh(Path(tmp) / ("volcsg.ply" if method.startswith("volcsg") else "poisson.ply"))
                e = errors("sphere_cap", out)
                got[method] = best
                rows.append({"case": f"sphere{seg}", "faces": int(len(holey.faces)), "method": method,
                             "seconds": best, "call_s": call, "valid": volcsg.validate(out).ok, **e})
                print(f"  {len(holey.faces):6d} faces  {method:16} {best:5.2f} s"
                      + (f" (the call {call:.2f} s)" if call is not None else "              ")
                      + f"  hole max {e['hole_max']:.4f} rms {e['hole_rms']:.4f}  valid={rows[-1]['valid']}",
                      flush=True)
            print(f"  {len(holey.faces):6d} faces  volcsg / Poisson: x{got['volcsg fill'] / got['meshlab poisson']:.1f}"
                  "   (target <= x2, under 3 s)")
    return rows


def main():
    """The benchmark's command line (see the module's text)."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="the sphere case only")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--config", nargs="*", default=[], help="rbf.fit options (csrbf fields), key=value")
    ap.add_argument("--methods", nargs="*", default=list(METHODS))
    ap.add_argument("--cases", nargs="*", default=None, help=f"of {', '.join(CASES)}, figure")
    ap.add_argument("--png", type=Path, default=None, help="render the figure case's fills to this PNG")
    ap.add_argument("--small", action="store_true",
                    help="only the small meshes' volcsg fill against screened Poisson, a process each")
    a = ap.parse_args()
    if a.small:
        rows = small_section()
        if a.json:
            a.json.write_text(json.dumps(rows, indent=2))
        return
    config = {}
    for kv in a.config:
        k, v = kv.split("=")
        config[k] = float(v) if v.replace(".", "", 1).isdigit() else v
    cases = a.cases or (["sphere_cap"] if a.quick else list(CASES) + ["figure"])
    rows = run([c for c in cases if c != "figure"], config, a.methods)
    if "figure" in cases:
        rows += run_figure(a.methods, a.png)
    print("\nratios (MeshLab error / volcsg patch error inside the hole, > 1 means volcsg is better):")
    for case in dict.fromkeys(r["case"] for r in rows if r["case"] != "figure"):
        mine = next((r for r in rows if r["case"] == case and r["method"] == "volcsg patch"), None)
        if mine is None:
            continue
        for r in rows:
            if r["case"] == case and r["method"].startswith("meshlab"):
                print(f"  {case:15} {r['method']:20} rms x{r['hole_rms'] / mine['hole_rms']:.1f}, "
                      f"max x{r['hole_max'] / mine['hole_max']:.1f}")
    if a.json:
        a.json.write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
