"""Length units: what a scene's world unit is, and how files that know units are told.

A scene's ``[scene] units`` (default ``"mm"``) names its world unit.  3MF files carry
it in their ``unit`` attribute; GLB files are in metres (glTF's unit), converted.
"""
from __future__ import annotations

from ..errors import ParameterError

#: unit name -> metres per unit
METRES = {"um": 1e-6, "mm": 1e-3, "cm": 1e-2, "m": 1.0, "in": 0.0254, "ft": 0.3048}
#: unit name -> 3MF's ``unit`` attribute
THREEMF = {"um": "micron", "mm": "millimeter", "cm": "centimeter", "m": "meter", "in": "inch", "ft": "foot"}
#: 3MF's ``unit`` attribute (and the plural spellings readers report) -> millimetres
MM_PER_3MF = {"micron": 1e-3, "millimeter": 1.0, "centimeter": 10.0, "inch": 25.4, "foot": 304.8,
              "meter": 1000.0, "microns": 1e-3, "millimeters": 1.0, "centimeters": 10.0, "inches": 25.4,
              "feet": 304.8, "meters": 1000.0}
DEFAULT = "mm"


def check_units(units, name="units"):
    """``units`` checked: one of :data:`METRES`' names.

    Raises
    ------
    ParameterError
        Naming the known units.
    """
    if not isinstance(units, str) or units not in METRES:
        raise ParameterError(f"{name} must be one of {', '.join(METRES)}, got {units!r}")
    return units
