"""Mesh topology: edges, boundary loops, components, adjacency, genus.

The one home of a triangle mesh's combinatorics, used by the validation
(:mod:`volcsg.meshing.validation`), the hole filler and the rims
(:mod:`volcsg.restoration`).
"""
from __future__ import annotations

import numpy as np
from scipy import sparse
from scipy.sparse.csgraph import connected_components


def edge_census(faces):
    """The edges of a triangle mesh, directed and undirected.

    Parameters
    ----------
    faces : (F, 3) ndarray of int

    Returns
    -------
    e : (3F, 2) ndarray of int64
        Directed edges ``(0, 1)``, ``(1, 2)``, ``(2, 0)`` of every face (all first
        edges, then all second, then all third).
    inv : (3F,) ndarray of int64
        Index of each directed edge's undirected edge.
    cnt : (U,) ndarray of int64
        Number of directed edges (faces) on each undirected edge.
    """
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]).astype(np.int64)
    lo, hi = e.min(axis=1), e.max(axis=1)
    key = lo * (int(faces.max()) + 1) + hi          # one int64 per undirected edge
    _, inv, cnt = np.unique(key, return_inverse=True, return_counts=True)
    return e, inv.reshape(-1), cnt


def edge_counts(faces):
    """``(boundary, nonmanifold, misoriented)`` undirected edge counts of ``faces (F, 3)``.

    Parameters
    ----------
    faces : (F, 3) ndarray of int

    Returns
    -------
    boundary : int
        Edges used by exactly one face.
    nonmanifold : int
        Edges used by more than two faces.
    misoriented : int
        Edges used by two faces that traverse it in the same direction.
    """
    e, inv, cnt = edge_census(faces)
    boundary = int(np.count_nonzero(cnt == 1))
    nonmanifold = int(np.count_nonzero(cnt > 2))
    # on an edge used twice, the two directed copies must differ (opposite directions)
    fsum = np.bincount(inv, weights=(e[:, 0] < e[:, 1]), minlength=len(cnt))
    misoriented = int(np.count_nonzero((cnt == 2) & (fsum != 1)))
    return boundary, nonmanifold, misoriented


def components(mesh):
    """The connected components of ``mesh``'s faces (sharing a vertex).

    Parameters
    ----------
    mesh : Mesh

    Returns
    -------
    (F,) ndarray of int64
        A component label per face, ``0 .. C - 1``.
    """
    n = len(mesh.vertices)
    f = mesh.faces
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]]])
    g = sparse.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    return connected_components(g, directed=False)[1][f[:, 0]].astype(np.int64)


def adjacency(mesh):
    """The vertex adjacency of ``mesh`` as a symmetric CSR matrix.

    Parameters
    ----------
    mesh : Mesh

    Returns
    -------
    scipy.sparse.csr_matrix
        ``(V, V)``, non-zero where two vertices share an edge.
    """
    f = mesh.faces
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    e = np.vstack([e, e[:, ::-1]])
    n = len(mesh.vertices)
    a = sparse.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)).tocsr()
    a.data[:] = 1.0
    return a


def surface_genus(mesh):
    """The genus of ``mesh`` as a surface, summed over its components.

    A component with ``V`` vertices, ``E`` edges, ``F`` faces and ``b`` boundary loops
    has genus ``(2 - (V - E + F) - b) / 2``: capping each hole with a disc does not
    change it.  (manifold3d's genus of a closed mesh is ``1 - chi / 2`` over all
    components together.)

    Parameters
    ----------
    mesh : Mesh

    Returns
    -------
    int
    """
    if len(mesh.faces) == 0:
        return 0
    lab = components(mesh)
    vlab = np.full(len(mesh.vertices), -1)
    vlab[mesh.faces.reshape(-1)] = np.repeat(lab, 3)
    e, inv, cnt = edge_census(mesh.faces)
    first = np.zeros(len(cnt), dtype=np.int64)
    first[inv] = np.arange(len(inv))
    ncomp = lab.max() + 1
    chi = (np.bincount(vlab[vlab >= 0], minlength=ncomp) - np.bincount(vlab[e[first, 0]], minlength=ncomp)
           + np.bincount(lab, minlength=ncomp))
    loops = np.bincount([vlab[lp[0]] for lp in boundary_loops(mesh)], minlength=ncomp)
    return int(np.sum(2 - chi - loops) // 2)


def boundary_loops(mesh):
    """The holes of ``mesh``: a list of vertex-index arrays, one closed loop each."""
    if len(mesh.faces) == 0:
        return []
    e, inv, cnt = edge_census(mesh.faces)
    border = e[cnt[inv] == 1]
    if len(border) == 0:
        return []
    nxt = {}
    for a, b in border:
        nxt.setdefault(int(a), []).append(int(b))
    loops, seen = [], set()
    for a, b in border:
        a, b = int(a), int(b)
        if (a, b) in seen:
            continue
        loop, cur, prev = [a], b, a
        seen.add((a, b))
        while cur != a and len(loop) <= len(border):
            loop.append(cur)
            cands = [x for x in nxt.get(cur, []) if (cur, x) not in seen]
            if not cands:
                break
            prev, cur = cur, cands[0]
            seen.add((prev, cur))
        loops.append(np.array(loop, dtype=np.int64))
    return loops
