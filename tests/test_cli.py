"""The volcsg command, as a user runs it: exit codes, messages, no tracebacks."""
import json
import signal
import subprocess
import sys
from pathlib import Path

import pytest

import volcsg
from volcsg.meshing.mesh import Mesh

ROOT = Path(__file__).parent.parent


def volcsg_cmd(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "volcsg.cli", *map(str, args)], capture_output=True,
                          text=True, cwd=cwd, timeout=300)


def test_run_writes_everything_and_exits_zero(tmp_path):
    r = volcsg_cmd("run", ROOT / "scenes" / "csg_classic.toml", "-o", tmp_path, "--voxel-size", "0.06",
                   "--seed", "7", "-q")
    assert r.returncode == 0, r.stderr
    assert "part: valid" in r.stdout and "genus 5" in r.stdout
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["seed"] == 7 and report["ok"] and report["voxel_size"] == 0.06
    assert report["files"] == ["part.ply", "part.obj", "part.vdb", "preview.png", "csg_classic.mlp", "report.html", "report.json"]
    assert sorted(report["files"]) == sorted(p.name for p in tmp_path.iterdir())
    for f in report["files"]:
        assert (tmp_path / f).stat().st_size > 0
    val = report["objects"]["part"]["validation"]
    assert r.stdout.splitlines() == [
        f"part: valid, volume {val['volume']:.6g}, genus 5, {val['faces']} faces",
        f"report: {tmp_path / 'report.json'}"]
    assert report["methods"] == {}


