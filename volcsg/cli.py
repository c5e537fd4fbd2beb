"""The ``volcsg`` command.

    volcsg run SCENE [-o OUTDIR] [--voxel-size H] [--seed S] [--workers N | --scheduler ADDR] [-q]
    volcsg restore SCENE [-o OUTDIR] [--method M ...] [--voxel-size H] [--seed S]
                   [--workers N | --scheduler ADDR] [-q]
    volcsg extract SCENE -o OUT.ply [--object NAME] [--vdb OUT.vdb] [--voxel-size H]
                   [--workers N | --scheduler ADDR] [-q]
    volcsg fill INPUT -o OUTPUT [--voxel-size H] [--method csrbf|global] [--seed S]
                [--spacing S [S]] [--origin X Y Z] [--base B] [--scale K]
    volcsg validate MESH [--json]
    volcsg info FILE

Exit codes: 0 success; 1 the result fails validation (its files are still written
and the report marks it invalid); 2 bad input (a message naming the file and key,
no traceback, nothing written).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .errors import VolcsgError

EXIT_OK, EXIT_INVALID, EXIT_BAD_INPUT = 0, 1, 2


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        self.print_usage(sys.stderr)
        print(f"volcsg: error: {message}", file=sys.stderr)
        raise SystemExit(EXIT_BAD_INPUT)


def _workers(text):
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 1, got {text!r}")
    return n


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
    :data:`volcsg.restoration.options.METHODS`, read when first needed (on parsing
    ``--method`` or formatting its help), since importing :mod:`volcsg.restoration`
    loads numba, which ``volcsg --help`` should not wait for."""

    @staticmethod
    def _names():
        from .restoration.options import METHODS
        return METHODS

    def __contains__(self, name):
        return name in self._names()

    def __iter__(self):
        return iter(self._names())


