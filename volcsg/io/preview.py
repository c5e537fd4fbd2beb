"""``preview.png``: shaded offscreen renders of meshes from one fixed camera.

Each panel is a Lambert-shaded Poly3DCollection (matplotlib, Agg backend) seen from
elevation 50 degrees, azimuth -60 degrees, all panels at the same scale so that a
before/after pair lines up.  Meshes over ``max_faces`` are decimated for the picture
only, by vertex clustering with a cell sized from the mesh's area, which is fast
(quadric collapse took 5 s per 450k-face molar here).
"""
from __future__ import annotations

import textwrap

import numpy as np

from .atomic import atomic_path

ELEV, AZIM = 50.0, -60.0
LIGHT = np.array([-0.35, -0.5, 0.8])
BAR_INCHES = 1.2     # the colour bar's strip: its ticks and two-line label fit inside the picture


def decimate(mesh, max_faces):
    """``(vertices, faces, quality)`` of ``mesh``, clustered down to about ``max_faces``
    faces for a picture: the vertices in each cube of a grid whose cell is sized from the
    mesh's area (a closed surface has about 2 area / cell^2 faces) merge into their mean
    (and mean quality, where the mesh has one); faces that collapse or repeat go.  In
    numpy, 0.04-0.08 s for the molar's 450k faces (pymeshlab's clustering, with the copies
    in and out, took 0.35-0.8 s a call: 11 s of ``make demo``)."""
    q = getattr(mesh, "quality", None)
    if len(mesh.faces) <= max_faces:
        return mesh.vertices, mesh.faces, q
    v = np.asarray(mesh.vertices, dtype=np.float64)
    cell = np.sqrt(2.0 * mesh.area / max_faces)
    ijk = np.floor((v - v.min(axis=0)) / cell).astype(np.int64)
    n = ijk.max(axis=0) + 1
    _, cluster, count = np.unique((ijk[:, 0] * n[1] + ijk[:, 1]) * n[2] + ijk[:, 2], return_inverse=True,
                                  return_counts=True)
    cluster = cluster.reshape(-1)
    f = cluster[mesh.faces]
    f = f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])]
    t = np.sort(f, axis=1)
    nc = len(count)
    if nc < 1 << 21:                                       # one int64 key per face
        _, first = np.unique((t[:, 0] * nc + t[:, 1]) * nc + t[:, 2], return_index=True)
    else:
        _, first = np.unique(t, axis=0, return_index=True)
    f = f[np.sort(first)]
    used, f = np.unique(f, return_inverse=True)            # the clusters a face still uses
    f = f.reshape(-1, 3)

    def mean(x):
        return np.bincount(cluster, weights=x, minlength=len(count))[used] / count[used]
    out = np.stack([mean(v[:, k]) for k in range(3)], axis=1)
    return out, f, None if q is None else mean(np.asarray(q, dtype=np.float64))


