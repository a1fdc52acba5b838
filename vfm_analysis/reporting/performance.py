"""Report: speed and memory of the simulator, the targets of the performance issue.

``write(reports_dir)`` renders ``performance.md`` and ``figures/performance/*.png``
from the numbers stored in ``benchmarks/results.json``
(:mod:`vfm_analysis.results.benchmarks`); ``write(reports_dir, full=True,
measure=...)`` from a new run of the suite of ``benchmarks/run.py`` (the rows of
the issue, the first-call costs and the scaling study in N).
``vfm bench --report`` measures again;
:func:`render_report` writes the report from results already measured.

The suite lives in the source checkout (``benchmarks/`` next to the package),
not in the installed package: it needs the baseline of ``benchmarks/baseline.py``.

Examples
--------
>>> text = render(example_results())
>>> text.splitlines()[0]
'# Performance of the simulator'
"""

from __future__ import annotations

import sys
from pathlib import Path

from vfm_analysis.results.benchmarks import RESULTS_NAME, read_results, table_rows

__all__ = ["write", "render", "render_report", "benchmarks_dir", "example_results",
           "REPORT_NAME", "FIGURE_DIR", "REGENERATE"]

REPORT_NAME = "performance.md"
FIGURE_DIR = Path("figures") / "performance"
REGENERATE = "vfm bench --report"


def benchmarks_dir() -> Path:
    """``benchmarks/`` of the source checkout this package runs from.

    Returns
    -------
    Path
        The directory (it exists only in a source checkout).
    """
    return Path(__file__).resolve().parents[2] / "benchmarks"


def write(reports_dir, *, progress: bool = True, full: bool = False, measure=None) -> Path:
    """Write the report from ``benchmarks/results.json``, or from a new measurement if ``full``.

    ``vfm report`` reuses the stored measurements; ``vfm report --full`` and
    ``vfm bench --report`` measure again. This module does not run the suite
    (it lives in ``benchmarks/``, outside the package): with ``full``, the
    caller passes ``measure``, a function ``measure(progress) -> results``
    that runs it and stores the results where it decides
    (:func:`vfm_analysis.cli.bench.measure_for`).

    Parameters
    ----------
    reports_dir : str or Path
        Where ``performance.md`` and its figures are written.
    progress : bool, optional
        Say on stderr what is done (default True).
    full : bool, optional
        Measure again with ``measure`` (default False: the stored results).
    measure : callable, optional
        ``measure(progress) -> results``, needed with ``full``.

    Returns
    -------
    Path
        The report written.

    Raises
    ------
    ValueError
        With ``full`` and no ``measure``, or without ``full`` when the stored
        results are missing or unreadable.
    """
    if full:
        if measure is None:
            raise ValueError("full=True needs measure, the benchmark suite to run (vfm report --full provides it)")
        return render_report(measure(progress), reports_dir)
    stored = benchmarks_dir() / RESULTS_NAME
    if not stored.is_file():
        raise ValueError(f"{stored} not found: measure with vfm bench (or vfm report --full)")
    results = read_results(stored)
    if progress:
        print(f"performance: reusing {stored} (vfm report --full measures again)", file=sys.stderr)
    return render_report(results, reports_dir)


def _baseline_runs(base: dict) -> str:
    runs = base.get("baseline_wall_runs_s")
    if not runs:
        return "one run"
    return f"{len(runs)} runs ({', '.join(_fmt_s(r) for r in runs)})"


def render_report(results: dict, reports_dir) -> Path:
    """Draw the figures and write ``performance.md`` from measured ``results``.

    Parameters
    ----------
    results : dict
        The benchmark results (:func:`vfm_analysis.results.benchmarks.read_results`).
    reports_dir : str or Path
        Where the report and ``figures/performance/`` are written.

    Returns
    -------
    Path
        The report written.
    """
    from vfm_analysis.results import files

    reports_dir = Path(reports_dir)
    fig_dir = reports_dir / FIGURE_DIR
    fig_dir.mkdir(parents=True, exist_ok=True)
    _figures(results, fig_dir)
    return files.write_text_atomic(reports_dir / REPORT_NAME, render(results))


