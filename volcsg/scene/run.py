"""Running a scene into an output folder: sample, mesh and validate every object (and
the restorations) first, then write every file into a staging folder and move them
into place, so a failed run writes nothing and an input file is never overwritten."""
from __future__ import annotations

import contextlib
import os
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import __version__
from ..errors import EmptyResultError, SceneError, VolcsgError
from ..io.atomic import LOCK_NAME, interrupts_deferred, one_writer, staging_dir
from ..io.jsonsafe import dumps_strict
from ..meshing.validation import validate
from ..pipeline import sample_mesh
from .load import scene_voxel_size
from .reconstruct import rebuild_sections, restore_all
from .schema import PANEL_TITLES


@dataclass
class _Run:
    """One run of a scene: its settings and, once computed, every object's
    ``(grid, mesh, validation report, seconds)`` by name."""
    scene: object
    voxel_size: float
    seed: int
    t_start: float
    say: object
    names: list                                        # the scene's own objects, ``before`` first
    computed: dict = field(default_factory=dict)
    restorations: dict = field(default_factory=dict)   # restored_<method> -> (method, Restoration)
    rebuilt: dict = field(default_factory=dict)        # sections_<method> -> report dict

    @property
    def written(self):
        """The objects whose meshes are written, in the order of the files."""
        return self.names + list(self.restorations) + list(self.rebuilt)


def run_scene(scene, outdir, voxel_size=None, seed=None, progress=False, log=None, cluster=None):
    """Run ``scene`` into ``outdir``: sample, mesh and validate every object, then write.

    Every object is sampled, meshed and validated (and every restoration of
    ``[reconstruct]`` and rebuild of ``[sections]`` run) before anything is written;
    the files go to a staging folder first and are moved into place at the end, so a
    failed run leaves ``outdir`` as it was.

    Parameters
    ----------
    scene : Scene
        A loaded scene (:func:`volcsg.scene.load_scene`).
    outdir : str or Path
        The output folder; created if missing.
    voxel_size : float, optional
        Overrides the scene's voxel size, world units.
    seed : int, optional
        Overrides the scene's seed (recorded in the report).
    progress : bool
        Progress bars while sampling.
    log : callable, optional
        ``log(message)`` for progress messages; default: silent.
    cluster : volcsg.parallel.cluster.Cluster, optional
        Sample and mesh the objects tile by tile on it (the same meshes; see
        :mod:`volcsg.parallel.tiles`).

    Returns
    -------
    dict
        The report written as ``report.json``: ``ok`` (every result and restoration
        valid), ``objects`` (per object: role, validation, sampling, mesh, seconds,
        files), ``files``, ``methods`` (the restorations' reports), ``voxel_size``,
        ``seed``, ``versions`` and, with ``[sections]``, ``sections``.

    Raises
    ------
    SceneError
        An output would overwrite an input file, an object is empty at this voxel
        size, or sampling, meshing or a restoration fails; names the object or section.
    """
    t_start = time.perf_counter()
    run = _Run(scene, scene_voxel_size(scene, voxel_size), scene.seed if seed is None else seed, t_start,
               log or (lambda msg: None), _object_names(scene))
    outdir = Path(outdir)
    _check_overwrite(scene, outdir, _planned_files(scene, run.names))
    with one_writer(outdir / LOCK_NAME, outdir):    # one run per folder, before any work
        for name in run.names:
            run.computed[name] = _sample_object(run, name, progress, cluster)
        if scene.reconstruct is not None:
            run.restorations = restore_all(scene, run.voxel_size, run.say, run.computed, cluster)
        if scene.sections is not None:
            run.rebuilt = rebuild_sections(scene, run.voxel_size, run.say, run.computed)
        report = _stage_and_move(run, outdir, log)
    run.say(f"wrote {len(report['files'])} files to {outdir}")
    return report


def _object_names(scene):
    """The scene's objects to sample: ``before`` (unless it is a result), then the results."""
    return ([scene.before] if scene.before and scene.before not in scene.results else []) + scene.results


