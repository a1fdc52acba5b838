"""The sweep folder on disk: its files, its lock, and what ``resume`` and ``force`` find there.

Output directory: ``sweep.json`` (the canonical spec, checked on
``resume``), ``runs.csv`` (rows appended and flushed as runs finish, sorted
by run index when the sweep completes) and, when asked, ``runs/NNNNNN/``
result directories (:mod:`vfm_analysis.results.files`). A lock file
(``.sweep.lock``, ``fcntl.flock``, :class:`FolderLock`) refuses a second
sweep on a folder that one is writing to; it goes with the process that
holds it, however that process ends.

Examples
--------
>>> TABLE_FILE, META_FILE, RUNS_DIR, LOCK_FILE
('runs.csv', 'sweep.json', 'runs', '.sweep.lock')
"""

from __future__ import annotations

import csv
import io
import json
import os
import secrets
import shutil
import time
from pathlib import Path

from vfm_analysis.studies.sweep.spec import Spec
from vfm_analysis.studies.sweep.table import read_rows, row_line

__all__ = ["TABLE_FILE", "META_FILE", "RUNS_DIR", "LOCK_FILE", "FolderLock", "prepare", "create", "finish_table",
           "write_meta"]

#: The table's file name in a sweep folder.
TABLE_FILE = "runs.csv"
#: The canonical spec and statistics (``sweep.json``): what ``resume`` checks.
META_FILE = "sweep.json"
#: The folder of the per-run result directories (``save_runs``).
RUNS_DIR = "runs"
#: The lock file of a sweep folder (``fcntl.flock``; it stays, and goes unlocked with its process).
LOCK_FILE = ".sweep.lock"
#: Descriptors of the locks held by this process; a forked child (a local dask worker) drops its copies, so
#: that the lock goes with this process and never outlives it in a worker.
_HELD_LOCKS: set[int] = set()


def _drop_inherited_locks() -> None:
    for fd in list(_HELD_LOCKS):
        try:
            os.close(fd)
        except OSError:
            pass
    _HELD_LOCKS.clear()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_drop_inherited_locks)


