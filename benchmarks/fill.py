"""Hole filling against MeshLab's fillers on shapes whose intact surface is known.

    .venv/bin/python benchmarks/fill.py [--quick] [--json OUT] [--config k=v ...]

Each case meshes an analytic solid (volcsg, voxel 0.02), cuts a hole into it and
fills it with: volcsg's multi-level CSRBF (``volcsg fill``), volcsg's global RBF
baseline, pymeshlab ``meshing_close_holes`` and pymeshlab
``generate_surface_reconstruction_screened_poisson`` (depth 8).  Errors are measured on
200k area-weighted samples of each output surface against the exact surface: inside
the hole (max and RMS) and away from it (RMS); ``valid`` is manifold3d's verdict.
"""
from __future__ import annotations

import argparse
import json
import time
import warnings
from pathlib import Path

import numpy as np

import volcsg
from volcsg.restoration.fill import fill_mesh, surface_samples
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


# case -> (solid, hole predicate on points of the true surface, nearest point on the true surface)
CASES = {
    "sphere_cap": (volcsg.sphere(1.0), lambda f: f[:, 2] > 0.6, sphere_foot),
    "torus_patch": (volcsg.torus(R_TORUS, r_TORUS),
                    lambda f: (np.abs(np.arctan2(f[:, 1], f[:, 0])) < np.radians(35))
                    & (np.hypot(f[:, 0], f[:, 1]) > R_TORUS), torus_foot),
    "ellipsoid_cusp": (volcsg.ellipsoid(RADII), lambda f: f[:, 2] > 0.3, ellipsoid_foot),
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
        The mesh without the faces whose centres' feet lie in the hole.
    whole : Mesh
        The intact mesh.
    """
    shape, in_hole, foot = CASES[case]
    m = volcsg.mesh(volcsg.sample(shape, h))
    c = m.vertices[m.faces].mean(axis=1)
    return Mesh(m.vertices, m.faces[~in_hole(foot(c))]), m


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


METHODS = ("volcsg csrbf", "volcsg global", "meshlab close_holes", "meshlab poisson")


def run(cases, config, methods=METHODS):
    """Fill every case with every method, printing a line per fill.

    Parameters
    ----------
    cases : sequence of str
        Keys of ``CASES``.
    config : dict
        More :func:`volcsg.fields.rbf.fit` options for ``volcsg csrbf``.
    methods : sequence of str
        Names from ``METHODS``.

    Returns
    -------
    list of dict
        Per fill: ``case``, ``method``, ``seconds``, ``valid`` and the :func:`errors`.
    """
    rows = []
    for case in cases:
        holey, _ = holed(case)
        for method in methods:
            t = time.perf_counter()
            if method.startswith("volcsg"):
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    # the global baseline's field is dense to evaluate: a coarser grid for it
                    h = 0.02 if method.endswith("csrbf") else 0.04
                    out, _, rep = fill_mesh(holey, voxel_size=h, method=method.split()[1],
                                            fit_options=config if method.endswith("csrbf") else None)
                secs = rep.seconds["total"]
            else:
                out, secs = meshlab(holey, method.split()[1])
            e = errors(case, out)
            valid = volcsg.validate(out).ok
            rows.append({"case": case, "method": method, "seconds": secs, "valid": valid, **e})
            print(f"{case:15} {method:20} hole max {e['hole_max']:.4f} rms {e['hole_rms']:.4f} "
                  f"away rms {e['away_rms']:.5f}  {secs:6.2f} s  valid={valid}", flush=True)
    return rows


def main():
    """The benchmark's command line (see the module's text)."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="the sphere case only")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--config", nargs="*", default=[], help="rbf.fit options, key=value")
    ap.add_argument("--methods", nargs="*", default=list(METHODS))
    ap.add_argument("--cases", nargs="*", default=None)
    a = ap.parse_args()
    config = {}
    for kv in a.config:
        k, v = kv.split("=")
        config[k] = float(v) if v.replace(".", "", 1).isdigit() else v
    rows = run(a.cases or (["sphere_cap"] if a.quick else list(CASES)), config, a.methods)
    print("\nratios (MeshLab error / volcsg csrbf error inside the hole, > 1 means volcsg is better):")
    for case in dict.fromkeys(r["case"] for r in rows):
        mine = next((r for r in rows if r["case"] == case and r["method"] == "volcsg csrbf"), None)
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