def test_restore_methods_come_from_the_options_and_help_loads_no_numba():
    from volcsg.restoration.options import CHOICES as METHODS

    scene = ROOT / "scenes" / "csg_classic.toml"
    r = volcsg_cmd("restore", scene, "--method", "bogus")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    # Python 3.11 quotes the choices, 3.12.8+ and 3.13 do not
    assert any(f"argument --method: invalid choice: 'bogus' (choose from {', '.join(map(f, METHODS))})" in r.stderr
               for f in (repr, str)), r.stderr
    r = volcsg_cmd("restore", scene, "--method", METHODS[-1], "-q")          # a valid method, no section
    assert r.returncode == 2 and "needs a [reconstruct] section" in r.stderr
    r = volcsg_cmd("restore", "--help")
    assert r.returncode == 0 and f"({', '.join(METHODS)})" in " ".join(r.stdout.split())
    code = ("import sys\nfrom volcsg.cli import main\ntry:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
            "print('numba loaded:', 'numba' in sys.modules)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and r.stdout.splitlines()[-1] == "numba loaded: False", r.stdout + r.stderr


def test_bad_scene_exits_two_without_traceback(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text('[objects.ball]\ntype = "sphere"\nradius = -2.0\n')
    r = volcsg_cmd("run", p, "-o", tmp_path / "out")
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    assert f"{p}: objects.ball.radius: radius must be positive" in r.stderr
    assert not (tmp_path / "out").exists()


def test_missing_scene_and_bad_flags_exit_two(tmp_path):
    r = volcsg_cmd("run", tmp_path / "nope.toml")
    assert r.returncode == 2 and "no such scene file" in r.stderr and "Traceback" not in r.stderr
    r = volcsg_cmd("run", ROOT / "scenes" / "csg_classic.toml", "--voxel-size", "-1", "-o", tmp_path)
    assert r.returncode == 2 and "--voxel-size: must be a positive number" in r.stderr
    r = volcsg_cmd("frobnicate")
    assert r.returncode == 2 and "Traceback" not in r.stderr


def test_validate_exit_codes(tmp_path):
    m = volcsg.mesh(volcsg.sample(volcsg.sphere(1.0), 0.1))
    m.save(tmp_path / "ball.stl")
    Mesh(m.vertices, m.faces[5:]).save(tmp_path / "holey.ply")
    ok = volcsg_cmd("validate", tmp_path / "ball.stl")
    assert ok.returncode == 0 and "valid (watertight" in ok.stdout
    bad = volcsg_cmd("validate", tmp_path / "holey.ply", "--json")
    assert bad.returncode == 1
    assert json.loads(bad.stdout)["boundary_edges"] > 0
    (tmp_path / "empty.off").write_text("")
    empty = volcsg_cmd("validate", tmp_path / "empty.off")
    assert empty.returncode == 2 and "file is empty" in empty.stderr and "Traceback" not in empty.stderr


def test_info_on_grid_and_mesh(tmp_path):
    g = volcsg.sample(volcsg.torus(1.0, 0.3), 0.05)
    g.save(tmp_path / "t.vdb")
    volcsg.mesh(g).save(tmp_path / "t.obj")
    r = volcsg_cmd("info", tmp_path / "t.vdb")
    assert r.returncode == 0
    info = json.loads(r.stdout)
    # the file holds the band only (Grid.save writes a narrow-band level set)
    assert info["voxel_size"] == pytest.approx(0.05) and info["active_voxels"] == volcsg.load_grid(
        tmp_path / "t.vdb").active_voxels < g.active_voxels
    r = volcsg_cmd("info", tmp_path / "t.obj")
    assert r.returncode == 0 and json.loads(r.stdout)["genus"] == 1
    r = volcsg_cmd("info", tmp_path / "missing.vdb")
    assert r.returncode == 2 and "no such file" in r.stderr


def test_failed_run_keeps_earlier_outputs(tmp_path):
    out = tmp_path / "out"
    r = volcsg_cmd("run", ROOT / "scenes" / "csg_classic.toml", "-o", out, "--voxel-size", "0.08", "-q")
    assert r.returncode == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    r = volcsg_cmd("run", ROOT / "scenes" / "csg_classic.toml", "-o", out, "--voxel-size", "0.0003", "-q")
    assert r.returncode == 2 and "over the budget" in r.stderr
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    # finer still: refused by the voxel count (issue 13) before the budget is even estimated
    r = volcsg_cmd("run", ROOT / "scenes" / "csg_classic.toml", "-o", out, "--voxel-size", "1e-5", "-q")
    assert r.returncode == 2 and "--voxel-size" in r.stderr and "at most 8192" in r.stderr
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


@pytest.mark.parametrize("kind", [ImportError, SystemError])
def test_an_interrupt_inside_a_call_from_c_exits_130(monkeypatch, capsys, kind):
    """A Ctrl-C in an extension module's import or numba's cache load surfaces as an
    ImportError / SystemError caused by the KeyboardInterrupt: one line, exit 130; the
    same error with another cause still raises."""
    from volcsg import cli

    def interrupted(args):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as e:
            raise kind("initialization failed") from e

    def broken(args):
        raise kind("initialization failed")
    monkeypatch.setattr(cli, "_info", interrupted)
    assert cli.main(["info", "x.obj"]) == 130
    assert capsys.readouterr().err.strip().splitlines() == ["volcsg: interrupted"]
    monkeypatch.setattr(cli, "_info", broken)
    with pytest.raises(kind):
        cli.main(["info", "x.obj"])


@pytest.fixture
def interactive_sigint():
    """SIGINT as an interactive shell leaves it: Python's handler, unblocked (a test run
    started in the background, as CI's may be, inherits SIGINT ignored: then a raised
    SIGINT does nothing at all)."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    mask = signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)


@pytest.mark.parametrize("then", ["raise", "finish"])
def test_an_interrupt_swallowed_by_c_code_still_exits_130(monkeypatch, capsys, interactive_sigint, then):
    """pymeshlab's plugin load turns a Ctrl-C into ``RuntimeError("Irreversible error:
    ...")`` with no cause (seen in CI); other code may swallow it and go on: the SIGINT the
    command received makes either an interruption.  With no SIGINT the same error raises."""
    from volcsg import cli

    def swallowing(args):
        try:
            signal.raise_signal(signal.SIGINT)
        except KeyboardInterrupt:
            pass
        if then == "raise":
            raise RuntimeError("Irreversible error: impossible to know the position of the module.")
        return 0

    def broken(args):
        raise RuntimeError("Irreversible error: impossible to know the position of the module.")
    monkeypatch.setattr(cli, "_info", swallowing)
    assert cli.main(["info", "x.obj"]) == 130
    assert capsys.readouterr().err.strip().splitlines() == ["volcsg: interrupted"]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler   # handed back
    monkeypatch.setattr(cli, "_info", broken)
    with pytest.raises(RuntimeError, match="Irreversible"):
        cli.main(["info", "x.obj"])


def test_version_module_entry_and_help_examples():
    import subprocess
    import sys
    r = subprocess.run([sys.executable, "-m", "volcsg", "--version"], capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.strip().startswith("volcsg ")
    r = subprocess.run([sys.executable, "-m", "volcsg", "fill", "--help"], capture_output=True, text=True)
    assert r.returncode == 0 and "example:" in r.stdout and "volcsg fill" in r.stdout and "exit codes" in r.stdout


def test_a_closed_pipe_is_not_an_error(tmp_path):
    import os
    import subprocess
    import sys
    import volcsg
    path = tmp_path / "ball.ply"
    volcsg.mesh(volcsg.sample(volcsg.sphere(1.0), 0.25)).save(path)
    r, w = os.pipe()
    os.close(r)                                   # the reader is gone before the first write
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    p = subprocess.run([sys.executable, "-m", "volcsg", "info", str(path)], stdout=w, stderr=subprocess.PIPE,
                       text=True, env=env)
    os.close(w)
    assert p.returncode == 0 and p.stderr == ""


def test_progress_bars_only_on_a_terminal(tmp_path):
    import io
    import sys
    from volcsg.util import progress_bar
    old = sys.stderr
    sys.stderr = io.StringIO()                    # not a terminal
    try:
        bar = progress_bar(range(3), "x", enabled=True)
        assert bar.disable
    finally:
        sys.stderr = old


def test_without_openvdb_the_mesh_paths_work_and_the_rest_says_how_to_get_it(tmp_path):
    import subprocess
    import sys
    import volcsg
    path = tmp_path / "tet.ply"
    volcsg.Mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]).save(path)
    scene = ROOT / "scenes" / "csg_classic.toml"
    code = ("import sys; sys.modules['pyopenvdb'] = None\n"          # as if it were not installed
            "from volcsg.cli import main\n"
            "import volcsg\n"
            "assert 'pyopenvdb' not in sys.modules or sys.modules['pyopenvdb'] is None\n"
            f"codes = [main(['validate', {str(path)!r}]), main(['info', {str(path)!r}]),\n"
            f"         main(['run', {str(scene)!r}, '-o', {str(tmp_path / 'out')!r}, '-q'])]\n"
            "print(codes)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().splitlines()[-1] == "[0, 0, 2]"
    err = [line for line in r.stderr.splitlines() if line.strip()]
    assert len(err) == 1 and "pyopenvdb" in err[0] and "apt install python3-openvdb" in err[0]
    assert not (tmp_path / "out").exists()
    h = subprocess.run([sys.executable, "-c", "import sys; sys.modules['pyopenvdb'] = None\n"
                        "from volcsg.cli import main; main(['--help'])"], capture_output=True, text=True)
    assert h.returncode == 0 and "usage: volcsg" in h.stdout


def _random_delays(n, seed=25):
    import random
    rng = random.Random(seed)           # seeded: the same delays in every run, spread over the run
    return [round(rng.uniform(0.0, 6.0), 2) for _ in range(n)]


@pytest.mark.parametrize("delay", [0.3, 2.0, 4.0] + _random_delays(3))
def test_sigterm_is_handled_as_ctrl_c(tmp_path, delay):
    import os
    import time
    out = tmp_path / "out"
    p = subprocess.Popen([str(ROOT / ".venv" / "bin" / "volcsg"), "run", str(ROOT / "scenes" / "csg_classic.toml"),
                          "-o", str(out), "-q"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(delay)
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=120)
    if p.returncode == 0:               # it finished first: then everything is there
        assert (out / "report.json").is_file()
        return
    assert p.returncode == 143, (p.returncode, err)
    lines = [line for line in err.splitlines() if line.strip()]
    assert lines == ["volcsg: terminated"], err
    leftovers = [f for f in os.listdir(out)] if out.exists() else []
    assert not [f for f in leftovers if f.startswith(".staging")], leftovers
    assert "report.json" not in leftovers


def test_a_full_disk_is_one_line_naming_the_file_and_leaves_nothing(tmp_path):
    """A file-size ceiling (what a full disk does to a write, without filling one): the
    command says one line naming what it wrote, exits 2 and leaves no output or staging."""
    import resource
    out = tmp_path / "out"

    def ceiling():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)       # EFBIG instead of a signal
        resource.setrlimit(resource.RLIMIT_FSIZE, (20000, 20000))
    r = subprocess.run([str(ROOT / ".venv" / "bin" / "volcsg"), "run", str(ROOT / "scenes" / "csg_classic.toml"),
                        "-o", str(out), "-q"], capture_output=True, text=True, timeout=300, preexec_fn=ceiling)
    assert r.returncode == 2, r.stderr
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("volcsg: error: ") and str(out) in lines[0], r.stderr
    assert not out.exists() or not any(out.iterdir()), list(out.iterdir())


def test_an_error_that_names_no_file_is_given_the_commands_input():
    from volcsg.cli import _named
    assert _named(Path("s.toml"), "[Errno 28] No space left on device") == "s.toml: [Errno 28] No space left on device"
    assert _named(Path("s.toml"), "[Errno 13] Permission denied: 'o/x.ply'", "o/x.ply") == \
        "[Errno 13] Permission denied: 'o/x.ply'"
    assert _named(Path("s.toml"), "s.toml: objects.a: bad") == "s.toml: objects.a: bad"
    assert _named(None, "input nested too deeply") == "input nested too deeply"


def test_a_folder_or_fifo_given_as_input_is_named_for_what_it_is(tmp_path):
    import os
    (tmp_path / "scene.toml").mkdir()
    os.mkfifo(tmp_path / "pipe.toml")
    (tmp_path / "meshes").mkdir()
    for args, expect in ((["run", tmp_path / "scene.toml"], "is a folder, not a scene file"),
                         (["run", tmp_path / "pipe.toml"], "is a FIFO, not a scene file"),
                         (["validate", tmp_path / "meshes"], "is a folder, not a regular file"),
                         (["run", tmp_path / "absent.toml"], "no such scene file")):
        r = volcsg_cmd(*args)
        assert r.returncode == 2 and expect in r.stderr and "Traceback" not in r.stderr, (args, r.stderr)


def test_every_help_example_parses_and_the_quick_ones_run(tmp_path, monkeypatch, capsys):
    """Each command's --help example is a valid command line; run, info and validate run
    as written (the scene at a coarse voxel size), in a folder holding the scenes."""
    import shlex
    import shutil

    from volcsg.cli import EXAMPLES, _parser, main

    root = Path(__file__).resolve().parent.parent
    shutil.copytree(root / "scenes", tmp_path / "scenes")
    monkeypatch.chdir(tmp_path)
    for name, example in EXAMPLES.items():
        argv = shlex.split(example.split("#")[0])
        assert argv[0] == "volcsg" and argv[1] == name
        _parser().parse_args(argv[1:])              # exits (SystemExit) on a wrong option
    assert main(["run", "scenes/csg_classic.toml", "-o", "out", "--voxel-size", "0.08", "-q"]) == 0
    for name in ("info", "validate"):
        argv = shlex.split(EXAMPLES[name].split("#")[0])[1:]
        capsys.readouterr()
        assert main(argv) == 0, name
        assert "Traceback" not in capsys.readouterr().err


def test_the_cli_synopsis_in_the_docs_names_only_real_options():
    """docs/cli.md's synopsis: every command it shows exists and every option it names is
    that command's."""
    import re

    from volcsg.cli import _parser

    root = Path(__file__).resolve().parent.parent
    text = (root / "docs" / "cli.md").read_text()
    block = re.search(r"```sh\n(.*?)```", text, re.S).group(1)
    commands = {a.dest: a for a in _parser()._actions if a.dest == "command"}["command"].choices
    seen = set()
    name = None
    for line in block.splitlines():
        words = line.split("#")[0].split()
        if words[:1] == ["volcsg"] and len(words) > 1 and words[1].startswith("-"):     # the program's own
            top = {o for a in _parser()._actions for o in a.option_strings}
            assert all(w in top for w in words[1:]), line
            name = None
            continue
        if words[:1] == ["volcsg"] and len(words) > 1:
            name = words[1]
        if not words or name is None:
            continue
        assert name in commands, line
        known = {o for a in commands[name]._actions for o in a.option_strings}
        for opt in re.findall(r"--[a-z][a-z-]*", line.split("#")[0]):
            assert opt in known, f"{name}: {opt} (docs/cli.md) is not an option"
        seen.add(name)
    assert {"run", "restore", "extract", "fill", "validate", "info"} <= seen
