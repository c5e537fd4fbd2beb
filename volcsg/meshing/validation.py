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
from ..util import genus_words
from .mesh import Mesh
from .topology import edge_counts


@dataclass
class Report:
    """The outcome of :func:`validate`.

    Attributes
    ----------
    ok : bool
        True when ``problems`` is empty: manifold3d's status is ``NoError``, no edge is
        a boundary, non-manifold or misoriented, and the signed volume is positive.
    status : str
        manifold3d's status name (``"NoError"``, ...), or ``"Empty"`` for no faces.
    volume : float
        manifold3d's volume when the status is ``NoError``, else the mesh's signed
        volume (cubic world units).
    area : float
        Surface area (manifold3d's, or the mesh's own when the status is not
        ``NoError``), square world units.
    genus : int or None
        The handles summed over the components (``components - chi / 2``: 0 for any
        number of balls, never negative); None unless the status is ``NoError``.
    components : int
        Connected components (0 unless the status is ``NoError``).
    genera : list of int
        Each component's genus, the component with most faces first (empty unless the
        status is ``NoError``); ``genus`` is their sum.
    boundary_edges : int
        Undirected edges used by one face.
    nonmanifold_edges : int
        Undirected edges used by more than two faces.
    vertices, faces : int
        Counts.
    bounds : list
        ``[lo, hi]`` as lists of 3 floats; ``[]`` for a mesh with no faces.
    problems : list of str
        One sentence per failed check.
    """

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
    genera: list = field(default_factory=list)

    def genus_words(self) -> str:
        """The topology in words: ``"genus 0"`` for one component, ``"2 components, of
        genus 0 and 1"``, ``"21 components, each of genus 0"``, ``"242 components: 230 of
        genus 0, 12 of genus 1"``; ``"genus unknown"`` when the status is not ``NoError``."""
        return genus_words(self.genera)

    def to_dict(self) -> dict:
        """The report as a plain dict (``dataclasses.asdict``).

        Returns
        -------
        dict
        """
        return asdict(self)

    def to_json(self, indent: int | None = 2) -> str:
        """The report as JSON text.

        Parameters
        ----------
        indent : int
            Passed to :func:`json.dumps`.

        Returns
        -------
        str
        """
        return json.dumps(self.to_dict(), indent=indent)


def repeats_directed_edge(faces):
    """Whether two faces of ``faces (F, 3)`` traverse the same edge in the same direction.

    The directed edges are bucketed by their first vertex (a counting sort, in numba)
    and each vertex's few successors compared: linear, with one int32 per directed edge
    (the sort of 3F int64 keys it replaces took 1.1 s at 4.3M faces)."""
    from ._edges import repeats_directed     # loads numba: only when validating

    f = np.ascontiguousarray(faces, dtype=np.int64)
    if len(f) == 0:
        return False
    return bool(repeats_directed(f, int(f.max()) + 1))


def validate(mesh: Mesh) -> Report:
    """Prove ``mesh`` watertight with manifold3d (our edge census names the problems of a
    mesh it refuses); returns a Report.

    Parameters
    ----------
    mesh : Mesh
        Vertices are passed to manifold3d as float32.

    Returns
    -------
    Report
        ``ok`` only when the mesh is closed, 2-manifold, consistently oriented and
        outward (positive signed volume), and manifold3d reports ``NoError``.  A mesh
        with no faces gives ``ok=False`` and status ``"Empty"`` without calling
        manifold3d.

    Raises
    ------
    ParameterError
        If ``mesh`` is not a Mesh.
    """
    import manifold3d as m3d

    if not isinstance(mesh, Mesh):
        raise ParameterError(f"validate() takes a Mesh, got {type(mesh).__name__}")
    problems = []
    if len(mesh.faces) == 0:
        return Report(False, "Empty", 0.0, 0.0, None, 0, 0, 0, len(mesh.vertices), 0, [], ["no faces"])
    m = m3d.Mesh(vert_properties=np.ascontiguousarray(mesh.vertices, dtype=np.float32),
                 tri_verts=np.ascontiguousarray(mesh.faces, dtype=np.uint32))
    try:
        man = m3d.Manifold(m)
        status = man.status().name
    except getattr(m3d, "ManifoldError", ()) as e:     # manifold3d 4 raises where 3 set a status
        man, status = None, "".join(w.capitalize() for w in str(e).split()) or "NotManifold"
    # manifold3d pairs every half-edge with an opposite one, so NoError proves the mesh
    # closed and consistently wound, but it pairs the four half-edges of an edge shared by
    # four faces too: such an edge repeats a directed edge, which one sort finds.  The
    # full census runs only to name what is wrong.
    boundary = nonmanifold = misoriented = 0
    if status != "NoError" or repeats_directed_edge(mesh.faces):
        boundary, nonmanifold, misoriented = edge_counts(mesh.faces)
    if boundary:
        problems.append(f"{boundary} boundary edges (holes)")
    if nonmanifold:
        problems.append(f"{nonmanifold} edges shared by more than two faces")
    if misoriented:
        problems.append(f"{misoriented} edges whose faces disagree on orientation")
    if status != "NoError":
        problems.append(f"manifold3d status {status}")
        volume, area, genus, components = mesh.signed_volume, mesh.area, None, 0
    else:
        volume, area = float(man.volume()), float(man.surface_area())   # signed: < 0 inside out
        # components by one union-find pass over the faces: manifold3d's decompose() builds
        # a Manifold per component (28 s for the 242 letters of the Prospero plate)
        from ._edges import component_genera
        per, nf = component_genera(np.ascontiguousarray(mesh.faces), len(mesh.vertices))
        genera = [int(x) for x in per[np.argsort(-nf, kind="stable")]]
        components = len(genera)
        # manifold3d's genus is 1 - chi/2 over all components (-20 for 21 balls); the handles
        # summed over the components are that plus components - 1 (never negative), which
        # the components' own genera sum to
        genus = int(man.genus()) + max(components - 1, 0)
        if genus != sum(genera):
            problems.append(f"the components' genera {genera} do not sum to manifold3d's {genus}")
        if volume <= 0:
            problems.append(f"inside-out: signed volume {volume:g} <= 0")
    lo, hi = mesh.bounds
    ok = not problems
    return Report(ok, status, float(volume), float(area), genus, int(components), boundary,
                  nonmanifold, len(mesh.vertices), len(mesh.faces), [lo.tolist(), hi.tolist()], problems,
                  genera if status == "NoError" else [])
