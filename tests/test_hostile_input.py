"""Issue 13: nothing a user feeds volcsg crashes it, hangs it, eats the machine or
overwrites their files.  Every refusal is exit 2 with one stderr line naming the file
and the key or option, no traceback, and nothing written; Ctrl-C is exit 130."""
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import DRILLED_BALL_RESTORE

import volcsg
from volcsg.cli import main, one_line
from volcsg.errors import SceneError
from volcsg.io.jsonsafe import dumps_strict, strict_json
from volcsg.restoration.options import OptionError, RestoreOptions
from volcsg.scene.expr import MAX_DEPTH, ExprError, parse
from volcsg.scene.load import shape_depth
from volcsg.shapes.models import molar_heights

ROOT = Path(__file__).parent.parent
PY = sys.executable
BALL = '[objects.ball]\ntype = "sphere"\nradius = 1.0\n'
RECONSTRUCT = "\n" + DRILLED_BALL_RESTORE + 'methods = ["csrbf"]\n'


def refused(capsys, argv, *named, out=None):
    """Run the CLI; assert exit 2, one stderr line naming ``named``, no traceback, no output."""
    try:
        rc = main([str(a) for a in argv])
    except SystemExit as e:      # refused while parsing the arguments
        rc = e.code
    err = capsys.readouterr().err
    assert rc == 2, err
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for word in named:
        assert word in lines[0], lines[0]
    if out is not None:
        assert not Path(out).exists() or not any(Path(out).iterdir())
    return lines[0]


def scene_refused(tmp_path, capsys, text, key, *more):
    p = tmp_path / "s.toml"
    p.write_text(text)
    out = tmp_path / "out"
    return refused(capsys, ["run", p, "-o", out, "-q"], str(p), key, *more, out=out)


# -- scene files ------------------------------------------------------------------------

@pytest.mark.parametrize("text, key, ceiling", [
    (BALL + "[grid]\nvoxel_size = nan\n", "grid.voxel_size", "finite"),
    (BALL + "[grid]\nvoxel_size = inf\n", "grid.voxel_size", "finite"),
    (BALL + "[grid]\nvoxel_size = 1e-6\n", "grid.voxel_size", "8192"),
    (BALL + "[grid]\nresolution = 1000000\n", "grid.resolution", "8192"),
    (BALL + "[grid]\nband = 9223372036854775807\n", "grid.band", "64"),
    (BALL + "[grid]\nmemory_budget_gib = nan\n", "grid.memory_budget_gib", "finite"),
    (BALL + "[grid]\nmemory_budget_gib = inf\n", "grid.memory_budget_gib", "finite"),
    (BALL + "[grid]\nmemory_budget_gib = 1e300\n", "grid.memory_budget_gib", "at most"),
    (BALL + "[grid]\nmemory_budget_gib = -1.0\n", "grid.memory_budget_gib", "positive"),
    ('[objects.ball]\ntype = "sphere"\nradius = nan\n', "objects.ball.radius", "finite"),
    ('[objects.ball]\ntype = "sphere"\nradius = 1.0\ncenter = [0, inf, 0]\n', "objects.ball.center", "finite"),
    ("[scene]\nseed = -1\n" + BALL, "scene.seed", ">= 0"),
    ('[objects.restored_csrbf]\ntype = "sphere"\nradius = 1.0\n', "objects.restored_csrbf", "reserved"),
    ('[objects.sections_naive_rbf]\ntype = "sphere"\nradius = 1.0\n', "objects.sections_naive_rbf", "reserved"),
    ('[objects.ball]\ntype = "sphere"\nradius = 1.0\nbounds = [[nan, 0, 0], [1, 1, 1]]\n', "objects.ball.bounds",
     "finite"),
    (BALL + '[objects]\nout = "offset(ball, 1e999)"\n', "objects.out", "too large"),
    (BALL + '[sections]\nreference = "ball"\nlevels = [0.0, nan]\npole = [0, 0, 1]\n', "sections.levels", "finite"),
    (BALL + '[sections]\nreference = "ball"\nlevels = [' + "0.0, " * 1001 + ']\npole = [0, 0, 1]\n',
     "sections.levels", "1000"),
    (BALL + "# " + "x" * (17 << 20) + "\n", "s.toml", "16 MiB"),
    (BALL + RECONSTRUCT + "population = 1000000\n", "reconstruct.population", "1000"),
    (BALL + RECONSTRUCT + "generations = 1000000000\n", "reconstruct.generations", "10000"),
    (BALL + RECONSTRUCT + "steps = 1000000\n", "reconstruct.steps", "100"),
    (BALL + RECONSTRUCT + "control_points = 100000\n", "reconstruct.control_points", "1000"),
])
def test_scene_ceilings(tmp_path, capsys, text, key, ceiling):
    scene_refused(tmp_path, capsys, text, key, ceiling)


