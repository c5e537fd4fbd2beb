"""Ctrl-C while the ``volcsg`` command starts (``import volcsg`` itself): exit 130 and
one line, no traceback (issue 13).

The signal is sent once the process has loaded numpy, i.e. in the middle of
``import volcsg``, before :func:`volcsg.cli.main` runs; with the console script
pointing at ``volcsg.cli:main`` this printed Python's traceback.
"""
import os
import pathlib
import signal
import subprocess
import sys
import time

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
SCRIPT = pathlib.Path(sys.executable).parent / "volcsg"
WRAPPER = "from volcsg_entry import script\nscript()\n"


def _command():
    """The installed console script when it is the current one, else its equivalent."""
    if SCRIPT.is_file() and "volcsg_entry" in SCRIPT.read_text(errors="replace"):
        return [str(SCRIPT)]
    return [sys.executable, "-c", WRAPPER]


def _interactive_sigint():
    """In the child: SIGINT at its default and unblocked, as a shell starts a command (a
    test run started in the background inherits it ignored)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


def _loaded(pid, name):
    try:
        return name in pathlib.Path(f"/proc/{pid}/maps").read_text()
    except OSError:
        return False


@pytest.mark.skipif(not pathlib.Path("/proc/self/maps").exists(), reason="needs /proc")
@pytest.mark.parametrize("delay", [0.0, 0.05, 0.2])
def test_ctrl_c_while_importing_exits_130_with_one_line(tmp_path, delay):
    (tmp_path / "t.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n")
    proc = subprocess.Popen([*_command(), "info", str(tmp_path / "t.obj")], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_interactive_sigint)
    deadline = time.monotonic() + 60
    while not _loaded(proc.pid, "_multiarray_umath") and proc.poll() is None:
        assert time.monotonic() < deadline, "numpy never loaded"
        time.sleep(0.002)
    time.sleep(delay)
    still_importing = not _loaded(proc.pid, "pymeshlab")
    if proc.poll() is not None:
        pytest.skip(f"the command ended within {delay} s of loading numpy")
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    where = f"delay {delay}: rc {proc.returncode}, stderr {err!r}"
    if proc.returncode == 0 and not err and out.rstrip().endswith("}"):
        # the whole report written and a clean exit: the signal came as the process was
        # leaving (os._exit), after every handler; nothing was left to interrupt
        pytest.skip(f"the command had finished when the signal landed ({where})")
    assert proc.returncode == 130, where
    assert "Traceback" not in err and err.strip().splitlines() == ["volcsg: interrupted"], where
    assert still_importing or delay > 0, where       # the signal landed in `import volcsg`


def test_entry_module_imports_nothing_heavy():
    code = "import sys, volcsg_entry; print(sorted(m for m in sys.modules if m.startswith(('volcsg', 'numpy'))))"
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                       timeout=60, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "['volcsg_entry']"


def test_leave_exits_with_the_code_after_threads_atexit_and_buffered_output(tmp_path):
    """The console script leaves by os._exit, skipping the interpreter's finalization:
    what finalization would still do for us must happen first."""
    code = ("import atexit, threading, time\n"
            "from volcsg_entry import leave\n"
            f"mark = {str(tmp_path / 'thread.txt')!r}\n"
            "def late():\n"
            "    time.sleep(0.3)\n"
            "    open(mark, 'w').write('done')\n"
            "threading.Thread(target=late).start()\n"
            "atexit.register(lambda: print('atexit ran'))\n"
            "print('x' * 100000)\n"         # more than one buffer, into a file
            "leave(3)\n")
    with open(tmp_path / "out.txt", "w") as out:
        r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, stdout=out, stderr=subprocess.PIPE,
                           text=True, timeout=60, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert r.returncode == 3, r.stderr
    assert (tmp_path / "out.txt").read_text() == "x" * 100000 + "\natexit ran\n"
    assert (tmp_path / "thread.txt").read_text() == "done"


def test_a_ctrl_c_inside_pymeshlabs_import_waits_for_its_end():
    """A SIGINT raised while pymeshlab's extension is being imported (a finder signals it
    on the way) comes out as KeyboardInterrupt after the import, pymeshlab whole."""
    code = ("import importlib.abc, signal, sys\n"
            "class Ctrl(importlib.abc.MetaPathFinder):\n"
            "    def find_spec(self, name, path, target=None):\n"
            "        if name == 'pymeshlab.pmeshlab':\n"
            "            signal.raise_signal(signal.SIGINT)\n"
            "        return None\n"
            "sys.meta_path.insert(0, Ctrl())\n"
            "from volcsg.io.formats import meshlab\n"
            "try:\n"
            "    meshlab()\n"
            "except KeyboardInterrupt:\n"
            "    import pymeshlab\n"
            "    print('deferred', hasattr(pymeshlab, 'MeshSet'))\n")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120,
                       env={**os.environ, "PYTHONPATH": str(ROOT)}, preexec_fn=_interactive_sigint)
    assert r.returncode == 0 and r.stdout.strip() == "deferred True", (r.stdout, r.stderr[-2000:])


@pytest.mark.skipif(not pathlib.Path("/dev/full").exists(), reason="needs /dev/full")
def test_output_lost_to_a_full_disk_is_said_and_exits_2(tmp_path):
    """stdout to a full device: the buffered report cannot be written when the script
    leaves: one line and exit 2, not a silent 0 (found by a hostile review)."""
    (tmp_path / "t.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}
    with open("/dev/full", "w") as full:
        r = subprocess.run([*_command(), "info", str(tmp_path / "t.obj")], cwd=ROOT, stdout=full,
                           stderr=subprocess.PIPE, text=True, timeout=120, env=env)
    assert r.returncode == 2, r.stderr
    assert r.stderr.strip().splitlines() == ["volcsg: error: standard output: [Errno 28] No space left on device"]


def test_closed_stdout_is_no_error(tmp_path):
    """Started with stdout closed (``volcsg info x >&-``, Python's sys.stdout is None): the
    command still exits 0, as the interpreter's own exit does."""
    (tmp_path / "t.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n")
    r = subprocess.run([*_command(), "info", str(tmp_path / "t.obj")], cwd=ROOT, stdout=subprocess.DEVNULL,
                       stderr=subprocess.PIPE, text=True, timeout=120, pass_fds=(), close_fds=True,
                       preexec_fn=lambda: os.close(1))
    assert r.returncode == 0 and r.stderr == "", r.stderr
