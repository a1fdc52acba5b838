"""Execution on dask: the LocalCluster or scheduler, the workers' warm-up and the size of a sweep's tasks.

Execution uses ``dask.distributed`` (a ``LocalCluster`` on this machine's
cores, or an existing scheduler) when the sweep is large enough to gain
from it (:func:`estimated_seconds` against :data:`STARTUP_S`), serially
otherwise. Runs are grouped into a few tasks per worker (:func:`chunks`), so
dask's per-task cost is paid a few times, not once per run; local workers
are forked from this process after it has loaded the compiled kernels
(:func:`warm_up`), remote ones run the warm-up once.

Examples
--------
>>> chunks(list(range(10)), workers=1)
[[0, 1, 2], [3, 4, 5], [6, 7, 8], [9]]
"""

from __future__ import annotations

import math
import os
import sys

from vfm_analysis.model.params import paper
from vfm_analysis.studies.sweep.metrics import linear_module
from vfm_analysis.studies.sweep.point import one_line
from vfm_analysis.studies.sweep.spec import Spec

__all__ = ["STARTUP_S", "HANDSHAKE_TIMEOUT_S", "WORKER_START_TIMEOUT_S", "WORKERS_PER_CORE", "TASKS_PER_WORKER",
           "max_local_workers", "estimated_seconds", "chunks", "warm_up", "check_scheduler_address", "have_distributed",
           "quiet_distributed", "start_client", "close_client", "check_client", "client_address"]


#: Most workers a LocalCluster may have, per core of this machine (each is a process with open sockets and pipes).
WORKERS_PER_CORE = 4
#: Tasks per worker: enough to balance the load, few enough that dask's per-task cost (a few ms, plus
#: pickling the spec) is amortised over many runs.
TASKS_PER_WORKER = 4
#: Estimated cost [s] of starting a LocalCluster whose workers are forked from this (warmed-up) process, and
#: of connecting to a running scheduler; a sweep whose serial cost is below twice this cannot gain from two
#: workers (with two workers the runs take half as long, so the saving is half the serial cost).
STARTUP_S = {"local": 1.5, "scheduler": 1.0}
#: Per-run cost [s] outside the time stepping (assembling the result, metrics, a row), measured on the paper's grid.
_PER_RUN_S = 0.02


def max_local_workers() -> int:
    """The most workers :func:`~vfm_analysis.studies.sweep.execution.run` starts in a LocalCluster: 4 per core.

    Returns
    -------
    int
        :data:`WORKERS_PER_CORE` times this machine's cores.
    """
    return WORKERS_PER_CORE * (os.cpu_count() or 1)


def estimated_seconds(spec: Spec) -> float:
    """Rough serial cost [s] of a sweep: its runs times the cost of one run of the base parameters.

    From the kernel's measured cost per step (``4e-7 + 1.5e-8 N`` s, see
    :mod:`vfm_analysis.simulation.simulate`) and the base step and span;
    infinite when the base step cannot be resolved (the runs will say why).

    Parameters
    ----------
    spec : Spec
        The sweep.

    Returns
    -------
    float
        Seconds of runs, in one process.
    """
    from vfm_analysis.simulation.stability import default_dt

    num = spec.base.numerics
    try:
        dt = num.dt if num.dt is not None else default_dt(spec.base, num.intervals)
    except (ValueError, ArithmeticError):
        return math.inf
    steps = num.t_end / dt
    # A user's controller runs on the generic path, about 30 us per step (vfm_analysis.controllers.callable).
    per_step = 3e-5 if spec.controller is not None else 4e-7 + 1.5e-8 * num.intervals
    return spec.runs * (steps * per_step + _PER_RUN_S)


def chunks(pending: list, workers: int) -> list[list]:
    """``pending`` split into consecutive chunks, about :data:`TASKS_PER_WORKER` per worker.

    Parameters
    ----------
    pending : list
        The run indices to run, in order.
    workers : int
        The workers that run them.

    Returns
    -------
    list of list
        Consecutive chunks of equal size (the last one shorter), one dask task each.
    """
    size = max(1, math.ceil(len(pending) / (max(1, workers) * TASKS_PER_WORKER)))
    return [pending[i:i + size] for i in range(0, len(pending), size)]


def have_distributed() -> bool:
    """Whether ``dask.distributed`` can be imported.

    Returns
    -------
    bool
        True if it is installed.
    """
    try:
        import distributed  # noqa: F401
    except ImportError:
        return False
    return True


