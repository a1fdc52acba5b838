"""Plant the bugs of issue 11 one at a time and check that the suite catches each.

Usage (from the checkout; a few minutes)::

    PYTHONPATH=. python tests/plant_bugs.py

Each bug is a one-line edit of a derived quantity; the script applies it,
runs the tests that should catch it, restores the file and prints which test
failed (or MISSED). The files are restored even when interrupted.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: (bug, file, original text, planted text, tests that must catch it)
BUGS = (
    ("the voltage's gravity sign", "vfm_analysis/simulation/observables.py",
     "            - gravity\n            + pl.c2", "            + gravity\n            + pl.c2",
     "tests/test_derived_quantities.py"),
    ("a dropped term of V3", "vfm_analysis/simulation/observables.py",
     " * e_in * eps + 0.5 * e_in**2 * lam", " * e_in * eps", "tests/test_derived_quantities.py"),
    ("EI_eff for EI in V1", "vfm_analysis/simulation/observables.py",
     "V1 = kinetic + 0.5 * pl.EI *", "V1 = kinetic + 0.5 * pl.EI_eff *", "tests/test_derived_quantities.py"),
    ("the patch weights", "vfm_analysis/spillover/models.py",
     "w[0] = w[-1] = grid.dx / 2", "w[0] = w[-1] = grid.dx", "tests/test_derived_quantities.py"),
    ("the rate rows of observation spillover", "vfm_analysis/spillover/models.py",
     "omega * np.linalg.norm(C[:, nq:] @ shapes", "np.linalg.norm(C[:, nq:] @ shapes",
     "tests/test_derived_quantities.py"),
    ("a report threshold", "vfm_analysis/studies/paper.py",
     "SAME_SCALE = 0.3", "SAME_SCALE = 0.2", "tests/test_reports.py"),
)


def main() -> int:
    missed = 0
    for name, path, old, new, tests in BUGS:
        target = ROOT / path
        text = target.read_text()
        if text.count(old) != 1:
            print(f"{name}: cannot plant (the code changed; update tests/plant_bugs.py)")
            missed += 1
            continue
        target.write_text(text.replace(old, new))
        try:
            run = subprocess.run([sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", tests],
                                 cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)}, capture_output=True,
                                 text=True)
        finally:
            target.write_text(text)
        failed = [line.split()[1] for line in run.stdout.splitlines() if line.startswith("FAILED")]
        if run.returncode and failed:
            print(f"{name}: caught by {failed[0]}")
        else:
            print(f"{name}: MISSED")
            missed += 1
    return 1 if missed else 0


if __name__ == "__main__":
    sys.exit(main())
