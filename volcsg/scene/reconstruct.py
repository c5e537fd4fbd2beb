"""The scene's ``[reconstruct]`` and ``[sections]`` sections: their checks (file and
key in every message) and their runs (every method on the same hole, the
hemisphere rebuilt from sections)."""
from __future__ import annotations

from ..errors import EmptyResultError, SceneError, TemplateError, VolcsgError
from ..meshing.validation import validate
from .schema import MAX_SECTION_LEVELS, isfinite, table


# the [reconstruct] keys that are options of restore(), and their names there
_OPTION_KEYS = {"control_points": "control_points", "population": "population",
                "generations": "generations", "steps": "steps", "m": "m", "lambda": "lam",
                "optimizer": "optimizer", "seed": "seed", "field_base": "field_base"}
_SCENE_KEYS = {name: key for key, name in _OPTION_KEYS.items()}


def reconstruct_section(data, path, conv, objname, built, before, seed):
    """Check a scene's ``[reconstruct]`` section.

    The options of :func:`volcsg.restore` are checked by
    :class:`~volcsg.restoration.options.RestoreOptions` (their single home); this
    function checks the section's own keys (the objects, the list of methods, the
    panel) and points every error at its key.

    Parameters
    ----------
    data : dict
        The parsed scene file.
    path : str or Path
        The scene file, for the messages.
    conv : callable
        ``conv(where, kind, value)``: the scene's type check and conversion of a value.
    objname : callable
        ``objname(where, name)``: the name of a defined object, checked.
    built : dict
        The scene's objects (unused).
    before : str or None
        The scene's ``before`` object: the default reference.
    seed : int
        The scene's seed: the default of ``reconstruct.seed``.

    Returns
    -------
    dict or None
        None without the section; else the objects' names (``damaged``, ``region``,
        ``s2``, ``reference``), ``methods``, ``panel``, and the restore() options the
        section gives (``control_points`` and ``seed`` always).

    Raises
    ------
    SceneError
        Naming the file and the key (``reconstruct.<key>``) at fault.
    """
    from ..restoration.options import CHOICES

    if "reconstruct" not in data:
        return None
    rc = table(data, "reconstruct", path)
    for key in ("damaged", "region"):
        if key not in rc:
            raise SceneError(path, f"reconstruct.{key}", "missing (the section needs damaged and region)")
    rec = {"damaged": objname("reconstruct.damaged", rc["damaged"]),
           "region": objname("reconstruct.region", rc["region"])}
    rec["s2"] = objname("reconstruct.s2", rc["s2"]) if "s2" in rc else None
    rec["template"] = objname("reconstruct.template", rc["template"]) if "template" in rc else None
    if rec["template"] is not None and rec["template"] == rec["damaged"]:
        raise SceneError(path, "reconstruct.template", f"names the damaged object {rec['damaged']!r} itself: "
                                                       "a model of the intact object is needed")
    rec["templates"] = _templates(rc, path, objname, rec)
    ref = rc.get("reference", before)
    rec["reference"] = objname("reconstruct.reference", ref) if ref is not None else None
    methods = rc.get("methods", ["auto"])
    if not isinstance(methods, list) or not methods or any(not isinstance(m, str) or m not in CHOICES for m in methods) \
            or len(set(methods)) < len(methods):
        raise SceneError(path, "reconstruct.methods", f"must be a list of distinct names from {list(CHOICES)}, got {methods!r}")
    if rec["templates"] and methods != ["auto"]:
        raise SceneError(path, "reconstruct.templates", f"several models are ranked by methods = [\"auto\"] only, "
                                                        f"not by {methods!r}: use template for one model")
    rec["methods"] = methods
    rec.update(_restore_options(rc, path, seed))
    rec["panel"] = conv("reconstruct.panel", "bool", rc.get("panel", True))
    return rec


def _templates(rc, path, objname, rec):
    """``reconstruct.templates``: a list of distinct object names (models for ``auto``)."""
    names = rc.get("templates", [])
    if not isinstance(names, list) or any(not isinstance(n, str) for n in names) or len(set(names)) < len(names):
        raise SceneError(path, "reconstruct.templates", f"must be a list of distinct object names, got {names!r}")
    for i, n in enumerate(names):
        objname(f"reconstruct.templates[{i}]", n)
        if n == rec["damaged"]:
            raise SceneError(path, f"reconstruct.templates[{i}]", f"names the damaged object {n!r} itself: "
                                                                   "a model of the intact object is needed")
        if n == rec["template"]:
            raise SceneError(path, f"reconstruct.templates[{i}]", f"{n!r} is the template already")
    return names


def _restore_options(rc, path, seed):
    """The restore() options that ``[reconstruct]`` gives, checked by RestoreOptions; a
    refused one raises a SceneError at its key."""
    from ..restoration.options import OptionError, RestoreOptions

    given = {name: rc[key] for key, name in _OPTION_KEYS.items() if key in rc}
    given.setdefault("control_points", 20)
    given.setdefault("seed", seed)
    try:
        opts = RestoreOptions(**given)
    except OptionError as e:
        raise SceneError(path, f"reconstruct.{_SCENE_KEYS[e.option]}", str(e)) from None
    return {name: getattr(opts, name) for name in given}