def quiet_distributed() -> None:
    """Silence distributed's loggers in this process (shutdown chatter after Ctrl-C or a lost worker).

    Examples
    --------
    >>> import logging
    >>> quiet_distributed(); logging.getLogger("distributed").level == logging.CRITICAL
    True
    """
    import logging

    for name in ("distributed", "tornado", "asyncio"):
        logging.getLogger(name).setLevel(logging.CRITICAL)


def warm_up(metrics=()) -> str:
    """Load the compiled kernels and what ``metrics`` need in this process, once, before any run.

    A tiny run loads the simulator's compiled kernels from numba's cache;
    ``spectral_abscissa`` also builds a tiny linear model (importing
    python-control and scipy.signal). Each dask worker does this once
    (:func:`~vfm_analysis.studies.sweep.execution.run` calls it on every
    worker, and in this process before forking local workers).

    Parameters
    ----------
    metrics : sequence of str
        The sweep's metrics.

    Returns
    -------
    str
        ``"ready"``.
    """
    from vfm_analysis.simulation.simulate import simulate

    simulate("proposed", paper(), intervals=4, t_end=1e-3, progress=False)
    if "spectral_abscissa" in metrics:  # one linear model: imports python-control (seconds) here, not in a run
        linear_module().state_space("proposed", "fd", paper(), intervals=4)
    return "ready"


#: Longest wait [s] for a scheduler to connect and answer who it is (the connect timeout of
#: ``Client`` does not cover the handshake: a server that accepts and never answers hung it forever).
HANDSHAKE_TIMEOUT_S = 10.0


def check_scheduler_address(address) -> str:
    """The scheduler address as given, or a ValueError saying what is wrong with it (before any connection).

    ``[tcp://]HOST:PORT`` with a port from 1 to 65535 (or ``tls://``, ``ucx://``, ``inproc://``);
    anything else is refused at once.

    Parameters
    ----------
    address : str
        The address given.

    Returns
    -------
    str
        ``address``, unchanged.

    Examples
    --------
    >>> check_scheduler_address("tcp://127.0.0.1:8786")
    'tcp://127.0.0.1:8786'
    >>> check_scheduler_address("tcp://127.0.0.1:99999")
    Traceback (most recent call last):
    ...
    ValueError: scheduler 'tcp://127.0.0.1:99999': port 99999 is not from 1 to 65535
    """
    text = address if isinstance(address, str) else ""
    head = f"scheduler {address!r}"
    if not text.strip() or any(c.isspace() for c in text):
        raise ValueError(f"{head} is not an address; expected tcp://HOST:PORT")
    scheme, sep, rest = text.partition("://")
    if not sep:
        scheme, rest = "tcp", text
    if scheme not in ("tcp", "tls", "ucx", "inproc"):
        raise ValueError(f"{head}: unknown protocol {scheme!r}; expected tcp://HOST:PORT")
    if scheme == "inproc":
        return address
    if scheme == "ucx":
        import importlib.util

        if importlib.util.find_spec("ucp") is None and importlib.util.find_spec("distributed_ucxx") is None:
            raise ValueError(f"{head}: ucx:// needs UCX support for dask (distributed-ucxx), which is not installed")
    host, colon, port = rest.rpartition(":")
    if not colon or not host or "/" in rest:
        raise ValueError(f"{head} has no HOST:PORT; expected tcp://HOST:PORT")
    if not port.lstrip("-").isdigit():
        raise ValueError(f"{head}: port {port!r} is not a number; expected tcp://HOST:PORT")
    if not 1 <= int(port) <= 65535:
        raise ValueError(f"{head}: port {port} is not from 1 to 65535")
    return address


def _probe_scheduler(address: str) -> None:
    """Connect to ``address`` and ask its identity, all within :data:`HANDSHAKE_TIMEOUT_S`; a ValueError unless
    a dask scheduler answers (an echo server, a web server, garbage, silence: one line each)."""
    import asyncio

    check_scheduler_address(address)

    async def identity():
        from distributed.comm import connect

        comm = await connect(address, timeout=HANDSHAKE_TIMEOUT_S)
        try:
            await comm.write({"op": "identity", "reply": True})
            return await comm.read()
        finally:
            comm.abort()

    async def bounded():
        return await asyncio.wait_for(identity(), HANDSHAKE_TIMEOUT_S)

    head = f"the dask scheduler at {address!r}"
    try:
        answer = asyncio.run(bounded())
    except TimeoutError:
        raise ValueError(f"cannot connect to {head}: no dask handshake within {HANDSHAKE_TIMEOUT_S:g} s "
                         f"(is it a dask scheduler?)") from None
    except Exception as exc:  # refused, reset, a protocol it does not speak, bytes that are not dask messages
        raise ValueError(f"cannot connect to {head}: {one_line(exc) or type(exc).__name__} "
                         f"(is it a dask scheduler?)") from None
    if not isinstance(answer, dict) or answer.get("type") != "Scheduler":
        raise ValueError(f"{address!r} answered, but is not a dask scheduler (its identity: "
                         f"{one_line(str(answer))[:80]})")


