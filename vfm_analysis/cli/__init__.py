"""The ``vfm`` command line.

Each module of this package that defines ``register(subparsers)`` adds its
subcommands; a subcommand sets ``func`` to a callable taking the parsed
arguments and returning an exit code. This module only parses, dispatches
and turns errors into one-line messages on stderr:

* exit 2: a bad input (``ValueError``, including argparse's refusals) or a
  resource the run cannot have (``OSError``: unreadable file, read-only
  folder, full disk; ``MemoryError``);
* exit 130: Ctrl-C at a moment when nothing could be saved (a simulation
  interrupted inside its time loop saves its partial result instead, and
  ``vfm simulate`` exits with 3); SIGTERM and SIGHUP (how batch schedulers
  such as Slurm or Kubernetes stop a job, and a closed terminal) are
  handled like Ctrl-C, with exit 143 and 129 when nothing could be saved;
* exit 1: anything else, an internal error, reported in one line too.

``--debug`` prints the full traceback too, with the same exit codes. Warnings raised by
the numerics are collected and summarised, one line each, after the command.

The literal command line is handed to the subcommand as
``args.command_line`` (``["vfm", *argv]``) so that result files record it.
"""

from __future__ import annotations

# isort: off
from vfm_analysis.cli._early import EARLY as _EARLY, quiet_exit as _quiet_exit  # first: see its docstring
# isort: on
import argparse
import errno
import importlib
import os
import pkgutil
import re
import signal
import sys
import traceback
import warnings

from vfm_analysis._version import __version__
from vfm_analysis.cli import _supervisor

__all__ = ["main", "build_parser", "UsageError", "one_line", "with_flags", "EXIT_USAGE", "EXIT_INTERNAL",
           "EXIT_INTERRUPTED"]

#: Exit code of a bad input or an unavailable resource.
EXIT_USAGE = 2
#: Exit code of an unexpected internal error.
EXIT_INTERNAL = 1
#: Exit code of Ctrl-C when nothing was saved (128 + SIGINT).
EXIT_INTERRUPTED = 130

# Distinct warnings reported after a command; the rest are counted.
_MAX_WARNINGS = 3


class UsageError(ValueError):
    """A bad command-line input; reported in one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2, as argparse does, but without the usage block
        self.exit(EXIT_USAGE, f"vfm: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    """The full ``vfm`` parser with every registered subcommand."""
    parser = _Parser(prog="vfm", description="Control analysis of a vehicle-mounted flexible manipulator.")
    parser.add_argument("--version", action="version", version=f"vfm_analysis {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks for errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"{__name__}.{info.name}")
        register = getattr(module, "register", None)
        if register is not None:
            register(sub)
    parser.command_names = tuple(sorted(sub.choices))
    return parser


def one_line(exc: BaseException) -> str:
    """The first line of an exception's message; an OSError names its file.

    Examples
    --------
    >>> import errno
    >>> one_line(OSError(errno.ENOSPC, "No space left on device", "out/result.npz"))
    'out/result.npz: No space left on device'
    >>> one_line(ValueError("plant.L must be positive, got -1\\nmore"))
    'plant.L must be positive, got -1'
    >>> one_line(KeyError("w"))
    "KeyError: 'w'"
    """
    if isinstance(exc, OSError) and exc.strerror:
        where = exc.filename if exc.filename is not None else None
        if exc.filename2 is not None:
            where = f"{exc.filename} -> {exc.filename2}"
        text = f"{where}: {exc.strerror}" if where is not None else exc.strerror
    elif isinstance(exc, (ValueError, OSError)):
        text = str(exc)
    else:
        text = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
    lines = text.strip().splitlines()
    return lines[0] if lines else type(exc).__name__


def _explained(exc: BaseException) -> str:
    """:func:`one_line`, with a bare linear-algebra failure ("Singular matrix") put in context."""
    text = one_line(exc)
    if type(exc).__name__ == "LinAlgError":
        return (f"a linear solve of the model failed ({text}): the matrices are singular or not finite for these "
                f"parameters; check the [plant] constants and gains (or the frequencies asked)")
    return text
# The package's messages name parameters (``force=True``, ``numerics.t_end``); the command line
# adds the option that sets them. Settings of the numerics are annotated only in the advice of a
# message (after its first "; "): where a message names the value it refuses, that value may have
# come from a config file instead.
_FLAG_OF_ARGUMENT_VALUE = {"force=True": "--force", "resume=True": "--resume", "serial=True": "--serial"}
_FLAG_OF_SETTING = {
    "numerics.t_end": "numerics.t_end (--t-end)",
    "numerics.dt": "numerics.dt (--dt)",
    "numerics.sample_rate": "numerics.sample_rate (--sample-rate)",
    "numerics.intervals": "numerics.intervals (--intervals)",
}
_FLAG_OF_ARGUMENT = re.compile(r"\b(out|workers|scheduler)=")


def _substitute(table: dict, text: str) -> str:
    pattern = re.compile("|".join(re.escape(k) + r"(?![\w(])" for k in table))
    return pattern.sub(lambda m: table[m.group(0)], text)


def with_flags(message: str) -> str:
    """A message of the package with the command-line option of each setting it names.

    Examples
    --------
    >>> with_flags("output directory x already exists; pass force=True to replace it")
    'output directory x already exists; pass --force to replace it'
    >>> with_flags("t_end / dt = 4e+300 time steps; shorten numerics.t_end or raise numerics.dt")
    't_end / dt = 4e+300 time steps; shorten numerics.t_end (--t-end) or raise numerics.dt (--dt)'
    >>> with_flags("numerics.dt must be finite, got nan")
    'numerics.dt must be finite, got nan'
    >>> with_flags("out=runs exists and is not a directory")
    '--out runs exists and is not a directory'
    """
    head, sep, advice = message.partition("; ")
    if sep and "(from --" not in message:
        advice = _substitute(_FLAG_OF_SETTING, advice)
    text = _substitute(_FLAG_OF_ARGUMENT_VALUE, head + sep + advice)
    return _FLAG_OF_ARGUMENT.sub(lambda m: f"--{m.group(1)} ", text)


def _report_warnings(caught) -> None:
    seen = []
    for w in caught:
        text = f"{w.category.__name__}: {str(w.message).splitlines()[0] if str(w.message) else ''} " \
               f"({w.filename.rsplit('/', 1)[-1]}:{w.lineno})"
        if text not in seen:
            seen.append(text)
    for text in seen[:_MAX_WARNINGS]:
        print(f"vfm: warning: {text}", file=sys.stderr)
    if len(seen) > _MAX_WARNINGS:
        print(f"vfm: warning: and {len(seen) - _MAX_WARNINGS} more (rerun with --debug to see them)", file=sys.stderr)


class _Stopped(KeyboardInterrupt):
    """SIGTERM or SIGHUP, raised where Ctrl-C would be, so that the same code saves what it can."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