def test_voxel_size_override_is_counted(tmp_path, capsys):
    p = tmp_path / "s.toml"
    p.write_text(BALL)
    out = tmp_path / "out"
    refused(capsys, ["run", p, "-o", out, "--voxel-size", "1e-7", "-q"], str(p), "--voxel-size", "8192", out=out)
    refused(capsys, ["run", p, "-o", out, "--voxel-size", "nan", "-q"], "--voxel-size", out=out)
    refused(capsys, ["run", p, "-o", out, "--seed", "-1", "-q"], "--seed", out=out)


def test_deep_parentheses_are_a_clean_error(tmp_path, capsys):
    line = scene_refused(tmp_path, capsys, BALL + '[objects]\nout = "' + "(" * 5000 + "ball" + ")" * 5000 + '"\n',
                         "objects.out", f"nesting deeper than {MAX_DEPTH} levels")
    assert len(line) < 400           # the expression is quoted around the column, not whole


@pytest.mark.parametrize("text", ["(" * 5000 + "a" + ")" * 5000, "~" * 5000 + "a", "-" * 5000 + "1",
                                  "[" * 5000 + "]" * 5000, "offset(" * 5000 + "a" + ", 1)" * 5000])
def test_expression_depth_limit(text):
    with pytest.raises(ExprError, match=f"nesting deeper than {MAX_DEPTH} levels"):
        parse(text, lambda name, text, pos: None)


def test_expression_at_the_depth_limit_parses():
    from volcsg import sphere
    s = sphere(1.0)
    assert parse("(" * MAX_DEPTH + "a" + ")" * MAX_DEPTH, lambda *_: s) is s


def test_deep_toml_array(tmp_path, capsys):
    scene_refused(tmp_path, capsys, "x = " + "[" * 5000 + "]" * 5000 + "\n" + BALL, "nesting too deep")


def test_long_object_chain(tmp_path, capsys):
    chain = "[objects]\n" + "".join(f'o{i} = "o{i + 1}"\n' for i in range(10000))
    text = chain + '[objects.o10000]\ntype = "sphere"\nradius = 1.0\n'
    scene_refused(tmp_path, capsys, text, "objects.o", "nested deeper than 64")


def test_long_operator_chain(tmp_path, capsys):
    scene_refused(tmp_path, capsys, BALL + '[objects]\nout = "' + " | ".join(["ball"] * 5000) + '"\n',
                  "objects.out", "deeper than 128")


def test_nested_objects_and_expressions_together(tmp_path, capsys):
    chain = "".join(f'o{i} = "' + "(" * 60 + f"o{i + 1}" + ")" * 60 + '"\n' for i in range(63))
    text = "[objects]\n" + chain + '[objects.o63]\ntype = "sphere"\nradius = 1.0\n'
    scene_refused(tmp_path, capsys, text, "objects", "nest")


