"""The execution of a sweep: :func:`run` stores each row as it finishes, serially or on dask workers.

:func:`run` takes the folder's lock, checks what it holds (a new sweep, one
to resume, one to replace), chooses the executor (this process, a
LocalCluster, a scheduler or a given client), runs the pending runs in a
few tasks per worker and appends each row to ``runs.csv`` as it arrives,
then sorts the table and writes its statistics into ``sweep.json``. The
table is the same bytes whatever the executor. A run that could not be
stored because of the machine (a full disk while writing its result
directory, a worker that died, memory) is not a row: :func:`run` stores
every other row, then raises OSError naming the cause, and ``resume``
repeats those runs.

Examples
--------
>>> import tempfile
>>> from vfm_analysis.studies.sweep import parse_spec
>>> spec = parse_spec({"sweep": {"case": "open", "metrics": ["final_errors"]},
...                    "fixed": {"numerics": {"t_end": 0.01}}, "grid": {"plant.M": [0.02, 0.03]}})
>>> outcome = run(spec, tempfile.mkdtemp() + "/s", serial=True, progress=False, log=None)
>>> outcome.total, outcome.ran, outcome.executor, outcome.counts
(2, (0, 1), 'serial', {'completed': 2})
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from vfm_analysis.studies.sweep.cluster import (
    STARTUP_S,
    WORKERS_PER_CORE,
    check_client,
    check_scheduler_address,
    chunks,
    client_address,
    close_client,
    estimated_seconds,
    have_distributed,
    max_local_workers,
    quiet_distributed,
    start_client,
    warm_up,
)
from vfm_analysis.studies.sweep.folder import (
    RUNS_DIR,
    TABLE_FILE,
    FolderLock,
    create,
    finish_table,
    prepare,
    write_meta,
)
from vfm_analysis.studies.sweep.point import error_line, run_chunk
from vfm_analysis.studies.sweep.spec import Spec
from vfm_analysis.studies.sweep.table import read_table, row_line, summary_statistics

__all__ = ["run", "SweepOutcome", "PROGRESS_LINE_S"]


@dataclass(frozen=True)
class SweepOutcome:
    """What one call of :func:`run` did.

    Parameters
    ----------
    out_dir : Path
        The sweep directory.
    table : Path
        Its ``runs.csv``.
    total : int
        Runs in the spec.
    ran : tuple of int
        Run indices executed and stored by this call.
    reused : int
        Rows found in the table before this call (``resume``).
    counts : dict
        ``{status: rows}`` of the whole table after this call.
    executor : str
        How the runs were executed (serial, LocalCluster of K workers, or
        the scheduler address), and why serial when it was chosen.
    wall_s : float
        Wall-clock time of this call [s].
    lost : tuple of (int, str)
        Runs that could not be stored for a reason outside the run (a full
        disk, a worker that died), with the reason; they are not in the
        table, so ``resume`` runs them again.
    statistics : dict
        :func:`summary_statistics` of the table (also in ``sweep.json``).
    why_serial : str
        Why the runs went serially when dask was not refused explicitly
        (too small a sweep, dask missing); empty otherwise.
    """

    out_dir: Path
    table: Path
    total: int
    ran: tuple
    reused: int
    counts: dict
    executor: str
    wall_s: float
    lost: tuple = ()
    statistics: dict = field(default_factory=dict, repr=False)
    why_serial: str = ""

    @property
    def failed(self) -> int:
        """Rows whose status is not ``completed``.

        Returns
        -------
        int
            The number of failed rows in the whole table.
        """
        return sum(n for s, n in self.counts.items() if s != "completed")


def _stderr(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


#: Seconds between the progress lines of a sweep whose stderr is not a terminal (at least one line every 10 s
#: while runs finish).
PROGRESS_LINE_S = 5.0


class _Progress:
    """Counts runs done and failed; drives a tqdm bar on a terminal, else a line every :data:`PROGRESS_LINE_S` s."""

    def __init__(self, total: int, reused: int, failed: int, show: bool):
        self.total, self.done, self.failed = total, reused, failed
        self.bar = None
        self.lines = show and not sys.stderr.isatty()
        self.last = time.monotonic()
        if show and not self.lines:
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=reused, desc="sweep", unit="run", file=sys.stderr,
                            dynamic_ncols=True)
            self._postfix()

    def _postfix(self, refresh=True):
        self.bar.set_postfix_str(f"done {self.done}, failed {self.failed}, remaining {self.total - self.done}",
                                 refresh=refresh)

    def update(self, status: str) -> None:
        self.done += 1
        self.failed += status != "completed"
        if self.bar is not None:
            self._postfix(refresh=False)
            self.bar.update(1)
        elif self.lines and (time.monotonic() - self.last >= PROGRESS_LINE_S or self.done == self.total):
            self.last = time.monotonic()
            print(f"sweep: done {self.done} of {self.total}, failed {self.failed}", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def run(spec: Spec, out_dir: str | Path, *, resume: bool = False, scheduler: str | None = None,
        workers: int | None = None, serial: bool | None = None, save_runs: bool | None = None,
        progress: bool = True, log: Callable | None = _stderr, force: bool = False,
        client=None) -> SweepOutcome:
    """Run a sweep, storing each row as it finishes.

    Parameters
    ----------
    spec : Spec
        The sweep.
    out_dir : path
        Sweep directory; must be new or empty unless ``resume`` or ``force``.
    resume : bool
        Continue the sweep stored in ``out_dir``: runs whose rows are present
        are skipped, the rest are run. The stored spec must be the same.
    scheduler : str, optional
        Address of an existing dask scheduler (``tcp://host:port``). Per-run
        directories then need a file system shared with the workers.
    workers : int, optional
        Workers of the LocalCluster (default: this machine's cores, at most
        :func:`~vfm_analysis.studies.sweep.cluster.max_local_workers`); with ``scheduler``, wait until the
        cluster has this many.
    serial : bool, optional
        True: run in this process, without dask. False: use dask. None (the
        default): dask when ``scheduler`` or ``workers`` is given, or when the
        sweep's estimated serial cost (:func:`~vfm_analysis.studies.sweep.cluster.estimated_seconds`) is above
        twice the cost of starting a cluster (:data:`~vfm_analysis.studies.sweep.cluster.STARTUP_S`); serial
        otherwise, and ``log`` says so.
    save_runs : bool, optional
        Write ``runs/NNNNNN/`` result directories (default: the spec's).
    progress : bool
        Show a progress bar (runs done, failed, remaining) on stderr.
    log : callable or None
        Receives one-line messages (serial choice, resume); stderr by default.
    force : bool
        Replace a sweep stored in ``out_dir`` (only the files ``vfm sweep``
        writes; anything else there is refused).
    client : distributed.Client, optional
        An existing dask client to run on (its cluster's workers); it is
        used as it is and left open (not closed, not resized). Excludes
        ``scheduler``, ``workers`` and ``serial=True``. Per-run directories
        then need a file system shared with its workers.

    Returns
    -------
    SweepOutcome
        Runs that could not be stored (``lost``: a full disk, a dead worker)
        are left out of the table and repeated by ``resume``; :func:`run`
        then raises OSError after storing everything else.

    Raises
    ------
    ValueError
        Bad options, an ``out_dir`` holding something else, a resume with a
        different spec, an unreachable scheduler, another sweep writing to
        ``out_dir`` (a lock refuses it).
    OSError
        Some runs could not be stored (after every other row is stored).
    KeyboardInterrupt
        After storing every finished row (continue with ``resume=True``).
    """
    _check_options(spec, resume, scheduler, workers, serial, force, client)
    serial, note = _executor_choice(spec, scheduler, workers, False if client is not None else serial)
    save_runs = spec.save_runs if save_runs is None else bool(save_runs)

    start = time.perf_counter()
    from vfm_analysis.results.files import resolve_output

    out = resolve_output(out_dir)  # once, before any check: the folder checked is the folder written
    lock = FolderLock(out)
    lock.acquire()
    started = False
    try:
        stored = prepare(spec, out, resume, log, force=force)
        done = {} if stored is None else stored
        table_path = out / TABLE_FILE
        pending = [i for i in range(spec.runs) if i not in done]
        if done and log:
            log(f"resuming: {len(done)} of {spec.runs} runs already in {table_path}, {len(pending)} to run")
        if serial and note and pending and log:
            log(f"running serially{note}")
        job = _Job(spec, out, save_runs, pending)
        executor = _Executor(client)
        if pending and not serial:
            executor.start(spec, scheduler, workers, log)
        if stored is None:
            try:
                create(spec, out)
            except BaseException:
                executor.close(quick=True)
                raise
        started = True
        status_col = spec.columns().index("status")
        failed_before = sum(row[status_col] != "completed" for row in done.values())
        bar = _Progress(spec.runs, len(done), failed_before, progress and bool(pending))
        ran, lost = _execute(job, executor, bar, table_path, log, len(done))
        finish_table(spec, table_path)
        table = read_table(table_path)
        statistics = summary_statistics(table)
        write_meta(spec, out, statistics)
    finally:
        lock.release(remove_created=not started)
    if lost:
        first_index, first_reason = lost[0]
        raise OSError(f"{len(lost)} of {len(pending)} runs could not be stored (run {first_index}: {first_reason}); "
                      f"the other rows are in {table_path}; fix the cause and continue with resume=True")
    return SweepOutcome(out_dir=Path(out_dir), table=table_path, total=spec.runs, ran=tuple(sorted(ran)),
                        reused=len(done), counts=table.status_counts(), executor=executor.name,
                        wall_s=time.perf_counter() - start, lost=tuple(lost), statistics=statistics,
                        why_serial=note.strip(" ()") if serial else "")


def _check_options(spec, resume, scheduler, workers, serial, force, client) -> None:
    """One-line ValueErrors for options that do not go together, before anything is done."""
    if not isinstance(spec, Spec):
        raise ValueError(f"spec must be a Spec, got {type(spec).__name__}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ValueError(f"workers must be a positive integer, got {workers!r}")
    if workers is not None and scheduler is None and workers > max_local_workers():
        raise ValueError(f"workers={workers}: a local cluster may have at most {max_local_workers()} workers "
                         f"({WORKERS_PER_CORE} per core of this machine)")
    if serial and (scheduler is not None or workers is not None):
        raise ValueError("serial runs use no dask workers; drop scheduler and workers, or serial=True")
    if client is not None:
        check_client(client, scheduler, workers, serial)
    if resume and force:
        raise ValueError("resume=True continues the stored sweep and force=True replaces it; choose one")
    if scheduler is not None:
        check_scheduler_address(scheduler)  # a malformed address or port is refused before anything is done


def _executor_choice(spec: Spec, scheduler, workers, serial) -> tuple[bool, str]:
    """Whether to run serially, and why (in parentheses) when it was not asked for."""
    note = ""
    if serial is None:
        if scheduler is not None or workers is not None:
            serial = False
        elif (os.cpu_count() or 1) < 2:
            serial = True
            note = " (one core: a dask cluster cannot run anything in parallel here)"
        else:
            cost = estimated_seconds(spec)
            serial = cost < 2 * STARTUP_S["local"]
            if serial:
                note = (f" (estimated {cost:.2g} s of runs: too few for a dask cluster, whose start costs about "
                        f"{STARTUP_S['local']:.2g} s, to gain; pass workers=K to use one anyway)")
    if not serial and not have_distributed():
        if scheduler is not None or workers is not None:
            raise ValueError("scheduler and workers need dask.distributed: pip install 'vfm_analysis[sweep]'")
        note = " (dask.distributed is not installed; pip install 'vfm_analysis[sweep]' to run in parallel)"
        serial = True
    return serial, note


@dataclass
class _Job:
    """The runs to do: the spec, the folder, whether they write result directories, the pending indices."""

    spec: Spec
    out: Path
    save_runs: bool
    pending: list
    assignments: list = field(default_factory=list)

    def __post_init__(self) -> None:
        self.assignments = self.spec.assignments()

    def items(self, indices) -> list:
        """``[(index, values, run_dir), ...]`` of ``indices`` (what :func:`run_chunk` takes)."""
        return [(i, self.assignments[i], str(self.out / RUNS_DIR / f"{i:06d}") if self.save_runs else None)
                for i in indices]


class _Executor:
    """Where the runs go: this process, a cluster started here, or a given client (used, never closed)."""

    def __init__(self, given) -> None:
        self.given = given
        self.client = None
        self.cluster = None
        self.name = "serial"

    @property
    def parallel(self) -> bool:
        return self.client is not None

    def start(self, spec: Spec, scheduler, workers, log=None) -> None:
        """Use the given client, or start one (a LocalCluster forked from this warmed-up process)."""
        if self.given is not None:
            self.client, self.name = self.given, f"the given dask client ({client_address(self.given)})"
            return
        if scheduler is None:
            warm_up(spec.metrics)  # here first: the local workers are forked from this process
        self.client, self.cluster, self.name = start_client(scheduler, workers, log=log)

    def close(self, *, quick: bool = False) -> None:
        close_client(None if self.given is not None else self.client, self.cluster, quick=quick)


def _execute(job: _Job, executor: _Executor, bar: _Progress, table_path: Path, log, reused: int):
    """Run the pending runs, appending each row to the table as it arrives; the runs stored and lost."""
    from vfm_analysis.results.files import open_nofollow

    columns = job.spec.columns()
    ran: list[int] = []
    lost: list[tuple] = []
    interrupted = False
    try:
        with open_nofollow(table_path, "a") as table:
            def store(row):
                try:
                    table.write(row_line(columns, row))
                    table.flush()  # a killed sweep keeps every finished row
                except OSError as exc:
                    raise OSError(exc.errno, exc.strerror, os.fspath(table_path)) from exc
                ran.append(row["run"])
                bar.update(row["status"])

            if job.pending and executor.parallel:
                _run_on_dask(job, executor.client, store, lost)
            else:
                for i in job.pending:
                    rows, failures = run_chunk(job.spec, job.items([i]))
                    for row in rows:
                        store(row)
                    lost.extend(failures)
    except KeyboardInterrupt:
        interrupted = True
        bar.close()
        if log:
            log(f"interrupted: {reused + len(ran)} of {job.spec.runs} runs stored in {table_path}; "
                "continue with resume=True")
        raise
    finally:
        bar.close()
        executor.close(quick=interrupted)
    return ran, lost


def _run_on_dask(job: _Job, client, store: Callable, lost: list) -> None:
    """The pending runs as a few tasks per worker; each row stored as its task finishes."""
    from distributed import as_completed

    try:
        client.run(warm_up, job.spec.metrics)  # every worker loads the kernels once, in parallel
    except Exception as exc:
        raise OSError(f"the dask workers could not load the simulator: {error_line(exc)}") from None
    n_workers = len(client.scheduler_info().get("workers", {})) or 1
    futures = {}
    for chunk in chunks(job.pending, n_workers):
        futures[client.submit(run_chunk, job.spec, job.items(chunk), pure=False)] = chunk
    try:
        for future in as_completed(futures):
            chunk = futures.pop(future)
            try:
                rows, failures = future.result()
            except Exception as exc:  # a worker that died, a lost connection: not the runs' fault
                rows, failures = [], [(i, error_line(exc)) for i in chunk]
            for row in rows:
                store(row)
            lost.extend(failures)
    except BaseException:
        quiet_distributed()
        client.cancel(list(futures))
        raise
