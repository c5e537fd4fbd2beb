"""The options of :func:`volcsg.restore`, checked once, at entry."""
from __future__ import annotations

METHODS = ("naive_rbf", "csrbf", "blend", "blend_ga")   # every restoration method, in the paper's order
