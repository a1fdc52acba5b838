"""``python tests/native_gate.py GATE KIND WHERE ARGV...``: ``vfm ARGV`` (supervised) that enters native code and stays.

The signal tests need the command to be inside native code, holding the
interpreter lock, when the signal arrives: at the moment WHERE of the
command (``compute``: where ``vfm simulate`` checks its run, before the
time loop; ``write``: while ``result.npz`` is written into the temporary
folder), the patched function creates the file GATE (the event the test
waits for) and calls KIND:

* ``lapack`` -- ``scipy.linalg.eigvals`` of a dense 3000 x 3000 matrix (the
  interpreter lock is held throughout; a minute or more of CPU);
* ``numba`` -- a compiled loop that never ends.

The stop signals are blocked in the calling thread from before the gate
until the call has returned, so that (as in a call holding the
interpreter lock) no handler can run before the call ends, whenever the
signal comes (the test runs it with one BLAS thread: a signal must find
no other thread to be delivered to). Should the call ever return, the file GATE + ".returned" is
written: the test checks that it never is, so that the command was ended
inside the native call, not after it.
"""

from __future__ import annotations

import signal
import sys
from pathlib import Path

import numba
import numpy as np

from vfm_analysis.cli import main


@numba.njit(cache=False)
def _spin(n):
    i, x = 0, 0.0
    while i >= 0:  # i stays in [0, n): never ends
        x = x * 0.999 + 1.0
        i = (i + 1) % n
        if x < -1.0:
            return x
    return x


def _native(kind: str) -> None:
    if kind == "lapack":
        import scipy.linalg

        scipy.linalg.eigvals(np.random.default_rng(0).random((3000, 3000)))
    else:
        _spin(1000)


if __name__ == "__main__":
    gate, kind, where, argv = Path(sys.argv[1]), sys.argv[2], sys.argv[3], sys.argv[4:]
    if kind == "numba":
        _spin.compile("(int64,)")  # compiled before the gate: the test signals inside the loop itself

    def gated(*args, **kwargs):
        """Create the gate, then the native call; a marker if it ever returns."""
        # Blocked from before the gate to after the call, the stop signals reach this thread only once
        # the native call is over, as when the call holds the interpreter lock: never earlier, however
        # the test's signal and the call's start are timed.
        blocked = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM, signal.SIGHUP})
        gate.touch()
        try:
            _native(kind)
        finally:  # only a process killed inside the call skips this
            Path(f"{gate}.returned").touch()
            signal.pthread_sigmask(signal.SIG_SETMASK, blocked)
        return real(*args, **kwargs)

    if where == "compute":
        from vfm_analysis.cli import sim

        real = sim.check_run
        sim.check_run = gated
    else:
        real = np.savez
        np.savez = gated
    sys.exit(main(argv, supervised=True))
