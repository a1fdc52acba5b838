"""Leftovers of issue 23: each test fails without its fix (the fault-test style of tests/helpers_faults.py)."""

from __future__ import annotations

import subprocess
import sys

import pytest

# ---------------------------------------------------------------- a Ctrl-C while the command loads

_LANDS_IN = {
    # The handler runs inside the finalizer: an exception raised there is printed and dropped by Python.
    "a finalizer": ("class F:\n"
                    "    def __del__(self):\n"
                    "        os.kill(os.getpid(), signal.SIGINT)\n"
                    "        for _ in range(1000):\n"
                    "            pass\n"
                    "F()\n"),
    # As importlib's module-lock callback after every import: a weak-reference callback, dropped likewise.
    "a weakref callback": ("class O:\n"
                           "    pass\n"
                           "o = O()\n"
                           "r = weakref.ref(o, lambda ref: [os.kill(os.getpid(), signal.SIGINT), sum(range(1000))])\n"
                           "del o\n"),
}


@pytest.mark.parametrize("where", list(_LANDS_IN))
def test_a_ctrl_c_at_start_up_landing_where_exceptions_are_dropped_still_stops_the_command(where):
    # The command's modules are loading (the early handler of cli/_early.py is installed, main() has not
    # run): the signal must end the process with one line, not be dropped and leave the command running.
    script = ("import os, signal, sys, time, weakref; sys.argv[0] = 'vfm'; import vfm_analysis.cli\n"
              + _LANDS_IN[where]
              + "sys.stderr.write('the command ran on\\n')\n")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert (done.returncode, done.stderr) == (130, "vfm: interrupted\n")