def start_client(scheduler: str | None, workers: int | None, *, log=None):
    """A dask client: connected to ``scheduler``, or to a new LocalCluster of ``workers`` processes.

    Parameters
    ----------
    scheduler : str or None
        Address of a running scheduler; None starts a LocalCluster on this machine.
    workers : int or None
        Workers of the LocalCluster (default: this machine's cores); with ``scheduler``, wait (60 s at
        most) until the cluster has this many.
    log : callable, optional
        Receives a line if forked workers could not start and are started again with the configured method.

    Returns
    -------
    client : distributed.Client
        The client.
    cluster : distributed.LocalCluster or None
        The cluster started (None with ``scheduler``); :func:`close_client` closes both.
    executor : str
        What runs the sweep, in words (``dask LocalCluster of 2 workers``).

    Raises
    ------
    ValueError
        The scheduler cannot be reached, is no dask scheduler, or has too few workers.
    OSError
        The LocalCluster cannot be started.
    """
    if scheduler is not None:
        return _connect(scheduler, workers), None, f"dask scheduler {scheduler}"
    n = workers if workers is not None else (os.cpu_count() or 1)
    return *_local_cluster(n, log), f"dask LocalCluster of {n} worker{'s' * (n != 1)}"


def _connect(scheduler: str, workers: int | None):
    from distributed import Client

    _probe_scheduler(scheduler)  # one line, within HANDSHAKE_TIMEOUT_S, for anything that is not a scheduler
    try:
        client = Client(scheduler, timeout="15s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise ValueError(f"cannot connect to the dask scheduler at {scheduler!r}: {one_line(exc)}") from None
    if workers is not None:
        try:
            client.wait_for_workers(workers, timeout=60)
        except TimeoutError:
            have = len(client.scheduler_info().get("workers", {}))
            client.close()
            raise ValueError(f"workers={workers}: the cluster at {scheduler} has only {have} workers "
                             f"after 60 s") from None
    return client


def _start_method() -> tuple[str, bool]:
    """The configured start method of worker processes, and whether to fork instead.

    Workers forked from this process start in a fraction of a second with the compiled kernels already
    loaded (warm_up ran here); spawned ones import numpy, numba and the package and load the kernels each
    (seconds per worker). Fork unless the user configured another start method, and where it exists.
    """
    import multiprocessing

    import dask

    method = dask.config.get("distributed.worker.multiprocessing-method", "spawn")
    fork = method == "spawn" and sys.platform.startswith("linux") and "fork" in multiprocessing.get_all_start_methods()
    return method, fork


def _worker_signals() -> dict:
    """The signal dispositions the workers inherit.

    Ctrl-C in a terminal goes to the whole process group: the workers ignore it (they inherit SIG_IGN) and
    this process, which handles it, closes them; otherwise each worker prints its own traceback. They get
    the default SIGTERM and SIGHUP (the nanny stops them with SIGTERM), not this process's handlers.
    """
    import signal

    dispositions = {signal.SIGINT: signal.SIG_IGN}
    for name in ("SIGTERM", "SIGHUP"):
        if hasattr(signal, name):
            dispositions[getattr(signal, name)] = signal.SIG_DFL
    return dispositions


#: Longest wait [s] for the forked workers of a LocalCluster to report that they run; past it they are ended
#: and the cluster is started again with the configured start method (spawn: fresh interpreters). A forked
#: worker starts in well under a second; one that has not reported by then never will (it inherited a lock
#: that a thread of this process held at the fork, see :func:`_fork_with_dask_config_free`).
WORKER_START_TIMEOUT_S = 60.0
_FORK_GUARDED: list = []


def _fork_with_dask_config_free() -> None:
    """Fork only while dask's configuration lock is free, as CPython does for its own locks (once per process).

    A dask worker's first act in a forked process is ``dask.config.set`` (``distributed.nanny``), which takes
    ``dask.config.config_lock``; a fork made while another thread of this process held that lock (a
    ``Client`` being made, a ``dask.config.set`` in another thread) copied it locked into the child, whose
    worker then waited for it for ever and never reported, and the LocalCluster's start waited for that
    worker for ever: the sweep stalled before its first run. The fork now waits for the lock and the child
    gets it free.
    """
    if _FORK_GUARDED or not hasattr(os, "register_at_fork"):
        return
    from dask.config import config_lock

    os.register_at_fork(before=config_lock.acquire, after_in_parent=config_lock.release,
                        after_in_child=config_lock.release)
    _FORK_GUARDED.append(True)


def _local_cluster(n: int, log=None):
    import logging
    import signal

    import dask
    from distributed import Client, LocalCluster

    method, fork = _start_method()
    previous = {signum: signal.signal(signum, how) for signum, how in _worker_signals().items()}
    try:
        # One thread per worker process: the numba kernels hold the GIL.
        # dashboard_address=":0": distributed serves its HTTP routes even without a dashboard, on 8787 unless
        # told otherwise, and a second cluster (or a running one) then warns and leaks a socket; any free port.
        options = dict(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                       silence_logs=logging.CRITICAL)
        # No statistical profiler in the workers: it samples every task thread's stack every 10 ms for a
        # dashboard this cluster does not show, taking the interpreter lock from the runs each time.
        quiet = {"distributed.worker.profile.enabled": False}
        cluster = None
        if fork:
            _fork_with_dask_config_free()
            try:
                with dask.config.set({**quiet, "distributed.worker.multiprocessing-method": "fork"}):
                    cluster = LocalCluster(**options, death_timeout=WORKER_START_TIMEOUT_S)
            except Exception as exc:  # fork refused (a sandbox), or forked workers that never reported
                if log:
                    log(f"the forked dask workers did not start ({one_line(exc) or type(exc).__name__}); "
                        f"starting them with the {method} method")
        if cluster is None:
            with dask.config.set(quiet):
                cluster = LocalCluster(**options)  # the configured start method
    except RuntimeError as exc:
        raise OSError(f"cannot start a dask LocalCluster of {n} workers: {one_line(exc)}") from None
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    return Client(cluster), cluster


def close_client(client, cluster, *, quick: bool = False) -> None:
    """Close a client and the cluster started with it, never raising (a broken connection is left as it is).

    Parameters
    ----------
    client : distributed.Client or None
        The client (None: nothing to close).
    cluster : distributed.LocalCluster or None
        The cluster :func:`start_client` started, if any.
    quick : bool
        After Ctrl-C: short timeouts, and distributed's loggers silenced first.
    """
    if quick:
        quiet_distributed()
    if client is not None:
        try:
            client.close(timeout=2 if quick else 10)
        except Exception:  # closing a broken connection: nothing more to do
            pass
    if cluster is not None:
        try:
            cluster.close(timeout=5 if quick else 30)
        except Exception:
            pass


def check_client(client, scheduler, workers, serial) -> None:
    """Refuse a ``client`` that is not a running ``distributed.Client`` or that comes with other executors.

    Parameters
    ----------
    client : object
        What was given as ``client``.
    scheduler, workers, serial
        The other executor options of :func:`~vfm_analysis.studies.sweep.execution.run`.

    Raises
    ------
    ValueError
        One line saying what is wrong.
    """
    if scheduler is not None or workers is not None or serial:
        raise ValueError("client runs the sweep on the given dask client; drop scheduler, workers and serial=True")
    try:
        from distributed import Client
    except ImportError:
        raise ValueError("client needs dask.distributed: pip install 'vfm_analysis[sweep]'") from None
    if not isinstance(client, Client):
        raise ValueError(f"client must be a distributed.Client, got {type(client).__name__}")
    if client.status != "running":
        raise ValueError(f"client must be a running distributed.Client, got one whose status is {client.status!r}")


def client_address(client) -> str:
    """The address of a client's scheduler.

    Parameters
    ----------
    client : distributed.Client
        A connected client.

    Returns
    -------
    str
        ``tcp://HOST:PORT``, or ``unknown address``.
    """
    try:
        return str(client.scheduler.address)
    except AttributeError:  # pragma: no cover - an unusual client
        return "unknown address"
