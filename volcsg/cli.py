"""The ``volcsg`` command.

    volcsg run SCENE [-o OUTDIR] [--voxel-size H] [--seed S] [--workers N | --scheduler ADDR] [-q]
    volcsg restore SCENE [-o OUTDIR] [--method M ...] [--voxel-size H] [--seed S]
                   [--workers N | --scheduler ADDR] [-q]
    volcsg extract SCENE -o OUT.ply [--object NAME] [--vdb OUT.vdb] [--voxel-size H]
                   [--workers N | --scheduler ADDR] [-q]
    volcsg fill INPUT -o OUTPUT [--voxel-size H] [--mode patch|remesh] [--max-hole EDGES]
                [--min-faces N] [--method csrbf|global] [--seed S] [--samples N]
                [--spacing S [S]] [--origin X Y Z] [--base B] [--scale K]
    volcsg validate MESH [--json]
    volcsg info FILE

Exit codes: 0 success; 1 the result fails validation (its files are still written
and the report marks it invalid); 2 bad input (one line naming the file and key or
option, no traceback, nothing written); 130 interrupted (Ctrl-C, one line); 143
terminated (SIGTERM, handled as Ctrl-C: nothing half-written left).

Every JSON the command prints or writes is strict (no ``NaN``/``Infinity``: see
:mod:`volcsg.io.jsonsafe`).  The ceilings of the options are below.
"""
from __future__ import annotations

import argparse
import contextlib
import math
import os
import signal
import sys
import threading
import time
import warnings
from pathlib import Path

from .errors import Terminated, VolcsgError
from .io.atomic import interrupts_deferred

EXIT_OK, EXIT_INVALID, EXIT_BAD_INPUT, EXIT_INTERRUPTED, EXIT_TERMINATED = 0, 1, 2, 130, 143

# Ceilings of the command's options (issue 13: no input may eat the machine), checked
# when the arguments are parsed or, for those that need the input's extent, right
# after the input is read and before anything is fitted, sampled or written.
MAX_SAMPLES = 10 ** 6           # fill --samples: surface points of the fit (10x the default's cap; ~90 s)
MIN_VOXELS_PER_EXTENT = 4       # fill --voxel-size <= largest extent / 4
MAX_VOXELS_PER_EXTENT = 8192    # fill --voxel-size >= largest extent / 8192
MIN_SPACING = 1e-9              # fill --spacing: world units
MAX_FILL_COUNT = 10 ** 9        # fill --max-hole (edges) and --min-faces (faces)
MAX_WORKERS = 4 * (os.cpu_count() or 1)   # --workers: local processes
MAX_MESSAGE = 2000              # characters of an error line; longer ones are cut in the middle


def one_line(text):
    """``text`` with every run of white space (newlines included) collapsed to one space.

    Parameters
    ----------
    text : object
        A message (an exception's text, ...); ``str()`` is applied.

    Returns
    -------
    str
        The message on one line, stripped.
    """
    return " ".join(str(text).split())


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        print(f"{self.prog}: error: {one_line(message)} (see {self.prog} --help)", file=sys.stderr)
        raise SystemExit(EXIT_BAD_INPUT)


def _workers(text):
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 1, got {text!r}")
    if n > MAX_WORKERS:
        raise argparse.ArgumentTypeError(f"must be at most {MAX_WORKERS} (4 x this machine's CPUs), got {text!r}")
    return n


def _seed(text):
    """A seed: a whole number >= 0 (and below 2^63)."""
    try:
        n = int(text)
    except ValueError:
        n = -1
    if not 0 <= n < 2 ** 63:
        raise argparse.ArgumentTypeError(f"must be a whole number from 0 to 2^63 - 1, got {text!r}")
    return n


def _samples(text):
    """fill's ``--samples``: a whole number from 1 to :data:`MAX_SAMPLES`."""
    try:
        n = int(text)
    except ValueError:
        n = 0
    if not 1 <= n <= MAX_SAMPLES:
        raise argparse.ArgumentTypeError(f"must be a whole number from 1 to {MAX_SAMPLES}, got {text!r}")
    return n


def _count(least):
    """A parser of a whole number from ``least`` to :data:`MAX_FILL_COUNT` (fill's
    ``--max-hole``, ``--min-faces``)."""
    def parse(text):
        try:
            n = int(text)
        except ValueError:
            n = least - 1
        if not least <= n <= MAX_FILL_COUNT:
            raise argparse.ArgumentTypeError(f"must be a whole number from {least} to {MAX_FILL_COUNT}, got {text!r}")
        return n
    return parse


