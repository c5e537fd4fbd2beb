"""Proving a Mesh watertight with manifold3d: ``validate(mesh) -> Report``.

``ok`` holds only when manifold3d's status is ``NoError``, every edge is shared by
exactly two faces in opposite directions (closed and consistently oriented), and the
volume is positive (manifold3d accepts an inside-out mesh with negative volume).
"""
from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field

import numpy as np

from ..errors import ParameterError
from .mesh import Mesh


@dataclass
class Report:
    ok: bool
    status: str
    volume: float
    area: float
    genus: int | None
    components: int
    boundary_edges: int
    nonmanifold_edges: int
    vertices: int
    faces: int
    bounds: list
    problems: list = field(default_factory=list)

    def to_dict(self):
        return asdict(self)

    def to_json(self, indent=2):
        return json.dumps(self.to_dict(), indent=indent)


def edge_census(faces):
    """Directed edges ``e (3F, 2)``, the index of each one's undirected edge ``inv (3F,)``
    and how many faces use each undirected edge ``cnt``."""
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]).astype(np.int64)
    lo, hi = e.min(axis=1), e.max(axis=1)
    key = lo * (int(faces.max()) + 1) + hi          # one int64 per undirected edge
    _, inv, cnt = np.unique(key, return_inverse=True, return_counts=True)
    return e, inv.reshape(-1), cnt


def edge_counts(faces):
    """``(boundary, nonmanifold, misoriented)`` undirected edge counts of ``faces (F, 3)``."""
    e, inv, cnt = edge_census(faces)
    boundary = int(np.count_nonzero(cnt == 1))
    nonmanifold = int(np.count_nonzero(cnt > 2))
    # on an edge used twice, the two directed copies must differ (opposite directions)
    fsum = np.bincount(inv, weights=(e[:, 0] < e[:, 1]), minlength=len(cnt))
    misoriented = int(np.count_nonzero((cnt == 2) & (fsum != 1)))
    return boundary, nonmanifold, misoriented


def validate(mesh):
    """Check ``mesh`` with manifold3d and our own edge census; returns a Report."""
    import manifold3d as m3d

    if not isinstance(mesh, Mesh):
        raise ParameterError(f"validate() takes a Mesh, got {type(mesh).__name__}")
    problems = []
    if len(mesh.faces) == 0:
        return Report(False, "Empty", 0.0, 0.0, None, 0, 0, 0, len(mesh.vertices), 0, [], ["no faces"])
    boundary, nonmanifold, misoriented = edge_counts(mesh.faces)
    if boundary:
        problems.append(f"{boundary} boundary edges (holes)")
    if nonmanifold:
        problems.append(f"{nonmanifold} edges shared by more than two faces")
    if misoriented:
        problems.append(f"{misoriented} edges whose faces disagree on orientation")
    m = m3d.Mesh(vert_properties=np.ascontiguousarray(mesh.vertices, dtype=np.float32),
                 tri_verts=np.ascontiguousarray(mesh.faces, dtype=np.uint32))
    man = m3d.Manifold(m)
    status = man.status().name
    if status != "NoError":
        problems.append(f"manifold3d status {status}")
        volume, area, genus, components = mesh.signed_volume, mesh.area, None, 0
    else:
        volume, area = float(man.volume()), float(man.surface_area())
        genus, components = int(man.genus()), len(man.decompose())
        if mesh.signed_volume <= 0:
            problems.append(f"inside-out: signed volume {mesh.signed_volume:g} <= 0")
    lo, hi = mesh.bounds
    ok = not problems
    return Report(ok, status, float(volume), float(area), genus, int(components), boundary,
                  nonmanifold, len(mesh.vertices), len(mesh.faces), [lo.tolist(), hi.tolist()], problems)