def sections_section(data, path, conv, objname):
    """Check a scene's ``[sections]`` section.

    Parameters
    ----------
    data : dict
        The parsed scene file.
    path : str or Path
        The scene file, for the messages.
    conv : callable
        ``conv(where, kind, value)``: the scene's type check and conversion of a value.
    objname : callable
        ``objname(where, name)``: the name of a defined object, checked.

    Returns
    -------
    dict or None
        None without the section; else the from_sections() arguments: ``reference``
        (an object's name), ``levels``, ``pole`` and ``methods``.

    Raises
    ------
    SceneError
        Naming the file and the key (``sections.<key>``) at fault.
    """
    if "sections" not in data:
        return None
    st = table(data, "sections", path)
    if "reference" not in st or "levels" not in st or "pole" not in st:
        raise SceneError(path, "sections", "needs reference, levels and pole")
    lv = st["levels"]
    if not isinstance(lv, list) or not lv or not all(isfinite(x) for x in lv):
        raise SceneError(path, "sections.levels", f"must be a list of finite heights, got {lv!r}")
    if len(lv) > MAX_SECTION_LEVELS:
        raise SceneError(path, "sections.levels", f"at most {MAX_SECTION_LEVELS} levels, got {len(lv)}")
    ms = st.get("methods", ["naive_rbf", "csrbf"])
    if not isinstance(ms, list) or not ms or any(m not in ("naive_rbf", "csrbf") for m in ms):
        raise SceneError(path, "sections.methods", f"must be a list drawn from ['naive_rbf', 'csrbf'], got {ms!r}")
    return {"reference": objname("sections.reference", st["reference"]), "levels": [float(x) for x in lv],
            "pole": conv("sections.pole", "vec3", st["pole"]), "methods": ms}


def restore_all(scene, h, say, computed, cluster=None):
    """Run every method of ``[reconstruct]`` on the same hole.

    Parameters
    ----------
    scene : Scene
        A loaded scene with a ``[reconstruct]`` section.
    h : float
        Voxel size, world units.
    say : callable
        Called with progress lines.
    computed : dict
        Name -> ``(grid, mesh, validation, seconds)``; ``restored_<method>`` entries
        are added.
    cluster : volcsg.parallel.cluster.Cluster, optional
        Sample and mesh tile by tile on it.

    Returns
    -------
    dict
        ``restored_<method>`` -> ``(method, Restoration)``.

    Raises
    ------
    SceneError
        When a method fails (naming it).
    """
    from ..restoration import restore

    rec = scene.reconstruct
    obj = scene.objects
    args = {k: v for k, v in rec.items()
            if k not in ("damaged", "region", "s2", "template", "templates", "reference", "methods", "panel")}
    out = {}
    for method in rec["methods"]:
        say(f"restoring {rec['damaged']} with {method}")
        try:
            r = restore(obj[rec["damaged"]], obj[rec["region"]], s2=obj[rec["s2"]] if rec["s2"] else None,
                        template=obj[rec["template"]] if rec["template"] else None,
                        templates={n: obj[n] for n in rec.get("templates", [])} or None, method=method, voxel_size=h,
                        reference=obj[rec["reference"]] if rec["reference"] else None, log=say,
                        cluster=cluster, **args)
        except EmptyResultError as e:
            raise SceneError(scene.path, "reconstruct", f"{method}: the restored solid is empty: {e}") from None
        except TemplateError as e:
            raise SceneError(scene.path, "reconstruct.template", f"{method}: {e}") from None
        except VolcsgError as e:
            raise SceneError(scene.path, "reconstruct", f"{method}: {e}") from None
        name = f"restored_{method}"
        if r.report.template is not None and not r.report.template.get("ignored") and rec["panel"]:
            from ..restoration.template import views
            r.template_views = views(r.blend, r.field.map, 2.5 * h)
        rep = validate(r.mesh)
        computed[name] = (r.grid, r.mesh, rep, {"restore": r.report.seconds})
        out[name] = (method, r)
        hole_max = float("nan") if r.report.hole_max is None else r.report.hole_max
        pred = r.report.predicted_error or {}
        said = f", predicted error {pred['rms']:.4g}" if pred.get("rms") is not None else ""
        say(f"{r.method}: hole max {hole_max:.4g}{said}, "
            f"{'valid' if r.report.valid else 'INVALID'} ({r.report.seconds:.2f} s)")
    return out


def rebuild_sections(scene, h, say, computed):
    """Run every method of ``[sections]``.

    Parameters
    ----------
    scene : Scene
        A loaded scene with a ``[sections]`` section.
    h : float
        Voxel size, world units.
    say : callable
        Called with progress lines.
    computed : dict
        Name -> ``(grid, mesh, validation, seconds)``; ``sections_<method>`` entries
        are added.

    Returns
    -------
    dict
        ``sections_<method>`` -> the report as a dict
        (:meth:`~volcsg.restoration.report.SectionsReport.to_dict`), as ``report.json``
        holds it under ``sections``.

    Raises
    ------
    SceneError
        When a method fails (naming it).
    """
    from ..restoration import from_sections

    rebuilt = {}
    sc = scene.sections
    for meth in sc["methods"]:
        say(f"rebuilding {sc['reference']} from {len(sc['levels'])} sections and a pole with {meth}")
        try:
            rb = from_sections(scene.objects[sc["reference"]], sc["levels"], sc["pole"], method=meth,
                               voxel_size=h)
        except VolcsgError as e:
            raise SceneError(scene.path, "sections", f"{meth}: {e}") from None
        rep = rb.report
        computed[f"sections_{meth}"] = (rb.grid, rb.mesh, validate(rb.mesh), {"rebuild": rep.seconds})
        rebuilt[f"sections_{meth}"] = rep.to_dict()
        say(f"{meth}: max error {rep.max_error:.4g} ({100 * rep.max_error_relative:.1f}% of the radius)")
    return rebuilt