def _finite(text):
    """A finite number."""
    try:
        x = float(text)
    except ValueError:
        x = math.nan
    if not math.isfinite(x):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    return x


def _positive(text):
    """A finite number > 0."""
    x = _finite(text)
    if x <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}")
    return x


def _cluster_args(p):
    g = p.add_mutually_exclusive_group()
    g.add_argument("--workers", type=_workers, default=None, metavar="N",
                   help="sample and mesh tile by tile on a local Dask cluster of N processes")
    g.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="... on the Dask cluster whose scheduler is at ADDRESS (tcp://host:8786)")


def _cluster(args, log):
    """The Dask cluster that --workers / --scheduler ask for, or None (no Dask import)."""
    if args.workers is None and args.scheduler is None:
        return None
    from .parallel.cluster import Cluster
    cluster = Cluster(workers=args.workers, scheduler=args.scheduler)
    if log is not None:
        log(f"dask: {cluster.workers} workers; dashboard {cluster.dashboard_link or '(none)'}")
    return cluster


class _Methods:
    """The restoration methods as ``restore --method``'s choices: the tuple
    :data:`volcsg.restoration.options.CHOICES` (the methods and ``auto``), read when first needed (on parsing
    ``--method`` or formatting its help), since importing :mod:`volcsg.restoration`
    loads numba, which ``volcsg --help`` should not wait for."""

    @staticmethod
    def _names():
        from .restoration.options import CHOICES
        return CHOICES

    def __contains__(self, name):
        return name in self._names()

    def __iter__(self):
        return iter(self._names())


EXIT_CODES = ("exit codes: 0 success; 1 a result fails validation (its files are still written); "
              "2 bad input (one line naming the file, key or option; nothing written); 130 interrupted; "
              "143 terminated")
# command -> an example, shown at the end of its --help
EXAMPLES = {
    "run": "volcsg run scenes/drilled_molar.toml -o out          # meshes, report.json, preview.png",
    "restore": "volcsg restore scenes/drilled_molar.toml --method csrbf blend -o out",
    "extract": "volcsg extract scenes/csg_classic.toml -o part.ply --workers 2",
    "fill": "volcsg fill scan.ply -o scan_filled.ply --max-hole 200",
    "validate": "volcsg validate out/part.ply --json   # after: volcsg run scenes/csg_classic.toml -o out",
    "info": "volcsg info out/part.vdb          # after: volcsg run scenes/csg_classic.toml -o out",
}


