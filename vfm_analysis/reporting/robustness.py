"""Report: robustness of the nominal laws, Case 3 against Case 2, on plants within +/- 20 % of Table 1.

Two Monte Carlo sweeps (:mod:`vfm_analysis.studies.sweep`) over the same 200 plants,
plant.M, plant.EI, plant.rho and plant.I_h uniform within +/- 20 % of
Table 1, one under the PID control (Case 2) and one under the proposed
control (Case 3), on the paper's grid and horizon. The laws are nominal:
their own model values (``[controller]``: rho, M) stay Table 1's whatever
the plant, so a sampled rho or M is a controller-plant mismatch. The specs are
``reports/configs/robustness_pid.toml`` and ``robustness_proposed.toml``
(written from :data:`SPEC_TEMPLATE` when missing; they must differ only in
the case); the tables are stored in ``reports/data/robustness_<case>.csv``
and reused when they match the specs, unless ``full``.

Writes ``reports/robustness.md`` and ``reports/figures/robustness/*.png``.
"""

from __future__ import annotations

import math
import os
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

from vfm_analysis.model.params import paper
from vfm_analysis.studies import sweep
from vfm_analysis.studies.robustness import (
    CASES,
    SENSITIVITY,
    SUMMARY_ROWS,
    RobustnessReport,
    robustness_report,
    table_matches,  # noqa: F401 (re-exported: the stored-table check)
)

__all__ = ["write", "CASES", "SPEC_TEMPLATE", "spec_text", "spec_paths", "table_matches"]
_LABELS = {"pid": "Case 2 (PID)", "proposed": "Case 3 (proposed)"}
_COLORS = {"pid": "C0", "proposed": "C1"}
_SERIAL_BELOW = 20
_NAME = "robustness"

SPEC_TEMPLATE = """\
# Robustness study of the report reports/robustness.md: {title} with its
# nominal model values (Table 1's rho and M in [fixed.controller]) on plants
# within +/- 20 % of Table 1 (200 plants, the same for both cases).
# robustness_pid.toml and robustness_proposed.toml must differ only in sweep.case.
# Run alone:   vfm sweep reports/configs/robustness_{case}.toml --out DIR
# (DIR/runs.csv then holds the table of reports/data/robustness_{case}.csv, every
# value to 12 significant digits; on another machine a last digit can differ
# only where a value lies within about 1e-15 of a rounding boundary).

[sweep]
case = "{case}"
runs = 200
seed = 2018
# No spectral abscissa: with the law's rho, M not the plant's the set point is no equilibrium of the
# closed loop, and the linear models refuse to linearise about it.
metrics = ["funnel_held", "settling_time", "peak_inputs", "final_errors", "peak_errors"]

# The paper's settings: 10 intervals, dt = 2e-4 s, 4 s.
[fixed.numerics]
t_end = 4.0

# The laws' own model values: Table 1's, whatever the sampled plant (EI and I_h do not appear in the laws).
[fixed.controller]
rho = @RHO@
M = @M@

# Uniform within +/- 20 % of the paper's values (Table 1).
[distributions]
"plant.M" = {{ distribution = "uniform", relative = 0.2 }}
"plant.EI" = {{ distribution = "uniform", relative = 0.2 }}
"plant.rho" = {{ distribution = "uniform", relative = 0.2 }}
"plant.I_h" = {{ distribution = "uniform", relative = 0.2 }}
"""
# The laws' own rho and M: Table 1's (the paper's parameters).
SPEC_TEMPLATE = SPEC_TEMPLATE.replace("@RHO@", repr(paper().plant.rho)).replace("@M@", repr(paper().plant.M))
_TITLES = {"pid": "Case 2 (PID with gravity compensation)", "proposed": "Case 3 (the proposed control)"}


