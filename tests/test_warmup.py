"""No first-run surprise: the warm-up's marker, and the command saying when kernels must compile."""
import pytest

import volcsg.warmup as warmup
from volcsg.cli import main

SCENE = """
[grid]
voxel_size = 0.2
[objects.ball]
type = "sphere"
radius = 1.0
[output]
results = ["ball"]
formats = ["ply"]
vdb = false
preview = false
project = false
"""


@pytest.mark.parametrize("warm, quiet, said", [(False, False, True), (True, False, False), (False, True, False)])
def test_a_run_says_when_its_kernels_must_compile(tmp_path, monkeypatch, capsys, warm, quiet, said):
    marker = tmp_path / "kernels.warm"
    if warm:
        marker.write_text("0\n")
    monkeypatch.setattr(warmup, "MARKER", marker)
    assert warmup.kernels_warm() is warm
    scene = tmp_path / "s.toml"
    scene.write_text(SCENE)
    assert main(["run", str(scene), "-o", str(tmp_path / "out")] + (["-q"] if quiet else [])) == 0
    err = capsys.readouterr().err
    assert ("first run: compiling volcsg's kernels once" in err) is said
    assert "Traceback" not in err


def test_the_warm_up_leaves_its_marker(tmp_path, monkeypatch):
    marker = tmp_path / "cache" / "kernels.warm"
    monkeypatch.setattr(warmup, "MARKER", marker)
    lines = []
    seconds = warmup.warm(lines.append)
    assert marker.is_file() and seconds > 0 and len(lines) == 5
    # what the restorations' process needs last is compiled by the models' family, after
    # its own kernels (one process or two)
    ahead = lines.index("warm-up: the global spline, the space map, a mesh as a level set")
    assert ahead == lines.index("warm-up: field programs (values, intervals, gradients, sections)") + 1
    assert warmup.kernels_warm()


def test_a_failing_second_process_is_said_and_leaves_no_marker(tmp_path, monkeypatch):
    import subprocess
    import sys

    marker = tmp_path / "kernels.warm"
    monkeypatch.setattr(warmup, "MARKER", marker)
    monkeypatch.setattr(warmup, "_start_restorations", lambda: subprocess.Popen(
        [sys.executable, "-c", "print('compiling'); raise SystemExit('the kernels broke')"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT))
    with pytest.raises(RuntimeError, match="(?s)restorations' process failed \\(exit 1\\).*the kernels broke"):
        warmup.warm(parallel=True)
    assert not marker.exists()
