"""The main jobs, ``vfm spillover`` and ``vfm report``, against the previous version, in one run.

    python benchmarks/commands.py [--only spillover|report] [--reference REV]

:func:`measure` is also the ``spillover_command`` and ``report_command`` rows
of ``vfm bench`` (benchmarks/run.py). The previous version is the source tree
of :data:`REFERENCE` (the last version),
extracted with ``git archive`` into a temporary folder; both versions run the
same command in a fresh interpreter, each from a cold numba cache of its own
(``NUMBA_CACHE_DIR`` a new empty folder: what a fresh clone pays), into a
temporary output folder (the checkout is not written). They alternate, the
previous version first. Wall time is what a user waits for; CPU time (user +
system of the command and of its worker processes) is given next to it, since
the machine's other work slows wall time but hardly CPU time. The ratio is the
previous version's wall time over this one's; the outputs of the two runs are
compared byte for byte (``identical``). Not part of the tests.
"""

from __future__ import annotations

import argparse
import filecmp
import io
import json
import os
import resource
import shutil
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
#: The version measured against: the last version before the searches' tracked proofs reached the fine grids
#: and the passive sampled loops (the merge of the hardware study and the as_dict rename).
REFERENCE = "0ce3850f0a8d77635fa3874e85d0ff8ec73567b0"
#: The commands, each with the files whose bytes the two versions must share.
COMMANDS = {
    "spillover": (("spillover", "--out", "{out}"), ("spillover.json", "spillover.csv")),
    "report": (("report", "--out", "{out}", "--no-progress"),
               ("spillover.md", "figures/spillover/spillover.json", "figures/spillover/spillover.csv",
                "linear_analysis.md", "paper_reproduction.md", "robustness.md")),
}


def resolve(revision: str) -> str:
    """The full commit hash of ``revision`` in the checkout; OSError if it has none."""
    try:
        proc = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--verify", f"{revision}^{{commit}}"],
                              capture_output=True, text=True, check=False)
    except FileNotFoundError:
        raise OSError("git is not installed: the previous version cannot be extracted") from None
    if proc.returncode != 0:
        raise OSError(f"revision {revision} not found in {ROOT}: the benchmark needs the git checkout")
    return proc.stdout.strip()


def extract(revision: str, into: Path) -> Path:
    """The source tree of ``revision`` written under ``into`` (``git archive``); returns its root."""
    data = subprocess.run(["git", "-C", str(ROOT), "archive", "--format=tar", revision], capture_output=True,
                          check=True).stdout
    into.mkdir(parents=True, exist_ok=True)
    with tarfile.open(fileobj=io.BytesIO(data)) as tar:
        tar.extractall(into, filter="data")
    return into


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def run_command(tree: Path, name: str, scratch: Path) -> dict:
    """Run command ``name`` of the source tree ``tree`` once, cold; its wall and CPU time [s] and output folder."""
    argv, _ = COMMANDS[name]
    scratch.mkdir(parents=True, exist_ok=True)
    out = scratch / "out"
    if name == "report":  # the writers reuse the stored sweep tables, as in the checkout
        shutil.copytree(ROOT / "reports" / "data", out / "data")
    env = dict(os.environ)
    env["PYTHONPATH"] = str(tree)
    env["NUMBA_CACHE_DIR"] = str(scratch / "numba_cache")
    command = [sys.executable, "-m", "vfm_analysis", *(a.format(out=out) for a in argv)]
    cpu0, t0 = _children_cpu(), time.perf_counter()
    proc = subprocess.run(command, cwd=scratch, env=env, capture_output=True, text=True, check=False)
    wall, cpu = time.perf_counter() - t0, _children_cpu() - cpu0
    if proc.returncode != 0:
        tail = (proc.stderr.strip().splitlines() or ["no output"])[-1]
        raise RuntimeError(f"vfm {name} of {tree} exited {proc.returncode}: {tail}")
    return {"wall_s": wall, "cpu_s": cpu, "out": out}


def measure(names=tuple(COMMANDS), *, reference: str = REFERENCE, log=print) -> dict:
    """Each command of ``names`` run by the previous version and by this one; see the module docstring."""
    commit = resolve(reference)
    results = {}
    with tempfile.TemporaryDirectory(prefix="vfm_bench_commands_") as tmp:
        tmp = Path(tmp)
        previous = extract(commit, tmp / "previous")
        for name in names:
            log(f"  vfm {name}: the previous version ({commit[:12]}), then this one (minutes each) ...")
            old = run_command(previous, name, tmp / f"{name}_previous")
            new = run_command(ROOT, name, tmp / f"{name}_current")
            files = COMMANDS[name][1]
            same = all(filecmp.cmp(old["out"] / f, new["out"] / f, shallow=False) for f in files)
            results[name] = {
                "previous_wall_s": old["wall_s"], "previous_cpu_s": old["cpu_s"],
                "wall_s": new["wall_s"], "cpu_s": new["cpu_s"],
                "speedup": old["wall_s"] / new["wall_s"], "cpu_ratio": old["cpu_s"] / new["cpu_s"],
                "identical": same, "compared": list(files), "reference": commit, "workers": os.cpu_count(),
            }
    return results


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--only", choices=sorted(COMMANDS), action="append", help="one command (repeatable)")
    parser.add_argument("--reference", default=REFERENCE, help="the previous version (a git revision)")
    args = parser.parse_args(argv)
    print(json.dumps(measure(tuple(args.only or COMMANDS), reference=args.reference), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