#: The last stop signal received during this command (a KeyboardInterrupt re-raised by the code it
#: interrupted, e.g. after saving a partial result, no longer carries it).
_received: list[int] = []


def _in_finalizer(frame) -> bool:
    """True if ``frame`` runs inside a ``__del__`` (an exception raised there is printed and dropped)."""
    while frame is not None:
        if frame.f_code.co_name == "__del__":
            return True
        frame = frame.f_back
    return False


def _stop(signum, frame, exception):
    """Answer the supervisor, then raise ``exception`` where the signal landed, unless that is a finalizer.

    An exception raised inside ``__del__`` is dropped by Python ("Exception ignored in ..."): a Ctrl-C
    landing there (llvmlite's objects while numba loads its kernels, a dask ``Future`` collected) was
    lost and the command ran on. There the signal is sent again a moment later, from another thread
    (sent from this one, the handler would run again at once, still inside the finalizer), until it
    lands outside.
    """
    if not _deferred:
        _supervisor.answer(signum)
    if _in_finalizer(frame):
        _deferred.add(signum)
        import threading

        again = threading.Timer(0.01, os.kill, (os.getpid(), signum))
        again.daemon = True
        again.start()
        return
    _deferred.discard(signum)
    _received.append(signum)
    raise exception


#: Signals sent again because they landed in a finalizer (answered to the supervisor once).
_deferred: set[int] = set()


def _raise_stopped(signum, frame):
    _stop(signum, frame, _Stopped(signum))


def _raise_interrupt(signum, frame):
    _stop(signum, frame, KeyboardInterrupt())


#: Signals handled like Ctrl-C (those that exist on this platform).
STOP_SIGNALS = tuple(getattr(signal, name) for name in ("SIGTERM", "SIGHUP") if hasattr(signal, name))


def _install_stop_handlers() -> dict:
    """Handle SIGTERM and SIGHUP like Ctrl-C; returns the previous handlers (restored after the command)."""
    previous = {}
    try:
        if signal.getsignal(signal.SIGINT) in (signal.default_int_handler, _quiet_exit):  # not if Ctrl-C is ignored
            previous[signal.SIGINT] = signal.signal(signal.SIGINT, _raise_interrupt)
        for signum in STOP_SIGNALS:
            if signal.getsignal(signum) in (signal.SIG_DFL, _quiet_exit):  # leave nohup's SIG_IGN, a caller's handler
                previous[signum] = signal.signal(signum, _raise_stopped)
    except ValueError:  # not the main thread: signals cannot be handled here
        pass
    return previous