def spec_text(case: str) -> str:
    """The spec of ``case`` written when missing (:data:`SPEC_TEMPLATE`).

    Parameters
    ----------
    case : {"pid", "proposed"}
        The law the sweep runs.

    Returns
    -------
    str
        The TOML text of the sweep spec.
    """
    return SPEC_TEMPLATE.format(case=case, title=_TITLES[case])


def spec_paths(reports_dir) -> dict:
    """``{case: path of its spec}`` under ``reports_dir/configs``.

    Parameters
    ----------
    reports_dir : str or Path
        The reports directory.

    Returns
    -------
    dict of str to Path
        The spec file of each case, ``configs/<name>_<case>.toml``.
    """
    return {case: Path(reports_dir) / "configs" / f"{_NAME}_{case}.toml" for case in CASES}


def _specs(reports_dir) -> dict:
    specs = {}
    for case, path in spec_paths(reports_dir).items():
        if not path.exists():
            from vfm_analysis.results import files

            # Atomically, never through a link (a dangling one is not "missing": it is refused).
            files.write_text_atomic(path, spec_text(case), force=False)
        specs[case] = sweep.load_spec(path)
        if specs[case].case != case:
            raise ValueError(f"{path}: sweep.case must be {case!r}, got {specs[case].case!r}")
    a, b = (specs[c] for c in CASES)
    if a.with_case(b.case).canonical() != b.canonical():
        raise ValueError(f"{spec_paths(reports_dir)['pid']} and {spec_paths(reports_dir)['proposed']} "
                         "must differ only in sweep.case")
    return specs


def _run(spec: sweep.Spec, dest: Path, progress: bool) -> None:
    """Run a sweep in a scratch directory and move its table to ``dest`` (atomically)."""
    dest.parent.mkdir(parents=True, exist_ok=True)
    scratch = Path(tempfile.mkdtemp(prefix=f".{dest.stem}.", dir=dest.parent))
    try:
        # A cluster's start-up (seconds) only pays off for more than a handful of runs.
        sweep.run(spec, scratch / "sweep", serial=spec.runs < _SERIAL_BELOW, progress=progress,
                  log=_log if progress else None)
        os.replace(scratch / "sweep" / sweep.TABLE_FILE, dest)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


def _log(message: str) -> None:
    print(f"robustness: {message}", file=sys.stderr, flush=True)


def _tables(reports_dir: Path, specs: dict, progress: bool, full: bool) -> dict:
    tables = {}
    for case, spec in specs.items():
        path = reports_dir / "data" / f"{_NAME}_{case}.csv"
        if path.exists() and not full:
            table = sweep.read_table(path)
            if table_matches(table, spec):
                tables[case] = table
                continue
            if progress:
                _log(f"{path} does not match {spec_paths(reports_dir)[case]}; rerunning")
        elif progress:
            _log(f"running {spec.runs} runs of case {case}")
        _run(spec, path, progress)
        tables[case] = sweep.read_table(path)
    return tables


# ----------------------------------------------------------------- formatting


def _fmt(x: float) -> str:
    if not math.isfinite(x):
        return "n/a"
    if x == 0:
        return "0"
    if 1e-2 <= abs(x) < 1e4:
        return f"{x:.4g}"
    return f"{x:.3e}"


def _stat(s) -> str:
    if s.finite == 0:
        return f"undefined in all {s.total} runs"
    text = f"{_fmt(s.median)} [{_fmt(s.low)}, {_fmt(s.high)}]"
    if s.finite < s.total:
        text += f" ({s.finite} of {s.total} runs)"
    return text


def _cell(text: str) -> str:
    """Escape the pipes of a label for a Markdown table cell."""
    return text.replace("|", "\\|")


_SUMMARY_ROWS = SUMMARY_ROWS
_SENSITIVITY = SENSITIVITY


# ----------------------------------------------------------------- figures


