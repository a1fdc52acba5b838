"""Benchmarks of the simulator and the linear tools; also ``vfm bench``.

Runs every row of the performance issue, prints a table (measured figure,
target, ratio to the baseline where there is one) and writes
``benchmarks/results.json``; ``--report`` also regenerates
``reports/performance.md`` with the scaling study. Not part of the test suite.

Every measurement runs in a fresh child process limited to one thread
(``OPENBLAS_NUM_THREADS`` = ``OMP_NUM_THREADS`` = ``MKL_NUM_THREADS`` =
``NUMBA_NUM_THREADS`` = 1: one core of the machine), so that peak memory is
the child's own and a row cannot warm another's caches. Times are wall-clock
medians after a warm-up run (the first-call costs are measured separately);
CPU times are given next to them, since other work on the machine slows
wall time but hardly CPU time. The load average before and after is recorded.

Usage::

    python benchmarks/run.py [--report] [--quick] [--results FILE] [--reports-dir DIR]
    vfm bench [--report] [--quick] ...
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
RESULTS = HERE / "results.json"
#: Runs of the baseline per suite (its median is the ratio's denominator).
BASELINE_REPEATS = 5

PAPER_GRID = 10
PAPER_DT = 2e-4
T_END = 4.0
FINE_GRID = 100
MEMORY_GRID = 200
SCALING_GRIDS = (10, 20, 40, 70, 100, 140, 200)
EIG_COMMAND = ("eig", "--case", "proposed", "--model", "fd", "--intervals", "200")
BODE_STATES = 400
BODE_POINTS = 1000
#: Grids of the implicit integrator's scaling study (fit over N >= IMPLICIT_FIT_FROM).
IMPLICIT_GRIDS = (10, 40, 100, 140, 200, 400, 700, 1000)
IMPLICIT_FIT_FROM = 100
#: RK4 above the scaling study's grids: short runs (the cost per step is constant in time), span [s].
RK4_SHORT_SPANS = {400: 0.05, 700: 0.02, 1000: 0.01}
SLOWEST_COMMAND = ("eig", "--case", "proposed", "--model", "fd", "--intervals", "2000", "--slowest", "20")
#: The accuracy study: the implicit integrator at the paper's step against small-step RK4.
ACCURACY_GRIDS = (10, 40, 160)
ACCURACY_CASES = ("open", "pid", "proposed")

#: Row keys, titles and targets (value, unit, "max" or "min").
ROWS = {
    "paper_grid": ("Case 3, paper grid (N = 10, dt = 2e-4 s, 4 s), simulate() end to end", 0.030, "s", "max"),
    "fine_grid": ("Case 3, N = 100, 4 s, stable dt", 3.0, "s", "max"),
    "baseline": ("the same 4 s at N = 10 against the baseline (Radau, rtol 1e-8)", 50.0, "x", "min"),
    "memory": ("peak memory, Case 3 at N = 200, 4 s, default sampling", 300.0, "MB", "max"),
    "eig": ("`vfm eig --case proposed --model fd --intervals 200`", 2.0, "s", "max"),
    "bode": ("Bode of a 400-state model at 1000 frequencies", 2.0, "s", "max"),
    "implicit_200": ("Case 3, 4 s, N = 200, implicit integrator (dt = 2e-4 s)", 0.3, "s", "max"),
    "implicit_1000": ("Case 3, 4 s, N = 1000, implicit integrator (dt = 2e-4 s)", 2.0, "s", "max"),
    "implicit_exponent": ("time per simulated second against N = 100..1000, implicit: fitted exponent", 1.2,
                          "exponent", "max"),
    "slowest_eig": ("slowest 20 eigenvalues of the Case 3 loop, N = 2000 (linear.eigen.slowest_eigenvalues)", 2.0,
                    "s", "max"),
    "sweep_local": ("sweep of the 200-run robustness study, 2 local workers (LocalCluster) against serial", 1.5,
                    "x", "min"),
    "sweep_cli": ("the same sweep on `dask scheduler` + 2 `dask worker` processes (--scheduler) against serial",
                  1.5, "x", "min"),
    "spillover_command": ("`vfm spillover` (the default study, cold numba cache), against the previous version",
                          90.0, "s", "max"),
    "report_command": ("`vfm report` into a new folder (cold numba cache), against the previous version",
                       180.0, "s", "max"),
}

_ONE_THREAD = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
               "NUMBA_NUM_THREADS": "1"}


# ------------------------------------------------------------------ children


def _maxrss_mb() -> float:
    """Peak resident set of this process [MB] since it started its interpreter.

    Linux's ``ru_maxrss`` survives ``exec`` and so includes the RSS of the
    parent at ``fork`` (a child of a large ``vfm report`` reported the
    parent's 335 MB); ``VmHWM`` of /proc/self/status belongs to the new
    address space. ``ru_maxrss`` remains the fallback elsewhere.
    """
    try:
        with open("/proc/self/status", encoding="ascii") as status:
            for line in status:
                if line.startswith("VmHWM:"):
                    return float(line.split()[1]) / 1024.0  # kB
    except OSError:
        pass
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # kB on Linux


def _child_simulate(spec: dict) -> dict:
    """Time simulate() end to end: first call, then ``repeats`` runs."""
    start = time.perf_counter()
    from vfm_analysis import paper, simulate

    import_s = time.perf_counter() - start
    p = paper()
    kwargs = dict(intervals=spec["intervals"], dt=spec.get("dt"), t_end=spec["t_end"], progress=False,
                  integrator=spec.get("integrator", "rk4"))
    first = None
    if spec.get("warmup", True):
        # A short run loads the compiled code: what remains is the runtime's own memory.
        simulate(spec["case"], p, **{**kwargs, "t_end": 50 * (spec.get("dt") or PAPER_DT)})
    else:
        t0 = time.perf_counter()
        simulate(spec["case"], p, **kwargs)
        first = time.perf_counter() - t0
    rss_start = _maxrss_mb()
    walls, cpus, kernels = [], [], []
    res = None
    for _ in range(spec["repeats"]):
        del res  # one result alive at a time, as for a user's single run
        t0, c0 = time.perf_counter(), time.process_time()
        res = simulate(spec["case"], p, **kwargs)
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
        kernels.append(res.wall_s)
    if spec.get("save"):
        np.savez(spec["save"], t=res.t, theta=res.theta, r=res.r, w_L=res.w_L)
    return {
        "import_s": import_s, "first_call_s": first, "walls_s": walls, "cpus_s": cpus,
        "kernel_walls_s": kernels, "steps": res.steps, "dt": res.dt, "status": res.status,
        "samples": int(res.t.size), "maxrss_before_run_mb": rss_start, "maxrss_mb": _maxrss_mb(),
    }


def _child_baseline(spec: dict) -> dict:
    sys.path.insert(0, str(HERE))
    import baseline

    from vfm_analysis import paper

    # The median of several runs, like the fast side: one run of the baseline carries the machine's noise.
    walls, cpus = [], []
    for _ in range(spec.get("repeats", BASELINE_REPEATS)):
        c0 = time.process_time()
        res = baseline.run("proposed", paper(), intervals=spec["intervals"], t_end=spec["t_end"])
        cpus.append(time.process_time() - c0)
        walls.append(res.wall_s)
    np.savez(spec["save"], t=res.t, theta=res.theta, r=res.r, w_L=res.w_L)
    return {"wall_s": float(np.median(walls)), "cpu_s": float(np.median(cpus)), "wall_runs_s": walls,
            "status": res.status, "nfev": res.nfev, "njev": res.njev}


def _child_bode(spec: dict) -> dict:
    from vfm_analysis import paper
    from vfm_analysis.linear import analysis

    intervals = BODE_STATES // 2 - 2  # states (theta, r, w_1..w_N) and their rates
    omega = analysis.default_omega(BODE_POINTS)
    analysis.bode_data("proposed", ("fd",), input="tau", output="theta", params=paper(), intervals=10,
                       omega=omega[:5])  # warm-up: imports, caches
    walls, cpus = [], []
    for _ in range(spec["repeats"]):
        t0, c0 = time.perf_counter(), time.process_time()
        (data,) = analysis.bode_data("proposed", ("fd",), input="tau", output="theta", params=paper(),
                                     intervals=intervals, omega=omega)
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    from vfm_analysis.linear import models

    states = len(models.second_order("proposed", "fd", paper(), intervals=intervals).states)
    return {"walls_s": walls, "cpus_s": cpus, "states": states, "intervals": intervals,
            "points": int(np.size(omega)), "api": "analysis.bode_data('proposed', ('fd',), input='tau', "
                                                   "output='theta', intervals=198, omega=default_omega(1000))"}


def _child_eig(spec: dict) -> dict:
    """The computation behind `vfm eig`, in process: imports and eigen_summary timed apart."""
    t0 = time.perf_counter()
    from vfm_analysis import paper
    from vfm_analysis.linear import analysis

    import_s = time.perf_counter() - t0
    analysis.eigen_summary("proposed", "fd", paper(), intervals=10)  # warm-up
    walls = []
    for _ in range(spec["repeats"]):
        t0 = time.perf_counter()
        analysis.eigen_summary("proposed", "fd", paper(), intervals=spec["intervals"])
        walls.append(time.perf_counter() - t0)
    return {"import_s": import_s, "walls_s": walls}


def _child_slowest(spec: dict) -> dict:
    """linear.eigen.slowest_eigenvalues in process: its own time, without the CLI's start-up."""
    from vfm_analysis import paper
    from vfm_analysis.linear import eigen

    eigen.slowest_eigenvalues("proposed", paper(), intervals=40, count=5)  # warm-up
    walls = []
    for _ in range(spec["repeats"]):
        t0 = time.perf_counter()
        s = eigen.slowest_eigenvalues("proposed", paper(), intervals=spec["intervals"], count=spec["count"])
        walls.append(time.perf_counter() - t0)
    return {"walls_s": walls, "residual": s.residual, "spectral_abscissa": s.spectral_abscissa}


def _reference_dt(params, n: int, sample_dt: float, fraction: float, cap: float) -> float:
    """The largest step sample_dt / m (m integer) at most ``fraction`` of RK4's bound and at most ``cap``.

    Steps dividing the sampling interval put the samples of every run at the same times.
    """
    import math

    from vfm_analysis.simulation.stability import stable_dt

    m = max(1, math.ceil(sample_dt / min(cap, fraction * stable_dt(params, n))))
    return sample_dt / m


def _child_accuracy(spec: dict) -> dict:
    """The implicit integrator at the paper's step against small-step RK4, 4 s, every case.

    The reference: RK4 at a quarter of its bound and at most 2.5e-5 s (1/8 of the paper's step);
    also RK4 at half its bound and at most the paper's 2e-4 s (the step a user would take) against
    the same reference, with the walls. The sample times of all runs coincide (steps dividing the
    1 ms sampling interval).
    """
    from vfm_analysis import paper, simulate

    p = paper()
    n = spec["intervals"]
    out = []
    for case in spec["cases"]:
        ref_dt = _reference_dt(p, n, 1e-3, 0.25, PAPER_DT / 8)
        rk4_dt = _reference_dt(p, n, 1e-3, 0.5, PAPER_DT)
        ref = simulate(case, p, intervals=n, dt=ref_dt, progress=False)
        rk4 = simulate(case, p, intervals=n, dt=rk4_dt, progress=False) if rk4_dt != ref_dt else ref
        imp = simulate(case, p, intervals=n, integrator="implicit", progress=False)
        entry = {"case": case, "intervals": n, "reference_dt": ref_dt, "rk4_dt": rk4_dt, "implicit_dt": imp.dt,
                 "status": [ref.status, rk4.status, imp.status], "rk4_wall_s": rk4.wall_s,
                 "implicit_wall_s": imp.wall_s, "implicit": {}, "rk4": {}}
        for name in ("theta", "r", "w_L"):
            r = getattr(ref, name)
            scale = float(np.ptp(r))
            for key, run in (("implicit", imp), ("rk4", rk4)):
                d = float(np.max(np.abs(getattr(run, name) - r)))
                entry[key][name] = {"max_abs": d, "relative_to_range": d / scale if scale > 0 else None}
        out.append(entry)
    return {"runs": out}


_CHILDREN = {"simulate": _child_simulate, "baseline": _child_baseline, "bode": _child_bode, "eig": _child_eig,
             "slowest": _child_slowest, "accuracy": _child_accuracy}


def _run_child(task: str, spec: dict, *, env: dict | None = None, timeout: float = 1800) -> dict:
    """Run one measurement in a fresh one-thread interpreter; returns its JSON answer."""
    full_env = dict(os.environ)
    full_env.update(_ONE_THREAD)
    full_env.update(env or {})
    proc = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--child", task, json.dumps(spec)],
                          capture_output=True, text=True, env=full_env, timeout=timeout)
    if proc.returncode != 0:
        tail = (proc.stderr.strip().splitlines() or ["no output"])[-1]
        raise RuntimeError(f"benchmark child {task} failed: {tail}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


# ------------------------------------------------------------------ rows


def _stats(values) -> dict:
    a = np.asarray(values, dtype=float)
    return {"median": float(np.median(a)), "min": float(a.min()), "max": float(a.max()), "n": int(a.size)}


def _row(key: str, measured: float | None, *, ratio: float | None = None, details: dict | None = None,
         note: str = "") -> dict:
    title, target, unit, sense = ROWS[key]
    if measured is None:
        ok = None
    else:
        ok = bool(measured <= target) if sense == "max" else bool(measured >= target)
    return {"key": key, "title": title, "measured": measured, "unit": unit, "target": target,
            "sense": sense, "ratio_to_baseline": ratio, "ok": ok, "note": note, "details": details or {}}


def _log(progress: bool, text: str) -> None:
    if progress:
        print(text, file=sys.stderr, flush=True)


def scaling_study(grids=SCALING_GRIDS, *, progress=True, quick=False) -> dict:
    """Case 3 for 4 s on each grid (stable dt, default sampling): time and peak memory."""
    runs = []
    for n in grids:
        repeats = 20 if n == PAPER_GRID else (3 if n <= FINE_GRID else 1)
        if quick:
            repeats = min(repeats, 3 if n == PAPER_GRID else 1)
        _log(progress, f"  scaling: N = {n}, {repeats} run(s) of 4 s ...")
        spec = {"case": "proposed", "intervals": n, "t_end": T_END, "repeats": repeats}
        if n == PAPER_GRID:
            spec["dt"] = PAPER_DT
            spec["save"] = str(Path(tempfile.gettempdir()) / f"vfm_bench_fast_{os.getpid()}.npz")
        out = _run_child("simulate", spec)
        out.update(intervals=n, wall=_stats(out["walls_s"]), cpu=_stats(out["cpus_s"]),
                   kernel=_stats(out["kernel_walls_s"]), save=spec.get("save"))
        out["time_per_simulated_second_s"] = out["wall"]["median"] / T_END
        out["time_per_step_us"] = out["kernel"]["median"] / out["steps"] * 1e6
        runs.append(out)
    sizes = np.array([r["intervals"] for r in runs], dtype=float)
    per_second = np.array([r["time_per_simulated_second_s"] for r in runs])
    per_step = np.array([r["time_per_step_us"] for r in runs])
    memory = np.array([r["maxrss_mb"] for r in runs])
    fine = sizes >= 40  # the asymptotic range: fixed costs no longer dominate

    def slope(y, mask):
        mask = mask & (y > 0)  # a memory increase below the RSS resolution can be 0
        return float(np.polyfit(np.log(sizes[mask]), np.log(y[mask]), 1)[0]) if mask.sum() >= 2 else None

    # One step = a fixed cost + a cost per node: least squares of time per step = a + b N.
    a, b = np.linalg.lstsq(np.column_stack([np.ones_like(sizes), sizes]), per_step, rcond=None)[0]
    residual = float(np.max(np.abs(a + b * sizes - per_step) / per_step))
    return {
        "runs": runs,
        "per_step_fixed_us": float(a),
        "per_step_per_node_ns": float(b * 1e3),
        "per_step_linear_fit_max_rel_residual": residual,
        "exponent_time_per_simulated_second": slope(per_second, fine),
        "exponent_time_per_simulated_second_all": slope(per_second, np.ones_like(fine)),
        "exponent_time_per_step": slope(per_step, fine),
        "exponent_steps": slope(np.array([r["steps"] for r in runs], dtype=float), fine),
        "exponent_memory_above_runtime": slope(memory - np.array([r["maxrss_before_run_mb"] for r in runs]), fine),
        "fit_range": "N >= 40",
        "fit_from": 40,
    }


def _fit_exponent(sizes, values) -> float | None:
    sizes = np.asarray(sizes, dtype=float)
    values = np.asarray(values, dtype=float)
    ok = values > 0
    return float(np.polyfit(np.log(sizes[ok]), np.log(values[ok]), 1)[0]) if ok.sum() >= 2 else None


def integrator_study(rk4_runs, *, progress=True, quick=False) -> dict:
    """Case 3 time per simulated second against N for both integrators, measured in the same suite.

    The implicit integrator runs the whole 4 s on every grid of :data:`IMPLICIT_GRIDS`. RK4 reuses
    the scaling study's 4 s runs (N <= 200) and adds short runs above (:data:`RK4_SHORT_SPANS`: at
    N = 1000 the 4 s would take about 20 minutes; its cost per step is constant in time, so the cost
    per simulated second of a short run is that of the whole). Exponents: least squares on log-log
    over N >= :data:`IMPLICIT_FIT_FROM`.
    """
    implicit = []
    for n in IMPLICIT_GRIDS:
        repeats = 1 if quick else (5 if n <= 200 else 3)
        _log(progress, f"  implicit: N = {n}, {repeats} run(s) of 4 s ...")
        out = _run_child("simulate", {"case": "proposed", "intervals": n, "t_end": T_END, "repeats": repeats,
                                      "integrator": "implicit"})
        out.update(intervals=n, wall=_stats(out["walls_s"]), cpu=_stats(out["cpus_s"]),
                   kernel=_stats(out["kernel_walls_s"]), span_s=T_END)
        out["time_per_simulated_second_s"] = out["wall"]["median"] / T_END
        out["time_per_step_us"] = out["kernel"]["median"] / out["steps"] * 1e6
        implicit.append(out)
    rk4 = [dict(r, span_s=T_END) for r in rk4_runs]
    for n, span in RK4_SHORT_SPANS.items():
        _log(progress, f"  rk4: N = {n}, one run of {span:g} s ...")
        out = _run_child("simulate", {"case": "proposed", "intervals": n, "t_end": span, "repeats": 1})
        out.update(intervals=n, wall=_stats(out["walls_s"]), cpu=_stats(out["cpus_s"]),
                   kernel=_stats(out["kernel_walls_s"]), span_s=span)
        out["time_per_simulated_second_s"] = out["wall"]["median"] / span
        out["time_per_step_us"] = out["kernel"]["median"] / out["steps"] * 1e6
        rk4.append(out)

    def exponent(runs):
        fit = [r for r in runs if r["intervals"] >= IMPLICIT_FIT_FROM]
        return _fit_exponent([r["intervals"] for r in fit], [r["time_per_simulated_second_s"] for r in fit])

    by_rk4 = {r["intervals"]: r for r in rk4}
    ratios = {str(r["intervals"]): by_rk4[r["intervals"]]["time_per_simulated_second_s"]
              / r["time_per_simulated_second_s"] for r in implicit if r["intervals"] in by_rk4}
    for r in implicit + rk4:
        r.pop("save", None)
    return {"implicit": implicit, "rk4": rk4, "fit_from": IMPLICIT_FIT_FROM,
            "exponent_implicit": exponent(implicit), "exponent_rk4": exponent(rk4),
            "speedup_per_simulated_second": ratios,
            "newton_note": "implicit midpoint, simplified Newton on the bordered banded system, dt = 2e-4 s"}


def accuracy_study(*, progress=True, quick=False) -> dict:
    """The implicit integrator against small-step RK4 on the three cases at N = 10, 40, 160 (4 s)."""
    runs = []
    for n in ACCURACY_GRIDS[:2] if quick else ACCURACY_GRIDS:
        _log(progress, f"  accuracy: N = {n}, three cases, implicit and RK4 against RK4 at a quarter of its bound ...")
        runs += _run_child("accuracy", {"intervals": n, "cases": list(ACCURACY_CASES)})["runs"]
    return {"runs": runs,
            "reference": "RK4 at the largest step dividing 1 ms below a quarter of its bound and 2.5e-5 s",
            "rk4_step": "RK4 at the largest step dividing 1 ms below half its bound and 2e-4 s"}


def slowest_row(*, progress=True, repeats=3) -> dict:
    why = _linear_available()
    if why is not None:
        return _row("slowest_eig", None, note=f"not available yet ({why})")
    _log(progress, f"  vfm {' '.join(SLOWEST_COMMAND)} x {repeats} ...")
    env = dict(os.environ)
    env.update(_ONE_THREAD)
    walls = []
    for _ in range(repeats + 1):  # the first run warms the disk cache
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "vfm_analysis", *SLOWEST_COMMAND], capture_output=True,
                              text=True, env=env)
        walls.append(time.perf_counter() - t0)
        if proc.returncode != 0:
            tail = (proc.stderr.strip().splitlines() or ["no output"])[-1]
            return _row("slowest_eig", None, note=f"failed (vfm eig exited {proc.returncode}: {tail})")
    lines = [ln for ln in proc.stdout.splitlines() if ln and not ln.startswith("#")]
    inner = _run_child("slowest", {"repeats": repeats, "intervals": 2000, "count": 20})
    # The row is the computation (the "dense: minutes" is the eigenproblem); the whole command,
    # whose start-up alone is about a second (see the eig row), is given next to it.
    return _row("slowest_eig", _stats(inner["walls_s"])["median"], details={
        "wall": _stats(inner["walls_s"]), "command_wall": _stats(walls[1:]), "eigenvalues": len(lines),
        "command": "vfm " + " ".join(SLOWEST_COMMAND),
        "includes": "the command's interpreter start-up and imports", "slowest_eigenvalues_s": _stats(inner["walls_s"])["median"],
        "residual": inner["residual"], "spectral_abscissa": inner["spectral_abscissa"],
        "dense_reference": "the dense eigenproblem of the 4008-state A (LAPACK, O(N^3)) is what `vfm eig` "
                           "without --slowest solves"})