def _parser():
    from . import __version__
    p = _Parser(prog="volcsg", description="Implicit-volume CSG on OpenVDB voxels.",
                epilog=EXIT_CODES + ". Each command's --help shows an example.",
                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action="version", version=f"volcsg {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    _add_scene_commands(sub)
    _add_file_commands(sub)
    for name, parser in sub.choices.items():
        parser.epilog = f"example:\n  {EXAMPLES[name]}\n\n{EXIT_CODES}"
        parser.formatter_class = argparse.RawDescriptionHelpFormatter
    return p


_VOXEL_HELP = "override the scene's voxel size (a mesh object without its own voxel_size is a level set at it)"


def _add_scene_commands(sub):
    """``run``, ``restore`` and ``extract``: the commands that read a scene file."""
    r = sub.add_parser("run", help="run a scene file into an output folder")
    r.add_argument("scene", type=Path)
    r.add_argument("-o", "--outdir", type=Path, default=Path("out"),
                   help="output folder (default ./out; made if missing, locked while the run writes)")
    r.add_argument("--voxel-size", type=_positive, default=None, help=_VOXEL_HELP)
    r.add_argument("--seed", type=_seed, default=None, help="override the scene's seed")
    r.add_argument("-q", "--quiet", action="store_true", help="no progress output")
    _cluster_args(r)
    rs = sub.add_parser("restore", help="run a scene's [reconstruct] section (and its objects)")
    rs.add_argument("scene", type=Path)
    rs.add_argument("-o", "--outdir", type=Path, default=Path("out"),
                    help="output folder (default ./out; made if missing, locked while the run writes)")
    rs.add_argument("--method", nargs="+", default=None, choices=_Methods(), metavar="METHOD",
                    help="override the section's methods (%(choices)s); "
                         "auto: the one predicted best on hidden surviving surface")
    rs.add_argument("--voxel-size", type=_positive, default=None, help=_VOXEL_HELP)
    rs.add_argument("--seed", type=_seed, default=None, help="override the section's seed")
    rs.add_argument("-q", "--quiet", action="store_true", help="no progress output")
    _cluster_args(rs)
    x = sub.add_parser("extract", help="one object of a scene, tile by tile, its mesh streamed to PLY "
                                       "(for results too large to hold)")
    x.add_argument("scene", type=Path)
    x.add_argument("-o", "--output", type=Path, required=True, help="the PLY file to stream the mesh to")
    x.add_argument("--object", default=None, help="which object (default: the scene's last result)")
    x.add_argument("--vdb", type=Path, default=None, help="also write the grid assembled from the tiles")
    x.add_argument("--voxel-size", type=_positive, default=None, help=_VOXEL_HELP)
    x.add_argument("-q", "--quiet", action="store_true", help="no progress output")
    _cluster_args(x)


def _add_file_commands(sub):
    """``fill``, ``validate`` and ``info``: the commands that read a mesh, grid or map file."""
    f = sub.add_parser("fill", help="fill the holes of a mesh, or the NaN region of a height map")
    f.add_argument("input", type=Path)
    f.add_argument("-o", "--output", type=Path, required=True, help="output mesh (.ply .stl .obj .off)")
    f.add_argument("--voxel-size", type=_positive, default=None,
                   help=f"default: 1/128 of the largest extent (from 1/{MAX_VOXELS_PER_EXTENT} "
                        f"to 1/{MIN_VOXELS_PER_EXTENT} of it)")
    f.add_argument("--mode", choices=("patch", "remesh"), default="patch",
                   help="patch (default): keep the input's triangles and patch the holes; "
                        "remesh: re-make the whole surface from the field")
    f.add_argument("--max-hole", type=_count(3), default=None, metavar="EDGES",
                   help="patch mode: leave open the holes whose boundary loop has more edges (default: fill all)")
    f.add_argument("--min-faces", type=_count(1), default=32, metavar="N",
                   help="drop components (specks) of fewer faces, never the largest (default 32)")
    f.add_argument("--method", choices=("csrbf", "global"), default="csrbf")
    f.add_argument("--seed", type=_seed, default=0, help="seed of the surface sampling")
    f.add_argument("--samples", type=_samples, default=None,
                   help=f"surface samples for the fit, in all (1 to {MAX_SAMPLES})")
    f.add_argument("--report", type=Path, default=None, help="default: report.json beside the output")
    f.add_argument("--spacing", type=_positive, nargs="+", default=None,
                   help=f"height maps: sample spacing, one or two (x y) numbers above {MIN_SPACING:g}")
    f.add_argument("--origin", type=_finite, nargs=3, default=(0.0, 0.0, 0.0), help="height maps")
    f.add_argument("--base", type=_finite, default=0.0, help="height maps: bottom above the origin")
    f.add_argument("--scale", type=_positive, default=1.0, help="height maps: world units per stored unit")
    f.add_argument("-q", "--quiet", action="store_true")
    v = sub.add_parser("validate", help="check a mesh file for watertightness (manifold3d)")
    v.add_argument("mesh", type=Path)
    v.add_argument("--json", action="store_true", help="print the full report as JSON")
    i = sub.add_parser("info", help="describe a .vdb grid or a mesh file")
    i.add_argument("file", type=Path)


def _run(args):
    from .errors import SceneError
    from .scene import load_scene, run_scene
    from .util import StatusLine, genus_words

    scene = load_scene(args.scene, args.voxel_size)
    if args.command == "restore":
        if scene.reconstruct is None:
            raise SceneError(scene.path, "reconstruct", "missing: `volcsg restore` needs a [reconstruct] section")
        if args.method:
            scene.reconstruct["methods"] = list(dict.fromkeys(args.method))
        if args.seed is not None:
            scene.reconstruct["seed"] = args.seed
    log = None if args.quiet else StatusLine()     # on a terminal, each step's time as it runs
    _first_run_note(log)
    try:
        cluster = _cluster(args, log)
        try:
            report = run_scene(scene, args.outdir, voxel_size=args.voxel_size, seed=args.seed,
                               progress=not args.quiet, log=log, cluster=cluster)
        finally:
            if cluster is not None:
                cluster.close()
    finally:
        if log is not None:
            log.close()
    for name, obj in report["objects"].items():
        val = obj["validation"]
        state = "valid" if obj["valid"] else "INVALID (" + "; ".join(map(one_line, val["problems"])) + ")"
        print(f"{name}: {state}, volume {val['volume']:.6g}, {genus_words(val.get('genera') or [])}, "
              f"{val['faces']} faces")
    for meth, rep in report.get("methods", {}).items():
        err = f"hole max {rep['hole_max']:.4g} rms {rep['hole_rms']:.4g}, " if "hole_max" in rep else ""
        pred = rep.get("predicted_error") or {}
        if pred.get("rms") is not None:
            err += f"predicted error rms {pred['rms']:.4g} max {pred['max']:.4g}, "
        if rep.get("chosen"):
            err = f"chose {rep['chosen']}, " + err
        print(f"{meth}: {err}rim angle max {rep['rim_angle_max_deg']:.1f} deg, folds {rep['folds']}, "
              f"{'valid' if rep['valid'] else 'INVALID'}, {rep['seconds']:.2f} s")
    print(f"report: {args.outdir / 'report.json'}")
    return EXIT_OK if report["ok"] else EXIT_INVALID


def _extract(args):
    from .errors import SceneError
    from .io.atomic import file_lock, one_writer
    from .scene import load_scene, scene_voxel_size

    scene = load_scene(args.scene, args.voxel_size)
    name = args.object or scene.results[-1]
    if name not in scene.objects:
        raise SceneError(scene.path, "--object", f"no object {name!r} (the scene has {', '.join(scene.objects)})")
    if args.output.suffix.lower() != ".ply":
        raise VolcsgError(f"{args.output}: the streamed mesh is written as PLY (.ply)")
    if args.vdb is not None and args.vdb.suffix.lower() != ".vdb":
        raise VolcsgError(f"{args.vdb}: --vdb wants a .vdb file")
    for out in filter(None, (args.output, args.vdb)):
        if out.resolve() in {Path(p).resolve() for p in [scene.path] + scene.inputs}:
            raise SceneError(scene.path, "output", f"would overwrite the input file {out}")
    h = scene_voxel_size(scene, args.voxel_size)
    from .util import StatusLine

    log = None if args.quiet else StatusLine()
    _first_run_note(log)
    with contextlib.ExitStack() as locks:       # one writer per output, before any work
        if log is not None:
            locks.callback(log.close)
        for out in filter(None, (args.output, args.vdb)):
            locks.enter_context(one_writer(file_lock(out), out))
        return _extract_locked(args, scene, name, h, log)


def _extract_locked(args, scene, name, h, log):
    from .errors import SceneError
    from .parallel.tiles import extract

    cluster = _cluster(args, log)
    try:
        if log is not None:
            log(f"{name}: tiles at voxel size {h:.5g}")
        grid, _, stats = extract(scene.objects[name], h, bounds=scene.bounds.get(name), band=scene.band,
                                 cluster=cluster, grid=args.vdb is not None, ply=args.output,
                                 progress=not args.quiet)
    except VolcsgError as e:
        raise SceneError(scene.path, f"objects.{name}", str(e)) from None
    finally:
        if cluster is not None:
            cluster.close()
    if grid is not None:
        grid.save(args.vdb)
    print(f"{args.output}: {stats['tiles']} tiles in {stats['seconds_tiles']:.2f} s"
          + (f"; grid {args.vdb} ({grid.active_voxels} active voxels)" if grid is not None else "")
          + f"; check it with `volcsg validate {args.output}`")
    return EXIT_OK


def _first_run_note(log):
    """Say, once per run, that the kernels must compile first where ``make setup``'s
    warm-up (:mod:`volcsg.warmup`) has not run: 30-120 s, silent otherwise."""
    from .warmup import kernels_warm

    if log is not None and not kernels_warm():
        log("first run: compiling volcsg's kernels once (30-120 s; later runs load them; "
            "`make setup` or `python -m volcsg.warmup` does it ahead)")


def _fill(args):
    from .io.atomic import file_lock, one_writer
    from .util import StatusLine

    report_path = _fill_report_path(args)
    log = None if args.quiet else StatusLine()
    _first_run_note(log)
    with contextlib.ExitStack() as locks:       # one writer per output and report, before any work
        if log is not None:
            locks.callback(log.close)
        for target in dict.fromkeys((args.output, report_path, report_path.with_suffix(".html"))):
            locks.enter_context(one_writer(file_lock(target), target))
        report = _fill_locked(args, report_path, log)
    _print_fill(args.output, report, report_path)
    return EXIT_OK if report.ok else EXIT_INVALID


def _fill_locked(args, report_path, log=None):
    """``fill``'s work and writes, its outputs locked."""
    from .io.atomic import atomic_path
    from .io.jsonsafe import dumps_strict
    from .meshing.mesh import load_mesh
    from .restoration.fill import fill_height_map, fill_mesh
    from .shapes.data import HEIGHT_FORMATS

    heights = None
    if args.input.suffix.lower() in HEIGHT_FORMATS:
        _check_spacing(args)
        _check_fill_voxel_size(args, _height_map_extent(args))
        if log is not None:
            log(f"filling {args.input} (fit, sample, mesh, validate)")
        out, report, heights = fill_height_map(args.input, args.spacing, args.origin, args.base, args.scale,
                                               voxel_size=args.voxel_size, progress=not args.quiet)
    else:
        if args.max_hole is not None and args.mode != "patch":
            raise VolcsgError("--max-hole applies to --mode patch only (--mode remesh closes everything)")
        mesh = load_mesh(args.input)
        lo, hi = mesh.bounds
        _check_fill_voxel_size(args, float((hi - lo).max()) if len(mesh.vertices) else None)
        if log is not None:
            steps = "fit, patch, validate" if args.mode == "patch" else "fit, sample, mesh, validate"
            log(f"filling {args.input} ({steps})")
        out, _, report = fill_mesh(mesh, voxel_size=args.voxel_size, method=args.method,
                                   samples=args.samples, seed=args.seed, progress=not args.quiet,
                                   mode=args.mode, max_hole=args.max_hole, min_faces=args.min_faces)
    report.input, report.output = str(args.input), str(args.output)
    hp = args.output.with_suffix(".heights.npy") if heights is not None else None
    report.heights_file = str(hp) if hp is not None else report.heights_file
    text = dumps_strict(report.to_dict(), indent=2)
    with interrupts_deferred():           # the outputs as a set: a Ctrl-C now waits for the last
        out.save(args.output)
        if hp is not None:
            import numpy as np
            with atomic_path(hp) as tmp:
                np.save(tmp, heights)
        with atomic_path(report_path) as tmp:
            Path(tmp).write_text(text)
        _fill_html(report_path.with_suffix(".html"), args, None if heights is not None else mesh, out, report)
    return report


def _fill_html(path, args, before, after, report):
    """``report.html`` beside ``fill``'s report: its tables and the input and output in 3D."""
    from .io.html import VIEW_FACES, fill_sections, view, write_report_html
    from .io.preview import decimate

    views = [view(f"{name}: {p.name}", *decimate(m, VIEW_FACES)[:2])
             for name, p, m in (("input", args.input, before), ("output", args.output, after))
             if m is not None and len(m.faces)]
    state = "valid" if report.ok else "INVALID"
    write_report_html(path, f"volcsg fill: {args.input.name}", fill_sections(report.to_dict()), views,
                      lines=[f"{args.input} -> {args.output}: {state}"])


def _fill_report_path(args):
    """``fill``'s report path, once its output, input and voxel size are checked."""
    from .io.formats import FORMATS, TRIMESH

    if args.output.suffix.lower() not in (*FORMATS, *TRIMESH):
        raise VolcsgError(f"{args.output}: output must be a mesh file ({', '.join([*FORMATS, *TRIMESH])})")
    report_path = args.report or args.output.parent / "report.json"
    ins = args.input.resolve()
    derived = args.output.with_suffix(".heights.npy")           # a height map's filled heights
    if ins in (args.output.resolve(), report_path.resolve(), derived.resolve(),
               report_path.with_suffix(".html").resolve()):
        raise VolcsgError(f"{args.input}: refusing to overwrite the input (an output of this fill would be "
                          "written there)")
    if args.voxel_size is not None and not (args.voxel_size > 0 and args.voxel_size < float("inf")):
        raise VolcsgError(f"--voxel-size: must be a positive number, got {args.voxel_size}")
    from .io.atomic import check_target
    for target in (args.output, report_path, derived):          # before anything is written
        check_target(target)
    return report_path


def _check_spacing(args):
    """A height map's ``--spacing``: given, one or two numbers above :data:`MIN_SPACING`."""
    if args.spacing is None:
        raise VolcsgError(f"{args.input}: a height map needs --spacing")
    if len(args.spacing) > 2:
        raise VolcsgError(f"{args.input}: --spacing: one number (x and y) or two (x y), got {len(args.spacing)}")
    if min(args.spacing) <= MIN_SPACING:
        raise VolcsgError(f"{args.input}: --spacing: must be above {MIN_SPACING:g}, got {min(args.spacing)!r}")


def _height_map_extent(args):
    """The largest extent of a height map's solid (footprint and height range), or
    None without ``--voxel-size`` (the file is then read once, by the fill)."""
    if args.voxel_size is None:
        return None
    import numpy as np
    from .shapes.data import read_height_map

    raw = read_height_map(args.input, args.scale)
    if raw.ndim != 2:
        return None          # the fill says why
    sx, sy = (args.spacing * 2)[:2]
    ext = [(raw.shape[1] - 1) * sx, (raw.shape[0] - 1) * sy]
    finite = raw[np.isfinite(raw)]
    if finite.size:
        ext.append(float(finite.max()) - min(float(finite.min()), 0.0) + abs(args.base))
    return max(ext)


def _check_fill_voxel_size(args, extent):
    """``--voxel-size`` within [extent / :data:`MAX_VOXELS_PER_EXTENT`, extent /
    :data:`MIN_VOXELS_PER_EXTENT`] of the input's largest ``extent`` (None: unknown)."""
    h = args.voxel_size
    if h is None or extent is None or not math.isfinite(extent) or extent <= 0:
        return
    if h > extent / MIN_VOXELS_PER_EXTENT:
        raise VolcsgError(f"{args.input}: --voxel-size: {h!r} is more than 1/{MIN_VOXELS_PER_EXTENT} of the "
                          f"input's largest extent ({extent:.4g}): at most {extent / MIN_VOXELS_PER_EXTENT:.4g}")
    if h < extent / MAX_VOXELS_PER_EXTENT:
        raise VolcsgError(f"{args.input}: --voxel-size: {h!r} gives more than {MAX_VOXELS_PER_EXTENT} voxels "
                          f"along the input's largest extent ({extent:.4g}): at least {extent / MAX_VOXELS_PER_EXTENT:.4g}")


def _print_fill(output, report, report_path):
    """``fill``'s summary of a :class:`volcsg.restoration.fill.FillReport` on stdout."""
    state = "valid" if report.ok else "INVALID (" + "; ".join(map(one_line, report.validation["problems"])) + ")"
    if report.kind == "mesh":
        print(f"{output}: {state}; holes before {report.holes_before['count']}, "
              f"after {report.holes_after['count']}")
        left = [h for h in report.holes if h["left_open"]]
        if left:
            print(f"  left open: {len(left)} hole(s), the largest {left[0]['edges']} edges: {left[0]['left_open']}")
        for key, comps in (("input", report.components), ("output", report.components.get("output"))):
            if comps and comps["dropped_count"]:
                print(f"  dropped {comps['dropped_count']} speck(s) of the {key} ({comps['dropped_faces']} faces, "
                      f"under {comps['min_faces']} faces each)")
        print(f"  genus before {report.genus['before']}, after {report.genus['after']}")
    else:
        print(f"{output}: {state}; {report.filled_cells} NaN cells filled, "
              f"holes after {report.holes_after['count']}")
    if report.distance_away_from_holes is not None:
        d = report.distance_away_from_holes
        print(f"  distance to the input away from the holes: max {d['hausdorff']:.4g}, mean {d['mean']:.4g}")
    print(f"report: {report_path}")


def _validate(args):
    from .meshing import load_mesh, validate

    rep = validate(load_mesh(args.mesh))
    if args.json:
        from .io.jsonsafe import dumps_strict
        print(dumps_strict(rep.to_dict(), indent=2))
    else:
        state = "valid (watertight, manifold, outward)" if rep.ok else "INVALID: " + "; ".join(map(one_line, rep.problems))
        print(f"{args.mesh}: {state}")
        print(f"  volume {rep.volume:.6g}, area {rep.area:.6g}, {rep.genus_words()} (genus {rep.genus} "
              f"summed), {rep.vertices} vertices, {rep.faces} faces")
    return EXIT_OK if rep.ok else EXIT_INVALID


def _info(args):
    from .io.jsonsafe import dumps_strict

    if args.file.suffix.lower() == ".vdb":
        from .sampling.grid import load_grid
        print(dumps_strict(load_grid(args.file).info(), indent=2))
        return EXIT_OK
    from .meshing import load_mesh, validate

    m = load_mesh(args.file)
    rep = validate(m)
    lo, hi = m.bounds
    print(dumps_strict({"file": str(args.file), "vertices": len(m.vertices), "faces": len(m.faces),
                      "colors": m.colors is not None, "bounds": [lo.tolist(), hi.tolist()],
                      "valid": rep.ok, "volume": rep.volume, "area": rep.area, "genus": rep.genus,
                      "components": rep.components, "genera": rep.genera,
                      "boundary_edges": rep.boundary_edges}, indent=2))
    return EXIT_OK


def main(argv=None):
    """The ``volcsg`` command (see the module's text).

    Parameters
    ----------
    argv : list of str, optional
        The arguments after the program name; default ``sys.argv[1:]``.

    Returns
    -------
    int
        The exit code: 0 success, 1 a result fails validation (its files are still
        written), 2 bad input (a one-line message on stderr, nothing written), 130
        interrupted (Ctrl-C at any moment, the lazy imports included: one line).

    Raises
    ------
    SystemExit
        From argument parsing: ``--help`` (code 0) or bad arguments (code 2, one line).
    """
    signalled = len(_SIGINTS)
    del _WARNINGS[:]
    subject = None          # the command's input, named by an error that names no file
    try:
        with warnings.catch_warnings(), _sigints_counted(), _interrupts_not_swallowed(), \
                _readers_may_leave():
            warnings.showwarning = _show_warning
            args = _parser().parse_args(argv)
            subject = next((getattr(args, k) for k in ("scene", "input", "mesh", "file")
                            if getattr(args, k, None) is not None), None)
            handler = {"run": _run, "restore": _run, "extract": _extract, "fill": _fill,
                       "validate": _validate, "info": _info}[args.command]
            code = handler(args)
    except Terminated:
        return _fail("terminated", EXIT_TERMINATED)
    except KeyboardInterrupt:
        return _fail("interrupted", EXIT_INTERRUPTED)
    except Exception as e:
        # a Ctrl-C inside a call from C comes out as whatever that code makes of it
        # (numba's cache load: SystemError; an extension's import: ImportError, or
        # pymeshlab's plugin load: RuntimeError with no cause): a SIGINT the command
        # received, or a KeyboardInterrupt among the causes, makes it an interruption
        if signal.SIGTERM in _SIGINTS[signalled:] or _interrupted(e, Terminated):
            return _fail("terminated", EXIT_TERMINATED)
        if len(_SIGINTS) > signalled or _interrupted(e):
            return _fail("interrupted", EXIT_INTERRUPTED)
        if isinstance(e, VolcsgError):      # bad input: the message names its file and key
            return _fail(f"error: {one_line(e)}")
        if isinstance(e, OSError):          # the environment refused a file operation
            return _fail(f"error: {_named(subject, one_line(e), e.filename)}")   # (disk full, ...)
        if isinstance(e, RecursionError):  # a nesting no explicit limit caught: still bad input
            return _fail(f"error: {_named(subject, 'input nested too deeply')}")
        if isinstance(e, MemoryError):     # an allocation the budgets did not foresee
            return _fail(f"error: {_named(subject, 'out of memory (try a coarser voxel size or resolution)')}")
        raise
    if signal.SIGTERM in _SIGINTS[signalled:]:
        return _fail("terminated", EXIT_TERMINATED)
    if len(_SIGINTS) > signalled:   # swallowed by C code, and the command went on to the end
        return _fail("interrupted", EXIT_INTERRUPTED)
    _print_warnings()
    return code


def _named(subject, message, filename=None):
    """``message`` prefixed with the command's input where it names no file itself
    (``[Errno 28] No space left on device`` says neither what was read nor written)."""
    if subject is None or filename is not None or str(subject) in message:
        return message
    return f"{subject}: {message}"


_WARNINGS = []      # the command's warnings, one line each: said at its end, unless it failed


def _print_warnings():
    """The warnings of a command that did not fail, once each (a failed command says
    only its one error line: a numpy overflow warning before it is noise)."""
    for line in dict.fromkeys(_WARNINGS):
        try:
            print(line, file=sys.stderr)
        except (OSError, ValueError):
            break
    del _WARNINGS[:]


class _Outliving:
    """A text stream whose reader may go away (``volcsg run s | head -1``): the first
    write that finds the pipe closed points the descriptor at /dev/null (Python's
    documented remedy, so that the interpreter's last flush does not fail again) and every
    later write is dropped.  The command itself goes on to the end, writes its files and
    exits with its own code: a closed pipe loses only the lines nobody would read."""

    def __init__(self, stream):
        self._stream = stream
        self.gone = False

    def _left(self):
        self.gone = True
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, self._stream.fileno())
            os.close(devnull)
        except (OSError, ValueError, AttributeError):
            pass                    # a stream with no descriptor (pytest's capture)

    def write(self, text):
        if not self.gone:
            try:
                return self._stream.write(text)
            except BrokenPipeError:
                self._left()
        return len(text)

    def flush(self):
        if not self.gone:
            try:
                self._stream.flush()
            except BrokenPipeError:
                self._left()

    def __getattr__(self, name):
        return getattr(self._stream, name)


