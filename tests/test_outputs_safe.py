"""No silent loss (issue 31): a reader that goes away never stops the work, one writer
per output, and a report that describes exactly the files beside it."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import volcsg
from volcsg.errors import OutputBusyError
from volcsg.io.atomic import LOCK_NAME, file_lock, one_writer

ROOT = Path(__file__).parent.parent
VOLCSG = [sys.executable, "-m", "volcsg"]

SCENE = """[scene]
name = "tiny"
[grid]
voxel_size = 0.2
[objects.ball]
type = "sphere"
radius = 1.0
[output]
formats = {formats}
vdb = false
preview = false
project = false
"""


def _scene(tmp_path, formats=("ply",)):
    path = tmp_path / "tiny.toml"
    path.write_text(SCENE.format(formats=json.dumps(list(formats))))
    return path


def _listing(out):
    return sorted(p.name for p in out.iterdir())


@pytest.mark.parametrize("reader", ["true", "head -1"])
@pytest.mark.parametrize("command", ["run", "fill"])
def test_a_closed_pipe_never_stops_the_work(tmp_path, command, reader):
    """``volcsg ... 2>&1 | head -1`` and ``| true``: the command finishes, writes every
    output and exits with its own code (0), whatever the reader did."""
    out = tmp_path / "out"
    if command == "run":
        args = ["run", str(_scene(tmp_path)), "-o", str(out)]
    else:
        holed = tmp_path / "holed.ply"
        m = volcsg.mesh(volcsg.sample(volcsg.sphere(1.0), 0.2))
        keep = m.vertices[m.faces].mean(axis=1)[:, 2] < 0.8          # a cap cut off: one hole
        volcsg.Mesh(m.vertices, m.faces[keep]).save(holed)
        out.mkdir()
        args = ["fill", str(holed), "-o", str(out / "filled.ply"), "--voxel-size", "0.2"]
    line = " ".join(f"'{a}'" for a in VOLCSG + args)
    r = subprocess.run(["bash", "-c", f"{line} 2>&1 | {reader}; exit ${{PIPESTATUS[0]}}"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    report = json.loads((out / "report.json").read_text())
    assert report["ok"]
    if command == "run":
        assert sorted(report["files"]) == _listing(out)
    else:
        assert (out / "filled.ply").stat().st_size > 0


def test_a_closed_stderr_alone_does_not_stop_a_run(tmp_path):
    out = tmp_path / "out"
    p = subprocess.Popen(VOLCSG + ["run", str(_scene(tmp_path)), "-o", str(out)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    p.stderr.close()                            # nobody reads the progress lines
    stdout = p.stdout.read()
    assert p.wait(timeout=300) == 0
    assert "ball: valid" in stdout and (out / "report.json").is_file()


def test_a_second_writer_into_one_folder_is_refused_before_any_work(tmp_path):
    out = tmp_path / "out"
    with one_writer(out / LOCK_NAME, out):
        r = subprocess.run(VOLCSG + ["run", str(_scene(tmp_path)), "-o", str(out)],
                           capture_output=True, text=True, timeout=300)
        assert r.returncode == 2, r.stderr
        lines = r.stderr.strip().splitlines()
        assert lines == [f"volcsg: error: {out}: another volcsg (process {os.getpid()}) is writing there; "
                         "wait for it to end or choose another output"], r.stderr
        assert _listing(out) == [LOCK_NAME]           # nothing of the refused run
    assert not out.exists()                           # the lock made the folder and took it away


def test_a_stale_lock_of_a_dead_process_is_taken(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / LOCK_NAME).write_text("999999999\n")       # left by a process killed with SIGKILL
    r = subprocess.run(VOLCSG + ["run", str(_scene(tmp_path)), "-o", str(out), "-q"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert LOCK_NAME not in _listing(out)


def test_the_lock_is_per_output_file_and_says_the_file(tmp_path):
    target = tmp_path / "filled.ply"
    with one_writer(file_lock(target), target):
        with pytest.raises(OutputBusyError, match="filled.ply: another volcsg"):
            with one_writer(file_lock(target), target):
                pass
        with one_writer(file_lock(tmp_path / "other.ply"), "other"):    # another file: free
            pass
    assert list(tmp_path.iterdir()) == []


def test_a_rerun_removes_what_the_earlier_report_listed_and_nothing_else(tmp_path):
    out = tmp_path / "out"
    scene = _scene(tmp_path, ("ply", "stl"))
    assert subprocess.run(VOLCSG + ["run", str(scene), "-o", str(out), "-q"], timeout=300).returncode == 0
    (out / "notes.txt").write_text("mine")            # the user's own file, in no report
    scene = _scene(tmp_path, ("obj",))
    assert subprocess.run(VOLCSG + ["run", str(scene), "-o", str(out), "-q"], timeout=300).returncode == 0
    report = json.loads((out / "report.json").read_text())
    assert report["files"] == ["ball.obj", "report.json"]
    assert _listing(out) == ["ball.obj", "notes.txt", "report.json"]