def first_call_costs(*, progress=True) -> dict:
    """Import and first-call (compilation or cache load) costs of the paper-grid run."""
    _log(progress, "  first call: cold numba cache (compiles) ...")
    with tempfile.TemporaryDirectory(prefix="vfm_numba_cold_") as cache:
        cold = _run_child("simulate", {"case": "proposed", "intervals": PAPER_GRID, "dt": PAPER_DT,
                                       "t_end": T_END, "repeats": 3, "warmup": False},
                          env={"NUMBA_CACHE_DIR": cache})
    _log(progress, "  first call: warm numba cache (loads) ...")
    warm = _run_child("simulate", {"case": "proposed", "intervals": PAPER_GRID, "dt": PAPER_DT,
                                   "t_end": T_END, "repeats": 3, "warmup": False})
    steady = float(np.median(warm["walls_s"]))
    return {
        "import_s": warm["import_s"],
        "cold_first_call_s": cold["first_call_s"],
        "cold_compile_s": cold["first_call_s"] - float(np.median(cold["walls_s"])),
        "warm_first_call_s": warm["first_call_s"],
        "warm_cache_load_s": warm["first_call_s"] - steady,
        "steady_s": steady,
        "cache": "numba cache=True, in vfm_analysis/__pycache__ (NUMBA_CACHE_DIR moves it)",
    }


