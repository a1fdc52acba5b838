"""``python tests/gated_sweep.py GATE FREE ARGV...``: ``vfm ARGV`` whose sweep runs from index FREE on block.

The signalled-sweep tests need the sweep to be running when the signal
arrives, whatever the machine's load: runs 0 to FREE - 1 run as usual, and
every later run creates the file GATE (the event the test waits for) and
then waits until the process is signalled. No test then passes or fails
by timing: the signal always reaches a sweep with exactly the free runs
stored (serially), or at least one chunk stored and the others running
(dask workers, forked from this process, inherit the gate).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from vfm_analysis.cli import main
from vfm_analysis.studies import sweep

if __name__ == "__main__":
    gate, free, argv = Path(sys.argv[1]), int(sys.argv[2]), sys.argv[3:]
    real = sweep.point.run_one

    def gated(spec, index, values, run_dir=None):
        """The real run below FREE; from FREE on, the event, then a wait that only a signal ends."""
        if index < free:
            return real(spec, index, values, run_dir)
        gate.touch()
        while True:
            time.sleep(0.05)

    sweep.point.run_one = gated  # run_chunk calls it from the module that defines both
    sys.exit(main(argv))