@contextlib.contextmanager
def _readers_may_leave():
    """Within: stdout and stderr are :class:`_Outliving` (a closed pipe never stops the
    work); restored after, with a last flush that cannot fail."""
    saved = sys.stdout, sys.stderr
    sys.stdout, sys.stderr = (None if s is None else _Outliving(s) for s in saved)   # None: started closed
    try:
        yield
    finally:
        for stream in filter(None, (sys.stdout, sys.stderr)):
            with contextlib.suppress(OSError):   # a full disk: said by the entry point's last flush
                stream.flush()
        sys.stdout, sys.stderr = saved


_SIGINTS = []       # one entry per SIGINT received while a command ran (see _sigints_counted)


def _on_sigint(signum, frame):
    """The command's SIGINT handler: Python's own (raise KeyboardInterrupt), counted;
    SIGTERM the same way (raise :class:`~volcsg.errors.Terminated`, exit 143)."""
    _SIGINTS.append(signum)
    if signum == signal.SIGTERM:
        raise Terminated
    raise KeyboardInterrupt


@contextlib.contextmanager
def _sigints_counted():
    """Within: SIGINT handled by :func:`_on_sigint` when Python's default handler is the
    current one (in the main thread), so that a Ctrl-C some extension swallows or turns
    into another error is still known to have happened."""
    if threading.current_thread() is not threading.main_thread() \
            or signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        yield
        return
    signal.signal(signal.SIGINT, _on_sigint)
    previous_term = signal.signal(signal.SIGTERM, _on_sigint)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)
        signal.signal(signal.SIGTERM, previous_term)