def _linear_available() -> str | None:
    """None if vfm_analysis.linear.models and `vfm eig` are importable, else why not."""
    try:
        import importlib

        importlib.import_module("vfm_analysis.linear.models")
        importlib.import_module("vfm_analysis.linear.analysis")
        importlib.import_module("vfm_analysis.cli.linear")
    except Exception as exc:  # an engineer's work in progress: say why, do not fail the suite
        return f"{type(exc).__name__}: {exc}"
    return None


def eig_row(*, progress=True, repeats=3) -> dict:
    why = _linear_available()
    if why is not None:
        return _row("eig", None, note=f"not available yet ({why})")
    _log(progress, f"  vfm {' '.join(EIG_COMMAND)} x {repeats} ...")
    env = dict(os.environ)
    env.update(_ONE_THREAD)
    walls, cpus = [], []
    for _ in range(repeats + 1):  # the first run warms the disk cache and numba's
        t0 = time.perf_counter()
        before = os.times()
        proc = subprocess.run([sys.executable, "-m", "vfm_analysis", *EIG_COMMAND], capture_output=True,
                              text=True, env=env)
        after = os.times()
        walls.append(time.perf_counter() - t0)
        cpus.append((after.children_user - before.children_user) + (after.children_system - before.children_system))
        if proc.returncode != 0:
            tail = (proc.stderr.strip().splitlines() or ["no output"])[-1]
            return _row("eig", None, note=f"not available yet (vfm eig exited {proc.returncode}: {tail})")
    lines = [ln for ln in proc.stdout.splitlines() if ln and not ln.startswith("#")]
    wall = _stats(walls[1:])
    # Where the time goes: the CLI's start-up (every subcommand's module is imported to build the
    # parser) and the computation itself.
    startup = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "vfm_analysis", "--version"], capture_output=True, env=env)
        startup.append(time.perf_counter() - t0)
    inner = _run_child("eig", {"repeats": repeats, "intervals": int(EIG_COMMAND[-1])})
    return _row("eig", wall["median"], details={
        "wall": wall, "cpu": _stats(cpus[1:]), "eigenvalues": len(lines), "command": "vfm " + " ".join(EIG_COMMAND),
        "includes": "interpreter start-up and imports",
        "startup_s": _stats(startup)["median"], "import_analysis_s": inner["import_s"],
        "eigen_summary_s": _stats(inner["walls_s"])["median"]})