def _parser():
    p = _Parser(prog="volcsg", description="Implicit-volume CSG on OpenVDB voxels.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    _add_scene_commands(sub)
    _add_file_commands(sub)
    return p


def _add_scene_commands(sub):
    """``run``, ``restore`` and ``extract``: the commands that read a scene file."""
    r = sub.add_parser("run", help="run a scene file into an output folder")
    r.add_argument("scene", type=Path)
    r.add_argument("-o", "--outdir", type=Path, default=Path("out"))
    r.add_argument("--voxel-size", type=float, default=None, help="override the scene's voxel size")
    r.add_argument("--seed", type=int, default=None, help="override the scene's seed")
    r.add_argument("-q", "--quiet", action="store_true", help="no progress output")
    _cluster_args(r)
    rs = sub.add_parser("restore", help="run a scene's [reconstruct] section (and its objects)")
    rs.add_argument("scene", type=Path)
    rs.add_argument("-o", "--outdir", type=Path, default=Path("out"))
    rs.add_argument("--method", nargs="+", default=None, choices=_Methods(), metavar="METHOD",
                    help="override the section's methods (%(choices)s)")
    rs.add_argument("--voxel-size", type=float, default=None, help="override the scene's voxel size")
    rs.add_argument("--seed", type=int, default=None, help="override the section's seed")
    rs.add_argument("-q", "--quiet", action="store_true", help="no progress output")
    _cluster_args(rs)
    x = sub.add_parser("extract", help="one object of a scene, tile by tile, its mesh streamed to PLY "
                                       "(for results too large to hold)")
    x.add_argument("scene", type=Path)
    x.add_argument("-o", "--output", type=Path, required=True, help="the PLY file to stream the mesh to")
    x.add_argument("--object", default=None, help="which object (default: the scene's last result)")
    x.add_argument("--vdb", type=Path, default=None, help="also write the grid assembled from the tiles")
    x.add_argument("--voxel-size", type=float, default=None, help="override the scene's voxel size")
    x.add_argument("-q", "--quiet", action="store_true", help="no progress output")
    _cluster_args(x)


def _add_file_commands(sub):
    """``fill``, ``validate`` and ``info``: the commands that read a mesh, grid or map file."""
    f = sub.add_parser("fill", help="fill the holes of a mesh, or the NaN region of a height map")
    f.add_argument("input", type=Path)
    f.add_argument("-o", "--output", type=Path, required=True, help="output mesh (.ply .stl .obj .off)")
    f.add_argument("--voxel-size", type=float, default=None, help="default: 1/128 of the largest extent")
    f.add_argument("--method", choices=("csrbf", "global"), default="csrbf")
    f.add_argument("--seed", type=int, default=0, help="seed of the surface sampling")
    f.add_argument("--samples", type=int, default=None, help="surface samples for the fit")
    f.add_argument("--report", type=Path, default=None, help="default: report.json beside the output")
    f.add_argument("--spacing", type=float, nargs="+", default=None, help="height maps: sample spacing")
    f.add_argument("--origin", type=float, nargs=3, default=(0.0, 0.0, 0.0), help="height maps")
    f.add_argument("--base", type=float, default=0.0, help="height maps: bottom above the origin")
    f.add_argument("--scale", type=float, default=1.0, help="height maps: world units per stored unit")
    f.add_argument("-q", "--quiet", action="store_true")
    v = sub.add_parser("validate", help="check a mesh file for watertightness (manifold3d)")
    v.add_argument("mesh", type=Path)
    v.add_argument("--json", action="store_true", help="print the full report as JSON")
    i = sub.add_parser("info", help="describe a .vdb grid or a mesh file")
    i.add_argument("file", type=Path)


def _run(args):
    from .errors import SceneError
    from .scene import load_scene, run_scene

    scene = load_scene(args.scene)
    if args.command == "restore":
        if scene.reconstruct is None:
            raise SceneError(scene.path, "reconstruct", "missing: `volcsg restore` needs a [reconstruct] section")
        if args.method:
            scene.reconstruct["methods"] = list(dict.fromkeys(args.method))
        if args.seed is not None:
            scene.reconstruct["seed"] = args.seed
    log = None if args.quiet else (lambda msg: print(msg, file=sys.stderr))
    cluster = _cluster(args, log)
    try:
        report = run_scene(scene, args.outdir, voxel_size=args.voxel_size, seed=args.seed,
                           progress=not args.quiet, log=log, cluster=cluster)
    finally:
        if cluster is not None:
            cluster.close()
    for name, obj in report["objects"].items():
        val = obj["validation"]
        state = "valid" if obj["valid"] else "INVALID (" + "; ".join(val["problems"]) + ")"
        print(f"{name}: {state}, volume {val['volume']:.6g}, genus {val['genus']}, "
              f"{val['faces']} faces")
    for meth, rep in report.get("methods", {}).items():
        err = f"hole max {rep['hole_max']:.4g} rms {rep['hole_rms']:.4g}, " if "hole_max" in rep else ""
        print(f"{meth}: {err}rim angle max {rep['rim_angle_max_deg']:.1f} deg, folds {rep['folds']}, "
              f"{'valid' if rep['valid'] else 'INVALID'}, {rep['seconds']:.2f} s")
    print(f"report: {args.outdir / 'report.json'}")
    return EXIT_OK if report["ok"] else EXIT_INVALID


def _extract(args):
    from .errors import SceneError
    from .scene import load_scene, scene_voxel_size
    from .parallel.tiles import extract

    scene = load_scene(args.scene)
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
    log = None if args.quiet else (lambda msg: print(msg, file=sys.stderr))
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


def _fill(args):
    from .io.atomic import atomic_path
    from .meshing.mesh import load_mesh
    from .restoration.fill import fill_height_map, fill_mesh
    from .shapes.data import HEIGHT_FORMATS

    report_path = _fill_report_path(args)
    if not args.quiet:
        print(f"filling {args.input} (fit, sample, mesh, validate)", file=sys.stderr)
    heights = None
    if args.input.suffix.lower() in HEIGHT_FORMATS:
        if args.spacing is None:
            raise VolcsgError(f"{args.input}: a height map needs --spacing")
        out, report, heights = fill_height_map(args.input, args.spacing, args.origin, args.base, args.scale,
                                               voxel_size=args.voxel_size, progress=not args.quiet)
    else:
        out, _, report = fill_mesh(load_mesh(args.input), voxel_size=args.voxel_size, method=args.method,
                                   samples=args.samples, seed=args.seed, progress=not args.quiet)
    report.input, report.output = str(args.input), str(args.output)
    out.save(args.output)
    if heights is not None:
        import numpy as np
        hp = args.output.with_suffix(".heights.npy")
        with atomic_path(hp) as tmp:
            np.save(tmp, heights)
        report.heights_file = str(hp)
    with atomic_path(report_path) as tmp:
        Path(tmp).write_text(json.dumps(report.to_dict(), indent=2))
    _print_fill(args.output, report, report_path)
    return EXIT_OK if report.ok else EXIT_INVALID


def _fill_report_path(args):
    """``fill``'s report path, once its output, input and voxel size are checked."""
    from .io.formats import FORMATS

    if args.output.suffix.lower() not in FORMATS:
        raise VolcsgError(f"{args.output}: output must be a mesh file ({', '.join(FORMATS)})")
    report_path = args.report or args.output.parent / "report.json"
    ins = args.input.resolve()
    if ins in (args.output.resolve(), report_path.resolve()):
        raise VolcsgError(f"{args.input}: refusing to overwrite the input")
    if args.voxel_size is not None and not (args.voxel_size > 0 and args.voxel_size < float("inf")):
        raise VolcsgError(f"--voxel-size: must be a positive number, got {args.voxel_size}")
    return report_path


def _print_fill(output, report, report_path):
    """``fill``'s summary of a :class:`volcsg.restoration.fill.FillReport` on stdout."""
    state = "valid" if report.ok else "INVALID (" + "; ".join(report.validation["problems"]) + ")"
    if report.kind == "mesh":
        print(f"{output}: {state}; holes before {report.holes_before['count']}, "
              f"after {report.holes_after['count']}")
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
        print(rep.to_json())
    else:
        state = "valid (watertight, manifold, outward)" if rep.ok else "INVALID: " + "; ".join(rep.problems)
        print(f"{args.mesh}: {state}")
        print(f"  volume {rep.volume:.6g}, area {rep.area:.6g}, genus {rep.genus}, "
              f"components {rep.components}, {rep.vertices} vertices, {rep.faces} faces")
    return EXIT_OK if rep.ok else EXIT_INVALID


def _info(args):
    if args.file.suffix.lower() == ".vdb":
        from .sampling.grid import load_grid
        print(json.dumps(load_grid(args.file).info(), indent=2))
        return EXIT_OK
    from .meshing import load_mesh, validate

    m = load_mesh(args.file)
    rep = validate(m)
    lo, hi = m.bounds
    print(json.dumps({"file": str(args.file), "vertices": len(m.vertices), "faces": len(m.faces),
                      "colors": m.colors is not None, "bounds": [lo.tolist(), hi.tolist()],
                      "valid": rep.ok, "volume": rep.volume, "area": rep.area, "genus": rep.genus,
                      "components": rep.components, "boundary_edges": rep.boundary_edges}, indent=2))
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
        interrupted.

    Raises
    ------
    SystemExit
        From argument parsing: ``--help`` (code 0) or bad arguments (code 2).
    """
    args = _parser().parse_args(argv)
    handler = {"run": _run, "restore": _run, "extract": _extract, "fill": _fill, "validate": _validate,
               "info": _info}[args.command]
    try:
        return handler(args)
    except VolcsgError as e:
        print(f"volcsg: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as e:  # the environment refused a file operation (permissions, disk full)
        print(f"volcsg: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("volcsg: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
