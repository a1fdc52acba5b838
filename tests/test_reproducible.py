"""The reports that use LAPACK come out byte for byte the same under other BLAS kernels and thread counts.

OpenBLAS picks its compute kernels for the CPU it runs on (``DYNAMIC_ARCH``)
and splits its work over threads; both change the rounding of every dense
eigenvalue, solve and product. ``OPENBLAS_CORETYPE`` forces a kernel (an
Intel Haswell machine's, a SkylakeX machine's, ...) and
``OPENBLAS_NUM_THREADS`` the thread count, so one machine can run the
arithmetic of several. Each test regenerates the files in subprocesses
under each setting and compares their bytes; first it checks that the
settings do change the arithmetic here (the same computation written with
all its digits differs), or the comparison would prove nothing.

Measured before the rounding of :mod:`vfm_analysis.linear.accuracy`
(``vfm report --only linear --out DIR`` under Haswell and SkylakeX, 1 and 2
threads, on an AMD EPYC): ``linear_analysis.md``, the eight
``eigen_*.csv``, ``convergence.json``, ``distance.csv``, the four
``convergence_*.png``, ``distance.png`` and three ``eigenvalues_*.png``
differed; the Bode and cross-validation figures did not.
"""

from __future__ import annotations

import functools
import os
import re
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: Kernels asked for, in order of preference (Zen runs Haswell's kernels in OpenBLAS).
KERNELS = ("Haswell", "SkylakeX", "Sandybridge")

_SMALL_LINEAR = """
import sys
from pathlib import Path
from vfm_analysis.linear import analysis
from vfm_analysis.linear.report import eigen_study
from vfm_analysis.reporting import linear
from vfm_analysis.results.strict import dumps

out = Path(sys.argv[1])
(out / "rounded").mkdir(parents=True)
sizes = dict(fd_sizes=(10, 20, 40), modal_sizes=(2, 4, 8))
# the same eigenvalues with every digit, not rounded
raw = {f"{case}/{model}": analysis.eigen_convergence(case, model, sizes[f"{model}_sizes"]).eigenvalues
       for case in ("clamped", "pid") for model in ("fd", "modal")}
(out / "raw.json").write_text(dumps({k: [[z.real, z.imag] for z in v.ravel()] for k, v in raw.items()}, digits=17))
tables, study, _ = eigen_study(distance_modes=(1, 2), **sizes)
linear.write_convergence_files(study, out / "rounded")
linear.write_eigenvalue_maps(tables, out / "rounded")
(out / "rounded" / "tables.md").write_text(linear.eigen_tables_text(tables))
"""


@functools.cache
def _kernels() -> tuple:
    """The kernels of :data:`KERNELS` that OpenBLAS really runs on this CPU (it falls back silently)."""
    found = []
    for kernel in KERNELS:
        env = dict(os.environ, OPENBLAS_CORETYPE=kernel, OPENBLAS_VERBOSE="2")
        run = subprocess.run([sys.executable, "-c", "import numpy, scipy.linalg"], env=env, capture_output=True,
                             text=True, timeout=120)
        cores = set(re.findall(r"Core:\s*(\w+)", run.stdout + run.stderr))
        if cores == {kernel} and kernel not in found:
            found.append(kernel)
    return tuple(found)


def _env(kernel: str, threads: int) -> dict:
    env = dict(os.environ, OPENBLAS_CORETYPE=kernel, MPLBACKEND="Agg")
    for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        env[name] = str(threads)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT)] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    return env


def _run_all(jobs) -> None:
    """Run the (argv, env) jobs, two at a time; fail with the stderr of any that fails."""
    def one(job):
        argv, env = job
        return subprocess.run(argv, env=env, capture_output=True, text=True, timeout=3600, cwd=ROOT)

    with ThreadPoolExecutor(max_workers=2) as pool:
        for run in pool.map(one, jobs):
            assert run.returncode == 0, run.stderr[-3000:]


def _files(directory: Path) -> dict:
    return {p.relative_to(directory).as_posix(): p.read_bytes() for p in sorted(directory.rglob("*")) if p.is_file()}


def _differing(outputs: dict) -> dict:
    """``{setting: [files whose bytes differ from the first setting's]}`` (missing files count)."""
    (first, reference), *others = outputs.items()
    out = {}
    for setting, files in others:
        names = sorted(set(reference) | set(files))
        bad = [n for n in names if reference.get(n) != files.get(n)]
        if bad:
            out[setting] = bad
    return out


