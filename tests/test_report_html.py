"""report.html: the run's figures, pictures and a 3D view that works offline, opened in
headless Chromium (Debian's package; `scripts/setup.sh --tests` installs it)."""
import io
import json
import re
import shutil
import subprocess

import numpy as np
import pytest
from conftest import DRILLED_BALL_RESTORE
from PIL import Image

from volcsg.cli import main

SCENE = """
[scene]
name = "ball_restore"
units = "mm"
[grid]
voxel_size = 0.1
[objects.ball]
type = "sphere"
radius = 1.0
""" + DRILLED_BALL_RESTORE + """methods = ["csrbf"]
[output]
results = ["damaged"]
formats = ["ply"]
vdb = false
project = false
"""

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
FLAGS = ["--headless", "--no-sandbox", "--disable-dev-shm-usage", "--enable-unsafe-swiftshader",
         "--use-angle=swiftshader", "--virtual-time-budget=8000"]


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    d = tmp_path_factory.mktemp("html")
    (d / "s.toml").write_text(SCENE)
    assert main(["run", str(d / "s.toml"), "-o", str(d / "out"), "-q"]) == 0
    return d / "out" / "report.html"


def browse(page, *args, fragment=""):
    if CHROMIUM is None:
        pytest.skip("no Chromium: scripts/setup.sh --tests installs Debian's chromium")
    r = subprocess.run([CHROMIUM, *FLAGS, *args, f"{page.as_uri()}{fragment}"], capture_output=True, timeout=120,
                       cwd=page.parent)
    return r


def status(page, fragment=""):
    r = browse(page, "--dump-dom", fragment=fragment)
    m = re.search(r'<body data-status="([^"]*)"', r.stdout.decode())
    assert m, r.stderr.decode()[-2000:]
    return m.group(1)


def test_the_report_is_listed_and_holds_everything_offline(page):
    rep = json.loads((page.parent / "report.json").read_text())
    assert "report.html" in rep["files"]
    text = page.read_text()
    assert not re.search(r"https?://", text) and "<script src" not in text     # nothing fetched
    for name in ("damaged", "restored_csrbf"):
        assert f'"name": "{name}"' in text
    for picture in ("preview.png", "restoration.png"):
        assert f'src="{picture}"' in text and (page.parent / picture).is_file()
    assert "hole RMS (mm)" in text and "distance to the intact surface" in text


def test_chromium_draws_every_view_without_an_error(page):
    assert status(page) == "drawn"
    assert status(page, "#damaged") == "drawn"


def test_the_view_is_not_blank_and_shows_the_error_map(page, tmp_path):
    shot = tmp_path / "shot.png"
    r = browse(page, f"--screenshot={shot}", "--window-size=900,900")
    assert shot.is_file(), r.stderr.decode()[-2000:]
    img = np.asarray(Image.open(io.BytesIO(shot.read_bytes())).convert("RGB"), dtype=float)
    canvas = img[240:820, 30:820]                           # the 800 x 600 canvas below the buttons
    assert canvas.std() > 20, "a blank 3D view"
    red_or_blue = np.abs(canvas[..., 0] - canvas[..., 2]) > 40
    assert red_or_blue.mean() > 0.005, "no error map colours in the restoration's view"
    plain = tmp_path / "plain.png"                         # the damaged object: shaded, no error map
    browse(page, f"--screenshot={plain}", "--window-size=900,900", fragment="#damaged")
    other = np.asarray(Image.open(plain).convert("RGB"), dtype=float)[240:820, 30:820]
    assert other.std() > 20 and (np.abs(other[..., 0] - other[..., 2]) > 40).mean() < 0.001


def test_fill_writes_its_page_beside_its_report(tmp_path):
    import volcsg

    ball = volcsg.mesh(volcsg.sample(volcsg.sphere(1.0), 0.1))
    c = ball.vertices[ball.faces].mean(axis=1)
    volcsg.Mesh(ball.vertices, ball.faces[c[:, 2] < 0.7]).save(tmp_path / "open.ply")
    assert main(["fill", str(tmp_path / "open.ply"), "-o", str(tmp_path / "closed.ply"), "-q"]) == 0
    page = tmp_path / "report.html"
    text = page.read_text()
    assert "holes before" in text and '"name": "input: open.ply"' in text and '"name": "output: closed.ply"' in text
    assert status(page) == "drawn"
