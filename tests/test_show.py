"""What a user turns in their hands: volcsg.render, Shape.save and Mesh.save by extension,
and the notebook display of Shapes, Meshes and Restorations (issue 34)."""
import base64
import io
import re

import numpy as np
import pytest
from PIL import Image

import volcsg
from volcsg import BoundsError, ParameterError

PNG = b"\x89PNG\r\n\x1a\n"


def picture(data):
    """The PNG's pixels, checked not blank: the shaded part differs from the background."""
    assert data[:8] == PNG
    img = np.asarray(Image.open(io.BytesIO(data)).convert("L"), dtype=float)
    assert img.std() > 10, "a blank picture"
    return img


def part():
    return (volcsg.box(1.6) & volcsg.sphere(1.0)) - volcsg.cylinder(0.3, 3.0)


def test_a_shape_shows_itself_in_a_notebook():
    img = picture(part()._repr_png_())
    assert img.shape == (440, 440)                       # 4 inches at 110 dpi
    assert volcsg.formula("1 - x*x")._repr_png_() is None      # unbounded: the text repr instead
    assert (volcsg.sphere(1.0) & volcsg.sphere(1.0).translate((5, 0, 0)))._repr_png_() is None   # empty


def test_a_mesh_shows_itself_and_saves_a_picture(tmp_path):
    m = volcsg.mesh(volcsg.sample(part(), 0.05))
    picture(m._repr_png_())
    m.save(tmp_path / "part.png")
    picture((tmp_path / "part.png").read_bytes())
    assert volcsg.Mesh(m.vertices, m.faces[:0])._repr_png_() is None


def test_render_draws_panels_side_by_side(tmp_path):
    a = picture(volcsg.render(part()))
    two = picture(volcsg.render(("the part", part()), volcsg.sphere(0.5)))
    assert two.shape[0] == a.shape[0] and two.shape[1] == 2 * a.shape[1]
    out = volcsg.render(volcsg.sample(part(), 0.1), path=tmp_path / "grid.png", size=2.0)
    assert out == tmp_path / "grid.png" and picture(out.read_bytes()).shape == (220, 220)
    with pytest.raises(ParameterError, match="at least one"):
        volcsg.render()
    with pytest.raises(ParameterError, match="got str"):
        volcsg.render("part.stl")
    with pytest.raises(BoundsError, match="unbounded"):
        volcsg.render(volcsg.formula("1 - x*x"))


def test_a_shape_saves_by_extension(tmp_path):
    ball = volcsg.sphere(1.0)
    m = ball.save(tmp_path / "ball.stl", voxel_size=0.05)
    back = volcsg.load_mesh(tmp_path / "ball.stl")
    assert len(back.faces) == len(m.faces)
    assert volcsg.validate(back).volume == pytest.approx(4 / 3 * np.pi, rel=0.01)
    grid = ball.save(tmp_path / "ball.vdb", voxel_size=0.1)
    back = volcsg.load_grid(tmp_path / "ball.vdb")
    assert back.voxel_size == grid.voxel_size == 0.1 and np.array_equal(back.index_bbox(), grid.index_bbox())
    assert volcsg.validate(volcsg.mesh(back)).volume == pytest.approx(4 / 3 * np.pi, rel=0.03)
    picture(ball.save(tmp_path / "ball.png").read_bytes())
    with pytest.raises(ParameterError, match=r"ball\.xyz.*unknown extension '\.xyz'"):
        ball.save(tmp_path / "ball.xyz")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ball.png", "ball.stl", "ball.vdb"]
    with pytest.raises(BoundsError, match="unbounded"):
        volcsg.formula("1 - x*x").save(tmp_path / "slab.stl")


def test_a_restoration_shows_its_picture_and_figures():
    ball = volcsg.sphere(1.0)
    drill = volcsg.drill((0.3, 0.2, 2.0), (0, 0, -1), 0.8, 1.5)
    r = volcsg.restore(ball - drill, drill, method="csrbf", voxel_size=0.08, reference=ball)
    page = r._repr_html_()
    assert "<table>" in page and "csrbf" in page and "hole RMS" in page and "predicted error" in page
    png = base64.b64decode(re.search(r'src="data:image/png;base64,([^"]+)"', page).group(1))
    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=float)
    # coloured by the distance to the reference: the colour bar makes it wider than one panel
    assert img.shape[1] > 440 and (np.ptp(img, axis=2) > 40).any()


def test_a_picture_decimates_a_mesh_by_clustering_its_vertices():
    from volcsg.io.preview import decimate

    ball = volcsg.mesh(volcsg.sample(volcsg.sphere(1.0), 0.02))         # about 60k faces
    ball = ball.with_quality(ball.vertices[:, 2])
    v, f, q = decimate(ball, 4000)
    assert 2000 < len(f) < 8000 < len(ball.faces)
    assert np.all((f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2]))
    assert len(np.unique(np.sort(f, axis=1), axis=0)) == len(f)            # no face twice
    assert f.max() == len(v) - 1 and len(np.unique(f)) == len(v)           # every vertex used
    cell = np.sqrt(2.0 * ball.area / 4000)
    r = np.linalg.norm(v, axis=1)
    assert np.all(np.abs(r - 1.0) < cell)                                  # means of nearby surface points
    assert np.all(np.abs(q - v[:, 2]) < cell)                              # the quality averaged with them
    same = decimate(ball, 10 ** 6)                                         # under the limit: as it is
    assert same[0] is ball.vertices and same[1] is ball.faces
