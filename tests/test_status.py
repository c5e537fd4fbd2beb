"""No silent step: on a terminal the command shows the current step's time as it runs
(volcsg.util.StatusLine), and nothing of it where the output is not a terminal."""
import io
import os
import pty
import subprocess
import sys
import time

from tqdm import tqdm

from volcsg.util import StatusLine


class Terminal(io.StringIO):
    def isatty(self):
        return True


def test_a_long_step_shows_its_time_and_is_cleared_by_the_next_line():
    out = Terminal()
    with StatusLine(out, delay=0.3) as st:
        st.say("fitting the field")
        time.sleep(1.3)
        st.say("meshing")
    text = out.getvalue()
    assert text.startswith("fitting the field\n")
    assert "\r\x1b[Kfitting the field ... 1 s" in text                      # the step's time, redrawn
    assert text.endswith("\r\x1b[Kmeshing\n")                               # cleared before the next line
    assert "meshing ..." not in text                                          # a short step: no status


def test_no_status_where_the_stream_is_no_terminal_and_none_over_a_tqdm_bar():
    plain = io.StringIO()
    with StatusLine(plain, delay=0.0) as st:
        st.say("sampling")
        time.sleep(0.8)
    assert plain.getvalue() == "sampling\n"
    out = Terminal()
    with StatusLine(out, delay=0.0) as st:
        st.say("sampling")
        with tqdm(range(3), file=io.StringIO()) as bar:      # a bar owns the line meanwhile
            time.sleep(0.8)
            list(bar)
    assert out.getvalue() == "sampling\n"


def test_the_command_runs_on_a_terminal(tmp_path):
    scene = tmp_path / "s.toml"
    scene.write_text('[grid]\nvoxel_size = 0.1\n[objects.ball]\ntype = "sphere"\nradius = 1.0\n'
                     '[output]\nresults = ["ball"]\nformats = ["ply"]\nvdb = false\npreview = false\nproject = false\n')
    main, sub = pty.openpty()
    p = subprocess.Popen([sys.executable, "-m", "volcsg", "run", str(scene), "-o", str(tmp_path / "out")],
                         stdin=sub, stdout=sub, stderr=sub, close_fds=True)
    os.close(sub)
    chunks = []
    while True:
        try:
            data = os.read(main, 4096)
        except OSError:                 # the child closed the terminal
            break
        if not data:
            break
        chunks.append(data)
    assert p.wait(timeout=300) == 0
    text = b"".join(chunks).decode(errors="replace")
    assert "ball: sampling at voxel size 0.1" in text and "ball: valid" in text and "Traceback" not in text
