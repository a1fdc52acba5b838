"""``python tests/forked_start.py MODE OUT``: a two-worker sweep whose forked workers meet MODE; prints the log.

``never-report``: every worker forked after the serial sweep blocks in the child for ever (it never
reports, as a worker that inherited a held lock did), with a start bound of 5 s: the LocalCluster is
started again with the configured method and the sweep must still give the serial table.

``lock-held``: a thread holds ``dask.config.config_lock`` from the start of the LocalCluster, and lets
it go only once a fork is under way (an event, set by an at-fork hook that runs before the package's):
the fork must wait for the lock, so the workers start forked at the first attempt, nothing to report.

Both run in a process of their own: at-fork hooks cannot be removed.
"""

from __future__ import annotations

import json
import os
import sys
import threading
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from test_sweep import monte_carlo  # noqa: E402

from vfm_analysis.studies import sweep  # noqa: E402
from vfm_analysis.studies.sweep import cluster  # noqa: E402

if __name__ == "__main__":
    mode, out = sys.argv[1], Path(sys.argv[2])
    spec = monte_carlo()
    serial = sweep.run(spec, out / "serial", serial=True, progress=False, log=None)
    if mode == "never-report":
        cluster.WORKER_START_TIMEOUT_S = 5.0  # a bound on workers that never report, not a timing
        os.register_at_fork(after_in_child=lambda: threading.Event().wait())
    elif mode == "lock-held":
        import distributed
        from dask.config import config_lock

        cluster._fork_with_dask_config_free()  # the package's hook first, so that the one below runs before it
        forking = threading.Event()
        os.register_at_fork(before=forking.set)

        def holder(held):
            with config_lock:
                held.set()
                forking.wait()

        class HeldAtFork(distributed.LocalCluster):
            """A LocalCluster whose start begins while another thread holds dask's configuration lock."""

            def __init__(self, *args, **kwargs):
                held = threading.Event()
                threading.Thread(target=holder, args=(held,), daemon=True).start()
                held.wait()
                super().__init__(*args, **kwargs)

        distributed.LocalCluster = HeldAtFork
    else:
        sys.exit(f"unknown mode {mode!r}")
    messages = []
    parallel = sweep.run(spec, out / "dask", workers=2, progress=False, log=messages.append)
    print(json.dumps({"executor": parallel.executor, "messages": messages,
                      "same_table": parallel.table.read_bytes() == serial.table.read_bytes()}))