def _planned_files(scene, names):
    """Every file name a run of ``scene`` may write."""
    extra = [f"restored_{m}" for m in scene.reconstruct["methods"]] if scene.reconstruct else []
    extra += [f"sections_{m}" for m in scene.sections["methods"]] if scene.sections else []
    planned = [f"{n}.{fmt}" for n in names + extra for fmt in scene.formats]
    planned += ["restoration.png"] if extra else []
    planned += ["restoration_closeup.png"] if scene.reconstruct and scene.reconstruct.get("reference") else []
    rec = scene.reconstruct or {}
    planned += ["template.png"] if rec.get("template") or rec.get("templates") else []
    planned += ["optimiser_blend_ga.png"] if "blend_ga" in rec.get("methods", []) else []
    planned += [f"{n}.vdb" for n in names if scene.write_vdb] + ["report.json"]
    planned += ["preview.png", "report.html"] if scene.write_preview else []
    if scene.write_project:
        planned.append(f"{scene.name}.mlp")
        if "ply" not in scene.formats:          # the project's own layer meshes
            planned += [f"{scene.name}.{n}.ply" for n in names + extra]
    return planned


def _check_overwrite(scene, outdir, planned):
    """Refuse a run whose outputs would overwrite the scene file or a file it reads
    (compared by resolved path: links and ``..`` included), or land on a folder."""
    protected = {Path(p).resolve() for p in [scene.path] + scene.inputs}
    if outdir.exists() and not outdir.is_dir():
        raise SceneError(scene.path, "output", f"the output folder {outdir} is a file")
    for f in planned:
        target = (outdir / f).resolve()
        if target in protected:
            raise SceneError(scene.path, "output", f"would overwrite the input file {outdir / f}")
        if target.is_dir():
            raise SceneError(scene.path, "output", f"an output would replace the folder {outdir / f}")


def _sample_object(run, name, progress, cluster):
    """Sample, mesh and validate one object: ``(grid, mesh, validation, seconds)``."""
    scene, h = run.scene, run.voxel_size
    t0 = time.perf_counter()
    run.say(f"{name}: sampling at voxel size {h:.5g}")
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
    run.say(f"{name}: {len(m.faces)} triangles, {'valid' if rep.ok else 'INVALID: ' + '; '.join(rep.problems)}"
            f" ({t3 - t0:.2f} s)")
    return grid, m, rep, {"sample_and_mesh": t1 - t0, "validate": t3 - t1}


def _stage_and_move(run, outdir, log):
    """Write every output into a staging folder in ``outdir``, then move them into place
    as one set: ``report.json`` is the manifest (it lists the files): the old one is
    removed before the first file moves and the new one moves last, so a run killed
    half-way leaves a folder without ``report.json`` (incomplete, and said so by its
    absence) rather than a report that describes files of two runs.  The files an earlier
    run listed in its report that this run does not write are removed with it: the
    report always describes exactly the files beside it."""
    staging = staging_dir(outdir)
    try:
        report = _write_outputs(run, staging, log)
        with interrupts_deferred():          # a Ctrl-C now waits until the set has moved
            earlier = _listed(outdir / "report.json")
            with contextlib.suppress(FileNotFoundError):
                os.unlink(outdir / "report.json")
            for f in sorted(os.listdir(staging)):
                if f != "report.json":
                    os.replace(staging / f, outdir / f)
            inputs = {Path(p).resolve() for p in [run.scene.path] + run.scene.inputs}
            for f in sorted(earlier - set(report["files"])):
                if (outdir / f).resolve() in inputs:     # an earlier output this scene reads
                    continue
                with contextlib.suppress(OSError):
                    os.unlink(outdir / f)
            os.replace(staging / "report.json", outdir / "report.json")
    finally:
        with interrupts_deferred():
            shutil.rmtree(staging, ignore_errors=True)
    return report


def _listed(report_path):
    """The plain file names an earlier ``report.json`` lists (none where it is missing,
    unreadable, or names anything but a file of its own folder)."""
    import json
    try:
        files = json.loads(Path(report_path).read_text()).get("files", [])
    except (OSError, ValueError, AttributeError):
        return set()
    if not isinstance(files, list):
        return set()
    return {f for f in files if isinstance(f, str) and f and Path(f).name == f and not f.startswith(".")
            and (Path(report_path).parent / f).is_file() and not (Path(report_path).parent / f).is_symlink()}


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


