"""Strict JSON (RFC 8259) out of volcsg's reports: no ``NaN`` or ``Infinity`` tokens.

Python's :func:`json.dumps` writes ``NaN``, ``Infinity`` and ``-Infinity`` by default,
which no strict JSON reader accepts.  :func:`strict_json` replaces every non-finite
float by ``null`` and, inside a dict, adds a sibling key ``<key>_nonfinite`` holding
``"nan"``, ``"inf"`` or ``"-inf"``, so the reason is kept.  :func:`dumps_strict`
sanitises and then dumps with ``allow_nan=False``: a non-finite number that slips
through is an error, not a silent ``NaN`` in a file.
"""
from __future__ import annotations

import json
import math
from pathlib import PurePath

import numpy as np

NONFINITE_SUFFIX = "_nonfinite"     # the sibling key that says why a value is null


def _why(x):
    return "nan" if math.isnan(x) else ("inf" if x > 0 else "-inf")


def _scalar(x):
    """``x`` as a plain Python scalar if it is one (numpy included), else ``x``."""
    if isinstance(x, np.generic):
        return x.item()
    return x


def strict_json(obj):
    """A copy of ``obj`` that :func:`json.dumps` can write with ``allow_nan=False``.

    Parameters
    ----------
    obj : object
        Dicts, lists, tuples, numpy arrays and scalars, Paths, strings, numbers,
        booleans and None, nested in any way.

    Returns
    -------
    object
        The same structure with dicts and lists (tuples and arrays become lists,
        numpy scalars Python scalars, Paths strings, dict keys strings); every NaN or
        infinity is ``None``, and in a dict the key ``<key>_nonfinite`` (unless the
        dict has it already) says ``"nan"``, ``"inf"`` or ``"-inf"``.  Objects of
        other types are returned as they are (``json.dumps`` will refuse them).
    """
    obj = _scalar(obj)
    if isinstance(obj, dict):
        out = {}
        for k, v in obj.items():
            key = str(_scalar(k)) if not isinstance(k, str) else k
            v = _scalar(v)
            if isinstance(v, float) and not math.isfinite(v):
                out[key] = None
                out.setdefault(key + NONFINITE_SUFFIX, _why(v))
            else:
                out[key] = strict_json(v)
        return out
    if isinstance(obj, (list, tuple, np.ndarray)):
        return [strict_json(v) for v in (obj.tolist() if isinstance(obj, np.ndarray) else obj)]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, PurePath):
        return str(obj)
    return obj


def dumps_strict(obj, **kwargs):
    """``json.dumps(strict_json(obj), allow_nan=False, **kwargs)``.

    Parameters
    ----------
    obj : object
        As for :func:`strict_json`.
    **kwargs
        More arguments of :func:`json.dumps` (``indent``, ...).

    Returns
    -------
    str
        Strict JSON text.

    Raises
    ------
    ValueError
        A non-finite number survived the sanitising (a bug).
    TypeError
        ``obj`` holds something JSON cannot represent.
    """
    return json.dumps(strict_json(obj), allow_nan=False, **kwargs)
