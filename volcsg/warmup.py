"""Compile (or load from numba's cache) volcsg's kernels once, ahead of the first run.

    .venv/bin/python -m volcsg.warmup

``make setup`` runs it: on a fresh install the kernels (numba, cached on disk beside
the modules) compile the first time they are used, about 95 s of compilation in all
here; after that, loading them takes a few seconds.  It runs a small piece of every
path that has kernels at coarse voxel sizes, in two families that share few kernels:
the models (marching cubes first, then CSG sampling, validation, field programs and
sections, then what the other family needs last: the global spline, the space map, a
mesh as a level set) and the restorations (the elevation spline and its program, the CSRBF
fit and its sums, the blend, a template, hole filling).  Where the process may use two
cores or more the second family compiles in a second process beside the first (numba
compiles one kernel at a time per process, and loads what the other has written): 66 s
instead of 96 s on one core of this 2-core machine, from an empty cache.  It then leaves
a marker, so that the ``volcsg`` command can say when a run will have to compile them
first (:func:`kernels_warm`).
"""
from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

MARKER = Path(__file__).resolve().parent / "__pycache__" / "kernels.warm"
# the second family's lines as the parent says them (the child's own output is shown
# only when it fails)
RESTORATION_LINE = "warm-up: the molar, its restorations (CSRBF, global spline, blend, template), hole filling"


def kernels_warm():
    """Whether :func:`warm` has run in this installation (its marker exists)."""
    return MARKER.exists()


def _cores():
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:                 # not Linux
        return os.cpu_count() or 1


def _models(say):
    """The models' kernels: marching cubes (first: the restorations' process needs them
    soon), CSG sampling, validation, field programs and sections."""
    import numpy as np

    import volcsg
    from volcsg.meshing.cubes import triangles

    say("warm-up: marching cubes")
    x = np.linspace(-1.5, 1.5, 12, dtype=np.float32)
    triangles(np.ascontiguousarray(1.0 - np.sqrt(x[:, None, None] ** 2 + x[None, :, None] ** 2
                                                 + x[None, None, :] ** 2)), np.float32(1e-6))
    say("warm-up: CSG sampling, validation")
    csg = (volcsg.box(1.6) & volcsg.sphere(1.0)) - volcsg.cylinder(0.3, 3.0)
    volcsg.validate(volcsg.mesh(volcsg.sample(csg, 0.1)))
    volcsg.sample(volcsg.union(volcsg.box(1.0), volcsg.sphere(0.5, (0.5, 0.0, 0.0)), round=0.1), 0.1)
    say("warm-up: field programs (values, intervals, gradients, sections)")
    csg.gradient([[0.1, 0.2, 0.3]])
    csg.interval([[0.0, 0.0, 0.0]], [[0.1, 0.1, 0.1]])
    volcsg.slice(csg, 80)
    _ahead(say)


def _ahead(say):
    """What the restorations' process needs last, compiled here first (the models' own
    kernels were done in 39 s against the other family's 66 s from an empty cache; numba
    loads what the other process has already written to its cache): the global spline,
    the space map, a mesh as a level set."""
    import numpy as np

    import volcsg
    from volcsg.fields import rbf
    from volcsg.fields.spacemap import SpaceMap

    say("warm-up: the global spline, the space map, a mesh as a level set")
    v = np.random.default_rng(0).normal(size=(120, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    volcsg.sample(rbf.fit(v, normals=v, method="global"), 0.25)
    q = v[:10]
    sm = SpaceMap(q, q + 0.05 * v[10:20], m=2)
    sm.displacement(v)
    sm.jacobian_det(v)
    ball = volcsg.sphere(1.0)
    ball_mesh = volcsg.mesh(volcsg.sample(ball, 0.1))
    shape = volcsg.from_mesh(ball_mesh, voxel_size=0.1)
    volcsg.mesh(volcsg.sample(shape, 0.1))


def _restorations(say):
    """The restorations' kernels: the molar (an elevation), each method, a template and
    hole filling."""
    import volcsg
    from volcsg.restoration.fill import fill_mesh

    say(RESTORATION_LINE)
    tooth = volcsg.models.molar(resolution=33)
    drill = volcsg.drill((1.3, -1.4, 9.0), (0, 0, -1), 2.6, 5.2)
    for method, extra in (("csrbf", {}), ("naive_rbf", {"max_global": 300}),
                          ("blend_ga", {"generations": 2, "population": 6, "steps": 2})):
        volcsg.restore(tooth - drill, drill, method=method, voxel_size=0.3, control_points=8,
                       reference=tooth, **extra)
    volcsg.restore(tooth - drill, drill, method="blend", voxel_size=0.3, control_points=8,
                   template=tooth.translate((0.05, 0.0, 0.0)), reference=tooth)
    ball_mesh = volcsg.mesh(volcsg.sample(volcsg.sphere(1.0), 0.1))
    c = ball_mesh.vertices[ball_mesh.faces].mean(axis=1)
    fill_mesh(volcsg.Mesh(ball_mesh.vertices, ball_mesh.faces[c[:, 2] < 0.7]), voxel_size=0.1)


def _start_restorations():
    """The restorations' family in a second process (the same sources: the folder holding
    this package first on its path), its output captured."""
    root = str(Path(__file__).resolve().parent.parent)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([root] + [p for p in [os.environ.get("PYTHONPATH")] if p]))
    return subprocess.Popen([sys.executable, "-m", "volcsg.warmup", "--part", "restorations"], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)


def warm(say=None, parallel=None):
    """Run every kernel family once on small inputs, then write the marker.

    Parameters
    ----------
    say : callable, optional
        Called with a line per stage.
    parallel : bool, optional
        Compile the restorations' family in a second process beside the models'; by
        default where this process may use two cores or more.

    Returns
    -------
    float
        Seconds taken.

    Raises
    ------
    RuntimeError
        When the second process fails (its output's last lines in the message).
    """
    say = say or (lambda msg: None)
    parallel = _cores() >= 2 if parallel is None else parallel
    t0 = time.perf_counter()
    child = None
    if parallel:
        child = _start_restorations()
        say(RESTORATION_LINE + " (in a second process)")
    try:
        _models(say)
    finally:
        if child is not None:
            out, _ = child.communicate()
    if child is not None and child.returncode != 0:
        tail = "\n".join(out.decode(errors="replace").splitlines()[-15:])
        raise RuntimeError(f"warm-up: the restorations' process failed (exit {child.returncode}):\n{tail}")
    if child is None:
        _restorations(say)
    try:
        MARKER.parent.mkdir(exist_ok=True)
        MARKER.write_text(f"{time.time():.0f}\n")
    except OSError:            # a read-only install: the kernels went to numba's user cache
        pass
    return time.perf_counter() - t0


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if argv[:2] == ["--part", "restorations"]:
        _restorations(print)
        return 0
    seconds = warm(print)
    print(f"setup: volcsg's kernels compiled or loaded ({seconds:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
