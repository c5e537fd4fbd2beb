"""The figures of a restoration and of the hemisphere test, as typed reports.

:class:`RestorationReport` is :attr:`Restoration.report <volcsg.restoration.api.Restoration>`
and :class:`SectionsReport` the report of :func:`volcsg.from_sections`.  Each
``to_dict()`` gives the keys and values that a scene's ``report.json`` holds under
``methods`` and ``sections``.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields

# present only when the method ran the blend / only when the undamaged solid was given
_BLEND_ONLY = ("synthetic_points", "steps", "fitness_final", "fitness_initial", "control_points",
               "rank_correlation")
_REFERENCE_ONLY = ("hole_max", "hole_rms", "rim_angle_max_reference_deg", "roughness_reference_deg",
                   "hole_surface_rms", "hole_surface_max", "top_error")


@dataclass(kw_only=True)
class RestorationReport:
    """The figures of one :func:`volcsg.restore` run.

    Attributes
    ----------
    method : str
        The restoration method.
    voxel_size : float
        Sampling and meshing resolution, world units.
    points : int
        Surface points of the fitted patch (after thinning to one per voxel).
    rims : int
        Rim loops of the hole (a blind hole has one, a through hole two).
    synthetic_points : int or None
        Synthetic surface points the blend added; None without the blend.
    steps : int or None
        Stretching steps run, over all rims; None without the blend.
    fitness : list of dict or None
        Per rim and stretching step: ``{"rim", "step", "initial", "best"}``, the
        fitness of the initial creature and the best fitness per generation (the point
        blend adds ``folding_refused``); None without the blend.
    fitness_final, fitness_initial : float or None
        Sum over rims and steps of the chosen creatures' fitness, and of the initial
        creatures' fitness; None without the blend.
    bending_energy : float or None
        Sum of the bending energy of the chosen maps; None without the blend.
    folds_map : int
        Sheet points where the map folds (Jacobian determinant <= 0).
    folds_normal : int
        Synthetic points whose mapped normal flipped against the sheet's.
    control_points : list or None
        ``[[q, d]]``: the control points q and destinations d of the first stretching
        step of the first rim, each an (M, 3) nested list; None without the blend.
    gap_warnings : list of str
        The gap warnings of the field's fit.
    valid : bool
        Whether the restored mesh is a closed, manifold, consistently oriented surface.
    genus : int
        Genus of the restored mesh.
    problems : list of str
        What the validation found wrong (empty when valid).
    rim_angle_max_deg, rim_angle_mean_deg : float
        Largest and mean angle between the surface normals 3 voxels either side of the
        rim points, degrees.
    folds_mesh : int
        Faces inside the hole that turn against their neighbourhood.
    folds : int
        ``folds_mesh + folds_map + folds_normal``.
    hole_max, hole_rms : float or None
        Largest and RMS ``|reference(v)|`` over the restored mesh's vertices inside the
        region, world units (for a distance field); None without a reference.
    rim_angle_max_reference_deg : float or None
        The reference's own largest rim angle, degrees; None without a reference.
    roughness_deg : dict
        ``{"mean", "p99", "max"}`` of :func:`~volcsg.restoration.measures.roughness`
        over the restored mesh's faces inside the region, degrees.
    roughness_reference_deg : dict or None
        The same of the reference's mesh at the same voxel size (its faces inside the
        region); None without a reference.
    hole_surface_rms, hole_surface_max : float or None
        Area-weighted RMS and largest distance from the restored faces inside the region
        to the reference's surface (densely sampled), world units
        (:func:`~volcsg.restoration.measures.surface_error`); None without a reference.
    top_error : float or None
        Height of the restored surface's highest point inside the region along the
        hole's axis, less the reference's (a rebuilt cusp tip's error), world units;
        None without a reference.
    template : dict or None
        With a template: ``{"ignored": False, "alignment": {scale, angle_deg,
        translation, rms, overlap, iterations, stretch, tolerance, stages}, "nodes"}``
        (``stages``: the registration's residual after the similarity, the affine and
        the non-rigid stage), or ``{"ignored": True, "reason"}`` for a method that does
        not use it; None without one.
    rank_correlation : dict or None
        ``blend_ga`` with a reference: Spearman's rank correlation between the fitness
        and the quality of the patch each creature makes (``roughness_deg``,
        ``hole_rms``) over the optimiser's ``"first"`` and ``"last"`` populations
        (positive: a lower fitness, a better patch).  For the point blend the mean over
        its steps (each step's own in its ``fitness`` entry; the quality of a step's new
        synthetic points), with a template that of the warped model's points.
    optimiser_guard : dict or None
        ``blend_ga``: the reference-free roughness (degrees) of the fill the optimiser's
        creatures make and of the fill from the initial ones, and which was kept
        (``{"optimised", "initial", "kept"}``): the optimiser's result is kept only where
        it is no rougher.  The blend's figures (fitness, synthetic points, control points,
        bending energy) stay those of the optimiser's run either way.  None for the other
        methods.
    components : int
        Connected components of the restored mesh (one where the damaged solid is one:
        more is a stray part, a problem).
    predicted_error : dict or None
        What the surviving surface predicts of the error, without the intact solid:
        ``{"rms", "max", "band", "seconds"}``, the area-weighted RMS and largest
        distance (world units) of the surface that the same method rebuilds over a band
        ``band`` wide of hidden surviving surface around the rim, to that hidden surface
        (:mod:`volcsg.restoration.problem`); None where it was not asked for.
    chosen : str or None
        ``method="auto"``: the candidate chosen (``"csrbf"``, ``"blend_ga + <model>"``).
    ranking : list of dict or None
        ``method="auto"``: every candidate, ``{"candidate", "method", "template",
        "predicted_error", "seconds"}``, with ``"refused"`` (the reason) for a model that
        could not be aligned, ``"not_used"`` for a model predicted worse than the CSRBF
        fill, ``"rejected"`` for one whose restoration was not valid.
    seconds_data, seconds_blend, seconds_fit, seconds_mesh, seconds_measure, seconds : float
        Wall-clock time of the stages and in all.
    """

    method: str
    voxel_size: float
    points: int
    rims: int
    seconds_data: float = 0.0
    synthetic_points: int | None = None
    steps: int | None = None
    fitness: list | None = None
    fitness_final: float | None = None
    fitness_initial: float | None = None
    bending_energy: float | None = None
    folds_map: int = 0
    folds_normal: int = 0
    control_points: list | None = None
    gap_warnings: list = field(default_factory=list)
    valid: bool = False
    genus: int = 0
    problems: list = field(default_factory=list)
    rim_angle_max_deg: float = 0.0
    rim_angle_mean_deg: float = 0.0
    folds_mesh: int = 0
    folds: int = 0
    hole_max: float | None = None
    hole_rms: float | None = None
    rim_angle_max_reference_deg: float | None = None
    roughness_deg: dict | None = None
    roughness_reference_deg: dict | None = None
    hole_surface_rms: float | None = None
    hole_surface_max: float | None = None
    top_error: float | None = None
    template: dict | None = None
    rank_correlation: dict | None = None
    optimiser_guard: dict | None = None
    components: int = 0
    predicted_error: dict | None = None
    chosen: str | None = None
    ranking: list | None = None
    seconds_blend: float = 0.0
    seconds_fit: float = 0.0
    seconds_mesh: float = 0.0
    seconds_measure: float = 0.0
    seconds: float = 0.0

    def to_dict(self):
        """The report as ``report.json`` holds it under ``methods``.

        Returns
        -------
        dict
            Every attribute, in declaration order, except the blend's figures
            (``synthetic_points``, ``steps``, ``fitness_final``, ``fitness_initial``,
            ``control_points``, ``rank_correlation``) for a method without the blend and the reference's
            (``hole_max``, ``hole_rms``, ``rim_angle_max_reference_deg``) when none was
            given.  Values are not copied.
        """
        skip = set()
        if self.synthetic_points is None:
            skip.update(_BLEND_ONLY)
        if self.hole_max is None:
            skip.update(_REFERENCE_ONLY)
        if self.template is None:
            skip.add("template")
        for key in ("optimiser_guard", "predicted_error", "chosen", "ranking"):
            if getattr(self, key) is None:
                skip.add(key)
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name not in skip}


@dataclass(kw_only=True)
class SectionsReport:
    """The figures of one :func:`volcsg.from_sections` run (the paper's hemisphere test).

    Attributes
    ----------
    method : {"naive_rbf", "csrbf"}
        The field fitted through the sections.
    levels : list of float
        The section levels along the axis, sorted, world units.
    pole : list of float
        The pole point, ``[x, y, z]``.
    points : int
        Points of the fit (thinned section points and the pole).
    max_error, rms_error : float
        Largest and RMS ``|reference(v)|`` over the rebuilt mesh's vertices more than
        2 voxels beyond the lowest level (towards the pole), world units.
    max_error_relative : float
        ``max_error`` over the reference's half-extent across the axis.
    valid : bool
        Whether the rebuilt mesh is a closed, manifold surface.
    seconds : float
        Wall-clock time of the rebuild.
    """

    method: str
    levels: list
    pole: list
    points: int
    max_error: float
    rms_error: float
    max_error_relative: float
    valid: bool
    seconds: float

    def to_dict(self):
        """The report as ``report.json`` holds it under ``sections``.

        Returns
        -------
        dict
            Every attribute, in declaration order.  Values are not copied.
        """
        return {f.name: getattr(self, f.name) for f in fields(self)}
