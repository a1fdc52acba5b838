"""Running the spillover study's independent computations on the machine's cores, with progress.

The study (:func:`vfm_analysis.spillover.study.run`) is a list of
independent tasks: one loop on one truth with its critical dampings and
their convergence in N, the diagnostics, the nonlinear runs. :func:`execute`
runs them in a pool of worker processes forked from the caller (so the
designs, closures included, need no pickling; only the results travel back),
each worker with one BLAS thread, the longest tasks first, and returns the
results in the tasks' order: the same numbers as a serial run, since every
task runs the same code on the same inputs. With one worker (or where
``fork`` is not available) the tasks run in order in this process.

:class:`Progress` is what the user sees meanwhile: a tqdm bar on a terminal,
otherwise a line on stderr at least every :data:`PROGRESS_INTERVAL` seconds
(a log or a CI job shows the run is alive).

Examples
--------
>>> execute([lambda: 1, lambda: 2, lambda: 3], workers=1)
[1, 2, 3]
"""

from __future__ import annotations

import multiprocessing
import os
import sys
import time
from concurrent import futures

__all__ = ["PROGRESS_INTERVAL", "MAX_WORKERS", "Progress", "default_workers", "execute"]

#: Seconds between two progress lines when stderr is not a terminal (the target is a line every 10 s).
PROGRESS_INTERVAL = 5.0
#: Most worker processes :func:`default_workers` proposes.
MAX_WORKERS = 8


def default_workers() -> int:
    """The cores this process may use (at most :data:`MAX_WORKERS`).

    Returns
    -------
    int
    """
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        cores = os.cpu_count() or 1
    return max(1, min(cores, MAX_WORKERS))


class Progress:
    """Progress of ``total`` steps on stderr: a bar on a terminal, else timed lines.

    Parameters
    ----------
    mode : bool or {"bar", "lines"}
        True: ``"bar"`` when stderr is a terminal, ``"lines"`` otherwise;
        False or None: nothing.
    total : int
    desc : str
        What is counted (the start of each line).
    interval : float, optional
        Seconds between lines (default :data:`PROGRESS_INTERVAL`).
    clock : callable, optional
        Seconds, monotonic (default :func:`time.monotonic`).
    stream : file-like, optional
        Where the bar or lines go (default ``sys.stderr``).

    Examples
    --------
    >>> import io
    >>> stream = io.StringIO()
    >>> with Progress("lines", 2, "demo", interval=0.0, stream=stream) as p:
    ...     p.update()
    ...     p.update()
    >>> stream.getvalue().splitlines()[0].startswith("demo: 1/2 done")
    True
    """

    def __init__(self, mode, total: int, desc: str, *, interval: float | None = None, clock=None, stream=None):
        if mode is True:
            mode = "bar" if sys.stderr.isatty() else "lines"
        if mode not in (False, None, "bar", "lines"):
            raise ValueError(f"progress must be True, False, 'bar' or 'lines', got {mode!r}")
        self.mode = mode or None
        self.total = int(total)
        self.desc = desc
        self.interval = PROGRESS_INTERVAL if interval is None else float(interval)
        self.clock = clock or time.monotonic
        self.stream = stream
        self.done = 0
        self.bar = None
        self.start = self.last = self.clock()
        if self.mode == "bar":
            from tqdm import tqdm

            self.bar = tqdm(total=self.total, desc=desc, leave=False, file=stream or sys.stderr)

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _line(self) -> None:
        now = self.clock()
        self.last = now
        print(f"{self.desc}: {self.done}/{self.total} done, {now - self.start:.0f} s",
              file=self.stream or sys.stderr, flush=True)

    def update(self, n: int = 1) -> None:
        """``n`` more steps done.

        Parameters
        ----------
        n : int
            Steps done since the last call.
        """
        self.done += n
        if self.bar is not None:
            self.bar.update(n)
        self.heartbeat()

    def heartbeat(self) -> None:
        """In line mode, a line if the last one is :attr:`interval` seconds old."""
        if self.mode == "lines" and self.clock() - self.last >= self.interval:
            self._line()

    def wait_time(self) -> float | None:
        """Seconds until the next line is due (None: no lines to keep up).

        Returns
        -------
        float or None
        """
        if self.mode != "lines":
            return None
        return max(0.05, self.interval - (self.clock() - self.last))

    def close(self) -> None:
        """Close the bar (the lines need no closing)."""
        if self.bar is not None:
            self.bar.close()
            self.bar = None


# The tasks of the running :func:`execute`, inherited by its forked workers.
_TASKS: list = []


def _call(index: int):
    from vfm_analysis.spillover.critical import single_threaded_blas

    with single_threaded_blas():
        return _TASKS[index]()


def _fork_context():
    try:
        return multiprocessing.get_context("fork")
    except ValueError:  # no fork on this platform
        return None


def execute(tasks, *, workers: int = 1, costs=None, progress: Progress | None = None) -> list:
    """``[task() for task in tasks]``, shared among ``workers`` processes.

    Parameters
    ----------
    tasks : sequence of callable
        Functions of no argument; their results must be picklable when
        ``workers > 1``.
    workers : int
        Worker processes (forked); 1 runs the tasks in order in this process.
    costs : sequence of float, optional
        Estimated cost of each task: the costliest start first (the results
        keep the tasks' order whatever the costs).
    progress : Progress, optional
        Updated once per task done.

    Returns
    -------
    list
        The results in the order of ``tasks``. An exception raised by a task
        is raised here (after the running tasks are stopped).
    """
    global _TASKS
    tasks = list(tasks)
    context = _fork_context()
    if workers <= 1 or len(tasks) <= 1 or context is None:
        results = []
        for task in tasks:
            results.append(task())
            if progress is not None:
                progress.update()
        return results
    order = sorted(range(len(tasks)), key=lambda i: -(costs[i] if costs is not None else 0.0))
    results = [None] * len(tasks)
    _TASKS = tasks
    pool = futures.ProcessPoolExecutor(max_workers=min(workers, len(tasks)), mp_context=context)
    try:
        pending = {pool.submit(_call, i): i for i in order}
        while pending:
            done, _ = futures.wait(pending, timeout=None if progress is None else progress.wait_time(),
                                   return_when=futures.FIRST_COMPLETED)
            for f in done:
                results[pending.pop(f)] = f.result()
                if progress is not None:
                    progress.update()
            if progress is not None:
                progress.heartbeat()
    except BaseException:  # a task's error, Ctrl-C, SIGTERM: stop the workers now rather than after their tasks
        for process in list((getattr(pool, "_processes", None) or {}).values()):
            process.terminate()
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    else:
        pool.shutdown(wait=True)
    finally:
        _TASKS = []
    return results
