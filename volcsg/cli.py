"""The ``volcsg`` command.

    volcsg run SCENE [-o OUTDIR] [--voxel-size H] [--seed S] [-q]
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


def _parser():
    p = _Parser(prog="volcsg", description="Implicit-volume CSG on OpenVDB voxels.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    r = sub.add_parser("run", help="run a scene file into an output folder")
    r.add_argument("scene", type=Path)
    r.add_argument("-o", "--outdir", type=Path, default=Path("out"))
    r.add_argument("--voxel-size", type=float, default=None, help="override the scene's voxel size")
    r.add_argument("--seed", type=int, default=None, help="override the scene's seed")
    r.add_argument("-q", "--quiet", action="store_true", help="no progress output")
    v = sub.add_parser("validate", help="check a mesh file for watertightness (manifold3d)")
    v.add_argument("mesh", type=Path)
    v.add_argument("--json", action="store_true", help="print the full report as JSON")
    i = sub.add_parser("info", help="describe a .vdb grid or a mesh file")
    i.add_argument("file", type=Path)
    return p


def _run(args):
    from .scene import load_scene, run_scene

    scene = load_scene(args.scene)
    log = None if args.quiet else (lambda msg: print(msg, file=sys.stderr))
    report = run_scene(scene, args.outdir, voxel_size=args.voxel_size, seed=args.seed,
                       progress=not args.quiet, log=log)
    for name, obj in report["objects"].items():
        val = obj["validation"]
        state = "valid" if obj["valid"] else "INVALID (" + "; ".join(val["problems"]) + ")"
        print(f"{name}: {state}, volume {val['volume']:.6g}, genus {val['genus']}, "
              f"{val['faces']} faces")
    print(f"report: {args.outdir / 'report.json'}")
    return EXIT_OK if report["ok"] else EXIT_INVALID


def _validate(args):
    from .exchange import load_mesh
    from .validate import validate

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
        from .grid import load_grid
        print(json.dumps(load_grid(args.file).info(), indent=2))
        return EXIT_OK
    from .exchange import load_mesh
    from .validate import validate

    m = load_mesh(args.file)
    rep = validate(m)
    lo, hi = m.bounds
    print(json.dumps({"file": str(args.file), "vertices": len(m.vertices), "faces": len(m.faces),
                      "colors": m.colors is not None, "bounds": [lo.tolist(), hi.tolist()],
                      "valid": rep.ok, "volume": rep.volume, "area": rep.area, "genus": rep.genus,
                      "components": rep.components, "boundary_edges": rep.boundary_edges}, indent=2))
    return EXIT_OK


def main(argv=None):
    args = _parser().parse_args(argv)
    handler = {"run": _run, "validate": _validate, "info": _info}[args.command]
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
