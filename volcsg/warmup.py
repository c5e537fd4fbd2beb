"""Compile (or load from numba's cache) volcsg's kernels once, ahead of the first run.

    .venv/bin/python -m volcsg.warmup

``make setup`` runs it: on a fresh install the kernels (numba, cached on disk beside
the modules) compile in 30-120 s (all of them: 126 s here) the first time they are used; after that, loading
them takes a few seconds.  It runs a small piece of every path that has kernels (CSG
sampling, marching cubes and the weld, validation, field programs and sections, the elevation spline, the CSRBF fit
and its sums, the global spline, the space map, the blend, a template, a mesh as a
level set, hole filling) at coarse voxel sizes, then leaves a marker, so that the
``volcsg`` command can say when a run will have to compile them first
(:func:`kernels_warm`).
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

MARKER = Path(__file__).resolve().parent / "__pycache__" / "kernels.warm"


def kernels_warm():
    """Whether :func:`warm` has run in this installation (its marker exists)."""
    return MARKER.exists()


def warm(say=None):
    """Run every kernel family once on small inputs, then write the marker.

    Parameters
    ----------
    say : callable, optional
        Called with a line per stage.

    Returns
    -------
    float
        Seconds taken.
    """
    import volcsg
    from volcsg.restoration.fill import fill_mesh

    say = say or (lambda msg: None)
    t0 = time.perf_counter()
    say("warm-up: CSG sampling, marching cubes, validation")
    csg = (volcsg.box(1.6) & volcsg.sphere(1.0)) - volcsg.cylinder(0.3, 3.0)
    ball_mesh = volcsg.mesh(volcsg.sample(csg, 0.1))
    volcsg.validate(ball_mesh)
    say("warm-up: field programs (values, intervals, gradients, sections)")
    csg.gradient([[0.1, 0.2, 0.3]])
    csg.interval([[0.0, 0.0, 0.0]], [[0.1, 0.1, 0.1]])
    volcsg.slice(csg, 80)
    say("warm-up: the molar, its restorations (CSRBF, global spline, blend, template)")
    tooth = volcsg.models.molar(resolution=33)
    drill = volcsg.drill((1.3, -1.4, 9.0), (0, 0, -1), 2.6, 5.2)
    for method, extra in (("csrbf", {}), ("naive_rbf", {"max_global": 300}),
                          ("blend_ga", {"generations": 2, "population": 6, "steps": 2})):
        volcsg.restore(tooth - drill, drill, method=method, voxel_size=0.3, control_points=8,
                       reference=tooth, **extra)
    volcsg.restore(tooth - drill, drill, method="blend", voxel_size=0.3, control_points=8,
                   template=tooth.translate((0.05, 0.0, 0.0)), reference=tooth)
    say("warm-up: a mesh as a level set, hole filling")
    shape = volcsg.from_mesh(ball_mesh, voxel_size=0.1)
    volcsg.mesh(volcsg.sample(shape, 0.1))
    c = ball_mesh.vertices[ball_mesh.faces].mean(axis=1)
    fill_mesh(volcsg.Mesh(ball_mesh.vertices, ball_mesh.faces[c[:, 2] < 0.7]), voxel_size=0.1)
    try:
        MARKER.parent.mkdir(exist_ok=True)
        MARKER.write_text(f"{time.time():.0f}\n")
    except OSError:            # a read-only install: the kernels went to numba's user cache
        pass
    return time.perf_counter() - t0


def main():
    seconds = warm()
    print(f"setup: volcsg's kernels compiled or loaded ({seconds:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
