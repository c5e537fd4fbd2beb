"""The options of :func:`volcsg.restore`, checked once, at entry.

:class:`RestoreOptions` is the single home of their checks: :func:`volcsg.restore`
builds one before it samples anything, the scene loader builds one for its
``[reconstruct]`` section (and points at the key of the option at fault), and the
stages behind them (:func:`volcsg.restoration.blend.blend`, ...) take the checked
values as they are.
"""
from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from ..errors import ParameterError
from .optimizers import OPTIMIZERS

METHODS = ("naive_rbf", "csrbf", "blend", "blend_ga")   # every restoration method, in the paper's order
CHOICES = METHODS + ("auto",)  # what ``method`` takes: a method, or the one predicted best
LAMBDA = 1.0                   # weight of the (scaled) bending energy in the fitness
# blend_ga with a template keeps the optimiser's warp only where the warped model's
# patch is no rougher than with the initial creature by more than this share (that
# roughness is measured on the warped model's samples, without meshing, and resolves
# about 1 %: the fills' mesh roughness moved by -0.5..+0.7 % between blend and blend_ga
# over the molar's library family while the hole error fell by 4-35 %).  The point
# blend's guard meshes both fills around the region and compares the report's own
# roughness, with no tolerance.
GUARD_TOLERANCE = 0.01

# Ceilings of the options (issue 13: no input may run until killed or eat the machine).
# The defaults are far below them; a run at the ceilings is slow but finishes.
MAX_POPULATION = 1000          # creatures per generation of the optimiser
MAX_GENERATIONS = 10000        # generations of the optimiser
MAX_STEPS = 100                # stretching steps of the blend
MAX_EVALUATIONS = 10 ** 6      # population x generations x steps: the optimiser's blend steps in all
MAX_CONTROL_POINTS = 1000      # rim control points (a count or the points themselves)
MAX_M = 10                     # order of the volume spline
MAX_BASE = 3000               # points of the field's global base (3x with offsets, + guides: < GLOBAL_MAX)
MAX_GLOBAL = 100000            # surface points of naive_rbf (its dense system is ~3x this squared)
MAX_SEED = 2 ** 63 - 1         # seeds must fit numpy's generators
MAX_LAMBDA = 1e6               # the bending energy's weight: scaled to the residuals, 1e6 is all bending


class OptionError(ParameterError):
    """A :class:`~volcsg.errors.ParameterError` that names the option at fault.

    Attributes
    ----------
    option : str
        The field of :class:`RestoreOptions` whose value was refused (``"lam"``, ...).
    """

    def __init__(self, option, message):
        super().__init__(message)
        self.option = option


def _whole(name, low, high):
    def check(value):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
            raise OptionError(name, f"{name} must be a whole number >= {low}, got {value!r}")
        if value > high:
            raise OptionError(name, f"{name} must be at most {high}, got {value!r}")
        return value
    return check


def _positive_or_none(name):
    def check(value):
        if value is None:
            return None
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
                or not np.isfinite(value) or value <= 0:
            raise OptionError(name, f"{name} must be a positive number (or None for the default), got {value!r}")
        return float(value)
    return check


def _method(value):
    if not isinstance(value, str) or value not in CHOICES:
        raise OptionError("method", f"method must be one of {CHOICES}, got {value!r}")
    return value


def _control_points(value):
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        if value < 3:
            raise OptionError("control_points", f"control_points must be at least 3, got {int(value)}")
        if value > MAX_CONTROL_POINTS:
            raise OptionError("control_points", f"control_points must be at most {MAX_CONTROL_POINTS}, "
                                                f"got {int(value)}")
        return int(value)
    got = f"an array of shape {value.shape}" if isinstance(value, np.ndarray) else repr(value)
    bad = f"control_points must be a count (>= 3) or an (M >= 3, 3) array of points, got {got}"
    try:
        q = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise OptionError("control_points", bad) from None
    if q.ndim != 2 or q.shape[1] != 3 or len(q) < 3 or not np.all(np.isfinite(q)):
        raise OptionError("control_points", bad)
    if np.max(np.abs(q)) > 1e150:         # their distances to the rim would overflow
        i = int(np.argmax(np.max(np.abs(q), axis=1)))
        raise OptionError("control_points", f"control point {q[i].tolist()} (index {i}) lies beyond 1e150: "
                                            "control points lie on the rim of the hole")
    if len(q) > MAX_CONTROL_POINTS:
        raise OptionError("control_points", f"control_points must be at most {MAX_CONTROL_POINTS} points, "
                                            f"got {len(q)}")
    return tuple(tuple(p) for p in q.tolist())


def _lam(value):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value <= MAX_LAMBDA:
        raise OptionError("lam", f"lam (the weight lambda of the bending energy, scaled to the residuals) "
                                 f"must be a number from 0 to {MAX_LAMBDA:g}, got {value!r}")
    return float(value)