def _figures(results: dict, fig_dir: Path) -> list[Path]:
    import matplotlib.pyplot as plt

    from vfm_analysis.plotting import memory_scaling, time_scaling
    from vfm_analysis.reporting.figures import save_figure

    s = results["scaling"]
    runs = s["runs"]
    sizes = [r["intervals"] for r in runs]
    memory_row = next(r for r in results["rows"] if r["key"] == "memory")
    fig, axes = plt.subplots(1, 3, figsize=(15.5, 4.2))
    fit_from = s.get("fit_from")
    time_scaling(sizes, [r["wall"]["median"] / 4.0 for r in runs], label="wall (median)",
                 extra={"CPU (median)": [r["cpu"]["median"] / 4.0 for r in runs]},
                 exponent=s["exponent_time_per_simulated_second"], fit_from=fit_from, ax=axes[0])
    axes[0].set_title("Case 3, 4 s at the stable dt: cost per simulated second")
    a, b = s["per_step_fixed_us"] * 1e-6, s["per_step_per_node_ns"] * 1e-9
    time_scaling(sizes, [r["time_per_step_us"] * 1e-6 for r in runs], label="kernel time per RK4 step",
                 exponent=s["exponent_time_per_step"], fit_from=fit_from,
                 model=(f"{a * 1e6:.2f} us + {b * 1e9:.1f} ns x N", [a + b * n for n in sizes]),
                 ylabel="time per step [s]", ax=axes[1])
    axes[1].set_title("cost of one step (O(N) expected)")
    memory_scaling(sizes, [r["maxrss_mb"] for r in runs], runtime_mb=[r["maxrss_before_run_mb"] for r in runs],
                   limit_mb=memory_row["target"], ax=axes[2])
    axes[2].set_title("peak memory, 4 s at 1000 samples/s")
    fig.tight_layout()
    path = fig_dir / "scaling.png"
    save_figure(fig, path, dpi=110, previous=path)
    paths = [path]
    integrators = results.get("integrators")
    if integrators:
        fig, ax = plt.subplots(figsize=(7.5, 4.8))
        fit_from = integrators["fit_from"]
        for key, label, color in (("rk4", "RK4 at its stable step", "C0"),
                                  ("implicit", "implicit midpoint, dt = 2e-4 s", "C1")):
            runs = integrators[key]
            time_scaling([r["intervals"] for r in runs], [r["time_per_simulated_second_s"] for r in runs],
                         label=label, exponent=integrators[f"exponent_{key}"], fit_from=fit_from,
                         color=color, ax=ax)
        ax.set_title(f"Case 3: wall time per simulated second (fits over N >= {fit_from})")
        fig.tight_layout()
        path = fig_dir / "integrators.png"
        save_figure(fig, path, dpi=110, previous=path)
        paths.append(path)
    return paths


def _exp(value) -> str:
    return "n/a" if value is None else f"{value:.2f}"


def _fmt_s(value: float) -> str:
    if value < 1e-3:
        return f"{value * 1e6:.0f} us"
    if value < 1:
        return f"{value * 1e3:.1f} ms"
    return f"{value:.2f} s"


