"""The ``volcsg`` console script: Ctrl-C at any moment exits 130 with one line.

``import volcsg`` takes a while (numpy, scipy, pymeshlab, ...), and a Ctrl-C during an
import raises KeyboardInterrupt wherever the import happens to be, before
:func:`volcsg.cli.main` can catch it: Python prints a traceback.  This module lives
outside the package so that importing it imports nothing heavy: it installs a SIGINT
handler first, then imports :mod:`volcsg.cli`, then hands Ctrl-C back to the
command (which exits 130 with one line), and takes it again while the interpreter
shuts down.  The console script (:func:`script`) then leaves without the interpreter's
finalization (0.15-0.25 s here: numba's, llvmlite's and scipy's teardown, during which
Python has restored SIGINT's default and a Ctrl-C killed the process with no message).
"""
import atexit
import os
import signal
import sys
import threading

EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 143         # SIGTERM: handled as Ctrl-C
EXIT_BAD_INPUT = 2            # volcsg.cli's code for bad input or a file it cannot write
MESSAGE = "volcsg: interrupted"


def _exit_now(signum, frame):
    """SIGINT outside the command: say so on one line and exit 130 at once."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except Exception:       # a write of the main thread was cut, or no stream: lost anyway
            pass
    os.write(2, (MESSAGE + "\n").encode())
    os._exit(EXIT_INTERRUPTED)


def _exit_terminated(signum, frame):
    """SIGTERM outside the command: one line, exit 143 at once (nothing written yet)."""
    os.write(2, b"volcsg: terminated\n")
    os._exit(EXIT_TERMINATED)


signal.signal(signal.SIGINT, _exit_now)
signal.signal(signal.SIGTERM, _exit_terminated)


def main(argv=None):
    """Run ``volcsg`` (:func:`volcsg.cli.main`) with Ctrl-C handled at any moment.

    Parameters
    ----------
    argv : list of str, optional
        The arguments after the program name; default ``sys.argv[1:]``.

    Returns
    -------
    int
        The command's exit code; 130 when interrupted.
    """
    signal.signal(signal.SIGINT, _exit_now)
    from volcsg.cli import main as command

    try:
        signal.signal(signal.SIGINT, signal.default_int_handler)
        return command(argv)
    except KeyboardInterrupt:   # in the few steps before the command's own handler
        print(MESSAGE, file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        signal.signal(signal.SIGINT, _exit_now)


def script():
    """The ``volcsg`` console script: :func:`main` on ``sys.argv``, then :func:`leave`."""
    leave(main())


def leave(code):
    """Exit with ``code`` the way the interpreter would, less its finalization: other
    non-daemon threads joined, the ``atexit`` handlers run, the standard streams flushed,
    then ``os._exit``.  A reader that went away (``volcsg info x | head -1``) is not an
    error; any other failure to write what is still buffered (a full disk, a quota) is
    said on one line and exits 2 (as the command does for a file it cannot write).  A
    Ctrl-C meanwhile exits 130 with one line."""
    signal.signal(signal.SIGINT, _exit_now)
    for t in threading.enumerate():
        if t is not threading.main_thread() and not t.daemon:
            t.join()
    atexit._run_exitfuncs()
    code = code if isinstance(code, int) and 0 <= code <= 255 else 1
    for name, stream in (("standard output", sys.stdout), ("standard error", sys.stderr)):
        if stream is None:           # started with the descriptor closed (``>&-``)
            continue
        try:
            stream.flush()
        except BrokenPipeError:
            pass
        except (OSError, ValueError) as e:      # ValueError: the stream was closed
            try:
                os.write(2, f"volcsg: error: {name}: {' '.join(str(e).split())}\n".encode())
            except OSError:
                pass
            code = EXIT_BAD_INPUT if code == 0 else code
    os._exit(code)