def _optimizer(value):
    if not callable(value) and (not isinstance(value, str) or value not in OPTIMIZERS):
        raise OptionError("optimizer", f"optimizer must be one of {sorted(OPTIMIZERS)} or a callable, "
                                       f"got {value!r}")
    return value


def _field_base(value):
    if (isinstance(value, bool) or not isinstance(value, (int, np.integer))
            or not (value == 0 or 10 <= value <= MAX_BASE)):
        raise OptionError("field_base", f"field_base (surface points of the field's global base) must be 0 "
                                        f"(none) or a whole number from 10 to {MAX_BASE}, got {value!r}")
    return int(value)


_CHECKS = {
    "method": _method, "control_points": _control_points, "seed": _whole("seed", 0, MAX_SEED),
    "voxel_size": _positive_or_none("voxel_size"), "steps": _whole("steps", 1, MAX_STEPS),
    "population": _whole("population", 5, MAX_POPULATION),
    "generations": _whole("generations", 1, MAX_GENERATIONS), "lam": _lam,
    "m": _whole("m", 2, MAX_M), "optimizer": _optimizer, "grow": _positive_or_none("grow"),
    "patch": _positive_or_none("patch"), "max_global": _whole("max_global", 1, MAX_GLOBAL),
    "field_base": _field_base,
}


@dataclass(frozen=True)
class RestoreOptions:
    """Every option of :func:`volcsg.restore`, checked once, when built.

    Parameters
    ----------
    method : {"blend_ga", "blend", "csrbf", "naive_rbf", "auto"}
        The restoration method (see :data:`METHODS`), or ``"auto"``: the one predicted
        best.
    control_points : int or (M, 3) array_like of float
        The rim's control points q: how many, evenly spaced (3 to
        :data:`MAX_CONTROL_POINTS`), or the points
        themselves (world units; snapped to the rim).  Points are kept as a tuple of
        ``(x, y, z)`` tuples, so the options stay immutable and comparable.
    seed : int
        Seeds the optimiser and the subsamples (>= 0): a run is reproducible.
    voxel_size : float or None
        Surface sampling and meshing resolution, world units; None: 1/128 of the
        damaged solid's extent.
    steps : int
        Stretching steps of the blend (1 to :data:`MAX_STEPS`).
    population : int
        Creatures per generation of the optimiser (5 to :data:`MAX_POPULATION`).
    generations : int
        Generations of the optimiser (1 to :data:`MAX_GENERATIONS`).
    lam : float
        Weight lambda of the (scaled) bending energy in the fitness (>= 0).
    m : int
        Order of the volume spline (2 to :data:`MAX_M`; the paper saw folding with m = 3).
    optimizer : str or callable
        A name from :data:`volcsg.restoration.optimizers.OPTIMIZERS`, or a callable
        ``optimizer(fitness, init, bounds, generations, seed) -> (x, f, history)``.
    grow : float or None
        How far beyond the region the field may add material, world units; None: 2 voxels.
    patch : float or None
        Surface within this distance of the region is fitted, world units; None: 1.5 x
        the rim radius + 4 voxels.
    max_global : int
        Surface points for ``naive_rbf`` (1 to :data:`MAX_GLOBAL`; its constraints are
        about 3x this).
    field_base : int
        0, or 10 to :data:`MAX_BASE` surface points of a global polyharmonic base under
        the field of ``csrbf`` and the blends (see :func:`volcsg.restore`).

    Raises
    ------
    OptionError
        (a :class:`~volcsg.errors.ParameterError`) naming the first option whose value
        is refused, and the value, e.g. ``generations must be a whole number >= 1, got 0``.
    """

    method: str = "blend_ga"
    control_points: int | tuple = 20
    seed: int = 0
    voxel_size: float | None = None
    steps: int = 5
    population: int = 30
    generations: int = 40
    lam: float = LAMBDA
    m: int = 2
    optimizer: object = "differential_evolution"
    grow: float | None = None
    patch: float | None = None
    max_global: int = 3000
    field_base: int = 0

    def __post_init__(self):
        for f in fields(self):
            object.__setattr__(self, f.name, _CHECKS[f.name](getattr(self, f.name)))
        work = self.population * self.generations * self.steps
        if self.method in ("blend_ga", "auto") and work > MAX_EVALUATIONS:
            raise OptionError("generations", f"population x generations x steps = {work}, over the ceiling of "
                                             f"{MAX_EVALUATIONS} blend steps for the optimiser; lower one of them")

    @property
    def blends(self):
        """Whether the method runs the blend (``"blend"`` or ``"blend_ga"``)."""
        return self.method in ("blend", "blend_ga")