def _dying(pid: int) -> bool:
    """True while process ``pid`` is being killed: SIGKILL pending, or exiting (Linux ``/proc``; else False)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
        flags = int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[6])
    except (OSError, ValueError, IndexError):
        return False
    fields = dict(line.split(":", 1) for line in status.splitlines() if ":" in line)
    pending = int(fields.get("SigPnd", "0").strip(), 16) | int(fields.get("ShdPnd", "0").strip(), 16)
    return bool(pending & (1 << (9 - 1))) or bool(flags & 0x4) or fields.get("State", "").strip()[:1] in ("Z", "X")


def _wait_while_dying(pid: int, bound: float = 30.0) -> bool:
    """Wait (at most ``bound`` s) while the lock's holder is being killed; True if it was (then retry the lock).

    A sweep killed with SIGKILL releases its lock only once the kernel has closed its files: the
    command's supervised child, say, dies a moment after the ``vfm`` process it belongs to.
    """
    if not _dying(pid):
        return False
    deadline = time.monotonic() + bound
    while _dying(pid) and time.monotonic() < deadline:
        time.sleep(0.01)
    return True


class FolderLock:
    """An exclusive ``fcntl.flock`` on ``DIR/.sweep.lock``: one sweep per folder at a time.

    The lock is released when the process ends, however it ends (the kernel
    drops it), so a killed sweep never leaves a stale lock. The file itself
    stays (removing a lock file races with the next sweep opening it).
    Where ``fcntl`` is missing (Windows) no lock is taken.

    Parameters
    ----------
    out : Path
        The sweep folder (made, with its parents, by :meth:`acquire`).
    """

    def __init__(self, out: Path):
        self.out = out
        self.fd = None
        self.created: list[Path] = []
        self.lock_created = False

    def acquire(self) -> None:
        """Take the lock, making the folder if needed, and write this process's id into the lock file.

        Raises
        ------
        ValueError
            Another sweep holds the lock (naming its process), ``out`` is not a directory, or the lock file
            is a symbolic link.
        OSError
            The lock file cannot be opened.
        """
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not on POSIX
            return
        self.created = [p for p in (*reversed(self.out.absolute().parents), self.out.absolute())
                        if not p.exists()]
        if self.out.exists() and not self.out.is_dir():
            raise ValueError(f"out={self.out} exists and is not a directory")
        from vfm_analysis.results.files import check_writable_parent

        if not self.out.exists():
            check_writable_parent(self.out)
        self.out.mkdir(parents=True, exist_ok=True)
        path = self.out / LOCK_FILE
        self.lock_created = not (path.exists() or path.is_symlink())
        try:  # never through a link: a linked lock file would be truncated to this process's id
            fd = os.open(path, os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0), 0o666)
        except OSError as exc:
            self.lock_created = False
            if path.is_symlink():
                raise ValueError(f"{path} is a symbolic link; refusing to write through it (remove the link)") from None
            raise OSError(exc.errno, exc.strerror, os.fspath(path)) from None
        locked = True
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            locked = False
            holder = os.read(fd, 64).decode("ascii", "replace").strip()
            if holder.isdigit() and _wait_while_dying(int(holder)):  # a killed sweep still releasing its files
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                    locked = True
                except OSError:
                    pass
            if not locked:
                os.close(fd)
                who = f" (process {holder})" if holder.isdigit() else ""
                raise ValueError(f"another sweep is writing to {self.out}{who}; wait for it to finish, "
                                 f"or choose another out") from None
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self.fd = fd
        _HELD_LOCKS.add(fd)

    def release(self, *, remove_created: bool = False) -> None:
        """Drop the lock.

        Parameters
        ----------
        remove_created : bool
            Also remove the lock file and the folders :meth:`acquire` made for it (those left empty):
            a sweep that wrote nothing leaves nothing.
        """
        if self.fd is None:
            return
        if remove_created and (self.created or self.lock_created):
            (self.out / LOCK_FILE).unlink(missing_ok=True)
            for folder in reversed(self.created):
                try:
                    folder.rmdir()
                except OSError:
                    break
        _HELD_LOCKS.discard(self.fd)
        os.close(self.fd)
        self.fd = None


def _holds_a_sweep(out: Path) -> bool:
    return (out / TABLE_FILE).exists() or (out / META_FILE).exists()


def _clear(out: Path) -> None:
    """Remove a previous sweep from ``out`` (``force``): only the entries ``vfm sweep`` writes, refusing others."""
    from vfm_analysis.results.manifest import foreign_entries, marker_problem

    here = Path.cwd().resolve()
    if out.resolve() == here or out.resolve() in here.parents:
        raise ValueError(f"out={out} is the working directory or one of its parents; refusing to replace it "
                         f"even with force=True (choose a new folder)")
    foreign = foreign_entries(out, META_FILE)
    if foreign:
        raise ValueError(f"out={out} holds {foreign[0]}, which vfm sweep does not write; refusing to replace "
                         f"it even with force=True (move it away or choose another out)")
    if any(p.name != LOCK_FILE for p in out.iterdir()):
        problem = marker_problem(out, META_FILE)
        if problem:  # a user's runs.csv, a hand-made sweep.json: nothing here is known to be ours
            raise ValueError(f"out={out} holds no sweep written by vfm sweep ({problem}); refusing to replace it "
                             f"even with force=True (move it away or choose another out)")
    # Every entry was checked above to be one vfm sweep writes.
    entries = [p for p in sorted(out.iterdir()) if p.name != LOCK_FILE]
    # Moved aside first, one rename per entry, and moved back if one fails: the folder then holds the
    # whole previous sweep or none of it, never a part. Only then is what was moved aside deleted.
    aside = out / f".replaced.{secrets.token_hex(4)}"
    aside.mkdir()
    moved = []
    try:
        for entry in entries:
            os.rename(entry, aside / entry.name)
            moved.append(entry)
    except OSError as exc:
        for entry in reversed(moved):
            os.rename(aside / entry.name, entry)
        aside.rmdir()
        raise OSError(exc.errno, f"cannot clear the previous sweep ({exc.strerror}); it is left as it was",
                      os.fspath(exc.filename) if exc.filename is not None else os.fspath(out)) from exc
    problems = []
    shutil.rmtree(aside, onerror=lambda function, path, info: problems.append((path, info[1])))
    if problems:
        import warnings

        path, error = problems[0]
        warnings.warn(f"the previous sweep was moved out of the way into {aside}, which could not be removed "
                      f"({path}: {error}); remove it by hand", stacklevel=3)


def _remove_run_leftovers(out: Path) -> None:
    """Remove the temporary siblings a killed sweep left in ``out/runs`` (``.NNNNNN.HEX8.tmp``, ``.old``).

    Called with the folder's lock held, so no run of this folder is being
    written. A leftover holding anything but a run's files is kept.
    """
    from vfm_analysis.results.manifest import RUN_LEFTOVERS, matches, patterns_for

    runs = out / RUNS_DIR
    if not runs.is_dir() or runs.is_symlink():
        return
    patterns = patterns_for(META_FILE)
    for entry in sorted(runs.iterdir()):
        relative = f"{RUNS_DIR}/{entry.name}"
        if not (entry.is_dir() and not entry.is_symlink() and matches(relative, RUN_LEFTOVERS)):
            continue
        inside = [p for p in entry.rglob("*")]
        if any(p.is_symlink() or not matches(p.relative_to(out).as_posix(), patterns) for p in inside):
            continue
        for path in sorted(inside, key=lambda p: len(p.parts), reverse=True):
            path.rmdir() if path.is_dir() else path.unlink()
        entry.rmdir()


# ------------------------------------------------------------------ the folder's state


def _write_atomic(path: Path, text: str) -> None:
    from vfm_analysis.results.files import atomic_file

    with atomic_file(path) as tmp:
        tmp.write_text(text, encoding="utf-8", newline="")


def prepare(spec: Spec, out: Path, resume: bool, log, force: bool = False) -> dict[int, list[str]] | None:
    """Check the sweep directory and find the rows already stored.

    Called with the folder's lock held. A new sweep's files are not written
    here (see :func:`create`).

    Parameters
    ----------
    spec : Spec
        The sweep.
    out : Path
        The sweep folder (resolved).
    resume : bool
        Continue the sweep stored there (its spec must be ``spec``).
    log : callable or None
        Receives a line when there is nothing to resume.
    force : bool
        Replace a sweep stored there first (only the entries ``vfm sweep`` writes).

    Returns
    -------
    dict or None
        ``{run index: its row's cells}`` of a sweep to resume, None for a new sweep.

    Raises
    ------
    ValueError
        One line: ``out`` is not a directory, holds a link, another sweep, something else, or a damaged table.
    """
    from vfm_analysis.results.files import refuse_links

    if out.exists() and not out.is_dir():
        raise ValueError(f"out={out} exists and is not a directory")
    refuse_links(out, f"the sweep folder {out}")  # its table, runs/ and figures/ are written in place
    if force and out.exists():
        _clear(out)
    if _holds_a_sweep(out):
        if not resume:
            raise ValueError(f"{out} already holds a sweep; pass resume=True to continue it, force=True to replace "
                             "it, or choose another out")
        _check_same_spec(spec, out)
        _remove_run_leftovers(out)
        return _stored_rows(spec, out / TABLE_FILE)
    others = sorted(p.name for p in out.iterdir() if p.name != LOCK_FILE) if out.exists() else []
    if others:
        raise ValueError(f"out={out} is a non-empty directory that holds no sweep (it holds {others[0]}); "
                         "choose a new or empty directory")
    if resume and log:
        log(f"nothing to resume in {out}: starting the sweep")
    return None


def _check_same_spec(spec: Spec, out: Path) -> None:
    """A ValueError unless ``out/sweep.json`` holds ``spec``'s canonical form, naming the keys that differ."""
    meta = out / META_FILE
    canonical = spec.canonical()
    try:
        stored = json.loads(meta.read_text(encoding="utf-8"))["spec"]
    except (OSError, ValueError, KeyError, TypeError):
        raise ValueError(f"{meta} is missing or unreadable; cannot check that {out} belongs to this spec") from None
    if not isinstance(stored, dict) or stored != json.loads(json.dumps(canonical)):
        stored = stored if isinstance(stored, dict) else {}
        differ = [k for k in canonical if stored.get(k) != json.loads(json.dumps(canonical[k]))]
        raise ValueError(f"{out} holds a sweep of a different spec (differs in: {', '.join(differ) or 'layout'}); "
                         "resume with the same spec or choose another out")


def _stored_rows(spec: Spec, table: Path) -> dict[int, list[str]]:
    """The rows of a sweep to resume by run index (a cut-off last line dropped, a missing table begun)."""
    from vfm_analysis.results.files import open_nofollow

    if not table.exists():
        with open_nofollow(table, "w") as f:
            f.write(row_line(spec.columns(), {c: c for c in spec.columns()}))
        return {}
    header, rows, partial = read_rows(table, spec.columns())
    if partial:
        # A run cut off while its row was written: drop the fragment, the run is repeated.
        with open_nofollow(table, "r+b") as f:
            data = f.read()
            f.truncate(data.rfind(b"\n") + 1)
    done: dict[int, list[str]] = {}
    for number, row in enumerate(rows, start=2):
        text = row[0]
        # A run index is the row's own: 0 to runs - 1, in plain digits (not -7, not 400 digits, not 1e3).
        if not (text.isascii() and text.isdigit() and len(text) <= 18 and int(text) < spec.runs):
            raise ValueError(f"{table}: row {number} has run index {text[:24]!r}"
                             f"{'...' if len(text) > 24 else ''}, not an integer from 0 to {spec.runs - 1}; "
                             f"the table was edited or is not this sweep's (remove the row or choose another out)")
        done.setdefault(int(text), row)
    return done


def _meta_text(spec: Spec, statistics: dict | None = None) -> str:
    from vfm_analysis._version import __version__
    from vfm_analysis.results.strict import dumps

    meta = {"version": __version__, "spec": spec.canonical()}
    if statistics is not None:
        meta["statistics"] = statistics
    return dumps(meta, indent=1) + "\n"


def create(spec: Spec, out: Path) -> None:
    """Write a new sweep directory: ``sweep.json`` and the table's header.

    Parameters
    ----------
    spec : Spec
        The sweep.
    out : Path
        The sweep folder.
    """
    out.mkdir(parents=True, exist_ok=True)
    _write_atomic(out / META_FILE, _meta_text(spec))
    _write_atomic(out / TABLE_FILE, row_line(spec.columns(), {c: c for c in spec.columns()}))


def write_meta(spec: Spec, out: Path, statistics: dict) -> None:
    """Rewrite ``sweep.json`` with the statistics of the finished table (atomically).

    Parameters
    ----------
    spec : Spec
        The sweep.
    out : Path
        The sweep folder.
    statistics : dict
        :func:`~vfm_analysis.studies.sweep.table.summary_statistics` of its table.
    """
    _write_atomic(out / META_FILE, _meta_text(spec, statistics))


def finish_table(spec: Spec, table: Path) -> None:
    """Rewrite the table sorted by run index, one row per run (atomically).

    Parameters
    ----------
    spec : Spec
        The sweep (its columns are the table's header).
    table : Path
        Its ``runs.csv``.
    """
    header, rows, _ = read_rows(table, spec.columns())
    unique: dict[int, list[str]] = {}
    for row in rows:
        unique.setdefault(int(row[0]), row)
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(header)
    for index in sorted(unique):
        writer.writerow(unique[index])
    _write_atomic(table, buffer.getvalue())
