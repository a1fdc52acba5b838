"""Mutation testing of the modules whose numbers the reports print, one module at a time, with mutmut 3.

Usage (from the repository root; see reports/quality.md)::

    pip install -e ".[mutation]"
    nice -n 19 python tests/mutation_run.py                      # every module of MODULES, every mutant
    nice -n 19 python tests/mutation_run.py --sample 40 --seed 0 spillover/verdicts.py
    nice -n 19 python tests/mutation_run.py --rerun spillover/resolution.py   # the undetected ones again
    python tests/mutation_run.py --report                         # the counts of the last runs

Each module runs in its own work folder ``mutants/<module>/`` (ignored by git): a copy of the package,
the tests and ``pyproject.toml`` whose ``[tool.mutmut]`` section is this repository's with ``only_mutate``
set to the module and the test selection set to the module's own tests (:data:`MODULES`); mutmut then
runs, for each mutant, only the selected tests that call the mutated function. ``--sample K --seed S``
runs a seeded random sample of K of the module's mutants (sorted by name before sampling: the same
sample on every machine for the same code).

Compiled functions: mutmut does not mutate decorated functions, so in the copy of a module listed with
``compiled=True`` the ``@numba.njit(...)`` lines are removed and the run has ``NUMBA_DISABLE_JIT=1``
(every compiled function of the package then runs as Python, the mutated ones through mutmut's
trampoline). The checkout itself is never modified.

The summary of each run is written to ``mutants/<module>/summary.json``: mutant name -> status
(killed, survived, timeout, no tests, ...), what ``--report`` prints.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
WORK = ROOT / "mutants"

#: module (under vfm_analysis/) -> (its tests, compiled: strip numba decorators and disable the JIT)
MODULES = {
    "spillover/resolution.py": (["tests/test_resolution.py", "tests/test_mutation_kills.py"], False),
    "spillover/verdicts.py": (["tests/test_spillover_verdicts.py", "tests/test_mutation_kills.py"], False),
    "spillover/critical.py": (["tests/test_mutation_kills.py", "tests/test_critical_tracking.py",
                               "tests/test_spillover.py::test_critical_damping_zero_none_and_a_bracketed_value",
                               "tests/test_spillover_speed.py::test_a_warm_started_search_still_checks_ten_times_its_"
                               "answer", "tests/test_spillover_speed.py::test_a_known_undamped_spectrum_is_not_solved_"
                               "again"], False),
    "linear/verdicts.py": (["tests/test_linear_verdicts.py", "tests/test_mutation_kills.py"], False),
    "linear/poles.py": (["tests/test_linear_verdicts.py", "tests/test_mutation_kills.py"], False),
    "simulation/observables.py": (["tests/test_derived_quantities.py", "tests/test_mutation_kills.py"], False),
    "simulation/settling.py": (["tests/test_sweep.py::test_settling_time_of_an_exponential_decay",
                                "tests/test_mutation_kills.py"], False),
    "controllers/laws.py": (["tests/test_laws.py", "tests/test_derived_quantities.py",
                             "tests/test_mutation_kills.py"], True),
}

_STATUS = {1: "killed", 3: "killed", 0: "survived", 5: "no tests", 33: "no tests", 34: "skipped", 36: "timeout",
           24: "timeout", -24: "timeout", 152: "timeout", 255: "timeout", 37: "caught by type check", None:
           "not checked", -11: "segfault", -9: "segfault"}
_DECORATOR = re.compile(r"^[ \t]*@numba\.njit(\(.*\))?[ \t]*\n", re.MULTILINE)


def _slug(module: str) -> str:
    return module.replace("/", ".").removesuffix(".py")


def _prepare(module: str) -> Path:
    """A fresh work folder for ``module``: package, tests, pyproject with the module's [tool.mutmut]."""
    tests, compiled = MODULES[module]
    work = WORK / _slug(module)
    if work.exists():
        shutil.rmtree(work)
    work.mkdir(parents=True)
    ignore = shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc", "mutants")
    for name in ("vfm_analysis", "tests"):
        shutil.copytree(ROOT / name, work / name, ignore=ignore)
    if compiled:
        target = work / "vfm_analysis" / module
        target.write_text(_DECORATOR.sub("", target.read_text()))
    base = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["mutmut"]
    lines = ["[tool.mutmut]"]
    for key, value in {**base, "only_mutate": [f"vfm_analysis/{module}"],
                       "pytest_add_cli_args_test_selection": tests}.items():
        lines.append(f"{key} = {json.dumps(value)}")
    (work / "pyproject.toml").write_text("\n".join(lines) + "\n")
    return work


