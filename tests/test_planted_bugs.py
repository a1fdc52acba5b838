"""Planted bugs: each one-line bug in a derived quantity must make the suite fail.

Every bug of :data:`BUGS` is planted in a copy of the package (never in this
checkout), the tests named for it run against the copy, and the test passes
only if at least one of them fails. A bug whose original text is no longer in
its file (the code moved) fails this test too: the table must follow the code,
or the evidence it gives is stale.

The bugs cover the law in its compiled form (the fused kernel and the
reference laws), the stiffness in its dense and matrix-free forms, the
derived quantities (voltage, Lyapunov function), the spillover measures and
realisations, the verdicts and a report threshold. Two copies run side by
side (one per core); numba's on-disk cache of each copy serves every bug
that does not touch a compiled file.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Bug:
    """One planted bug: ``old`` (found exactly once in ``path``) replaced by ``new``; ``tests`` must catch it."""

    name: str
    path: str
    old: str
    new: str
    tests: tuple[str, ...]


LAWS = "tests/test_laws.py::test_fused_kernel_equals_the_reference_laws_and_solve"
DERIVED = "tests/test_derived_quantities.py"

BUGS = (
    Bug("the damping sign of the proposed law in the compiled kernel", "vfm_analysis/simulation/kernel.py",
        "tau = -k[layout.K_KP1] * e1 - k[layout.K_KD1] * theta_t",
        "tau = -k[layout.K_KP1] * e1 + k[layout.K_KD1] * theta_t",
        (LAWS, "tests/test_controllers.py::test_paper_laws_reproduce_the_stored_trajectories")),
    Bug("the cart gain of the proposed law in the reference laws", "vfm_analysis/controllers/laws.py",
        "u_m = -k[p + 2] * e2 - k[p + 3] * r_t", "u_m = -k[p + 2] * e2 - 0.5 * k[p + 3] * r_t", (LAWS,)),
    Bug("the clamp row of the matrix-free stiffness", "vfm_analysis/model/fd.py",
        "acc += 2.0 * kappa[0]", "acc += kappa[0]",
        ("tests/test_fd.py::test_stiffness_operator_matches_the_matrix_and_is_symmetric",)),
    Bug("the half-cell weights of the dense stiffness", "vfm_analysis/model/fd.py",
        "nuc[0] = nuc[-1] = dx / 2\n    return D.T", "nuc[0] = nuc[-1] = dx\n    return D.T",
        ("tests/test_fd.py",)),
    Bug("the voltage's gravity sign", "vfm_analysis/controllers/paper.py",
        "- self._gravity_voltage(params, grid, theta) + c2 *", "+ self._gravity_voltage(params, grid, theta) + c2 *",
        (DERIVED,)),
    Bug("the voltage's curvature term in the linearisation", "vfm_analysis/controllers/paper.py",
        "K[link, link] = (pl.EI - pl.EI_eff) * ops.bending + g.kp4", "K[link, link] = pl.EI * ops.bending + g.kp4",
        ("tests/test_linear.py::test_proposed_jacobian_matches_central_differences",)),
    Bug("a dropped term of V3", "vfm_analysis/simulation/observables.py",
        " * e_in * eps + 0.5 * e_in**2 * lam", " * e_in * eps", (DERIVED,)),
    Bug("EI_eff for EI in V1", "vfm_analysis/simulation/observables.py",
        "V1 = kinetic + 0.5 * pl.EI *", "V1 = kinetic + 0.5 * pl.EI_eff *", (DERIVED,)),
    Bug("the patch weights of the realisations", "vfm_analysis/spillover/models.py",
        "w[0] = w[-1] = grid.dx / 2", "w[0] = w[-1] = grid.dx", (DERIVED,)),
    Bug("the rate rows of observation spillover", "vfm_analysis/spillover/models.py",
        "np.linalg.norm(Cs[:, :nq] @ shapes, axis=0) / omega,", "np.linalg.norm(Cs[:, :nq] @ shapes, axis=0),",
        (DERIVED,)),
    Bug("the band of real links in the verdicts", "vfm_analysis/spillover/resolution.py",
        'return "below" if zeta < lo else', 'return "below" if zeta < hi else',
        ("tests/test_spillover.py::test_json_real_link_comparison_follows_the_critical_damping",)),
    Bug("a report threshold", "vfm_analysis/studies/paper.py",
        "SAME_SCALE = 0.3", "SAME_SCALE = 0.2", ("tests/test_reports.py::test_range_verdict_flips_at_each_threshold",)),
)


def _copy(dest: Path) -> Path:
    for name in ("vfm_analysis", "tests"):
        shutil.copytree(ROOT / name, dest / name, ignore=shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc"))
    shutil.copy2(ROOT / "pyproject.toml", dest / "pyproject.toml")
    return dest


def _plant_and_run(copy: Path, bug: Bug) -> tuple[str, str]:
    """("caught", test id) / ("missed", output) / ("cannot plant", reason) for one bug in ``copy``."""
    target = copy / bug.path
    text = target.read_text()
    if text.count(bug.old) != 1:
        return "cannot plant", f"{bug.path} holds the original text {text.count(bug.old)} times, not once"
    target.write_text(text.replace(bug.old, bug.new))
    try:
        run = subprocess.run(
            [sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", "-p", "no:randomly",
             "-o", "addopts=", "-m", "not slow", *bug.tests],
            cwd=copy, env={**os.environ, "PYTHONPATH": str(copy)}, capture_output=True, text=True, timeout=600,
            stdin=subprocess.DEVNULL)
    finally:
        target.write_text(text)
    failed = [line.split()[1] for line in run.stdout.splitlines() if line.startswith("FAILED")]
    if run.returncode == 1 and failed:
        return "caught", failed[0]
    return "missed", f"exit {run.returncode}: {run.stdout[-600:]}{run.stderr[-600:]}"


def test_every_planted_bug_is_caught(tmp_path):
    copies = [_copy(tmp_path / f"copy{i}") for i in (0, 1)]
    halves = [BUGS[0::2], BUGS[1::2]]  # the compiled files' bugs on both copies, so both recompile in parallel

    def run_half(i):
        return [(bug, *_plant_and_run(copies[i], bug)) for bug in halves[i]]

    with ThreadPoolExecutor(2) as pool:
        outcomes = [o for half in pool.map(run_half, (0, 1)) for o in half]
    problems = [f"{bug.name}: {how} ({detail})" for bug, how, detail in outcomes if how != "caught"]
    assert not problems, "\n".join(problems)
    assert len(outcomes) == len(BUGS)


def test_the_bugs_are_planted_in_a_copy_only():
    # The checkout itself holds the original text of every bug (nothing was left planted).
    for bug in BUGS:
        assert (ROOT / bug.path).read_text().count(bug.old) == 1, bug.name


@pytest.mark.parametrize("bug", BUGS[:1], ids=["a planted bug"])
def test_a_missed_bug_is_reported(tmp_path, bug):
    """The harness itself: planting a harmless change (a comment) is reported as missed, not caught."""
    copy = _copy(tmp_path / "copy")
    harmless = Bug("a comment", "vfm_analysis/studies/paper.py", "SAME_SCALE = 0.3", "SAME_SCALE = 0.3  # planted",
                   ("tests/test_reports.py::test_range_verdict_flips_at_each_threshold",))
    how, _ = _plant_and_run(copy, harmless)
    assert how == "missed"
    gone = Bug("moved code", bug.path, "text that is not in the file", "x", bug.tests)
    assert _plant_and_run(copy, gone)[0] == "cannot plant"
