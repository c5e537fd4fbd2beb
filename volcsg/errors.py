"""Exceptions raised at volcsg's public boundary.

Every user mistake raises a subclass of :class:`VolcsgError` with the offending
value in its message; the CLI turns these into a one-line message and exit code 2.
"""


class VolcsgError(Exception):
    """Base class for every error volcsg raises on purpose."""


class ParameterError(VolcsgError, ValueError):
    """A parameter has the wrong type or an impossible value (negative radius, ...)."""


class BoundsError(VolcsgError, ValueError):
    """A shape has no finite bounding box and none was given."""


class MemoryBudgetError(VolcsgError, MemoryError):
    """A run would need more memory than its budget; raised before allocating."""


class EmptyResultError(VolcsgError):
    """A shape has no surface inside its bounds (for example a drill removed everything)."""


class MeshFileError(VolcsgError, OSError):
    """A mesh or grid file cannot be read or written, or holds no usable data."""


class ProgramError(VolcsgError, ValueError):
    """A formula or a field program is malformed; the message names the column or the
    file and line."""


class SceneError(VolcsgError):
    """A scene file is malformed; the message names the file and the key or line."""

    def __init__(self, path, where, message):
        self.path = str(path)
        self.where = where
        self.message = message
        loc = f"{self.path}: {where}: " if where else f"{self.path}: "
        super().__init__(loc + message)


class TemplateError(ParameterError):
    """A template (model) that cannot be used for a restoration: it cannot be aligned to
    the surviving surface, or the hole has several rims."""


class OutputBusyError(VolcsgError):
    """Another volcsg process is writing the same output (folder or file) right now."""


class Terminated(KeyboardInterrupt):
    """SIGTERM, handled as a Ctrl-C (the same clean-up: nothing half-written is left, the
    staging folder is removed); the command then exits 143."""


def not_finite(value, point):
    """The words of the contract for a field that is NaN or infinite at ``point``: the
    value, the point, and what makes such a value (for a one-line error)."""
    import math
    v = float(value)
    why = ("undefined there: 0/0, the root or logarithm of a negative number, or a parameter that overflows"
           if math.isnan(v) else "a division by zero, a logarithm of 0, or a parameter that overflows "
           "(huge factors, distances or counts)")
    return f"evaluates to {v} at {[round(float(c), 6) for c in point]}: {why}"
