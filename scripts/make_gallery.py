"""Render docs/gallery.png: the modelling vocabulary of issue 15 (README, "Modelling vocabulary").

Run from the repository root: ``.venv/bin/python scripts/make_gallery.py`` (about 20 s).
"""
import tempfile
from pathlib import Path

import numpy as np

import volcsg
from volcsg.io.preview import render
from volcsg.scene.load import load_scene

ROOT = Path(__file__).resolve().parent.parent


def panels():
    """The (title, shape, scale of the picture) of each panel."""
    bracket = load_scene(ROOT / "scenes" / "bracket.toml").objects["bracket"]
    hexagon = volcsg.extrude(volcsg.regular_polygon(6, 0.8), 2.0, twist=120, taper=0.5)
    c = np.random.default_rng(0).uniform(-0.8, 0.8, (20, 3))
    blob = volcsg.sphere(0.3, c[0])
    for x in c[1:]:
        blob = volcsg.union(blob, volcsg.sphere(0.3, x), k=0.15)        # no bounds= needed
    hub = volcsg.union(volcsg.rectangle([0.7, 0.3], center=(0.65, -0.6)),
                       volcsg.rectangle([0.3, 1.2], center=(0.45, -0.15)), round=0.1)
    flange = volcsg.revolve(hub) - volcsg.polar_array(volcsg.cylinder(0.07, 2.0), 6, offset=0.8)
    cup = volcsg.shell(volcsg.union(volcsg.sphere(0.8), volcsg.box(1.2, center=(0, 0, -0.6)), k=0.2), 0.1) \
        - volcsg.box(2.0, center=(1.0, -1.0, 0.5))
    lattice = volcsg.bend(volcsg.repeat(volcsg.box(0.3) | volcsg.box((0.6, 0.12, 0.12)), (0.5, 0, 0),
                                        count=(2, 0, 0)), 0.5)
    return [("bracket (scenes/bracket.toml)", bracket, 1 / 3), ("extrude: twist 120, taper 0.5", hexagon, 1.0),
            ("union(..., k=0.15) of 20 balls", blob, 1.0), ("revolve + polar_array", flange, 1.0),
            ("shell, cut open", cup, 1.0), ("repeat, then bend", lattice, 1.0)]


def main():
    """Sample and mesh every panel at 1/160 of its extent; two rows of three, stacked."""
    from PIL import Image
    meshes = []
    for title, shape, scale in panels():
        lo, hi = shape.bounds
        m = volcsg.mesh(volcsg.sample(shape, float((hi - lo).max()) / 160))
        assert volcsg.validate(m).ok, title
        meshes.append((title, volcsg.Mesh(m.vertices * scale, m.faces)))
    with tempfile.TemporaryDirectory() as tmp:
        rows = []
        for i in (0, 3):
            render(meshes[i:i + 3], Path(tmp) / f"row{i}.png", size=3.2)
            rows.append(Image.open(Path(tmp) / f"row{i}.png").convert("RGB"))
        out = Image.new("RGB", (max(r.width for r in rows), sum(r.height for r in rows)), "white")
        out.paste(rows[0], (0, 0))
        out.paste(rows[1], (0, rows[0].height))
        out.save(ROOT / "docs" / "gallery.png")


if __name__ == "__main__":
    main()
