"""The scene's ``[reconstruct]`` and ``[sections]`` sections: their checks (file and
key in every message) and their runs (every method on the same hole, the
hemisphere rebuilt from sections)."""
from __future__ import annotations

import numpy as np

from ..errors import EmptyResultError, SceneError, VolcsgError
from ..meshing.validation import validate
from .schema import isnum, table


def reconstruct_section(data, path, conv, objname, built, before, seed):
    """Check ``[reconstruct]``; returns a dict of restore() arguments (or None)."""
    from ..restoration import METHODS

    if "reconstruct" not in data:
        return None
    rc = table(data, "reconstruct", path)
    for key in ("damaged", "region"):
        if key not in rc:
            raise SceneError(path, f"reconstruct.{key}", "missing (the section needs damaged and region)")
    rec = {"damaged": objname("reconstruct.damaged", rc["damaged"]),
           "region": objname("reconstruct.region", rc["region"])}
    rec["s2"] = objname("reconstruct.s2", rc["s2"]) if "s2" in rc else None
    ref = rc.get("reference", before)
    rec["reference"] = objname("reconstruct.reference", ref) if ref is not None else None
    methods = rc.get("methods", list(METHODS))
    if not isinstance(methods, list) or not methods or any(m not in METHODS for m in methods) \
            or len(set(methods)) < len(methods):
        raise SceneError(path, "reconstruct.methods", f"must be a list of distinct names from {list(METHODS)}, got {methods!r}")
    rec["methods"] = methods
    cp = rc.get("control_points", 20)
    if isinstance(cp, list):
        if len(cp) < 3 or not all(isinstance(x, list) and len(x) == 3 and all(isnum(y) for y in x) for x in cp):
            raise SceneError(path, "reconstruct.control_points", "must be a count or a list of at least 3 points [x, y, z]")
        cp = np.array(cp, dtype=np.float64)
    else:
        cp = conv("reconstruct.control_points", "int", cp)
        if cp < 3:
            raise SceneError(path, "reconstruct.control_points", f"must be at least 3, got {cp}")
    rec["control_points"] = cp
    for key, low in (("population", 5), ("generations", 1), ("steps", 1), ("m", 2)):
        if key in rc:
            v = conv(f"reconstruct.{key}", "int", rc[key])
            if v < low:
                raise SceneError(path, f"reconstruct.{key}", f"must be at least {low}, got {v}")
            rec[key] = v
    if "lambda" in rc:
        lam = conv("reconstruct.lambda", "num", rc["lambda"])
        if lam < 0:
            raise SceneError(path, "reconstruct.lambda", f"must be >= 0, got {lam!r}")
        rec["lam"] = lam
    from ..restoration.optimizers import OPTIMIZERS
    if "optimizer" in rc:
        o = conv("reconstruct.optimizer", "str", rc["optimizer"])
        if o not in OPTIMIZERS:
            raise SceneError(path, "reconstruct.optimizer", f"must be one of {sorted(OPTIMIZERS)}, got {o!r}")
        rec["optimizer"] = o
    rec["seed"] = conv("reconstruct.seed", "int", rc.get("seed", seed))
    rec["panel"] = conv("reconstruct.panel", "bool", rc.get("panel", True))
    return rec


def sections_section(data, path, conv, objname):
    """Check ``[sections]``; returns a dict of from_sections() arguments (or None)."""
    if "sections" not in data:
        return None
    st = table(data, "sections", path)
    if "reference" not in st or "levels" not in st or "pole" not in st:
        raise SceneError(path, "sections", "needs reference, levels and pole")
    lv = st["levels"]
    if not isinstance(lv, list) or not lv or not all(isnum(x) for x in lv):
        raise SceneError(path, "sections.levels", f"must be a list of heights, got {lv!r}")
    ms = st.get("methods", ["naive_rbf", "csrbf"])
    if not isinstance(ms, list) or not ms or any(m not in ("naive_rbf", "csrbf") for m in ms):
        raise SceneError(path, "sections.methods", f"must be a list drawn from ['naive_rbf', 'csrbf'], got {ms!r}")
    return {"reference": objname("sections.reference", st["reference"]), "levels": [float(x) for x in lv],
            "pole": conv("sections.pole", "vec3", st["pole"]), "methods": ms}


def restore_all(scene, h, say, computed, cluster=None):
    """Every method of ``[reconstruct]`` on the same hole; adds ``restored_<method>`` meshes."""
    from ..restoration import restore

    rec = scene.reconstruct
    obj = scene.objects
    args = {k: v for k, v in rec.items() if k not in ("damaged", "region", "s2", "reference", "methods", "panel")}
    out = {}
    for method in rec["methods"]:
        say(f"restoring {rec['damaged']} with {method}")
        try:
            r = restore(obj[rec["damaged"]], obj[rec["region"]], s2=obj[rec["s2"]] if rec["s2"] else None,
                        method=method, voxel_size=h,
                        reference=obj[rec["reference"]] if rec["reference"] else None, log=say,
                        cluster=cluster, **args)
        except EmptyResultError as e:
            raise SceneError(scene.path, "reconstruct", f"{method}: the restored solid is empty: {e}") from None
        except VolcsgError as e:
            raise SceneError(scene.path, "reconstruct", f"{method}: {e}") from None
        name = f"restored_{method}"
        rep = validate(r.mesh)
        computed[name] = (r.grid, r.mesh, rep, {"restore": r.report["seconds"]})
        out[name] = (method, r)
        say(f"{method}: hole max {r.report.get('hole_max', float('nan')):.4g}, "
            f"{'valid' if rep.ok else 'INVALID'} ({r.report['seconds']:.2f} s)")
    return out


def rebuild_sections(scene, h, say, computed):
    """Every method of ``[sections]``; adds ``sections_<method>`` meshes to ``computed``."""
    from ..restoration import from_sections

    rebuilt = {}
    sc = scene.sections
    for meth in sc["methods"]:
        say(f"rebuilding {sc['reference']} from {len(sc['levels'])} sections and a pole with {meth}")
        try:
            _, rep, grid, m = from_sections(scene.objects[sc["reference"]], sc["levels"], sc["pole"],
                                            method=meth, voxel_size=h)
        except VolcsgError as e:
            raise SceneError(scene.path, "sections", f"{meth}: {e}") from None
        computed[f"sections_{meth}"] = (grid, m, validate(m), {"rebuild": rep["seconds"]})
        rebuilt[f"sections_{meth}"] = rep
        say(f"{meth}: max error {rep['max_error']:.4g} ({100 * rep['max_error_relative']:.1f}% of the radius)")
    return rebuilt