def _figures(fig_dir: Path, tables: dict, nominal: bool = False) -> list[Path]:
    import matplotlib.pyplot as plt

    from vfm_analysis.plotting import funnel_share, metric_histogram
    from vfm_analysis.reporting.figures import save_figure

    fig_dir.mkdir(parents=True, exist_ok=True)
    written = []

    fig, ax = plt.subplots(figsize=(6.4, 4))
    shares = {_LABELS[c]: t.funnel_share() for c, t in tables.items()}
    funnel_share(shares, ax=ax)
    if max(v for d in shares.values() for v in d.values()) < 0.5:  # low bars: the legend above them, not on them
        ax.legend(loc="upper right", fontsize="small")
    ax.set_title(f"Funnels held over the whole 4 s, {len(tables['proposed'])} plants with +/- 20 % M, EI, rho, I_h"
                 + (", nominal laws" if nominal else ""),
                 fontsize="small")
    fig.tight_layout()
    save_figure(fig, fig_dir / "funnel_share.png", dpi=110, previous=fig_dir / "funnel_share.png")
    written.append(fig_dir / "funnel_share.png")

    columns = [c for c, _ in _SUMMARY_ROWS if all(c in t.columns for t in tables.values())]
    cols = 4
    rows = math.ceil(len(columns) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.7 * cols, 2.9 * rows), squeeze=False)
    for ax in axes.flat[len(columns):]:
        ax.set_visible(False)
    for ax, col in zip(axes.flat, columns):
        values = {c: np.asarray(t[col], dtype=float) for c, t in tables.items()}
        if col.startswith("final_"):
            values = {c: np.abs(v) for c, v in values.items()}
        finite = np.concatenate([v[np.isfinite(v)] for v in values.values()])
        logx = col.startswith("final_") and finite.size > 0 and finite.min() > 0 and finite.max() > 10 * finite.min()
        if finite.size == 0:
            bins = 10
        elif logx:
            bins = np.geomspace(finite.min(), finite.max() * (1 + 1e-9), 31)
        else:
            lo, hi = finite.min(), finite.max()
            pad = 1e-9 * max(1.0, abs(hi)) if hi == lo else 0.0
            bins = np.linspace(lo - pad, hi + pad, 31)
        label = sweep.column_label(col)
        if col.startswith("final_"):
            label = f"|{label}|"
        for case in CASES:
            metric_histogram(values[case], xlabel=label, label=_LABELS[case], bins=bins, logx=logx,
                             color=_COLORS[case], ax=ax)
    fig.suptitle("Distributions over the 200 plants (same bins for both cases)", fontsize="small")
    fig.tight_layout()
    save_figure(fig, fig_dir / "histograms.png", dpi=110, previous=fig_dir / "histograms.png")
    written.append(fig_dir / "histograms.png")

    params = tables["proposed"].parameters
    metrics = [c for c in _SENSITIVITY if c in tables["proposed"].columns]
    fig, axes = plt.subplots(len(metrics), len(params), figsize=(3.2 * len(params), 2.5 * len(metrics)),
                             squeeze=False, sharex="col", sharey="row")
    for i, col in enumerate(metrics):
        for j, name in enumerate(params):
            ax = axes[i, j]
            for case in CASES:
                t = tables[case]
                y = np.abs(t[col]) if col.startswith("final_") else t[col]
                ax.plot(t[name], y, ".", ms=2.5, alpha=0.6, color=_COLORS[case], label=_LABELS[case])
            if col.startswith("final_"):
                ax.set_yscale("log")
            ax.grid(True, alpha=0.3)
            if i == len(metrics) - 1:
                ax.set_xlabel(sweep.column_label(name))
            if j == 0:
                label = sweep.column_label(col)
                ax.set_ylabel(f"|{label}|" if col.startswith("final_") else label, fontsize="small")
    axes[0, 0].legend(fontsize="x-small", markerscale=3)
    fig.suptitle("Metrics against the sampled parameters", fontsize="small")
    fig.tight_layout()
    save_figure(fig, fig_dir / "sensitivity.png", dpi=110, previous=fig_dir / "sensitivity.png")
    written.append(fig_dir / "sensitivity.png")
    return written


# ----------------------------------------------------------------- report