def bode_row(*, progress=True, repeats=3) -> dict:
    why = _linear_available()
    if why is not None:
        return _row("bode", None, note=f"not available yet ({why})")
    _log(progress, f"  Bode, {BODE_STATES} states, {BODE_POINTS} frequencies x {repeats} ...")
    try:
        out = _run_child("bode", {"repeats": repeats})
    except RuntimeError as exc:
        return _row("bode", None, note=f"not available yet ({exc})")
    wall = _stats(out["walls_s"])
    return _row("bode", wall["median"], details={"wall": wall, "cpu": _stats(out["cpus_s"]), **out})


def run_all(*, progress: bool = True, quick: bool = False) -> dict:
    """Every row, the first-call costs and the scaling study, as a JSON-ready dict."""
    load_before = os.getloadavg()
    started = time.perf_counter()
    _log(progress, "vfm bench: scaling study (also the paper-grid, N = 100 and N = 200 rows)")
    scaling = scaling_study(progress=progress, quick=quick)
    by_n = {r["intervals"]: r for r in scaling["runs"]}
    paper_run = by_n[PAPER_GRID]
    fine_run = by_n[FINE_GRID]
    memory_run = by_n[MEMORY_GRID]
    first = first_call_costs(progress=progress)

    _log(progress, "  baseline: Radau, rtol 1e-8, N = 10, 4 s (tens of seconds) ...")
    save = str(Path(tempfile.gettempdir()) / f"vfm_bench_baseline_{os.getpid()}.npz")
    base = _run_child("baseline", {"intervals": PAPER_GRID, "t_end": T_END, "save": save})
    fast_arrays = np.load(paper_run["save"])
    slow_arrays = np.load(save)
    diffs = {name: float(np.max(np.abs(fast_arrays[name] - slow_arrays[name]))) for name in ("theta", "r", "w_L")}
    scales = {name: float(np.max(np.abs(slow_arrays[name]))) for name in ("theta", "r", "w_L")}
    for path in (paper_run["save"], save):
        Path(path).unlink(missing_ok=True)
    fast_s = paper_run["wall"]["median"]
    ratio = base["wall_s"] / fast_s

    rows = [
        _row("paper_grid", fast_s, ratio=ratio,
             details={"wall": paper_run["wall"], "cpu": paper_run["cpu"], "kernel": paper_run["kernel"],
                      "steps": paper_run["steps"], "dt": paper_run["dt"], "samples": paper_run["samples"]}),
        _row("fine_grid", fine_run["wall"]["median"],
             details={"wall": fine_run["wall"], "cpu": fine_run["cpu"], "kernel": fine_run["kernel"],
                      "steps": fine_run["steps"], "dt": fine_run["dt"]}),
        _row("baseline", ratio,
             details={"baseline_wall_s": base["wall_s"], "baseline_cpu_s": base["cpu_s"], "baseline_nfev": base["nfev"],
                      "baseline_njev": base["njev"], "baseline_status": base["status"], "fast_wall_s": fast_s,
                      "baseline_wall_runs_s": base["wall_runs_s"],
                      "cpu_ratio": base["cpu_s"] / paper_run["cpu"]["median"],
                      "max_abs_difference": diffs, "max_abs_value": scales}),
        _row("memory", memory_run["maxrss_mb"],
             details={"maxrss_mb": memory_run["maxrss_mb"],
                      "maxrss_before_run_mb": memory_run["maxrss_before_run_mb"],
                      "samples": memory_run["samples"], "steps": memory_run["steps"], "dt": memory_run["dt"],
                      "wall": memory_run["wall"],
                      "measure": "VmHWM (peak RSS) of the whole child process (interpreter, numpy, scipy, numba and "
                                 "its loaded code included), after a short warm-up run"}),
        eig_row(progress=progress),
        bode_row(progress=progress),
    ]
    _log(progress, "vfm bench: the implicit integrator against RK4, side by side")
    integrators = integrator_study(scaling["runs"], progress=progress, quick=quick)
    imp = {r["intervals"]: r for r in integrators["implicit"]}
    rk4 = {r["intervals"]: r for r in integrators["rk4"]}
    for n in (200, 1000):
        run = imp[n]
        rk4_4s = rk4[n]["time_per_simulated_second_s"] * T_END
        rows.append(_row(f"implicit_{n}", run["wall"]["median"], details={
            "wall": run["wall"], "cpu": run["cpu"], "kernel": run["kernel"], "steps": run["steps"], "dt": run["dt"],
            "rk4_4s_s": rk4_4s, "rk4_measured_span_s": rk4[n]["span_s"], "rk4_dt": rk4[n]["dt"],
            "speedup_vs_rk4": rk4_4s / run["wall"]["median"]}))
    rows.append(_row("implicit_exponent", integrators["exponent_implicit"], details={
        "rk4_exponent": integrators["exponent_rk4"], "fit_from": integrators["fit_from"]}))
    rows.append(slowest_row(progress=progress))
    accuracy = accuracy_study(progress=progress, quick=quick)
    rows.extend(sweep_rows(progress=progress, quick=quick))
    rows.extend(command_rows(progress=progress, quick=quick))
    return {
        "generated": datetime.now(UTC).isoformat(timespec="seconds"),
        "command": "vfm bench" + (" --quick" if quick else ""),
        "environment": environment(load_before),
        "rows": rows,
        "first_call": first,
        "scaling": scaling,
        "integrators": integrators,
        "accuracy": accuracy,
        "total_wall_s": time.perf_counter() - started,
    }