def _signal_words(signum: int) -> str:
    return "interrupted" if signum == signal.SIGINT else f"stopped by {signal.Signals(signum).name}"


def _interrupted_code(exc: KeyboardInterrupt) -> int:
    signum = getattr(exc, "signum", None) or (_received[-1] if _received else signal.SIGINT)
    print(f"vfm: {_signal_words(signum)}", file=sys.stderr)
    return 128 + int(signum)


class _ClosedStream:
    """Stands for a standard output that was closed before start (``vfm params >&-``): writing fails."""

    def write(self, text):
        raise OSError(errno.EBADF, "standard output is closed", "<stdout>")

    def flush(self):
        pass


def main(argv: list[str] | None = None, *, supervised: bool | None = None) -> int:
    """Entry point of the ``vfm`` console script; returns the exit code.

    ``supervised`` (by default: when the command line is ``sys.argv``, as for the console script)
    runs the command in a child process that a stop signal ends even inside native code
    (:mod:`vfm_analysis.cli._supervisor`); ``main(argv)`` from Python runs it in this process.
    """
    if supervised is None:
        supervised = argv is None
    if supervised and _supervisor.available():
        return _supervisor.supervise(lambda: _in_process(argv))
    return _in_process(argv)


def _in_process(argv: list[str] | None) -> int:
    _received.clear()
    _deferred.clear()
    previous = _install_stop_handlers()
    try:
        code = _main(argv)
        if _received and code == 0:  # a stop signal was caught by code the command called: the run went on
            signum = _received[-1]
            print(f"vfm: {_signal_words(signum)}, but the signal was caught by code the command called and the "
                  f"command finished: its output is complete", file=sys.stderr)
            return 128 + int(signum)
        return code
    except KeyboardInterrupt as exc:  # at start-up or while reporting: quiet, nothing was written
        return _interrupted_code(exc)
    except Exception:
        if _received:  # a Ctrl-C turned into another error by the code it interrupted (numpy's import, say)
            return _interrupted_code(KeyboardInterrupt())
        raise
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        for signum, handler in _EARLY.items():  # the early handler is the command's alone
            if signal.getsignal(signum) is _quiet_exit:
                signal.signal(signum, handler)
        _EARLY.clear()


def _main(argv: list[str] | None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if sys.stdout is None:
        sys.stdout = _ClosedStream()
    # The command line only writes files; never open a window. Where matplotlib is not loaded yet (a
    # command that draws nothing never loads it: 0.3 s saved), its backend is set for when it is.
    if "matplotlib" in sys.modules:
        sys.modules["matplotlib"].use("Agg")
    else:
        os.environ["MPLBACKEND"] = "Agg"
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        print(f"vfm: error: a command is required, one of: {', '.join(parser.command_names)} "
              f"(vfm --help describes them)",
              file=sys.stderr)
        return EXIT_USAGE
    args.command_line = ["vfm", *argv]
    if args.debug:
        try:
            return int(args.func(args) or 0)
        except (ValueError, OSError, MemoryError):  # the traceback, and still the exit code of a bad input
            traceback.print_exc()
            return EXIT_USAGE
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("default")
        try:
            code = int(args.func(args) or 0)
        except BrokenPipeError:
            # The reader went away (``vfm eig ... | head``): not an error of ours, so say nothing.
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            return 1
        except KeyboardInterrupt as exc:
            return _interrupted_code(exc)
        except Exception as exc:
            if _received:  # a stop signal turned into another error by the code it interrupted
                return _interrupted_code(KeyboardInterrupt())
            return _failure_code(exc)
    _report_warnings(caught)
    return code


def _failure_code(exc: Exception) -> int:
    """Report an exception of the command in one line and return its exit code."""
    if isinstance(exc, (ValueError, OSError)):
        print(f"vfm: error: {with_flags(_explained(exc))}", file=sys.stderr)
        return EXIT_USAGE
    if isinstance(exc, MemoryError):
        print(f"vfm: error: not enough memory ({one_line(exc)}); ask for fewer intervals, samples or modes",
              file=sys.stderr)
        return EXIT_USAGE
    # an internal error: still one line; --debug shows the traceback
    print(f"vfm: internal error: {one_line(exc)} (rerun with --debug for the traceback)", file=sys.stderr)
    return EXIT_INTERNAL


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
