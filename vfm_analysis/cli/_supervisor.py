"""The ``vfm`` command in a child process, so that a stop signal is honoured even inside native code.

Python runs a signal handler only between two bytecodes: a stop signal
that arrives while the command is inside a LAPACK call (``scipy.linalg``
holds the interpreter lock) or a long compiled chunk of the time loop waits
until that call returns, seconds or minutes. The console script therefore
forks once at start (before anything heavy is imported) and runs the
command in the child; the parent, which only waits, supervises it:

* the parent receives the stop signals (Ctrl-C, SIGTERM, SIGHUP) and
  passes each on to the child, which handles it as before (a partial
  result saved, exit 3, or nothing left and 128 + the signal) and answers
  at once from its handler;
* if no answer comes within :data:`GRACE_CPU_S` of the child's CPU time
  (or :data:`GRACE_WALL_S` of wall time for a child that does not run), the
  child is inside native code: the parent ends it and every process it
  started (SIGKILL to its process group), removes the temporary files and
  folders its writes had made (the child reports each, see
  ``results.files``), prints the one line the child would have printed,
  and exits with 128 + the signal;
* a child killed from outside (the kernel's out-of-memory killer) is said
  in one line, and its temporary files are removed too.

The child has a process group of its own (so that a Ctrl-C reaches it once,
through the parent) and dies with the parent (``PR_SET_PDEATHSIG``).
Only the standard library is used here: the parent never imports numpy.
"""

from __future__ import annotations

import os
import select
import shutil
import signal
import sys
import time

__all__ = ["available", "supervise", "GRACE_CPU_S", "GRACE_WALL_S", "ANSWER_FD_ENV", "TEMPORARY_FD_ENV"]

#: CPU time of the child [s], counted from a signal, within which its handler must answer.
GRACE_CPU_S = 1.0
#: Wall time [s] after which a child that neither answers nor runs is ended.
GRACE_WALL_S = 10.0
#: Environment variables naming the pipe the child answers on (``"PID:FD"``) and the one it reports its
#: temporary files on (the same pipe; the name is ``results.files.TEMPORARY_FD_ENV``).
ANSWER_FD_ENV = "VFM_SUPERVISOR_FD"
TEMPORARY_FD_ENV = "VFM_TEMPORARY_FD"
#: Set to 1 to run the command in the process itself (no child).
DISABLE_ENV = "VFM_NO_SUPERVISOR"

_STOP = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n))
_PR_SET_PDEATHSIG = 1


def available() -> bool:
    """True where the command can run supervised: Linux (fork, ``/proc``, ``prctl``), not disabled."""
    return (sys.platform.startswith("linux") and hasattr(os, "fork") and os.environ.get(DISABLE_ENV) != "1"
            and os.path.exists(f"/proc/{os.getpid()}/stat"))


def answer(signum: int) -> None:
    """In the child: tell the supervisor that the handler of ``signum`` runs (no-op when not supervised)."""
    target = os.environ.get(ANSWER_FD_ENV, "")
    pid, _, fd = target.partition(":")
    if pid == str(os.getpid()):
        try:
            os.write(int(fd), f"!{int(signum)}\n".encode())
        except OSError:
            pass