def _env(module: str) -> dict:
    env = {**os.environ, "PYTHONPATH": ""}  # mutmut's copy in mutants/, not the checkout nor the editable install
    if MODULES[module][1]:
        env["NUMBA_DISABLE_JIT"] = "1"
    return env


def _statuses(work: Path, module: str) -> dict:
    meta = work / "mutants" / "vfm_analysis" / (module + ".meta")
    codes = json.loads(meta.read_text())["exit_code_by_key"]
    return {name: _STATUS.get(code, "suspicious") for name, code in sorted(codes.items())}


def run(module: str, sample: int | None, seed: int, children: int, rerun: bool = False) -> dict:
    """Mutation-test ``module`` (all mutants, or a seeded sample); returns name -> status of those run.

    ``rerun``: run again, at the current tests, only the mutants the last run of the module did not
    detect (survived, no tests, not checked); the others keep their status.
    """
    previous = None
    if rerun:
        previous = json.loads((WORK / _slug(module) / "summary.json").read_text())
        sample, seed = previous["sample"], previous["seed"]
    work = _prepare(module)
    mutmut = [sys.executable, "-m", "mutmut"]
    if previous is not None:
        chosen = sorted(n for n, st in previous["status"].items() if st not in ("killed", "timeout"))
        subprocess.run([*mutmut, "run", "--max-children", str(children), *chosen], cwd=work, env=_env(module),
                       check=False)
        statuses = {**previous["status"], **{n: _statuses(work, module)[n] for n in chosen}}
        summary = {**previous, "status": dict(sorted(statuses.items())), "tests": MODULES[module][0]}
        (work / "summary.json").write_text(json.dumps(summary, indent=1, sort_keys=True) + "\n")
        return summary
    if sample is None:
        subprocess.run([*mutmut, "run", "--max-children", str(children)], cwd=work, env=_env(module), check=False)
        chosen = None
    else:
        # Generate the mutants and the test map (a filter that matches nothing stops mutmut right after).
        subprocess.run([*mutmut, "run", "--max-children", str(children), "nothing-matches-this"], cwd=work,
                       env=_env(module), check=False, capture_output=True)
        names = sorted(_statuses(work, module))
        chosen = sorted(random.Random(seed).sample(names, min(sample, len(names))))
        subprocess.run([*mutmut, "run", "--max-children", str(children), *chosen], cwd=work, env=_env(module),
                       check=False)
    statuses = _statuses(work, module)
    total = len(statuses)
    if chosen is not None:
        statuses = {n: statuses[n] for n in chosen}
    summary = {"module": module, "mutants": total, "sample": sample, "seed": seed if sample else None,
               "tests": MODULES[module][0], "status": statuses}
    (work / "summary.json").write_text(json.dumps(summary, indent=1, sort_keys=True) + "\n")
    return summary


def report() -> None:
    """Print the counts of the last run of every module, and its survivors."""
    for module in MODULES:
        path = WORK / _slug(module) / "summary.json"
        if not path.exists():
            print(f"{module}: not run")
            continue
        s = json.loads(path.read_text())
        counts = {}
        for status in s["status"].values():
            counts[status] = counts.get(status, 0) + 1
        ran = "all" if s["sample"] is None else f"sample of {len(s['status'])} (seed {s['seed']})"
        print(f"{module}: {s['mutants']} mutants, {ran}: " + ", ".join(f"{v} {k}" for k, v in sorted(counts.items())))
        for name, status in s["status"].items():
            if status not in ("killed", "timeout"):
                print(f"    {status}: {name}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("modules", nargs="*", help=f"modules under vfm_analysis/ (default: all of {list(MODULES)})")
    parser.add_argument("--sample", type=int, default=None, help="run a random sample of this many mutants")
    parser.add_argument("--seed", type=int, default=0, help="the sample's seed (default 0)")
    parser.add_argument("--max-children", type=int, default=2, help="mutants run at once (default 2)")
    parser.add_argument("--rerun", action="store_true",
                        help="run again only the mutants the last run of each module did not detect")
    parser.add_argument("--report", action="store_true", help="print the counts of the last runs and stop")
    args = parser.parse_args(argv)
    if args.report:
        report()
        return 0
    unknown = [m for m in args.modules if m not in MODULES]
    if unknown:
        parser.error(f"unknown module(s) {unknown}; allowed: {list(MODULES)}")
    for module in args.modules or MODULES:
        run(module, args.sample, args.seed, args.max_children, rerun=args.rerun)
    report()
    return 0


if __name__ == "__main__":
    sys.exit(main())