def _nominal(spec) -> dict:
    """{name: value} of the laws' own model values the spec fixes ([fixed.controller] rho, M, g, h_L, beta_L)."""
    law = spec.base.controller
    return {k: getattr(law, k) for k in ("rho", "M", "g", "h_L", "beta_L") if getattr(law, k) is not None}


def _title(spec) -> str:
    """The report's title: what the sweeps test, read from the spec."""
    if _nominal(spec):
        return "Robustness of the nominal laws: Case 3 against Case 2 on plants within +/- 20 % of Table 1"
    return "Robustness of Case 3 against Case 2 under +/- 20 % parameter uncertainty (laws knowing the plant)"


def _what_varies(spec) -> str:
    """The set-up line saying whether the laws know the sampled plant, read from the spec."""
    fixed = _nominal(spec)
    sampled = [d.name.split(".", 1)[1] for d in spec.distributions if d.name.startswith("plant.")]
    if fixed:
        known = ", ".join(f"{k} = {_fmt(v)}" for k, v in fixed.items())
        mismatched = [k for k in fixed if k in sampled]
        unused = [k for k in sampled if k in ("EI", "I_h")]
        return ("- **The laws are nominal: a controller-plant mismatch.** Their own model values ([controller]) "
                f"stay {known} whatever the sampled plant, so the gravity feed-forward of (23)-(25) and (65) "
                f"uses the wrong {', '.join(mismatched) or 'values'}"
                + (f"; {' and '.join(unused)} do not appear in the laws (an uncertainty the laws do not model)"
                   if unused else "") + ".")
    return ("- **What varies is the plant the fixed gains act on, not a controller-plant mismatch.** The "
            "model-based terms of the laws (the gravity feed-forward of (23)-(25) and (65) uses rho, M, L, g) are "
            "evaluated with the sampled values: the controller is assumed to know the payload and the link's mass.")