def _interrupted(error, kind=KeyboardInterrupt):
    """Whether ``error``'s chain of causes holds a KeyboardInterrupt (or ``kind``)."""
    seen = set()
    while error is not None and id(error) not in seen:
        if isinstance(error, kind):
            return True
        seen.add(id(error))
        error = error.__cause__ or error.__context__
    return False


@contextlib.contextmanager
def _interrupts_not_swallowed():
    """Within: a Ctrl-C that lands in a callback from C (llvmlite's, a ``__del__``), where
    Python only prints the KeyboardInterrupt as "ignored", is signalled again a moment
    later from a helper thread, so that it is raised where the program goes on (the main
    thread, once the callback has returned) and the command exits 130."""
    previous = sys.unraisablehook

    def resignal():
        time.sleep(0.01)
        signal.raise_signal(signal.SIGINT)

    def hook(unraisable):
        if isinstance(unraisable.exc_value, KeyboardInterrupt) \
                and signal.getsignal(signal.SIGINT) in (signal.default_int_handler, _on_sigint):
            threading.Thread(target=resignal, daemon=True).start()
        else:
            previous(unraisable)
    sys.unraisablehook = hook
    try:
        yield
    finally:
        sys.unraisablehook = previous


def _show_warning(message, category, filename, lineno, file=None, line=None):
    """:func:`warnings.showwarning` for the command: one line, no source line, held until
    the command ends (:func:`_print_warnings`)."""
    _WARNINGS.append(f"volcsg: warning: {category.__name__}: {one_line(message)}")


def _fail(message, code=EXIT_BAD_INPUT):
    """Print ``volcsg: <message>`` on one line of stderr; return ``code``.  A second
    Ctrl-C while printing still exits with ``code``."""
    if len(message) > MAX_MESSAGE:       # a value quoted whole (a list of a million numbers)
        message = message[:MAX_MESSAGE - 200] + " ... " + message[-195:]
    try:
        print(f"volcsg: {message}", file=sys.stderr)
    except (KeyboardInterrupt, OSError):     # a second Ctrl-C, or nobody reading stderr
        pass
    return code


if __name__ == "__main__":
    sys.exit(main())