def render(panels, path, max_faces=20000, size=4.0, outlines=None, focus=None, scale=None, unit=""):
    """Write a PNG of ``panels``, a list of ``(title, Mesh)``, side by side (``path`` a
    file, written atomically, or a binary stream such as ``io.BytesIO``).

    Every panel is seen from the same camera (elevation 50 degrees, azimuth -60
    degrees) at the same scale: a cube around all the meshes' vertices (or around
    ``focus``).  Faces are Lambert-shaded, two-sided; a mesh with a vertex ``quality``
    (a restoration's signed distance to the intact surface) is coloured by it, blue
    short of the surface, red beyond it, with one colour bar for the picture; outlines
    are drawn over the surfaces (the rim shows through where it is hidden).  Written
    atomically, with matplotlib's Agg backend.

    Parameters
    ----------
    panels : list of (str, Mesh)
        Titles and meshes; at least one, each with vertices.
    path : str or Path or binary stream
        The PNG file, or a stream to write it to.
    max_faces : int
        Meshes with more faces are decimated for the picture only (vertex clustering)
        to about this many.
    size : float
        Height of the picture and width of each panel, in inches (110 dpi).
    outlines : list of list of (K, 3) ndarray, optional
        Per panel, closed polylines drawn over the mesh (the defect's rim).
    focus : pair of (3,) array_like, optional
        A box to close up on: the camera frames it, and faces outside it are left out.
    scale : float, optional
        The quality that takes the colour map's ends (default: the largest magnitude).
    unit : str
        The quality's unit, for the colour bar's label.
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import cm, colors
    from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection

    meshes = [(t, decimate(m, max_faces if focus is None else 4 * max_faces)) for t, m in panels]
    if focus is None:
        lo = np.min([v.min(axis=0) for _, (v, f, q) in meshes], axis=0)
        hi = np.max([v.max(axis=0) for _, (v, f, q) in meshes], axis=0)
    else:
        lo, hi = (np.asarray(b, dtype=np.float64) for b in focus)
    centre, half = (lo + hi) / 2, (hi - lo).max() / 2
    light = LIGHT / np.linalg.norm(LIGHT)
    qs = [np.abs(q) for _, (v, f, q) in meshes if q is not None and len(q)]
    coloured = bool(qs)
    if coloured:
        top = scale if scale is not None else max(float(np.max(a)) for a in qs)
        norm = colors.Normalize(vmin=-max(top, 1e-12), vmax=max(top, 1e-12))
        cmap = matplotlib.colormaps["RdBu_r"]
    fig = plt.figure(figsize=(size * len(meshes) + (BAR_INCHES if coloured else 0.0), size), dpi=110)
    for i, (title, (v, f, q)) in enumerate(meshes):
        ax = fig.add_subplot(1, len(meshes), i + 1, projection="3d")
        ax.computed_zorder = False           # the outlines are drawn over the surface
        tri = v[f]
        keep = slice(None)
        if focus is not None:
            c = tri.mean(axis=1)
            keep = np.all((c >= lo) & (c <= hi), axis=1)
            tri = tri[keep]
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
        shade = 0.25 + 0.75 * np.abs(n @ light)   # two-sided: clustering flips a few faces
        if q is not None:
            base = cmap(norm(q[f][keep].mean(axis=1)))[:, :3]
        else:
            base = np.array([0.93, 0.89, 0.80])[None]
        coll = Poly3DCollection(tri, facecolors=np.clip(shade[:, None] * (0.35 + 0.65 * base), 0, 1),
                                edgecolors="none", linewidths=0, antialiaseds=False)
        ax.add_collection3d(coll)
        for line in (outlines[i] if outlines and i < len(outlines) and outlines[i] else []):
            loop = np.vstack([line, line[:1]])
            ax.add_collection3d(Line3DCollection([loop], colors="k", linewidths=1.0, zorder=5))
        for setlim, k in ((ax.set_xlim, 0), (ax.set_ylim, 1), (ax.set_zlim, 2)):
            setlim(centre[k] - half, centre[k] + half)
        ax.set_box_aspect((1, 1, 1))
        ax.view_init(elev=ELEV, azim=AZIM)
        ax.set_axis_off()
        ax.set_title(title, fontsize=11)
    right = 1 - (BAR_INCHES / (size * len(meshes) + BAR_INCHES) if coloured else 0.0)
    fig.subplots_adjust(left=0, right=right, bottom=0, top=0.92, wspace=0)
    if coloured:
        bar = fig.add_axes([right + 0.15 * (1 - right), 0.12, 0.18 * (1 - right), 0.72])
        fig.colorbar(cm.ScalarMappable(norm=norm, cmap=cmap), cax=bar)
        bar.set_ylabel(f"distance to the intact surface\n({unit or 'scene units'})", fontsize=8)
        bar.tick_params(labelsize=7)
    _write(fig, path)


def _write(fig, path):
    """Write ``fig`` as PNG to a file (atomically) or a binary stream, and close it."""
    import matplotlib.pyplot as plt

    try:
        if hasattr(path, "write"):
            fig.savefig(path, format="png")
        else:
            with atomic_path(path) as tmp:
                fig.savefig(tmp, format="png")
    finally:
        plt.close(fig)


def plot_optimiser(steps, path, title="", unit="", note="", roughness_label="roughness (deg)"):
    """A PNG of the optimiser's progress: best fitness, and the patch's roughness and
    hole error where known, against the generation within each blend step.

    Parameters
    ----------
    steps : list of list of dict
        Per blend step (the point blend stretches its sheet in steps, each tuned by its
        own run of the optimiser; a template fit is one step), ``{"generation",
        "fitness"}`` and optionally ``"roughness_deg"`` (degrees) and ``"hole_rms"``
        (world units) per checkpoint; a missing or None value is not drawn.  The steps
        are drawn side by side, each from its own generation 0, divided and labelled.
    path : str or Path
        The PNG to write (atomically).
    title : str
        Drawn above the first panel.
    unit : str
        The world unit, for the hole error's axis ("scene units" when empty).
    note : str
        A line under the title (what the guard kept).
    roughness_label : str
        The roughness axis' label (what roughness was measured).
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [("fitness", "best fitness\n(residual + bending)"), ("roughness_deg", roughness_label),
            ("hole_rms", f"hole RMS ({unit or 'scene units'})")]
    rows = [r for r in rows if any(g.get(r[0]) is not None for s in steps for g in s)]
    fig, axes = plt.subplots(len(rows), 1, figsize=(6.0, 1.8 * len(rows) + 0.7), dpi=110, sharex=True,
                             squeeze=False)
    span = [max((g["generation"] for g in s), default=0) or 1 for s in steps]
    one = len(steps) == 1                      # one run (a template fit): plain generations
    for ax, (key, label) in zip(axes[:, 0], rows):
        for k, s in enumerate(steps):
            pts = [(g["generation"] if one else k + 0.9 * g["generation"] / span[k], g[key])
                   for g in s if g.get(key) is not None]
            ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-", ms=2.5, lw=1.2, color="C0")
            if k:
                ax.axvline(k - 0.05, color="0.6", lw=0.8)
        ax.set_ylabel(label, fontsize=8)
        ax.grid(alpha=0.3)
        ax.margins(y=0.15)
    last = axes[-1, 0]
    if one:
        last.set_xlabel("generation", fontsize=9)
    else:
        last.set_xticks([k + 0.45 for k in range(len(steps))],
                        [f"step {k + 1}\n(gen. 0-{span[k]})" for k in range(len(steps))], fontsize=8)
        last.set_xlabel("blend step (each tuned by its own run of the optimiser)", fontsize=9)
    axes[0, 0].set_title("\n".join([title] + textwrap.wrap(note, 80)), fontsize=9)
    fig.tight_layout()
    _write(fig, path)
