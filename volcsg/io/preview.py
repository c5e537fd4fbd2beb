"""``preview.png``: shaded offscreen renders of meshes from one fixed camera.

Each panel is a Lambert-shaded Poly3DCollection (matplotlib, Agg backend) seen from
elevation 50 degrees, azimuth -60 degrees, all panels at the same scale so that a
before/after pair lines up.  Meshes over ``max_faces`` are decimated for the picture
only, by vertex clustering (pymeshlab) with a cell sized from the mesh's area, which
is fast (quadric collapse took 5 s per 450k-face molar here).
"""
from __future__ import annotations

import numpy as np

from .atomic import atomic_path

ELEV, AZIM = 50.0, -60.0
LIGHT = np.array([-0.35, -0.5, 0.8])


def _decimate(mesh, max_faces):
    """``(vertices, faces)`` of ``mesh``, clustered down to about ``max_faces`` faces."""
    if len(mesh.faces) <= max_faces:
        return mesh.vertices, mesh.faces
    from .formats import meshlab

    pymeshlab = meshlab()

    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=mesh.vertices, face_matrix=mesh.faces.astype(np.int32)))
    cell = np.sqrt(2.0 * mesh.area / max_faces)          # a closed surface has ~2 area/cell^2 faces
    diag = float(np.linalg.norm(np.ptp(mesh.vertices, axis=0)))
    ms.meshing_decimation_clustering(threshold=pymeshlab.PercentageValue(100.0 * cell / diag))
    cm = ms.current_mesh()
    return cm.vertex_matrix(), cm.face_matrix()


def render(panels, path, max_faces=20000, size=4.0):
    """Write a PNG of ``panels``, a list of ``(title, Mesh)``, side by side.

    Every panel is seen from the same camera (elevation 50 degrees, azimuth -60
    degrees) at the same scale: a cube around all the meshes' vertices.  Faces are
    Lambert-shaded, two-sided.  Written atomically, with matplotlib's Agg backend.

    Parameters
    ----------
    panels : list of (str, Mesh)
        Titles and meshes; at least one, each with vertices.
    path : str or Path
        The PNG file.
    max_faces : int
        Meshes with more faces are decimated for the picture only (vertex clustering
        with pymeshlab) to about this many.
    size : float
        Height of the picture and width of each panel, in inches (110 dpi).
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    meshes = [(t, _decimate(m, max_faces)) for t, m in panels]
    lo = np.min([v.min(axis=0) for _, (v, f) in meshes], axis=0)
    hi = np.max([v.max(axis=0) for _, (v, f) in meshes], axis=0)
    centre, half = (lo + hi) / 2, (hi - lo).max() / 2
    light = LIGHT / np.linalg.norm(LIGHT)
    fig = plt.figure(figsize=(size * len(meshes), size), dpi=110)
    for i, (title, (v, f)) in enumerate(meshes):
        ax = fig.add_subplot(1, len(meshes), i + 1, projection="3d")
        tri = v[f]
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
        shade = 0.25 + 0.75 * np.abs(n @ light)   # two-sided: clustering flips a few faces
        base = np.array([0.93, 0.89, 0.80])
        coll = Poly3DCollection(tri, facecolors=shade[:, None] * base, edgecolors="none",
                                linewidths=0, antialiaseds=False)
        ax.add_collection3d(coll)
        for setlim, k in ((ax.set_xlim, 0), (ax.set_ylim, 1), (ax.set_zlim, 2)):
            setlim(centre[k] - half, centre[k] + half)
        ax.set_box_aspect((1, 1, 1))
        ax.view_init(elev=ELEV, azim=AZIM)
        ax.set_axis_off()
        ax.set_title(title, fontsize=11)
    fig.subplots_adjust(left=0, right=1, bottom=0, top=0.92, wspace=0)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)


def plot_optimiser(generations, path, title=""):
    """A PNG of the optimiser's progress: best fitness, and the patch's roughness and
    hole error where known, against the generation.

    Parameters
    ----------
    generations : list of dict
        ``{"generation", "fitness"}`` and optionally ``"roughness_deg"`` (degrees) and
        ``"hole_rms"`` (world units) per checkpoint; a missing or None value is not drawn.
    path : str or Path
        The PNG to write (atomically).
    title : str
        Drawn above the first panel.
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [("fitness", "best fitness"), ("roughness_deg", "roughness (deg)"), ("hole_rms", "hole RMS")]
    rows = [r for r in rows if any(g.get(r[0]) is not None for g in generations)]
    fig, axes = plt.subplots(len(rows), 1, figsize=(5.0, 1.8 * len(rows) + 0.4), dpi=110, sharex=True,
                             squeeze=False)
    for ax, (key, label) in zip(axes[:, 0], rows):
        pts = [(g["generation"], g[key]) for g in generations if g.get(key) is not None]
        ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-", ms=3, lw=1.2)
        ax.set_ylabel(label, fontsize=9)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("generation")
    axes[0, 0].set_title(title, fontsize=10)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