def render(results: dict) -> str:
    """The Markdown text of the report.

    Parameters
    ----------
    results : dict
        The benchmark results.

    Returns
    -------
    str
        The report's Markdown.
    """
    bench_rows = _table_rows(results)
    env = results["environment"]
    first = results["first_call"]
    s = results["scaling"]
    by_key = {r["key"]: r for r in results["rows"]}
    base = by_key["baseline"]["details"]
    lines = [
        "# Performance of the simulator",
        "",
        f"Regenerate with `{REGENERATE}` (or `vfm report`); the numbers are in `benchmarks/results.json`, "
        f"written by `vfm bench` (`python benchmarks/run.py`). Measured {results['generated']} "
        f"with `{results['command']}`.",
        "",
        "Every measurement runs in a fresh child process limited to one thread (one core of the "
        f"{env['cores']}-core machine: {env['cpu']}; Python {env['python']}, numpy {env['numpy']}, "
        f"numba {env['numba']}). Times are medians of several runs of `simulate()` end to end (argument "
        "checks, the compiled time stepping, the observables: voltage, energy, Lyapunov function, and the "
        "result object), after one warm-up run; first-call costs are below. CPU time is given next to "
        "the wall time: other work on the machine stretches the wall time but hardly the CPU time. "
        f"Load average (1 min) before and after the suite: {env['load_average_before'][0]:.2f} and "
        f"{env['load_average_after'][0]:.2f}.",
        "",
        "## The targets",
        "",
        "| benchmark | measured (median) | target | vs baseline | met |",
        "|---|---|---|---|---|",
    ]
    lines += [f"| {' | '.join(cells)} |" for cells in bench_rows]
    d = base["max_abs_difference"]
    m = base["max_abs_value"]
    lines += [
        "",
        f"The baseline is `benchmarks/baseline.py`: the same FD semi-discretisation written the plain way "
        f"(a Python right-hand side assembling the dense (N+2) x (N+2) mass matrix and its derivatives, "
        f"generic Lagrangian velocity terms, `np.linalg.solve` at every call), integrated by "
        f"`scipy.integrate.solve_ivp` (Radau, rtol 1e-8, atol 1e-10): {_fmt_s(base['baseline_wall_s'])} wall, "
        f"{_fmt_s(base['baseline_cpu_s'])} CPU, {base['baseline_nfev']} right-hand-side and "
        f"{base['baseline_njev']} Jacobian evaluations for 4 s at N = 10. The ratio is taken on wall time "
        f"(on CPU time it is {base['cpu_ratio']:.0f}x); the baseline's time is the median of "
        f"{_baseline_runs(base)} in the same suite, since one run of it carries the machine's noise. "
        f"Same answer: the largest differences over the "
        f"4001 samples are {d['theta']:.1e} rad in theta (of {m['theta']:.2f}), {d['r']:.1e} m in r "
        f"(of {m['r']:.2f}) and {d['w_L']:.1e} m in w_L (of {m['w_L']:.1e}), the RK4 error at dt = 2e-4 s.",
        "",
    ]
    mem = by_key["memory"]["details"]
    lines += [
        f"Memory is the peak resident set of the whole child process (`VmHWM` of /proc/self/status, which unlike `ru_maxrss` does not inherit the parent's at fork): {mem['maxrss_before_run_mb']:.0f} MB "
        f"before the run (the interpreter with numpy, scipy, numba and its loaded kernels after a short warm-up run) "
        f"and {mem['maxrss_mb']:.0f} MB after the N = 200 run ({mem['steps']} steps of {mem['dt']:.3g} s, "
        f"{mem['samples']} samples of the {2 * 200 + 7}-entry state and the (samples x 201) fields w, w_t, v).",
        "",
    ]
    for key in ("eig", "bode"):
        row = by_key[key]
        if row["measured"] is None:
            lines.append(f"- {row['title']}: {row['note']}.")
        elif key == "eig":
            d = row["details"]
            lines.append(f"- {row['title']}: the whole command, Python start-up and imports included, "
                         f"{d['eigenvalues']} eigenvalues printed. Of it, `vfm --version` alone (start-up: "
                         f"the dispatcher imports every subcommand's module to build its parser) takes "
                         f"{_fmt_s(d['startup_s'])}; in one process, importing `vfm_analysis.linear.analysis` takes "
                         f"{_fmt_s(d['import_analysis_s'])} and `analysis.eigen_summary` at N = 200 "
                         f"{_fmt_s(d['eigen_summary_s'])}.")
        else:
            lines.append(f"- {row['title']}: `{row['details']['api']}` ({row['details']['states']} states), "
                         "model assembly included.")
    lines += _integrator_section(results)
    lines += [
        "",
        "## First call",
        "",
        "The compiled code is cached on disk by numba (`cache=True`, in `vfm_analysis/__pycache__`; "
        "`NUMBA_CACHE_DIR` moves it), so only the first run after installing or editing the kernels "
        "compiles:",
        "",
        "| cost | time |",
        "|---|---|",
        f"| `import vfm_analysis` | {_fmt_s(first['import_s'])} |",
        f"| first `simulate()` with an empty cache: compilation | {_fmt_s(first['cold_compile_s'])} |",
        f"| first `simulate()` with the cache: loading the compiled code | {_fmt_s(first['warm_cache_load_s'])} |",
        f"| every later run (paper grid, 4 s) | {_fmt_s(first['steady_s'])} |",
        "",
        "## Scaling with the grid",
        "",
        "Case 3 for 4 s on N = 10 to 200 intervals, each at its automatic step (the paper's 2e-4 s where "
        "it is stable, else 80 % of the RK4 bound, which shrinks as dx^2), 1000 samples per second.",
        "",
        "| N | dt [s] | steps | wall per 4 s | CPU per 4 s | per simulated second | kernel per step | peak RSS |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in s["runs"]:
        lines.append(f"| {r['intervals']} | {r['dt']:.3g} | {r['steps']} | {_fmt_s(r['wall']['median'])} | "
                     f"{_fmt_s(r['cpu']['median'])} | {_fmt_s(r['time_per_simulated_second_s'])} | "
                     f"{r['time_per_step_us']:.2f} us | {r['maxrss_mb']:.0f} MB |")
    lines += [
        "",
        f"![scaling]({(FIGURE_DIR / 'scaling.png').as_posix()})",
        "",
        f"Observed exponents, least squares on log-log over {s['fit_range']}: time per simulated second "
        f"~ N^{_exp(s['exponent_time_per_simulated_second'])} (over all N: "
        f"N^{_exp(s['exponent_time_per_simulated_second_all'])}); steps ~ N^{_exp(s['exponent_steps'])}; "
        f"time per step ~ N^{_exp(s['exponent_time_per_step'])}; memory above the runtime's "
        f"~ N^{_exp(s['exponent_memory_above_runtime'])}. A straight line fits the cost of one step: "
        f"{s['per_step_fixed_us']:.2f} us + {s['per_step_per_node_ns']:.1f} ns x N (largest deviation "
        f"{100 * s['per_step_linear_fit_max_rel_residual']:.0f} %), i.e. O(N).",
        "",
        "Reading: the explicit step must shrink as dx^2 (the 5-point stencil's fastest mode grows as "
        "1/dx^2), so the number of steps grows as N^2, and one step costs O(N): the mass matrix couples only "
        "theta, r and the link, the link block is diagonal, and eliminating it leaves a 2 x 2 solve. The run "
        "therefore costs ~N^3 once the per-step cost is dominated by the nodes; at small N the fixed cost of a "
        "step (three transcendental functions of the law, sin and cos, the RK4 bookkeeping) dominates and the "
        "per-step exponent is below 1. Memory grows with the samples (N per sample), not with the steps.",
        "",
        "## How the kernel is fast",
        "",
        "- One compiled core per law (`kernel.MARCHES`, built from one template with the law's force function `kernel.FORCES`): RK4 with the right-hand side written once inside the "
        "stage loop, fusing the control law and the 2 x 2 Schur solve of `fd.accelerations` into one "
        "branch-free pass over the nodes; the stiffness acts through its five diagonals on views of the state "
        "itself, and the RK4 update of the link's entries is made in the loop that computes their rates "
        "(no rate array is stored and loaded back).",
        "- No array is passed to a function or sliced inside the time loop: numba reference-counts each such "
        "array with an atomic operation, which cost about 25 of them per stage (~0.2 us at N = 10, more than "
        "the arithmetic). The views are made once, before the loop.",
        "- Loops index views from 0: offset indices make numba emit negative-index checks, and the vectorised "
        "loads then become gathers, which are slow on this CPU.",
        "- The performance bounds lambda_i(t) are evaluated once per stage time, not once per call; the "
        "Pi terms use one `log1p` each; a sample's inputs are those of the next step's first stage.",
        "- fastmath is limited to reassociation, contraction and reciprocals: no `nnan`/`ninf`, so divergence "
        "is still detected, and no `nsz`, which together with reassociation let LLVM fold the finiteness test "
        "of the state away. Results agree with the previous kernel to rounding (1e-13 relative at N = 10, "
        "1e-10 at N = 100 after 310 000 steps); the right-hand side matches the dense baseline's to 1e-14.",
        "- `simulate()` calls the compiled core directly (a compiled wrapper would compile its own copy), and "
        "the observables use matrix products instead of per-sample loops and a three-operand `einsum`.",
    ]
    return "\n".join(lines) + "\n"


def _rel(entry: dict) -> str:
    return "/".join("-" if entry[name]["relative_to_range"] is None else f"{entry[name]['relative_to_range']:.1e}"
                    for name in ("theta", "r", "w_L"))


def _integrator_section(results: dict) -> list[str]:
    """The implicit integrator against RK4: cost against N, accuracy, the sparse eigenvalues."""
    integrators = results.get("integrators")
    if not integrators:
        return []
    by_key = {r["key"]: r for r in results["rows"]}
    rk4 = {r["intervals"]: r for r in integrators["rk4"]}
    lines = [
        "",
        "## The implicit integrator (`--integrator implicit`)",
        "",
        "`simulate(..., integrator=\"implicit\")` integrates the same semi-discrete model by the implicit "
        "midpoint rule (second order, A-stable, symmetric) at the paper's 2e-4 s on every grid: its step does "
        "not shrink with dx^2. Each step solves for the midpoint rates by a simplified Newton iteration whose "
        "matrix is the mass matrix plus h^2 times the banded stiffness of the law (probed once from the law "
        "itself): a constant 5-diagonal link block factored once per run, bordered by theta and r, so one "
        "iteration is a banded solve and a 2 x 2 Schur system, O(N); about two iterations per step. "
        "`--integrator auto` takes RK4 when the requested step is within RK4's bound and, without a step, "
        "the one whose steps cost less in all (RK4 on the paper's grid, the implicit integrator from about "
        "N = 50 on).",
        "",
        "Both integrators measured in this suite, Case 3, 4 s (RK4 above N = 200 from a short run: its cost per "
        "step does not change in time; wall-clock medians, the machine shared, so read the ratios of the "
        "same run rather than the absolute times):",
        "",
        "| N | RK4 dt [s] | RK4 per simulated second | implicit per simulated second | speed-up | "
        "implicit per step |",
        "|---|---|---|---|---|---|",
    ]
    for r in integrators["implicit"]:
        n = r["intervals"]
        other = rk4.get(n)
        if other is None:
            cells = ["-", "-"]
            speed = "-"
        else:
            cells = [f"{other['dt']:.3g}", _fmt_s(other["time_per_simulated_second_s"])]
            speed = f"{other['time_per_simulated_second_s'] / r['time_per_simulated_second_s']:.1f}x"
        lines.append(f"| {n} | {cells[0]} | {cells[1]} | {_fmt_s(r['time_per_simulated_second_s'])} | {speed} | "
                     f"{r['time_per_step_us']:.1f} us |")
    lines += [
        "",
        "![integrators](" + (FIGURE_DIR / "integrators.png").as_posix() + ")",
        "",
        f"Fitted exponents of the time per simulated second over N >= {integrators['fit_from']}: implicit "
        f"~ N^{_exp(integrators['exponent_implicit'])}, RK4 ~ N^{_exp(integrators['exponent_rk4'])}.",
    ]
    accuracy = results.get("accuracy")
    if accuracy:
        lines += [
            "",
            "Accuracy, 4 s of each case: the largest deviation of theta / r / w_L over the 4001 samples, "
            "relative to the range of each in the reference run (" + accuracy["reference"] + "); next to it "
            "RK4 at the step a user would take (" + accuracy["rk4_step"] + "), and the walls of the two:",
            "",
            "| case | N | implicit (dt = 2e-4 s) | RK4 (dt) | implicit wall | RK4 wall |",
            "|---|---|---|---|---|---|",
        ]
        for e in accuracy["runs"]:
            lines.append(f"| {e['case']} | {e['intervals']} | {_rel(e['implicit'])} | {_rel(e['rk4'])} "
                         f"({e['rk4_dt']:.3g} s) | {_fmt_s(e['implicit_wall_s'])} | {_fmt_s(e['rk4_wall_s'])} |")
        def worst(key, names):
            return max(max(e[key][k]["relative_to_range"] or 0.0 for k in names) for e in accuracy["runs"])

        fine = max(e["intervals"] for e in accuracy["runs"])
        speedups = [e["rk4_wall_s"] / e["implicit_wall_s"] for e in accuracy["runs"]
                    if e["intervals"] == fine and e["implicit_wall_s"] > 0]
        lines += [
            "",
            f"What was traded for what: the implicit integrator's error is second order in dt, at most "
            f"{worst('implicit', ('theta', 'r')):.1e} of the range in theta and r and "
            f"{worst('implicit', ('w_L',)):.1e} in w_L at the paper's step (the tip carries the fast link modes "
            f"the step does not resolve; tests/test_implicit.py measures the order), against at most "
            f"{worst('rk4', ('theta', 'r')):.1e} and {worst('rk4', ('w_L',)):.1e} for RK4 (fourth order, at "
            f"the step of the table); in return its cost grows as N^{_exp(integrators['exponent_implicit'])} instead "
            f"of N^{_exp(integrators['exponent_rk4'])}"
            + (f", and at N = {fine} the three cases ran {min(speedups):.0f}-{max(speedups):.0f}x faster than "
               f"RK4" if speedups else "")
            + ". RK4 stays the default, and the held-out comparisons of the simulator keep it; the implicit "
            "integrator is for fine grids (convergence studies, truth models, N = 160-1000).",
        ]
    local, cli = by_key.get("sweep_local"), by_key.get("sweep_cli")
    if local is not None and local["measured"] is not None:
        d = local["details"]
        text = (f"- Sweeps: the {d['runs']}-run robustness study (`reports/configs/robustness_proposed.toml`), "
                f"serial and on {d['workers']} dask workers, alternating, {d.get('repeats', len(d['serial_wall_s']))} "
                f"times each (medians). Runs go to the workers in a few chunks per worker, so that dask's "
                f"per-task cost is paid a few times per worker, not per run; serial is chosen by itself when a sweep "
                f"is too short to gain. A LocalCluster's times include starting it (workers forked from the "
                f"warmed-up process). The command-line cluster (`dask scheduler` and `dask worker` processes) "
                f"is started once, as a user's is")
        if cli is not None and cli["measured"] is not None and cli["details"].get("worker_warm_up_s") is not None:
            text += (f"; its workers load the kernels and python-control once, untimed "
                     f"({_fmt_s(cli['details']['worker_warm_up_s'])}, which the first sweep of a fresh cluster "
                     f"pays), and each sweep counts from its start")
        measured = [r for r in (local, cli) if r is not None and r["measured"] is not None]
        same = all(r["details"]["tables_identical"] for r in measured)
        lines += ["", text + (". Every table is the serial one byte for byte." if same else
                              ". Not every table is the serial one: see `tables_identical` in the results.")]
    row = by_key.get("slowest_eig")
    if row is not None and row["measured"] is not None:
        d = row["details"]
        lines += [
            "",
            f"- {row['title']}: {_fmt_s(d['slowest_eigenvalues_s'])} in one process"
            + (f", {_fmt_s(d['command_wall']['median'])} for the whole `{d['command']}` (start-up and imports "
               f"included)" if "command_wall" in d else "")
            + ": sparse FD matrices and ARPACK shift and invert at both ends of the spectrum (one sparse LU "
            "just right of 0 and one complex LU at the link's top frequency), merged; largest relative residual "
            f"{d['residual']:.1e}. The slowest eigenvalues are the K of largest real part, taken from both "
            "ends of the spectrum: the slow end and the top of the link spectrum (without structural damping "
            "the grid-scale modes' real parts tend to the law's link damping -c/(2 rho) from below; "
            "`tests/test_sparse_eig.py`). The RK4 stability bound uses LAPACK's banded "
            "eigensolver above 320 intervals (no dense eigenproblem).",
        ]
    return lines


def _table_rows(results: dict) -> list[tuple[str, ...]]:
    return [tuple(cell.replace("|", "\\|") for cell in row) for row in table_rows(results)]


def example_results() -> dict:
    """A small, made-up results dict of the right shape (for the doctest and for tests).

    Returns
    -------
    dict
        Results with a few rows and made-up numbers, never measured.
    """
    rows = []
    for key, measured in (("paper_grid", 0.012), ("fine_grid", 0.6), ("baseline", 80.0), ("memory", 250.0),
                          ("eig", None), ("bode", 0.3)):
        rows.append({"key": key, "title": key, "measured": measured, "unit": "s", "target": 1.0, "sense": "max",
                     "ratio_to_baseline": None, "ok": None if measured is None else True,
                     "note": "not available yet" if measured is None else "",
                     "details": {}})
    rows[2].update(unit="x", sense="min", details={
        "baseline_wall_s": 1.0, "baseline_cpu_s": 0.9, "baseline_nfev": 4000, "baseline_njev": 7, "cpu_ratio": 75.0,
        "max_abs_difference": {"theta": 1e-10, "r": 1e-10, "w_L": 1e-11},
        "max_abs_value": {"theta": 0.2, "r": 1.0, "w_L": 1e-3}})
    rows[3].update(unit="MB", details={"maxrss_before_run_mb": 100.0, "maxrss_mb": 250.0, "steps": 10, "dt": 1e-5,
                                       "samples": 4001})
    rows[5]["details"] = {"api": "analysis.bode_data(...)", "states": 400}
    run = {"intervals": 10, "dt": 2e-4, "steps": 20000, "wall": {"median": 0.012}, "cpu": {"median": 0.011},
           "time_per_simulated_second_s": 0.003, "time_per_step_us": 0.5, "maxrss_mb": 190.0,
           "maxrss_before_run_mb": 100.0}
    imp = [{"intervals": n, "time_per_simulated_second_s": 2e-5 * n, "time_per_step_us": 0.4 * n,
            "dt": 2e-4} for n in (10, 100, 1000)]
    rk4 = [{"intervals": n, "time_per_simulated_second_s": 3e-7 * n**3, "dt": 1.6e-1 / n**2} for n in (10, 100, 1000)]
    errors = {name: {"max_abs": 1e-6, "relative_to_range": 1e-5} for name in ("theta", "r", "w_L")}
    accuracy = {"reference": "RK4 small step", "rk4_step": "RK4 at half its bound",
                "runs": [{"case": "proposed", "intervals": 10, "implicit": errors, "rk4": errors, "rk4_dt": 2e-4,
                          "implicit_wall_s": 0.03, "rk4_wall_s": 0.02}]}
    rows.append({"key": "slowest_eig", "title": "slowest", "measured": 1.0, "unit": "s", "target": 2.0,
                 "sense": "max", "ratio_to_baseline": None, "ok": True, "note": "",
                 "details": {"slowest_eigenvalues_s": 0.2, "residual": 1e-14}})
    return {
        "integrators": {"implicit": imp, "rk4": rk4, "fit_from": 100, "exponent_implicit": 1.0,
                        "exponent_rk4": 3.0},
        "accuracy": accuracy,
        "generated": "2026-01-01T00:00:00+00:00", "command": "vfm bench",
        "environment": {"cores": 2, "cpu": "cpu", "python": "3.11", "numpy": "2", "numba": "0.6",
                        "load_average_before": [0.0], "load_average_after": [0.0]},
        "rows": rows,
        "first_call": {"import_s": 0.2, "cold_compile_s": 8.0, "warm_cache_load_s": 0.5, "steady_s": 0.012},
        "scaling": {"runs": [run], "fit_range": "N >= 40", "fit_from": 40, "per_step_fixed_us": 0.4,
                    "per_step_per_node_ns": 6.5, "per_step_linear_fit_max_rel_residual": 0.05,
                    "exponent_time_per_simulated_second": 2.9,
                    "exponent_time_per_simulated_second_all": 2.5, "exponent_steps": 2.0,
                    "exponent_time_per_step": 0.9, "exponent_memory_above_runtime": 1.0},
    }