def _settings():
    kernels = _kernels()
    if len(kernels) < 2:
        pytest.skip(f"OpenBLAS runs fewer than two of the kernels {KERNELS} on this CPU ({kernels})")
    return [(kernels[0], 1), (kernels[0], 2), (kernels[1], 1), (kernels[1], 2)]


def test_eigenvalue_files_are_the_same_under_other_kernels_and_threads(tmp_path):
    """The linear report's LAPACK-dependent files (convergence CSV, JSON and PNG files, eigenvalue maps and
    tables) at reduced sizes, under two kernels and 1 and 2 threads: the same bytes."""
    settings = _settings()
    script = tmp_path / "small_linear.py"
    script.write_text(_SMALL_LINEAR)
    outs = {s: tmp_path / f"out_{s[0]}_{s[1]}" for s in settings}
    _run_all([([sys.executable, str(script), str(d)], _env(*s)) for s, d in outs.items()])
    # The kernels must change the arithmetic, or the comparison below would prove nothing.
    raw = {s: {"raw.json": (d / "raw.json").read_bytes()} for s, d in outs.items() if s[1] == 1}
    assert _differing(raw), "the kernels gave the same raw eigenvalues"
    outputs = {s: _files(d / "rounded") for s, d in outs.items()}
    first = next(iter(outputs.values()))
    assert {"convergence.json", "eigen_pid_fd.csv", "eigenvalues_clamped.png", "tables.md"} <= set(first)
    assert b"| spectral abscissa | 0 | 0 | 0 | 0 |" in first["tables.md"]  # clamped: undamped, rounding only
    assert _differing(outputs) == {}


@pytest.mark.slow
def test_linear_report_is_the_same_under_other_kernels_and_threads(tmp_path):
    """``vfm report --only linear`` in full, under two kernels and 1 and 2 threads: the same bytes."""
    settings = _settings()
    outs = {s: tmp_path / f"out_{s[0]}_{s[1]}" for s in settings}
    jobs = [([sys.executable, "-m", "vfm_analysis", "report", "--only", "linear", "--out", str(d), "--no-progress"],
             _env(*s)) for s, d in outs.items()]
    _run_all(jobs)
    outputs = {s: _files(d) for s, d in outs.items()}
    assert "linear_analysis.md" in next(iter(outputs.values()))
    assert _differing(outputs) == {}


_SMALL_SPILLOVER = """
import sys
from vfm_analysis.reporting import spillover as report
from vfm_analysis.reporting.spillover import write_outputs
from vfm_analysis.spillover.study import run

if sys.argv[2] == "raw":  # the figures drawn from the unrounded eigenvalues
    report._rounded_design = lambda d: d
    report._rounded_paper = lambda p: p

study = run(intervals=20, modes=(1, 2), patches=(1, 2), paper_intervals=(10, 20, 40), observer_scales=(1.0,),
            sample_rates=(1e3,), sampling_filters=(None,), convergence_intervals=(), modal_truth_modes=6,
            sim_intervals=10, simulate=False, progress=False)
write_outputs(study, sys.argv[1])
"""


@pytest.mark.slow
def test_spillover_figures_are_the_same_under_other_kernels_and_threads(tmp_path):
    """The spillover eigenvalue maps and the paper's abscissa against N (a reduced study): the same bytes.

    Every other file of the reduced study came out the same as well when measured (Haswell against
    SkylakeX); the test compares the two figures whose data this package rounds."""
    settings = _settings()
    script = tmp_path / "small_spillover.py"
    script.write_text(_SMALL_SPILLOVER)
    outs = {s: tmp_path / f"out_{s[0]}_{s[1]}" for s in settings}
    raw = {k: tmp_path / f"raw_{k}" for k in {s[0] for s in settings}}
    jobs = [([sys.executable, str(script), str(d), "raw"], _env(k, 1)) for k, d in raw.items()]
    _run_all(jobs + [([sys.executable, str(script), str(d), "rounded"], _env(*s)) for s, d in outs.items()])
    figures = ("eigenvalue_maps.png", "paper_vs_N.png")
    # Drawn from the unrounded eigenvalues, the abscissa figure differs between the kernels (measured).
    assert "paper_vs_N.png" in str(_differing({k: _files(d) for k, d in raw.items()}))
    outputs = {s: {n: b for n, b in _files(d).items() if n in figures} for s, d in outs.items()}
    assert set(next(iter(outputs.values()))) == set(figures)
    assert _differing(outputs) == {}
