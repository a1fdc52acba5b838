"""Stop signals while the ``vfm`` command's own modules load: one line and 128 + the signal, no traceback.

Imported first by ``vfm_analysis.cli``, and only when the process runs the
command (the console script or ``python -m vfm_analysis``; never for a
program importing the package): from here on, until ``main()`` installs
its own handlers, a Ctrl-C, SIGTERM or SIGHUP at start-up is one quiet
line. (Before this module runs, the interpreter's own start-up is
Python's.)
"""

from __future__ import annotations

import os
import signal
import sys

__all__ = ["EARLY", "quiet_exit"]


def quiet_exit(signum, frame):
    """A stop signal while the command's modules load, before :func:`main`: one line and 128 + the signal.

    The process ends here (``os._exit``), not by an exception: a signal landing inside a finalizer or a
    weak-reference callback (importlib runs one after every import) would have its exception printed
    as "Exception ignored in ..." and dropped, and the command, its stop signals now ignored, would run
    to the end. Nothing is lost: before :func:`main` the command has neither written nor started anything.
    """
    for other in EARLY:  # the process is ending: a second signal (a terminal's and a forwarded one) adds nothing
        signal.signal(other, signal.SIG_IGN)
    text = "vfm: interrupted" if signum == signal.SIGINT else f"vfm: stopped by {signal.Signals(signum).name}"
    try:
        if sys.stderr is not None:
            sys.stderr.write(text + "\n")
            sys.stderr.flush()
    except (OSError, ValueError):  # stderr closed or gone: the exit code still says it
        pass
    os._exit(128 + signum)


def is_console() -> bool:
    """True when this module is imported to run the ``vfm`` command (the console script or ``-m``)."""
    first = sys.argv[0] if sys.argv and sys.argv[0] else ""
    return os.path.basename(first) == "vfm" or first.endswith(os.path.join("vfm_analysis", "__main__.py"))


# For the command only (never for a program importing the package): from here on, and until main()
# installs its own handlers, a Ctrl-C at start-up is one quiet line.
EARLY = {}
if is_console():
    _defaults = [(signal.SIGINT, signal.default_int_handler)]
    _defaults += [(getattr(signal, n), signal.SIG_DFL) for n in ("SIGTERM", "SIGHUP") if hasattr(signal, n)]
    for _signum, _default in _defaults:
        if signal.getsignal(_signum) is _default:  # never where it is ignored (nohup) or handled by a caller
            EARLY[_signum] = signal.signal(_signum, quiet_exit)