def _markdown(reports_dir: Path, specs: dict, report: RobustnessReport, figures: list[Path]) -> str:
    spec = specs["proposed"]
    base = spec.base
    paths = spec_paths(reports_dir)
    ranges = ", ".join(f"{d.name} in [{_fmt(d.a)}, {_fmt(d.b)}]" for d in spec.distributions)
    lines = [
        f"# {_title(spec)}",
        "",
        "Regenerate with `vfm report` (reuses `reports/data/robustness_pid.csv` and "
        "`reports/data/robustness_proposed.csv` when they match the specs) or `vfm report --full` "
        f"(reruns the {2 * spec.runs} runs: about a minute on 2 cores with dask). Each half alone: "
        f"`vfm sweep reports/configs/{paths['proposed'].name} --out DIR` "
        "(and the same with `robustness_pid.toml`) writes `DIR/runs.csv`, the stored table (every value to 12 "
        "significant digits; another machine can differ in a last digit only where a value lies within about "
        "1e-15 of a rounding boundary); "
        "`vfm sweep --plot DIR` draws its standard plots.",
        "",
        "## Set-up",
        "",
        f"- {spec.runs} plants, run k drawn with `numpy.random.default_rng([{spec.seed}, k])` and rounded to "
        f"12 significant digits, uniform: {ranges} "
        "(+/- 20 % of Table 1). Both cases run the *same* plants (the samples do not depend on the case).",
        f"- The paper's numerics: N = {base.numerics.intervals} intervals, dt = 2e-4 s, t_end = "
        f"{_fmt(base.numerics.t_end)} s; set points theta_d = {_fmt(base.setpoint.theta_d)} rad, "
        f"r_d = {_fmt(base.setpoint.r_d)} m; gains of Table 3 (Case 3) and of (62)-(65) (Case 2), not re-tuned.",
        _what_varies(spec),
        "- Settling time of e_i: the first sample time after which |e_i| <= lambda_i_inf (the funnel's final "
        "width: 0.002 rad, 0.003 m, 2e-5 m) up to 4 s; undefined when |e_i(4 s)| > lambda_i_inf.",
    ]
    if "spectral_abscissa" in spec.columns():
        lines.append("- Spectral abscissa: largest real part of the eigenvalues of the FD model linearised about the "
                     "set point (`vfm_analysis.linear.models.state_space(case, 'fd', params)`), Case 3 with "
                     "Pi -> -2 lambda_inf e.")
    lines += [
        "",
        "## Results",
        "",
    ]
    counts = report.counts
    shares = report.shares
    lines += [
        f"| quantity | {_LABELS['pid']} | {_LABELS['proposed']} |",
        "|---|---|---|",
        "| runs (status) | "
        + " | ".join(", ".join(f"{n} {s}" for s, n in sorted(counts[c].items())) for c in CASES) + " |",
    ]
    for key, what in (("all", "all three funnels held"), ("e1", "funnel of e1 held"), ("e2", "funnel of e2 held"),
                      ("e3", "funnel of e3 held")):
        lines.append(f"| {what} (share of runs) | " + " | ".join(f"{100 * shares[c][key]:.1f} %" for c in CASES) + " |")
    lines.append("")
    lines += [
        "Median [min, max] over the runs:",
        "",
        f"| metric | {_LABELS['pid']} | {_LABELS['proposed']} |",
        "|---|---|---|",
    ]
    for col, what in _SUMMARY_ROWS:
        if (col, CASES[0]) not in report.summaries:
            continue
        cells = [_stat(report.summaries[(col, c)]) for c in CASES]
        lines.append(f"| {what} | " + " | ".join(cells) + " |")
    lines.append("")

    params = report.parameters
    lines += [
        "Sensitivity: Pearson correlation of a metric with each sampled parameter "
        "(n/a: the metric does not vary or is undefined):",
        "",
        "| metric | case | " + " | ".join(params) + " |",
        "|---|---|" + "---|" * len(params),
    ]
    for col in _SENSITIVITY:
        for c in CASES:
            if (col, c, params[0]) not in report.correlations:
                continue
            lines.append(f"| {_cell(sweep.column_label(col))} | {_LABELS[c]} | "
                         + " | ".join(_fmt(report.correlations[(col, c, p)]) for p in params) + " |")
    lines.append("")

    lines += ["## Reading", ""]
    lines += [f"- {sentence}" for sentence in report.reading()]
    lines += ["", "## Figures", ""]
    captions = {
        "funnel_share.png": "Share of the plants for which |e_i(t)| < lambda_i(t) held over the whole run.",
        "histograms.png": "Distributions of the metrics over the plants, both cases on the same bins.",
        "sensitivity.png": "The most parameter-dependent metrics against each sampled parameter.",
    }
    for path in figures:
        rel = path.relative_to(reports_dir)
        lines += [f"![{captions.get(path.name, path.stem)}]({rel.as_posix()})", "", captions.get(path.name, ""), ""]
    return "\n".join(lines).rstrip() + "\n"


def write(reports_dir, *, progress: bool = True, full: bool = False) -> Path:
    """Write ``robustness.md`` and its figures; returns the Markdown path.

    Parameters
    ----------
    reports_dir : path
        The reports directory (``configs/``, ``data/``, ``figures/robustness/``).
    progress : bool
        Messages and sweep progress bars on stderr.
    full : bool
        Rerun both sweeps even if the stored tables match the specs.

    Returns
    -------
    Path
        The Markdown file written, ``reports_dir/robustness.md``.
    """
    reports_dir = Path(reports_dir)
    specs = _specs(reports_dir)
    tables = _tables(reports_dir, specs, progress, full)
    figures = _figures(reports_dir / "figures" / _NAME, tables, nominal=bool(_nominal(specs["proposed"])))
    text = _markdown(reports_dir, specs, robustness_report(tables), figures)
    out = reports_dir / f"{_NAME}.md"
    from vfm_analysis.results import files

    return files.write_text_atomic(out, text)