def _write_outputs(run, staging, log=None):
    """Meshes, grids, previews and the project into ``staging``, then ``report.json``."""
    scene = run.scene
    say = log or (lambda msg: None)
    say(f"writing {', '.join(scene.formats)}{' and .vdb' if scene.write_vdb else ''} files")
    objects, files = _write_meshes(run, staging)
    if scene.write_preview:
        say("rendering preview.png")
        files += _write_previews(run, staging)
    if scene.write_project:
        files += _write_project(run, staging, files)
    pictures = [f for f in files if f.endswith(".png")]
    if scene.write_preview:
        files.append("report.html")
    report = _report(run, objects, files)
    if scene.write_preview:
        say("writing report.html")
        _write_html(run, staging, report, pictures)
    (staging / "report.json").write_text(dumps_strict(report, indent=2))
    return report


def _write_html(run, staging, report, pictures):
    """``report.html``: the report's figures, the pictures and a 3D view of every object
    written (each restoration coloured by its distance to the reference, its rims drawn)."""
    from ..io.html import VIEW_FACES, fmt, scene_sections, view, write_report_html
    from ..io.preview import decimate

    views = []
    for name in run.written:
        v, f, q = decimate(run.computed[name][1], VIEW_FACES)
        rest = run.restorations.get(name)
        views.append(view(name, v, f, q, [r.points for r in (rest[1].rims or [])] if rest else ()))
    unit = run.scene.units or ""
    lines = [run.scene.description, f"{'all results valid' if report['ok'] else 'NOT all results valid'}; voxel size "
             f"{fmt(report['voxel_size'])} {unit or '(no unit)'}"]
    write_report_html(staging / "report.html", f"volcsg: {run.scene.name}", scene_sections(report, unit), views,
                      pictures, unit, lines)


def _write_meshes(run, staging):
    """Every object's mesh (each format) and grid; returns ``(objects report, file names)``."""
    scene = run.scene
    objects, files = {}, []
    for name in run.written:
        grid, m, rep, secs = run.computed[name]
        own = []
        for fmt in scene.formats:
            m.save(staging / f"{name}.{fmt}", units=scene.units)
            own.append(f"{name}.{fmt}")
        if scene.write_vdb:
            grid.save(staging / f"{name}.vdb")
            own.append(f"{name}.vdb")
        files += own
        objects[name] = {
            "role": ("restored" if name in run.restorations else
                     "result" if name in scene.results else "before"),
            "valid": rep.ok,
            "validation": rep.to_dict(),
            "sampling": grid.stats,
            "mesh": {"method": scene.method, "vertices": len(m.vertices), "faces": len(m.faces)},
            "seconds": secs,
            "files": own,
        }
    return objects, files


def _write_previews(run, staging):
    """``preview.png`` of every object but the restorations, and with restorations and
    ``[reconstruct] panel``, ``restoration.png``; returns the file names."""
    from ..io.preview import render

    scene, computed = run.scene, run.computed
    panels = [(("before: " if n == scene.before else "") + n, computed[n][1]) for n in run.written
              if n not in run.restorations]
    render(panels, staging / "preview.png")
    files = ["preview.png"]
    if run.restorations and scene.reconstruct["panel"]:
        dam = scene.reconstruct["damaged"]
        fig = [(PANEL_TITLES["damaged"], computed[dam][1])] if dam in computed else []
        fig += [(_panel_title(meth, r), computed[n][1]) for n, (meth, r) in run.restorations.items()]
        rims = [[r.points for r in rest.rims or []] for _, rest in run.restorations.values()]
        outlines = [rims[0] if rims else []] * (len(fig) - len(rims)) + rims
        render(fig, staging / "restoration.png", outlines=outlines, unit=run.scene.units or "")
        files.append("restoration.png")
        files += _closeup(run, staging, fig, outlines)
        files += _template_panel(run, staging)
    files += _optimiser_plots(run, staging)
    return files


def _panel_title(meth, r):
    """A restoration's panel title; for ``blend_ga`` whose guard kept the initial
    destinations' fill, said (its panel is then the blend's picture again)."""
    title = PANEL_TITLES[meth] if meth in PANEL_TITLES else f"{meth}: {r.method}"
    if (r.report.optimiser_guard or {}).get("kept") == "initial":
        title += ": the guard kept the blend's fill"
    return title