def sweep_rows(*, progress: bool = True, quick: bool = False) -> list[dict]:
    """The speed-up of the robustness sweep on 2 dask workers, local and command-line, against serial."""
    import importlib.util

    _log(progress, "vfm bench: the 200-run robustness sweep, serial against 2 dask workers (local, command line)")
    spec = importlib.util.spec_from_file_location("vfm_bench_sweep_speedup", HERE / "sweep_speedup.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    try:
        m = module.measure(workers=2, repeats=1 if quick else 5, log=(lambda s: _log(progress, s)))
    except (ImportError, OSError) as exc:  # no dask here: the rows say so
        note = f"not measured: {exc}"
        return [_row("sweep_local", None, note=note), _row("sweep_cli", None, note=note)]
    rows = []
    for key, kind in (("sweep_local", "local"), ("sweep_cli", "cli")):
        extra = {"worker_warm_up_s": m["cli_worker_warm_up_s"]} if kind == "cli" else {}
        rows.append(_row(key, m["speedup"][kind], details={
            "serial_wall_s": m["wall_s"]["serial"], "dask_wall_s": m["wall_s"][kind],
            "serial_median_s": m["median_s"]["serial"], "dask_median_s": m["median_s"][kind],
            "tables_identical": m["tables_identical"][kind], "runs": m["runs"], "workers": m["workers"],
            "repeats": m["repeats"], **extra}))
    return rows


def command_rows(*, progress: bool = True, quick: bool = False) -> list[dict]:
    """``vfm spillover`` and ``vfm report`` against the previous version, in this run (benchmarks/commands.py).

    ``quick`` measures ``vfm spillover`` only (the report takes many minutes per version).
    """
    import importlib.util

    _log(progress, "vfm bench: vfm spillover and vfm report, the previous version against this one")
    spec = importlib.util.spec_from_file_location("vfm_bench_commands", HERE / "commands.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    names = ("spillover",) if quick else ("spillover", "report")
    try:
        measured = module.measure(names, log=(lambda s: _log(progress, s)))
    except (OSError, RuntimeError, subprocess.CalledProcessError) as exc:
        note = f"not measured: {exc}"
        return [_row("spillover_command", None, note=note), _row("report_command", None, note=note)]
    rows = []
    for key, name in (("spillover_command", "spillover"), ("report_command", "report")):
        if name not in measured:
            rows.append(_row(key, None, note="not measured with --quick"))
            continue
        m = measured[name]
        rows.append(_row(key, m["wall_s"], ratio=m["speedup"], details={
            "wall": _stats([m["wall_s"]]), "cpu": _stats([m["cpu_s"]]),
            "previous_wall_s": m["previous_wall_s"], "previous_cpu_s": m["previous_cpu_s"],
            "cpu_ratio": m["cpu_ratio"], "outputs_identical": m["identical"], "compared": m["compared"],
            "reference": m["reference"], "cores": m["workers"]}))
    return rows


def merge_rows(results: dict, rows: list[dict], *, load_before) -> dict:
    """``results`` with ``rows`` in place of its rows of the same keys (appended otherwise), in the order of
    :data:`ROWS`; when and under which load they were measured goes to ``results["rows_updated"]``."""
    merged = {r["key"]: r for r in results.get("rows", [])}
    merged.update({r["key"]: r for r in rows})
    order = list(ROWS)
    out = dict(results)
    out["rows"] = sorted(merged.values(), key=lambda r: order.index(r["key"]) if r["key"] in order else len(order))
    updates = dict(results.get("rows_updated", {}))
    stamp = {"generated": datetime.now(UTC).isoformat(timespec="seconds"),
             "load_average_before": list(load_before), "load_average_after": list(os.getloadavg())}
    updates.update({r["key"]: stamp for r in rows})
    out["rows_updated"] = updates
    return out


def environment(load_before) -> dict:
    import numba
    import scipy

    cpu = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "python": platform.python_version(), "numpy": np.__version__, "scipy": scipy.__version__,
        "numba": numba.__version__, "cpu": cpu, "cores": os.cpu_count(), "platform": platform.platform(),
        "threads_per_measurement": 1, "openblas_coretype": os.environ.get("OPENBLAS_CORETYPE"),
        "load_average_before": list(load_before), "load_average_after": list(os.getloadavg()),
    }


# ------------------------------------------------------------------ output


def format_table(results: dict) -> str:
    header = ("benchmark", "measured (median)", "target", "vs baseline", "met")
    rows = [header, *table_rows(results)]
    widths = [max(len(r[i]) for r in rows) for i in range(len(header))]
    lines = ["  ".join(cell.ljust(w) for cell, w in zip(r, widths)).rstrip() for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    f = results["first_call"]
    env = results["environment"]
    lines.append("")
    lines.append(f"first call: import {f['import_s']:.2f} s; compile (cold cache) {f['cold_compile_s']:.1f} s; "
                 f"cache load (warm) {f['warm_cache_load_s']:.2f} s")
    s = results["scaling"]
    exp = {key: "n/a" if s[key] is None else f"{s[key]:.2f}"
           for key in ("exponent_time_per_simulated_second", "exponent_time_per_step")}
    lines.append(f"scaling ({s['fit_range']}): time per simulated second ~ N^{exp['exponent_time_per_simulated_second']}, "
                 f"time per step ~ N^{exp['exponent_time_per_step']}; one step = {s['per_step_fixed_us']:.2f} us "
                 f"+ {s['per_step_per_node_ns']:.1f} ns x N")
    lines.append(f"load average before/after: {env['load_average_before'][0]:.2f} / "
                 f"{env['load_average_after'][0]:.2f} on {env['cores']} cores")
    return "\n".join(lines)


def write_results(results: dict, path: Path = RESULTS) -> Path:
    """Write the JSON atomically (the format lives in :mod:`vfm_analysis.results.benchmarks`)."""
    return _results_format().write_results(results, path)


def table_rows(results: dict) -> list[tuple[str, str, str, str, str]]:
    """(benchmark, measured, target, vs baseline, met) strings for each row."""
    return _results_format().table_rows(results)


def _results_format():
    from vfm_analysis.results import benchmarks

    return benchmarks


def build_parser(parser: argparse.ArgumentParser | None = None) -> argparse.ArgumentParser:
    parser = parser or argparse.ArgumentParser(prog="benchmarks/run.py", description=__doc__.split("\n\n")[0])
    parser.add_argument("--report", action="store_true",
                        help="also regenerate reports/performance.md and its figures")
    parser.add_argument("--quick", action="store_true",
                        help="fewer repeats (a smoke run; the committed results use the full suite)")
    parser.add_argument("--results", type=Path, default=RESULTS, metavar="FILE",
                        help=f"where to write the JSON (default {RESULTS.relative_to(ROOT)})")
    parser.add_argument("--reports-dir", type=Path, default=ROOT / "reports", metavar="DIR",
                        help="reports directory for --report (default reports/)")
    parser.add_argument("--commands", action="store_true",
                        help="measure only the rows spillover_command and report_command (many minutes) and put "
                             "them into the existing results file, whose other rows are kept")
    return parser


def run(args) -> int:
    """Run the suite as parsed by :func:`build_parser`; returns the exit code."""
    if args.report and not Path(args.reports_dir).is_dir():
        raise ValueError(f"--reports-dir {args.reports_dir} is not a directory")
    if not Path(args.results).parent.is_dir():
        raise ValueError(f"--results {args.results}: directory {Path(args.results).parent} does not exist")
    if getattr(args, "commands", False):
        results = merge_rows(_results_format().read_results(args.results),
                             command_rows(progress=True, quick=args.quick), load_before=os.getloadavg())
    else:
        results = run_all(progress=True, quick=args.quick)
    print(format_table(results))
    print(f"wrote {write_results(results, args.results)}")
    if args.report:
        import matplotlib

        matplotlib.use("Agg")  # files only, never a window
        from vfm_analysis.reporting import performance

        print(f"wrote {performance.render_report(results, args.reports_dir)}")
    return 0


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--child"]:
        print(json.dumps(_CHILDREN[argv[1]](json.loads(argv[2]))))
        return 0
    return run(build_parser().parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