def test_shape_depth_counts_without_recursion():
    from volcsg import sphere
    s = a = sphere(1.0)
    for _ in range(3000):
        s = s | a
    assert shape_depth(s) == 3001 and shape_depth(a) == 1


def test_huge_molar_resolution_is_refused_before_allocating(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text('[objects.tooth]\ntype = "molar"\nresolution = 20000\n')
    code = ("import resource, sys, time; resource.setrlimit(resource.RLIMIT_AS, (2 << 30, 2 << 30));"
            "from volcsg.cli import main; t = time.perf_counter();"
            f"rc = main(['run', {str(p)!r}, '-o', {str(tmp_path / 'out')!r}, '-q']);"
            "print(f'{rc} {time.perf_counter() - t:.3f}')")
    r = subprocess.run([PY, "-c", code], capture_output=True, text=True, timeout=120)
    rc, seconds = r.stdout.split()
    assert rc == "2" and float(seconds) < 1.0, r.stderr
    assert r.stderr.count("\n") == 1 and "objects.tooth.resolution" in r.stderr and "4097" in r.stderr
    assert not (tmp_path / "out").exists()
    with pytest.raises(ValueError, match="4097"):
        molar_heights(resolution=4098)


@pytest.mark.parametrize("option, value, ceiling", [
    ("population", 1001, "1000"), ("generations", 10001, "10000"), ("steps", 101, "100"),
    ("control_points", 1001, "1000"), ("max_global", 10 ** 9, "at most"), ("m", 10 ** 6, "at most"),
    ("field_base", 10 ** 9, "from 10 to 3000"),
    ("control_points", [[1e308, 0, 0], [0, 1, 0], [0, 0, 1]], "beyond 1e150"),
])
def test_restore_option_ceilings(option, value, ceiling):
    with pytest.raises(OptionError, match=ceiling) as info:
        RestoreOptions(**{option: value})
    assert info.value.option == option


# -- fill, validate, info ---------------------------------------------------------------

@pytest.fixture(scope="module")
def ball_mesh(tmp_path_factory):
    import volcsg
    d = tmp_path_factory.mktemp("ball")
    volcsg.sample_mesh(volcsg.sphere(1.0), 0.2)[1].save(d / "ball.ply")
    return d / "ball.ply"


@pytest.mark.parametrize("args, option", [
    (["--samples", "-5"], "--samples"), (["--samples", "1000000000"], "--samples"),
    (["--samples", "1e9"], "--samples"), (["--seed", "-1"], "--seed"),
    (["--voxel-size", "1e300"], "--voxel-size"), (["--voxel-size", "1e-300"], "--voxel-size"),
    (["--voxel-size", "nan"], "--voxel-size"), (["--voxel-size", "-1"], "--voxel-size"),
    (["--origin", "0", "nan", "0"], "--origin"), (["--frobnicate"], "unrecognized arguments"),
])
def test_fill_option_ceilings(tmp_path, capsys, ball_mesh, args, option):
    out = tmp_path / "o"
    refused(capsys, ["fill", ball_mesh, "-o", out / "f.ply", "-q", *args], option, out=out)


@pytest.mark.parametrize("args, option", [
    (["--spacing", "1e-300"], "--spacing"), (["--spacing", "1", "1", "1"], "--spacing"),
    (["--spacing", "inf"], "--spacing"), (["--spacing", "0.1", "--voxel-size", "100"], "--voxel-size"),
    (["--spacing", "0.1", "--scale", "nan"], "--scale"),
])
def test_fill_height_map_options(tmp_path, capsys, args, option):
    import numpy as np
    np.save(tmp_path / "h.npy", np.ones((20, 20)))
    out = tmp_path / "o"
    refused(capsys, ["fill", tmp_path / "h.npy", "-o", out / "f.ply", "-q", *args], option, out=out)


def test_fill_report_is_strict_json(tmp_path, capsys, ball_mesh):
    out = tmp_path / "o" / "f.ply"
    assert main(["fill", str(ball_mesh), "-o", str(out), "-q", "--voxel-size", "0.25"]) in (0, 1)
    json.loads((out.parent / "report.json").read_text(), parse_constant=lambda c: pytest.fail(f"non-strict: {c}"))


def test_workers_ceiling(tmp_path, capsys):
    p = tmp_path / "s.toml"
    p.write_text(BALL)
    refused(capsys, ["run", p, "-o", tmp_path / "out", "--workers", "100000"], "--workers", "at most")


def test_info_and_validate_print_strict_json(tmp_path, capsys):
    f = tmp_path / "big.obj"     # finite coordinates whose area and volume overflow
    f.write_text("v 0 0 0\nv 1e308 0 0\nv 0 1e308 0\nv 0 0 1e308\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n")

    def strict(text):
        return json.loads(text, parse_constant=lambda c: pytest.fail(f"non-strict JSON: {c}"))
    main(["info", str(f)])
    info = strict(capsys.readouterr().out)
    assert info["area"] is None and info["area_nonfinite"] == "inf"
    main(["validate", str(f), "--json"])
    rep = strict(capsys.readouterr().out)
    assert rep["volume"] is None and rep["volume_nonfinite"] == "nan"


def test_strict_json_helper():
    import numpy as np
    obj = {"a": float("nan"), "b": [1.0, float("inf")], "c": np.float64("-inf"), "d": np.arange(2),
           "e": (Path("x"), np.int64(3), np.bool_(True)), 4: None}
    assert strict_json(obj) == {"a": None, "a_nonfinite": "nan", "b": [1.0, None], "c": None,
                                "c_nonfinite": "-inf", "d": [0, 1], "e": ["x", 3, True], "4": None}
    json.loads(dumps_strict(obj))
    with pytest.raises(ValueError):
        json.dumps({"x": math.nan}, allow_nan=False)


def test_messages_are_one_line():
    assert one_line("a\n  b\tc\n") == "a b c"
    e = SceneError("s.toml", "objects.x", "first line\nsecond line")
    assert one_line(e) == "s.toml: objects.x: first line second line"


def test_argparse_errors_are_one_line(capsys):
    with pytest.raises(SystemExit) as info:
        main(["run"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and "scene" in err


# -- Ctrl-C -----------------------------------------------------------------------------

START_ENV = dict(os.environ)          # as this process began (tests may write into os.environ)


def _default_sigint():
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


def test_ctrl_c_exits_130_one_line_nothing_written(tmp_path):
    # `volcsg run` once `import volcsg` is done (an interrupt inside the package's own
    # import, before main() runs, is outside main's reach): "ready", then Ctrl-C 1 s into
    # main, while it imports or samples (a fine voxel size: sampling takes seconds, so the
    # interrupt does not land in run.py's final moves, see the report of issue 13)
    # In a full fresh-clone run the signal was lost twice (the run finished with 0) but
    # never alone or in the files before it: the child starts as a shell would start it
    # (SIGINT at its default and unblocked, its own session, the environment this
    # process began with, before Dask's nanny wrote into it), and a second try at
    # another moment tells a lost signal from a command that does not exit 130.
    for attempt, delay in enumerate((1.0, 2.0)):
        out = tmp_path / f"out{attempt}"
        code = ("import sys, volcsg.cli; print('ready', file=sys.stderr, flush=True);"
                f"sys.exit(volcsg.cli.main(['run', {str(ROOT / 'scenes' / 'csg_classic.toml')!r}, '-o', "
                f"{str(out)!r}, '--voxel-size', '0.008', '-q']))")
        p = subprocess.Popen([PY, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                             env=START_ENV, start_new_session=True, preexec_fn=_default_sigint)
        assert p.stderr.readline() == "ready\n"
        time.sleep(delay)
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=120)
        if p.returncode != 0:
            break
    assert p.returncode == 130, err
    assert err.splitlines() == ["volcsg: interrupted"]
    assert not out.exists() or not os.listdir(out)


def _joined(t):
    t.join(2.0)                          # its item is done: only its last lines remain
    return not t.is_alive()


def test_ctrl_c_in_a_walk_waits_for_its_helper_threads():
    # the main thread's item is interrupted while a helper still works on its own: the
    # interrupt is raised only once the helper is done (a helper left in a numba kernel as
    # the interpreter shut down crashed a CI run with -11)
    import threading

    from volcsg.shapes.ops_kernel import _on_threads
    done = []

    def item(w):
        if threading.current_thread() is threading.main_thread():
            time.sleep(0.05)
            raise KeyboardInterrupt
        time.sleep(0.4)                  # a helper in the middle of its kernel
        done.append(w)

    with pytest.raises(KeyboardInterrupt):
        _on_threads(item, 2)
    assert len(done) == 1
    assert all(_joined(t) for t in threading.enumerate() if t.name == "volcsg-walk")
    # the Ctrl-C lands while this thread waits for the helper: raised, once it is done
    done.clear()
    started = threading.Event()

    def item2(w):
        if threading.current_thread() is threading.main_thread():
            started.wait(2.0)            # the helper holds the other item: this one waits in join
            done.append("main")
        else:
            started.set()
            time.sleep(0.4)
            done.append("helper")
    timer = threading.Timer(0.15, signal.pthread_kill, (threading.main_thread().ident, signal.SIGINT))
    timer.start()
    with pytest.raises(KeyboardInterrupt):
        _on_threads(item2, 2)
    timer.join()
    assert sorted(done) == ["helper", "main"]
    assert all(_joined(t) for t in threading.enumerate() if t.name == "volcsg-walk")


def test_keyboard_interrupt_during_lazy_imports(monkeypatch, capsys):
    import volcsg.cli as cli

    def interrupted(*a, **k):
        raise KeyboardInterrupt
    monkeypatch.setattr(cli, "_parser", interrupted)
    assert main(["info", "x.vdb"]) == 130
    assert capsys.readouterr().err == "volcsg: interrupted\n"


def test_a_huge_value_is_quoted_short(tmp_path, capsys):
    text = '[objects.a]\ntype = "sphere"\nradius = 1.0\ncenter = [' + ",".join(["1"] * 100000) + "]\n"
    line = scene_refused(tmp_path, capsys, text, "objects.a.center")
    assert len(line) < 2100


def test_a_voxel_too_small_for_openvdb_is_refused_in_one_line(tmp_path, capsys):
    # a sphere of radius 1e-4 at resolution 32: voxels of 6.25e-6 (OpenVDB takes >= 1.44e-5)
    text = '[objects.ball]\ntype = "sphere"\nradius = 1e-4\n[grid]\nresolution = 32\n'
    scene_refused(tmp_path, capsys, text, "grid.resolution", "smaller unit")
    with pytest.raises(volcsg.ParameterError, match="voxel_size 3.125e-06 is below"):
        volcsg.sample(volcsg.sphere(1e-4), 1e-4 / 32)
    g = volcsg.sample(volcsg.sphere(1e-3), 1e-3 / 32)       # small, but within OpenVDB's reach
    assert volcsg.validate(volcsg.mesh(g)).ok


def test_a_repeat_of_a_vanishing_spacing_is_refused(recwarn):
    with pytest.raises(volcsg.ParameterError, match="overlapping copies"):
        volcsg.repeat(volcsg.sphere(1.0), [1e-300, 1e-300, 1e-300])
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]


@pytest.mark.parametrize("target", ["device", "fifo", "folder_report", "folder_output"])
def test_outputs_that_are_not_regular_files_are_refused_before_anything_is_written(tmp_path, capsys, target):
    inp = tmp_path / "in.ply"
    volcsg.mesh(volcsg.sample(volcsg.sphere(1.0), 0.2)).save(inp)
    out, extra = tmp_path / "out.ply", []
    if target == "device":
        out = tmp_path / "dev.ply"
        out.symlink_to("/dev/null")                  # a character device behind the name
    elif target == "fifo":
        out = tmp_path / "pipe.ply"
        os.mkfifo(out)
    elif target == "folder_report":
        (tmp_path / "rep").mkdir()
        extra = ["--report", tmp_path / "rep"]
    else:
        out = tmp_path / "folder.ply"
        out.mkdir()
    before = sorted(p.name for p in tmp_path.iterdir())
    rc = main(["fill", str(inp), "-o", str(out), "-q", *map(str, extra)])
    err = capsys.readouterr().err
    assert rc == 2 and "not a regular file" in err and len(err.strip().splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == before    # nothing written, nothing replaced
    if target == "device":
        assert out.is_symlink() and os.path.realpath(out) == "/dev/null"


@pytest.mark.parametrize("line", ["translate = [1e308, 0, 0]", "scale = 1e300"])
def test_extreme_numbers_give_one_stderr_line(tmp_path, capsys, line):
    p = tmp_path / "s.toml"
    p.write_text(f'[objects.b]\ntype = "sphere"\nradius = 1.0\n{line}\n')
    rc = main(["run", str(p), "-o", str(tmp_path / "out"), "-q"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and err[0].startswith("volcsg: error:") and "objects.b" in err[0]
    assert not (tmp_path / "out").exists()


def test_warnings_of_a_failed_command_are_not_said(capsys):
    import warnings as w
    from volcsg import cli

    def noisy(args):
        w.warn("overflow encountered in multiply", RuntimeWarning)
        raise volcsg.ParameterError("bad value")
    old = cli._run
    cli._run = noisy
    try:
        rc = main(["run", "x.toml"])
    finally:
        cli._run = old
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and err == ["volcsg: error: bad value"]


@pytest.mark.parametrize("load, suffix", [("load_mesh", ".ply"), ("load_grid", ".vdb"), ("load_volume", ".vdb")])
def test_an_input_that_is_a_folder_or_fifo_says_what_it_is(tmp_path, load, suffix):
    folder = tmp_path / f"folder{suffix}"
    folder.mkdir()
    fifo = tmp_path / f"pipe{suffix}"
    os.mkfifo(fifo)
    for path, kind in ((folder, "a folder"), (fifo, "a FIFO")):
        with pytest.raises(volcsg.MeshFileError, match=f"is {kind}, not a regular file"):
            getattr(volcsg, load)(path)
    with pytest.raises(volcsg.MeshFileError, match="no such file"):
        getattr(volcsg, load)(tmp_path / f"missing{suffix}")


def test_a_fog_volume_iso_below_its_data_and_a_nan_voxel_are_refused(tmp_path):
    import numpy as np
    import pyopenvdb as vdb
    a = np.zeros((20, 20, 20), np.float32)
    a[5:15, 5:15, 5:15] = 1.0
    g = vdb.FloatGrid(0.0)
    g.copyFromArray(a)
    g.gridClass = vdb.GridClass.FOG_VOLUME
    vdb.write(str(tmp_path / "fog.vdb"), grids=[g])
    assert volcsg.load_volume(tmp_path / "fog.vdb", iso=0.5).bounded
    with pytest.raises(volcsg.ParameterError, match="iso -0.5 lies below the data's range .* every voxel"):
        volcsg.load_volume(tmp_path / "fog.vdb", iso=-0.5)
    g.getAccessor().setValueOn((10, 10, 10), float("nan"))
    vdb.write(str(tmp_path / "nan.vdb"), grids=[g])
    with pytest.raises(volcsg.ParameterError, match="holds NaN or infinite values"):
        volcsg.load_volume(tmp_path / "nan.vdb", iso=0.5)


def test_the_optimiser_work_and_a_template_that_is_the_damaged_object_are_refused(tmp_path, capsys):
    with pytest.raises(OptionError, match="population x generations x steps = 100000000"):
        RestoreOptions(population=1000, generations=1000, steps=100)
    assert RestoreOptions(population=1000, generations=1000, steps=1).generations == 1000
    assert RestoreOptions(method="csrbf", population=1000, generations=1000, steps=100).steps == 100
    tooth = volcsg.sphere(2.0)
    drill = volcsg.cylinder(0.5, 3.0, center=(0, 0, 2))
    damaged = tooth - drill
    with pytest.raises(volcsg.ParameterError, match="template is the damaged object itself"):
        volcsg.restore(damaged, drill, template=damaged, method="blend")
    text = ('[objects.tooth]\ntype = "sphere"\nradius = 2.0\n[objects.drill]\ntype = "cylinder"\nradius = 0.5\n'
            'height = 3.0\ncenter = [0, 0, 2]\n[objects]\ndamaged = "tooth - drill"\n'
            '[reconstruct]\ndamaged = "damaged"\nregion = "drill"\ntemplate = "damaged"\nmethods = ["blend"]\n')
    scene_refused(tmp_path, capsys, text, "reconstruct.template", "itself")


@pytest.mark.parametrize("kw", [{"origin": (1e308, 0.0, 0.0)}, {"origin": (1e20, 0.0, 0.0)}])
def test_a_volume_beyond_floating_point_range_is_refused_by_its_origin(tmp_path, kw):
    import numpy as np
    a = np.zeros((10, 10, 10), np.float32)
    a[3:7, 3:7, 3:7] = 1.0
    np.save(tmp_path / "v.npy", a)
    with pytest.raises(volcsg.ParameterError, match="beyond floating-point range, or make its voxels vanish"):
        volcsg.load_volume(tmp_path / "v.npy", iso=0.5, **kw)
    assert volcsg.load_volume(tmp_path / "v.npy", iso=0.5, origin=(1.0, 2.0, 3.0)).bounded


@pytest.mark.parametrize("offset", [1e9, 1e308])
def test_a_shape_beyond_openvdbs_voxel_coordinates_is_refused_in_one_line(offset):
    """Issue 25, item 7: a sphere translated by 1e308 said "is empty" (its bounds lost
    their extent to rounding) after RuntimeWarnings; one translated by 1e9 at voxel 0.125
    needs voxel coordinates past OpenVDB's 32 bits.  Both are refused before sampling."""
    import warnings
    import volcsg
    with warnings.catch_warnings():
        warnings.simplefilter("error")           # and no RuntimeWarning on the way
        with pytest.raises(volcsg.ParameterError, match="OpenVDB's voxel coordinates are 32-bit"):
            volcsg.sample(volcsg.sphere(1.0).translate([offset, 0, 0]), 0.125)
    g = volcsg.sample(volcsg.sphere(1.0).translate([1e6, 0, 0]), 0.125)    # 8e6 voxels out: fine
    assert g.info()["active_voxels"] > 0


def test_huge_repeat_spacing_and_a_lattice_coarser_than_the_object_are_said_plainly():
    """Issue 25, item 7: repeat spacing 1e308 overflowed (RuntimeWarning, then an error);
    an elevation map 1e-300 wide said only "every sample is outside"."""
    import warnings
    import numpy as np
    import volcsg
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(volcsg.ParameterError, match="would overflow"):
            volcsg.repeat(volcsg.sphere(0.3), [1e308, 1e308, 1e308], count=[2, 2, 2])
        with pytest.raises(volcsg.ParameterError, match="would overflow"):
            volcsg.repeat(volcsg.sphere(0.3), 1e308)
        volcsg.repeat(volcsg.sphere(0.3), 1.0)                   # endless copies of a unit spacing: fine
        with pytest.raises(volcsg.EmptyResultError, match="less than one voxel of 0.1: sample it finer"):
            volcsg.sample(volcsg.elevation(np.ones((4, 4)), 1e-300), 0.1)
