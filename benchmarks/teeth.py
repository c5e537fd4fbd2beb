"""Real teeth for the benchmarks: ``../shared/data/teeth`` (one patient's CBCT molars).

The files stay out of the repository (see that folder's README for their source and
licence); every function here takes the folder and says in one line when it is absent.

Each tooth is moved into its own frame (``axes.json``: the centre ``c`` and the end
points of its unit axes, ``z`` towards the occlusal surface) by a proper rotation, so
that no tooth is reflected; the frames of the two sides of the jaw are mirror images of
each other (their determinants differ in sign), so a contralateral tooth in its frame
is the patient's mirror image there until it is mirrored (``x -> -x``, faces turned).
A crown is the part of the tooth within ``CROWN`` mm of its occlusal end along ``z``,
cut by a plane (the cut closed flat, as ``volcsg fill`` closes an open crown).

The defects are placed on the crown by its own landmarks (its occlusal end, its extent,
the local maxima of its occlusal surface: the cusp tips), never by coordinates of one tooth:
the paper's 2.6 mm drill through a cusp, a 4 mm drill tilted through a cusp and the
wall, a lost cusp (a plane fracture) and an occlusal-proximal box.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

import volcsg
from volcsg.meshing.mesh import Mesh

DATA = Path(__file__).resolve().parent.parent.parent / "shared" / "data" / "teeth"
CROWN = 7.5                 # mm below the occlusal end
PATIENT = "19"              # lower left first molar
# model name -> (tooth, mirrored): the contralateral first molar, the neighbouring
# second molar, the contralateral second molar
MODELS = {"mirrored 30": ("30", True), "18": ("18", False), "mirrored 31": ("31", True)}
DEFECTS = ("drill", "wall", "lost_cusp", "box")


def available(folder=DATA):
    """None when the teeth are there, else the one line that says what is missing."""
    need = [folder / f"{t}.stl" for t in ("18", "19", "30", "31")] + [folder / "axes.json"]
    missing = [p.name for p in need if not p.is_file()]
    return None if not missing else f"no real teeth: {folder} lacks {', '.join(missing)}"


def local_mesh(tooth, mirror=False, folder=DATA):
    """Tooth ``tooth``'s mesh in its own frame (a proper rotation of the jaw's
    coordinates), mirrored in its frame's ``x`` when ``mirror``."""
    axes = json.loads((folder / "axes.json").read_text())[tooth]
    c = np.array(axes["c"])
    rot = np.array([np.array(axes[k]) - c for k in "xyz"]).T
    rot[:, 0] *= np.sign(np.linalg.det(rot))            # proper: no tooth reflected
    m = volcsg.load_mesh(folder / f"{tooth}.stl")
    v, f = (m.vertices - c) @ rot, m.faces
    if mirror:
        v, f = v * np.array([-1.0, 1.0, 1.0]), f[:, ::-1]
    return Mesh(np.ascontiguousarray(v), np.ascontiguousarray(f))


def crown(tooth, mirror=False, voxel_size=0.04, depth=CROWN, folder=DATA):
    """The crown of ``tooth`` as a Shape (its level set at ``voxel_size``, cut flat
    ``depth`` below the occlusal end), and the cut's height."""
    m = local_mesh(tooth, mirror, folder)
    top = float(m.vertices[:, 2].max())
    solid = volcsg.from_mesh(m, voxel_size=voxel_size)
    cut = top - depth
    return solid & volcsg.halfspace((0.0, 0.0, cut), (0.0, 0.0, -1.0)), cut


def landmarks(tooth, folder=DATA):
    """The crown's occlusal end, its horizontal box and centre, and its cusp tips: the
    vertices highest within 1.5 mm across (the local maxima of the occlusal surface),
    highest first, from the mesh."""
    from scipy.spatial import cKDTree

    v = local_mesh(tooth, folder=folder).vertices
    top = float(v[:, 2].max())
    v = v[v[:, 2] > top - CROWN]
    lo, hi = v.min(axis=0), v.max(axis=0)
    occ = v[v[:, 2] > top - 3.0]
    tree = cKDTree(occ[:, :2])
    tips = [p for p, near in zip(occ, tree.query_ball_point(occ[:, :2], 1.5)) if p[2] >= occ[near, 2].max()]
    tips = np.array(sorted(tips, key=lambda p: -p[2]))
    return {"top": top, "lo": lo, "hi": hi, "mid": 0.5 * (lo + hi), "tips": tips}


def defect(name, marks):
    """The region a defect removes from the crown of ``marks`` (:func:`landmarks`)."""
    top, lo, hi, mid, tips = marks["top"], marks["lo"], marks["hi"], marks["mid"], marks["tips"]
    tip = tips[0]                                            # the highest cusp
    if name == "drill":                                      # the paper's: 2.6 mm, down through a cusp
        entry = (tip[0] - 0.4 * (tip[0] - mid[0]), tip[1] - 0.4 * (tip[1] - mid[1]), top + 1.0)
        return volcsg.drill(entry=entry, direction=(0, 0, -1), diameter=2.6, depth=5.2 + (top + 1.0 - tip[2]))
    if name == "wall":                                       # 4 mm, tilted in through the cusp and its wall
        side = np.sign(tip[1] - mid[1]) or 1.0             # the wall on the cusp's side
        entry = (tip[0], (hi[1] if side > 0 else lo[1]) + 0.2 * side, top + 0.5)
        return volcsg.drill(entry=entry, direction=(0.0, -0.45 * side, -1.0), diameter=4.0, depth=5.6)
    if name == "lost_cusp":                                  # the highest cusp broken off by a plane
        point = tip - np.array([0.0, 0.0, 1.6])
        out = np.array([(tip[0] - mid[0]), (tip[1] - mid[1]), 0.0])
        out = 0.45 * out / np.linalg.norm(out)
        return volcsg.halfspace(point, (-out[0], -out[1], -0.8))
    if name == "box":                                        # occlusal-proximal, through a proximal wall
        side = np.sign(tip[0] - mid[0]) or 1.0             # the proximal wall nearer the cusp
        centre = ((hi[0] - 1.4) if side > 0 else (lo[0] + 1.4), mid[1], top - 2.0)
        return volcsg.box(size=(4.0, 2.4, 4.0), center=centre, rounding=0.3)
    raise ValueError(f"no defect {name!r}: one of {DEFECTS}")
