"""Running a scene into an output folder: sample, mesh and validate every object (and
the restorations) first, then write every file into a staging folder and move them
into place, so a failed run writes nothing and an input file is never overwritten."""
from __future__ import annotations

import json
import os
import shutil
import time
from pathlib import Path

import numpy as np

from .. import __version__
from ..errors import EmptyResultError, SceneError, VolcsgError
from ..meshing.validation import validate
from ..pipeline import sample_mesh
from .load import scene_voxel_size
from .reconstruct import rebuild_sections, restore_all
from .schema import PANEL_TITLES


def run_scene(scene, outdir, voxel_size=None, seed=None, progress=False, log=None, cluster=None):
    """Run ``scene`` into ``outdir``; returns the report dict (``report["ok"]``).

    Every object is sampled, meshed and validated before anything is written.  With a
    :class:`volcsg.cluster.Cluster`, objects are sampled and meshed tile by tile on it
    (the same meshes; see :mod:`volcsg.tiles`).
    """
    say = log or (lambda msg: None)
    t_start = time.perf_counter()
    h = scene_voxel_size(scene, voxel_size)
    seed = scene.seed if seed is None else seed
    outdir = Path(outdir)
    names = ([scene.before] if scene.before and scene.before not in scene.results else []) + scene.results
    extra = [f"restored_{m}" for m in scene.reconstruct["methods"]] if scene.reconstruct else []
    extra += [f"sections_{m}" for m in scene.sections["methods"]] if scene.sections else []
    planned = [f"{n}.{fmt}" for n in names + extra for fmt in scene.formats]
    planned += ["restoration.png"] if extra else []
    planned += [f"{n}.vdb" for n in names if scene.write_vdb] + ["report.json"]
    planned += ["preview.png"] if scene.write_preview else []
    planned += [f"{scene.name}.mlp"] if scene.write_project else []
    protected = {Path(p).resolve() for p in [scene.path] + scene.inputs}
    for f in planned:
        if (outdir / f).resolve() in protected:
            raise SceneError(scene.path, "output", f"would overwrite the input file {outdir / f}")

    computed = {}
    for name in names:
        t0 = time.perf_counter()
        say(f"{name}: sampling at voxel size {h:.5g}")
        try:
            grid, m = sample_mesh(scene.objects[name], h, bounds=scene.bounds.get(name), band=scene.band,
                                  cluster=cluster, method=scene.method, adaptivity=scene.adaptivity,
                                  memory_budget=scene.memory_budget, progress=progress)
            t1 = time.perf_counter()
        except EmptyResultError as e:
            raise SceneError(scene.path, f"objects.{name}",
                             f"is empty at voxel size {h:.5g}: {e} (does a drill or difference remove "
                             "the whole object?)") from None
        except VolcsgError as e:
            raise SceneError(scene.path, f"objects.{name}", str(e)) from None
        rep = validate(m)
        t3 = time.perf_counter()
        say(f"{name}: {len(m.faces)} triangles, {'valid' if rep.ok else 'INVALID: ' + '; '.join(rep.problems)}"
            f" ({t3 - t0:.2f} s)")
        computed[name] = (grid, m, rep, {"sample_and_mesh": t1 - t0, "validate": t3 - t1})

    restorations = {}
    if scene.reconstruct is not None:
        restorations = restore_all(scene, h, say, computed, cluster)
    rebuilt = rebuild_sections(scene, h, say, computed) if scene.sections is not None else {}

    outdir.mkdir(parents=True, exist_ok=True)
    staging = Path(os.path.join(outdir, f".staging-{os.getpid()}"))
    if staging.exists():
        shutil.rmtree(staging)
    staging.mkdir()
    try:
        report = _write_outputs(scene, staging, computed, names + list(restorations) + list(rebuilt), h,
                                seed, t_start, log, restorations)
        if rebuilt:
            report["sections"] = {n.split("_", 1)[1]: r for n, r in rebuilt.items()}
            (staging / "report.json").write_text(json.dumps(report, indent=2))
        for f in sorted(os.listdir(staging)):
            os.replace(staging / f, outdir / f)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    say(f"wrote {len(report['files'])} files to {outdir}")
    return report


def _jsonable(x):
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    return x


def _write_outputs(scene, staging, computed, names, h, seed, t_start, log=None, restorations=None):
    import numpy
    from ..io.preview import render
    from ..io.project import save_project
    from ..sampling.vdb import LIBRARY_VERSION

    objects, files = {}, []
    say = log or (lambda msg: None)
    say(f"writing {', '.join(scene.formats)}{' and .vdb' if scene.write_vdb else ''} files")
    for name in names:
        grid, m, rep, secs = computed[name]
        own = []
        for fmt in scene.formats:
            m.save(staging / f"{name}.{fmt}")
            own.append(f"{name}.{fmt}")
        if scene.write_vdb:
            grid.save(staging / f"{name}.vdb")
            own.append(f"{name}.vdb")
        files += own
        objects[name] = {
            "role": ("restored" if name in (restorations or {}) else
                     "result" if name in scene.results else "before"),
            "valid": rep.ok,
            "validation": rep.to_dict(),
            "sampling": grid.stats,
            "mesh": {"method": scene.method, "vertices": len(m.vertices), "faces": len(m.faces)},
            "seconds": secs,
            "files": own,
        }
    if scene.write_preview:
        say("rendering preview.png")
        panels = [(("before: " if n == scene.before else "") + n, computed[n][1]) for n in names
                  if n not in (restorations or {})]
        render(panels, staging / "preview.png")
        files.append("preview.png")
        if restorations and scene.reconstruct["panel"]:
            dam = scene.reconstruct["damaged"]
            fig = [(PANEL_TITLES["damaged"], computed[dam][1])] if dam in computed else []
            fig += [(PANEL_TITLES[meth], computed[n][1]) for n, (meth, _) in restorations.items()]
            render(fig, staging / "restoration.png")
            files.append("restoration.png")
    if scene.write_project:
        layers = {n: (staging / f"{n}.ply" if "ply" in scene.formats else computed[n][1]) for n in names}
        written = save_project(staging / f"{scene.name}.mlp", layers)
        files += [p.name for p in written if p.name not in files]
    ok = all(computed[n][2].ok for n in scene.results + list(restorations or {}))
    report = {
        "scene": scene.name,
        "scene_file": str(scene.path),
        "description": scene.description,
        "ok": ok,
        "voxel_size": h,
        "seed": seed,
        "objects": objects,
        "files": files + ["report.json"],
        "methods": {meth: _jsonable(r.report) for meth, r in (restorations or {}).values()},
        "seconds_total": time.perf_counter() - t_start,
        "versions": {"volcsg": __version__, "openvdb": ".".join(map(str, LIBRARY_VERSION)),
                     "numpy": numpy.__version__},
    }
    (staging / "report.json").write_text(json.dumps(report, indent=2))
    return report