def _closeup(run, staging, fig, outlines):
    """``restoration_closeup.png``: the same panels framed on the defect (the rims' box,
    grown by half its size), the restorations coloured by their distance to the intact
    surface; written when the scene names a reference."""
    from ..io.preview import render

    rest = [r for _, r in run.restorations.values() if r.rims]
    if not run.scene.reconstruct.get("reference") or not rest:
        return []
    pts = np.vstack([rim.points for rim in rest[0].rims])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    pad = 0.5 * float((hi - lo).max()) + 4 * run.voxel_size
    render(fig, staging / "restoration_closeup.png", outlines=outlines, focus=(lo - pad, hi + pad),
           unit=run.scene.units or "")
    return ["restoration_closeup.png"]


def _template_panel(run, staging):
    """``template.png``: the model aligned, the model warped, the result and the intact
    solid, for the last restoration that fitted the scene's template."""
    from ..io.preview import render

    fitted = [(n, r) for n, (_, r) in run.restorations.items() if getattr(r, "template_views", None)]
    if not fitted:
        return []
    name, r = fitted[-1]
    fig = [(PANEL_TITLES["template"], r.template_views[0]), (PANEL_TITLES["warped"], r.template_views[1]),
           (name, run.computed[name][1])]
    ref = run.scene.reconstruct["reference"]
    if ref in run.computed:
        fig.append((PANEL_TITLES["intact"], run.computed[ref][1]))
    rims = [rim.points for rim in r.rims or []]
    render(fig, staging / "template.png", outlines=[rims] * len(fig))
    return ["template.png"]


def _optimiser_plots(run, staging):
    """``optimiser_<method>.png`` for every restoration the optimiser tuned: the best
    fitness per generation, and with a reference the patch's roughness and hole error
    at the same generations, per blend step (the point blend: of each step's new points;
    a template fit is one step); the title says which fill the guard kept."""
    from ..io.preview import plot_optimiser

    files = []
    for name, (meth, r) in run.restorations.items():
        if meth != "blend_ga" or not r.report.fitness:
            continue
        tracked = (r.report.template or {}).get("generations")
        if tracked:
            steps, rough = [tracked], "roughness of the\nwarped patch (deg)"
        else:
            steps = [s.get("generations") or [{"generation": i, "fitness": f} for i, f in enumerate(s["best"])]
                     for s in r.report.fitness]
            rough = "roughness of the\nstep's new points (deg)"
        guard = r.report.optimiser_guard or {}
        note = ""
        if guard.get("kept") == "initial":
            note = (f"the guard kept the initial destinations' fill (mesh roughness {guard['initial']:.3g} deg "
                    f"against the optimiser's {guard['optimised']:.3g})")
        plot_optimiser(steps, staging / f"optimiser_{meth}.png", title=f"{run.scene.name}: {meth}",
                       unit=run.scene.units or "", note=note, roughness_label=rough)
        files.append(f"optimiser_{meth}.png")
    return files


def _write_project(run, staging, files):
    """The MeshLab project of every object; returns the names it wrote not in ``files``."""
    from ..io.project import save_project

    scene = run.scene
    layers = {n: (staging / f"{n}.ply" if "ply" in scene.formats else run.computed[n][1]) for n in run.written}
    written = save_project(staging / f"{scene.name}.mlp", layers)
    return [p.name for p in written if p.name not in files]


def _report(run, objects, files):
    """The run's report (``report.json``'s content)."""
    from ..sampling.vdb import library_version

    scene = run.scene
    ok = all(run.computed[n][2].ok for n in scene.results + list(run.restorations))
    ok = ok and all(r.report.valid for _, r in run.restorations.values())    # one solid: no stray part
    return {
        "scene": scene.name,
        "scene_file": str(scene.path),
        "description": scene.description,
        "units": scene.units,
        "ok": ok,
        "voxel_size": run.voxel_size,
        "seed": run.seed,
        "objects": objects,
        "files": files + ["report.json"],
        "methods": {meth: _jsonable(r.report.to_dict()) for meth, r in run.restorations.values()},
        "seconds_total": time.perf_counter() - run.t_start,
        "versions": {"volcsg": __version__, "openvdb": library_version(),
                     "numpy": np.__version__},
        **({"sections": {n.split("_", 1)[1]: r for n, r in run.rebuilt.items()}} if run.rebuilt else {}),
    }