def _cpu_seconds(pid: int) -> float:
    """User + system CPU time of process ``pid`` (all its threads) [s]; 0 when it cannot be read."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as handle:
            fields = handle.read().rsplit(b")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return 0.0


def _signal_name(signum: int) -> str:
    return "interrupted" if signum == signal.SIGINT else f"stopped by {signal.Signals(signum).name}"


def _remove(temporary: dict) -> None:
    """Remove what the child reported made and not gone: files and folders, and empty made folders."""
    for path, kind in sorted(temporary.items(), key=lambda item: -len(item[0])):  # innermost first
        try:
            if kind == "?":
                os.rmdir(path)
            elif os.path.isdir(path) and not os.path.islink(path):
                shutil.rmtree(path, ignore_errors=True)
            else:
                os.unlink(path)
        except OSError:
            pass


def _read_reports(fd: int, buffer: bytearray, temporary: dict, answered: list) -> bool | None:
    """Read what the child wrote: False at the end of the pipe, None when nothing is there now."""
    try:
        chunk = os.read(fd, 65536)
    except BlockingIOError:
        return None
    if not chunk:
        return False
    buffer.extend(chunk)
    *lines, rest = bytes(buffer).split(b"\n")
    buffer[:] = rest
    for line in lines:
        kind, text = chr(line[0]) if line else "", os.fsdecode(line[1:])
        if kind in "+?":
            temporary[text] = kind
        elif kind == "-":
            temporary.pop(text, None)
        elif kind == "!":
            answered.append(int(text))
    return True


def _child_setup(answer_w: int, parent: int) -> None:
    os.setpgid(0, 0)
    try:  # die with the parent, whatever kills it
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    except (OSError, AttributeError):
        pass
    if os.getppid() != parent:  # the parent died before the request above
        os._exit(128 + signal.SIGKILL)
    os.environ[ANSWER_FD_ENV] = os.environ[TEMPORARY_FD_ENV] = f"{os.getpid()}:{answer_w}"


def supervise(run) -> int:
    """Fork; the child calls ``run()`` and returns its code, the parent supervises it and returns its code.

    In the child this function returns what ``run()`` returns (the caller exits with it as usual); in
    the parent, the exit code to give.
    """
    blocked = signal.pthread_sigmask(signal.SIG_BLOCK, {*_STOP, signal.SIGCHLD, signal.SIGTSTP, signal.SIGCONT})
    answer_r, answer_w = os.pipe()
    for stream in (sys.stdout, sys.stderr):  # None when closed at start (``vfm params >&-``)
        if stream is not None:
            stream.flush()
    parent = os.getpid()
    pid = os.fork()
    if pid == 0:  # the child: the command, with the signal dispositions it had
        os.close(answer_r)
        _child_setup(answer_w, parent)
        signal.pthread_sigmask(signal.SIG_SETMASK, blocked)
        try:
            return run()
        finally:
            # The command is over (its handlers are restored to Python's): a stop signal from now on, while
            # the child exits (atexit, a Dask cluster's teardown), has nothing left to stop and would print
            # Python's traceback. Ignored here; the parent still ends a child that lingers (GRACE_*_S).
            for signum in _STOP:
                signal.signal(signum, signal.SIG_IGN)
    os.close(answer_w)
    try:
        os.setpgid(pid, pid)
    except OSError:  # the child did it first, or has already exited
        pass
    return _parent(pid, answer_r, blocked)


def _parent(pid: int, answer_r: int, blocked) -> int:
    wake_r, wake_w = os.pipe()
    os.set_blocking(wake_w, False)
    os.set_blocking(wake_r, False)
    os.set_blocking(answer_r, False)
    received: list[int] = []
    handled = [s for s in _STOP if signal.getsignal(s) not in (signal.SIG_IGN, None)]
    previous = {s: signal.signal(s, lambda signum, frame: received.append(signum)) for s in handled}
    previous[signal.SIGCHLD] = signal.signal(signal.SIGCHLD, lambda signum, frame: None)

    def stop_and_wait(signum, frame):  # Ctrl-Z: stop the child too, then this process
        _killpg(pid, signal.SIGSTOP)
        signal.signal(signal.SIGTSTP, signal.SIG_DFL)
        os.kill(os.getpid(), signal.SIGTSTP)

    def resumed(signum, frame):
        signal.signal(signal.SIGTSTP, stop_and_wait)
        _killpg(pid, signal.SIGCONT)

    if signal.getsignal(signal.SIGTSTP) is signal.SIG_DFL:
        previous[signal.SIGTSTP] = signal.signal(signal.SIGTSTP, stop_and_wait)
        previous[signal.SIGCONT] = signal.signal(signal.SIGCONT, resumed)
    old_wakeup = signal.set_wakeup_fd(wake_w, warn_on_full_buffer=False)
    signal.pthread_sigmask(signal.SIG_SETMASK, blocked)
    temporary: dict[str, str] = {}
    answered: list[int] = []
    forwarded: set[int] = set()
    buffer = bytearray()
    pending = None  # (signum, cpu at the signal, wall at the signal) of a signal not answered yet
    pipe_open = True
    try:
        while True:
            done, status = os.waitpid(pid, os.WNOHANG)
            if done:  # what the child wrote last (a process it started may still hold the pipe: no waiting)
                while pipe_open and _read_reports(answer_r, buffer, temporary, answered):
                    pass
                _remove(temporary)
                return _exit_code(status, forwarded)
            while received:
                signum = received.pop(0)
                answered.clear()
                try:
                    os.kill(pid, signum)
                except ProcessLookupError:
                    break
                forwarded.add(signum)
                pending = (signum, _cpu_seconds(pid), time.monotonic())
            if pending is not None and answered:
                pending = None
            if pending is not None:
                signum, cpu0, wall0 = pending
                if (_cpu_seconds(pid) - cpu0 >= GRACE_CPU_S or time.monotonic() - wall0 >= GRACE_WALL_S):
                    return _hard_stop(pid, signum, answer_r, buffer, temporary)
            timeout = 0.05 if pending is not None else None
            fds = [wake_r] + ([answer_r] if pipe_open else [])
            try:
                ready, _, _ = select.select(fds, [], [], timeout)
            except InterruptedError:
                ready = []
            if wake_r in ready:
                try:
                    os.read(wake_r, 4096)
                except BlockingIOError:
                    pass
            if answer_r in ready:
                pipe_open = _read_reports(answer_r, buffer, temporary, answered) is not False
    finally:
        signal.set_wakeup_fd(old_wakeup)
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        for fd in (wake_r, wake_w, answer_r):
            os.close(fd)


def _killpg(pid: int, signum: int) -> None:
    try:
        os.killpg(pid, signum)
    except (ProcessLookupError, PermissionError):
        pass


def _hard_stop(pid: int, signum: int, answer_r: int, buffer: bytearray, temporary: dict) -> int:
    """End the child (and what it started) that did not answer ``signum``; remove its temporary files."""
    _killpg(pid, signal.SIGKILL)
    try:
        os.kill(pid, signal.SIGKILL)  # in case it has not taken its own group yet
    except ProcessLookupError:
        pass
    while True:
        try:
            os.waitpid(pid, 0)
            break
        except InterruptedError:
            continue
        except ChildProcessError:
            break
    while _read_reports(answer_r, buffer, temporary, []):
        pass
    _remove(temporary)
    print(f"vfm: {_signal_name(signum)}", file=sys.stderr, flush=True)
    return 128 + int(signum)


def _exit_code(status: int, forwarded: set) -> int:
    """The exit code of the command from the child's wait status."""
    if os.WIFEXITED(status):
        return os.WEXITSTATUS(status)
    signum = os.WTERMSIG(status)
    if signum in forwarded:  # passed on before the child had its handlers (at its very start)
        print(f"vfm: {_signal_name(signum)}", file=sys.stderr, flush=True)
        return 128 + signum
    name = signal.Signals(signum).name if signum in signal.Signals._value2member_map_ else str(signum)
    why = " (out of memory?)" if signum == signal.SIGKILL else ""
    print(f"vfm: the command was killed by {name}{why}", file=sys.stderr, flush=True)
    return 128 + signum

