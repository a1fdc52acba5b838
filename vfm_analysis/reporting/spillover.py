"""Report: does the paper's PDE-based control avoid spillover? It writes ``reports/spillover.md``.

:func:`write_outputs` turns a :class:`~vfm_analysis.spillover.study.SpilloverStudy`
into files (JSON summary, CSV table, figures); ``vfm spillover`` uses it.
:func:`write` runs the default study and writes the Markdown report; ``vfm
report`` calls it. Every number in the report comes from the study run by
that command, and every verdict from
:func:`vfm_analysis.spillover.verdicts.verdicts`: this module only formats.
"""

from __future__ import annotations

import csv
import io as _stringio
import sys
from pathlib import Path

import numpy as np

from vfm_analysis.model.params import Params, paper
from vfm_analysis.results import files as result_files
from vfm_analysis.results import strict
from vfm_analysis.spillover.settings import DEFAULTS
from vfm_analysis.spillover.study import SpilloverStudy, run
from vfm_analysis.spillover.verdicts import entry_records, verdicts

__all__ = ["write", "write_outputs", "render", "REPORT_NAME", "FIGURE_DIR", "REGENERATE"]

REPORT_NAME = "spillover.md"
FIGURE_DIR = Path("figures") / "spillover"
REGENERATE = "vfm report"


def _say(progress: bool, message: str) -> None:
    if progress:
        print(f"spillover: {message}", file=sys.stderr)


def _fmt(value, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and not np.isfinite(value)):
        return "-"
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "no"
    if isinstance(value, (int, np.integer)):
        return str(value)
    return f"{value:.{digits}g}"


def _label(d) -> str:
    """Row label of a design or a realisation of the paper's law."""
    kind = getattr(d, "kind", None)
    if kind == "lqr_observer":
        strain = "theta, r, w_L + strain" if d.settings.get("strain") else "theta, r, w_L"
        return f"LQR + Kalman ({strain}), observer x{d.settings.get('observer_scale'):g}, n = {d.design_modes}"
    if kind == "modal_pd":
        return f"modal PD, collocated (zeta {d.settings.get('damping'):g}), n = {d.design_modes}"
    if kind == "lqg_rolloff":
        return f"LQG with roll-off (theta, r, w_L + strain, low-pass), n = {d.design_modes}"
    if kind == "collocated_rate":
        return f"collocated tip rate feedback, n = {d.design_modes}"
    if kind == "residual_mode_filter":
        return (f"LQR + Kalman (theta, r, w_L + strain) with a residual-mode filter of "
                f"{d.settings.get('residual_modes')} modes, n = {d.design_modes}")
    if hasattr(d, "eigenvalues_design"):
        return d.name
    if d.variant == "distributed":
        return "paper, as modelled ((11), (13), (38))"
    if d.variant == "sampled":
        cutoff = getattr(d, "cutoff_hz", None)
        filt = "" if d.filter is None else f", {d.filter.replace('_', ' ')}" + (f" {cutoff:g} Hz" if cutoff else "")
        form = ", c2 w_xx passive" if getattr(d, "passive_piezo", False) else ""
        return f"sampled free-end law, {d.sample_rate:g} Hz{form}{filt}"
    where = "distributed" if d.patches is None else f"P = {d.patches}"
    return {"as_printed": f"(26) as printed, {where}", "free_end": f"(26) from the free end, {where}",
            "collocated_patches": f"collocated patch law, {where}"}[d.realisation]


def table_csv(study: SpilloverStudy) -> str:
    """One CSV row per design and truth, and per realisation of the paper's control.

    Rows are told apart by kind, design_modes, reduction, observer_scale, strain, realisation, patches,
    sample_rate, passive_piezo, filter (and its cutoff), truth_model and truth_size; floats as in the
    JSON (4 significant digits).

    Parameters
    ----------
    study : SpilloverStudy
        The study.

    Returns
    -------
    str
        The CSV text.
    """
    buf = _stringio.StringIO()
    fields = ["name", "kind", "design_modes", "reduction", "observer_scale", "strain", "realisation", "patches",
              "sample_rate_hz", "passive_piezo", "filter", "filter_cutoff_hz", "truth_model", "truth_size",
              "truth_eta_s", "truth_zeta", "spectral_abscissa_design", "spectral_abscissa_truth",
              "unstable_rate", "unstable_frequency_rad_s", "unstable_resolved", "unstable_within_validity",
              "critical_eta_s", "critical_zeta",
              "eta_max_s", "zeta_max", "residual_min_damping", "residual_shift",
              "control_spillover_max", "observation_spillover_max", "h2_residual", "min_damping"]
    writer = csv.DictWriter(buf, fieldnames=fields, lineterminator="\n")
    writer.writeheader()
    for entry in study.as_dict()["designs"]:
        row = {k: entry.get(k) for k in fields}
        settings = entry.get("settings") or {}
        row["observer_scale"] = settings.get("observer_scale")
        row["strain"] = settings.get("strain")
        row["sample_rate_hz"] = entry.get("sample_rate")
        filt = entry.get("filter") or {}
        row["filter"], row["filter_cutoff_hz"] = filt.get("kind"), filt.get("cutoff_hz")
        mode = entry.get("unstable_mode") or {}
        row["unstable_rate"], row["unstable_frequency_rad_s"] = mode.get("rate"), mode.get("frequency_rad_s")
        row["unstable_resolved"], row["unstable_within_validity"] = mode.get("resolved"), mode.get("within_validity")
        row["truth_model"] = entry["truth"]["model"]
        row["truth_size"] = entry["truth"]["intervals"] or entry["truth"]["modes"]
        row["truth_eta_s"] = entry["truth"]["eta"]
        row["truth_zeta"] = entry["truth"]["zeta"]
        crit = entry.get("critical_damping") or {}
        row["critical_eta_s"] = crit.get("eta")
        row["critical_zeta"] = crit.get("zeta")
        row["eta_max_s"] = crit.get("eta_max")
        row["zeta_max"] = crit.get("zeta_max")
        writer.writerow(row)
    return buf.getvalue()


def _fd_entries(study):
    """(evaluation, stability) of every loop on the main FD truth, designs first."""
    N = study.settings["intervals"]
    out = []
    for ev, st in study.entries():
        if hasattr(ev, "eigenvalues_design"):
            if ev.truth_model == "fd" and ev.truth_size == N:
                out.append((ev, st))
        elif ev.variant != "distributed" and ev.intervals == N:
            out.append((ev, st))
    return out


def write_outputs(study: SpilloverStudy, directory: Path) -> dict[str, Path]:
    """Write ``spillover.json``, ``spillover.csv`` and the figures into ``directory``.

    Parameters
    ----------
    study : SpilloverStudy
        The study.
    directory : Path
        The output directory.

    Returns
    -------
    dict
        Name -> path of every file written.
    """
    import matplotlib.pyplot as plt

    from vfm_analysis import plotting

    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    files = {}
    (directory / "spillover.json").write_text(strict.dumps(study.as_dict(), indent=1), encoding="utf-8")
    files["json"] = directory / "spillover.json"
    (directory / "spillover.csv").write_text(table_csv(study), encoding="utf-8")
    files["csv"] = directory / "spillover.csv"
    v = verdicts(study)

    entries = _fd_entries(study)
    if entries and all(st is not None for _, st in entries):
        fig, axes = plt.subplots(1, 2, figsize=(14, 0.24 * len(entries) + 1.6), constrained_layout=True)
        plotting.spillover_critical_damping([(_label(e), st.eta.value) for e, st in entries], ax=axes[0],
                                            band=v.eta_band, upper=entries[0][1].eta.upper,
                                            xlabel="critical Kelvin-Voigt eta [s]")
        plotting.spillover_critical_damping([(_label(e), st.zeta.value) for e, st in entries], ax=axes[1],
                                            band=v.zeta_band, upper=entries[0][1].zeta.upper,
                                            xlabel="critical modal zeta [-]")
        axes[1].set_yticklabels([])
        fig.suptitle(f"critical damping on the FD truth (N = {study.settings['intervals']})", fontsize="small")
        files["critical"] = _save(fig, directory / "critical_damping.png")

    conv = [(e, st) for e, st in entries if st is not None and st.convergence is not None]
    if conv:
        fig, axes = plt.subplots(1, 3, figsize=(16, 5.0 + 0.09 * len(conv)), constrained_layout=True)
        plotting.spillover_convergence([(_label(e), st.convergence.intervals,
                                         [abs(a) for a in st.convergence.abscissa_reported])
                                        for e, st in conv], ax=axes[0], ylabel="|spectral abscissa| undamped [1/s]")
        plotting.spillover_convergence([(_label(e), st.convergence.intervals, [c.value for c in st.convergence.eta])
                                        for e, st in conv], ax=axes[1], ylabel="critical eta [s]")
        plotting.spillover_convergence([(_label(e), st.convergence.intervals, [c.value for c in st.convergence.zeta])
                                        for e, st in conv], ax=axes[2], ylabel="critical zeta [-]")
        handles, labels = axes[0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="outside lower center", ncol=3, fontsize="x-small")
        fig.suptitle("values on each FD grid (missing points: 0 = stable undamped, or none over the range)",
                     fontsize="small")
        files["convergence"] = _save(fig, directory / "convergence_in_N.png")

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.6), constrained_layout=True)
    plotting.spillover_abscissa(study.designs, ax=axes[0], truth_model="fd")
    fig.suptitle("Truncation designs: spectral abscissa against the design order n")
    axes[0].set_title(f"on the FD truth (N = {study.settings['intervals']}), undamped")
    plotting.spillover_abscissa(study.designs, ax=axes[1], truth_model="modal")
    axes[1].set_title(f"on the modal truth (n = {study.settings['modal_truth_modes']}), undamped")
    files["abscissa"] = _save(fig, directory / "abscissa_vs_modes.png")

    fd_designs = [d for d in study.designs if d.truth_model == "fd"]
    picks = []
    for kind, strain in (("lqr_observer", True), ("lqr_observer", False), ("modal_pd", None)):
        cands = [d for d in fd_designs if d.kind == kind and (strain is None or d.settings.get("strain") == strain)
                 and d.settings.get("observer_scale", 1.0) == 1.0]
        if cands:
            picks.append(sorted(cands, key=lambda d: d.design_modes)[min(1, len(cands) - 1)])
    if picks:
        fig, axes = plt.subplots(1, len(picks), figsize=(5.2 * len(picks), 4.4), constrained_layout=True,
                                 squeeze=False)
        for ax, d in zip(axes[0], picks):
            plotting.spillover_eigenvalue_map(_rounded_design(d), ax=ax)
            ax.set_title(_label(d), fontsize="small")
        files["eigenvalues"] = _save(fig, directory / "eigenvalue_maps.png")

    fig, ax = plt.subplots(figsize=(6.4, 4.2), constrained_layout=True)
    plotting.spillover_paper([_rounded_paper(p) for p in study.paper], ax=ax)
    ax.set_title("the paper's control on the FD truth, undamped")
    files["paper"] = _save(fig, directory / "paper_vs_N.png")

    if study.residual_energy:
        n_show = sorted({r.design_modes for r in study.residual_energy})
        n_pick = 2 if 2 in n_show else n_show[0]
        fig, ax = plt.subplots(figsize=(7.5, 4.4), constrained_layout=True)
        plotting.spillover_residual_energy([r for r in study.residual_energy if r.design_modes == n_pick], ax=ax)
        ax.set_title(f"energy share of the modes beyond n = {n_pick}, nonlinear set-point manoeuvre "
                     f"(N = {study.settings['sim_intervals']})", fontsize="small")
        files["energy"] = _save(fig, directory / "residual_energy.png")
    return files


def _rounded_design(d):
    """``d`` with its eigenvalues rounded to their normwise bound (drawn, not their rounding noise)."""
    from dataclasses import replace

    from vfm_analysis.linear.accuracy import round_spectrum
    from vfm_analysis.spillover.models import STABILITY_RTOL

    return replace(d, eigenvalues_truth=round_spectrum(d.eigenvalues_truth, STABILITY_RTOL),
                   eigenvalues_design=round_spectrum(d.eigenvalues_design, STABILITY_RTOL))


def _rounded_paper(p):
    """``p`` with its spectral abscissa that of its eigenvalues rounded to their normwise bound."""
    from dataclasses import replace

    from vfm_analysis.linear.accuracy import round_spectrum
    from vfm_analysis.spillover.models import STABILITY_RTOL

    values = round_spectrum(p.eigenvalues, STABILITY_RTOL)
    return replace(p, eigenvalues=values, spectral_abscissa=float(np.max(values.real)))


def _save(fig, path: Path) -> Path:
    from vfm_analysis.reporting.figures import save_figure

    return save_figure(fig, path, dpi=110)  # deterministic PNG, written atomically, figure closed


#: Sources of the reference band of structural damping (cited in the report).
DAMPING_SOURCES = (
    "L. Cremer, M. Heckl, B. A. T. Petersson, *Structure-Borne Sound*, 3rd ed., Springer, 2005, "
    "ch. 3 (loss factors of materials: of order 1e-4 for aluminium and steel themselves, far more in "
    "jointed and coated structures).",
    "C. F. Beards, *Structural Vibration: Analysis and Damping*, Arnold, 1996, ch. 3 (damping of built-up "
    "metal structures; loss factors of 1e-3 to a few 1e-2, i.e. damping ratios zeta = loss factor / 2).",
    "B. J. Lazan, *Damping of Materials and Members in Structural Mechanics*, Pergamon, 1968 (material "
    "damping of structural metals against stress amplitude).",
)


def _crit_text(c) -> str:
    if c is None:
        return "-"
    if c.value is None:
        return f"> {c.upper:g}"
    if c.value == 0:
        return "0 (marginal)" if c.marginal else "0"
    if c.value <= c.lower:
        return f"<= {c.lower:g}"
    return _fmt(c.value, 2)


def _map_table(study, v) -> list[str]:
    """The sample rate x cutoff section: its verdict and one row per cell (formatted, not decided)."""
    lines = ["", "### Sample rate x filter cutoff", "", v["cutoff_map"].heading + ". " + v["cutoff_map"].text,
             "", "| f_s [Hz] | c2 w_xx | cutoff [Hz] | origin | modes kept | undamped abscissa [1/s] | "
             "critical zeta | second grid |", "|---|---|---|---|---|---|---|---|"]
    for p in sorted(study.cutoff_map, key=lambda p: (p.passive_piezo, p.sample_rate, p.cutoff_hz)):
        lines.append(f"| {p.sample_rate:g} | {'passive' if p.passive_piezo else 'held'} | {p.cutoff_hz:.4g} | "
                     f"{p.origin} | {p.kept_modes} | {'stable' if p.stable else _fmt(p.spectral_abscissa)} | "
                     f"{_fmt(p.critical_zeta, 2) if p.critical_zeta is not None else '> max'} | "
                     f"{_map_check_cell(p)} |")
    return lines


def _map_check_cell(p) -> str:
    """What the second grid says of a map cell (formatted: the check is the study's)."""
    if p.resolved is None:
        return "not rechecked"
    what = "stable" if p.check_stable else ("zeta " + (_fmt(p.check_critical_zeta, 2)
                                                        if p.check_critical_zeta is not None else "> max")
                                             if p.stable == p.check_stable else "unstable")
    return f"N = {p.check_intervals}: {what}" + ("" if p.resolved else ", unresolved")


def _conv_cells(st) -> list[str]:
    if st is None or st.convergence is None:
        return ["-", "-", "-"]
    c = st.convergence
    mark = lambda ok: "" if ok else " (not converged)"  # noqa: E731
    return [" / ".join(_fmt(a, 3) if a else "0 (rounding)" for a in c.abscissa_reported) + mark(c.abscissa_converged),
            " / ".join(_crit_text(x) for x in c.eta) + mark(c.eta_converged),
            " / ".join(_crit_text(x) for x in c.zeta) + mark(c.zeta_converged)]


def _mode_cell(mode) -> str:
    if mode is None:
        return "none"
    where = ("unresolved" if not mode["resolved"] else
             "inside the band" if mode["within_validity"] else "beyond the band")
    return f"{_fmt(mode['rate'])} 1/s at {_fmt(mode['frequency_rad_s'])} rad/s, {where}"


def _converged_cell(st, which: str, ev) -> str:
    """The finest grid's value where converged (and resolved), else what is known of it; never a coarse grid's."""
    if st is None or st.convergence is None:
        if which == "abscissa":
            stable = ev.stable_truth if hasattr(ev, "stable_truth") else ev.stable
            return "stable" if stable else "one grid only"
        return "one grid only" if getattr(st, which, None) is not None and getattr(st, which).value != 0 else \
            _crit_text(getattr(st, which, None))
    c = st.convergence
    ok = {"abscissa": c.abscissa_converged, "eta": c.eta_converged, "zeta": c.zeta_converged}[which]
    if not ok:
        return "not converged"
    if not st.resolved_for("rate" if which == "abscissa" else which):
        return "unresolved"
    if which == "abscissa":
        a = c.abscissa_reported[-1]
        return "stable" if a <= 0 else _fmt(a)
    return _crit_text(getattr(c, which)[-1])


def _physical_section(study: SpilloverStudy, physical: SpilloverStudy) -> list[str]:
    """Section 7: the verdicts of the study on the physical link beside the paper's (formatted, not decided)."""
    from vfm_analysis.model.smartlink import ALUMINIUM, GEOMETRY, PZT5A

    v, w = verdicts(study), verdicts(physical)
    s, q = study.settings, physical.settings
    band = q.get("damping_band_at_mode") or w.zeta_band
    lines = [
        "## 7. A physical link beside the paper's",
        "",
        f"The same study on `physical()` (`vfm params --preset physical`): an aluminium link "
        f"{GEOMETRY['L'] * 1e3:g} x {GEOMETRY['b'] * 1e3:g} x {GEOMETRY['t_s'] * 1e3:g} mm (the beam geometry of "
        "Behrens, Moheimani & Fleming, J. Sound Vib. 266 (2003) 929-942, clamped here and carrying the paper's "
        f"payload) covered on both faces by {GEOMETRY['t_p'] * 1e3:g} mm PZT-5A layers (data sheet values of "
        "Erturk & Inman, Piezoelectric Energy Harvesting, Wiley 2011, Table E.1), h_L and beta_L by the paper's "
        "definitions, the paper's link gains kept dimensionless in the link's units "
        "(`vfm_analysis.model.smartlink`). L/a = "
        f"{_fmt(q.get('slenderness'))} against {_fmt(s.get('slenderness'))}: the validity band ends at "
        f"{_fmt(q.get('validity_cutoff_rad_s'), 4)} rad/s against {_fmt(s.get('validity_cutoff_rad_s'), 4)} rad/s. "
        f"Its damping band is the materials' own: a modal damping ratio of {band[0]:.2%} to {band[1]:.2%} by the "
        f"modal strain energy rule (Ungar & Kerwin, J. Acoust. Soc. Am. 34 (1962) 954-957) from aluminium's loss "
        f"factor {ALUMINIUM['loss'][0]:g} to {ALUMINIUM['loss'][1]:g} (Cremer, Heckl & Petersson 2005, Table 3.1; "
        f"Lazan 1968) and PZT-5A's mechanical quality factor {PZT5A['Qm'][0]:g} to {PZT5A['Qm'][1]:g}.",
        "",
        f"Reduced configuration (also in the settings of its JSON, `spillover_physical.json` beside the figures): "
        f"FD truth N = {q['intervals']}, convergence on N = {', '.join(map(str, q['convergence_intervals']))}, "
        f"the paper's law on N = {', '.join(map(str, q['paper_intervals']))}, design order n = "
        f"{', '.join(map(str, q['modes']))} (observer scale {', '.join(f'{x:g}' for x in q['observer_scales'])}), "
        f"patches P = {', '.join(map(str, q['patches']))}, sampled at "
        f"{', '.join(f'{r:g}' for r in q['sample_rates'])} Hz in both piezo forms with and without the filter, "
        f"comparators n = {', '.join(map(str, q.get('comparator_modes') or [])) or 'none'}, modal truth n = "
        f"{q['modal_truth_modes']}; no nonlinear runs, no balanced designs, no cutoff map. The paper's column is "
        "the full study above.",
        "",
        "| verdict | the paper's link | the physical link |",
        "|---|---|---|",
    ]
    for key in v.keys:
        mine = v[key]
        theirs = w[key] if key in w.keys else None
        lines.append(f"| {key} | {mine.heading} ({mine.status}) | "
                     + ("-" if theirs is None else f"{theirs.heading} ({theirs.status})") + " |")
    for key in ("counts", "answer"):
        if key in w.keys:
            lines += ["", f"Physical link, {key}: {w[key].text}"]
    return lines + [""]


def render(study: SpilloverStudy, figure_dir: str, command: str = REGENERATE,
           physical: SpilloverStudy | None = None) -> str:
    """The Markdown report (numbers and verdicts from ``study``, and from ``physical`` beside it when given;
    this function only formats).

    Parameters
    ----------
    study : SpilloverStudy
        The study on the paper's link.
    figure_dir : str
        The figures' directory, relative to the report.
    command : str
        How to regenerate it (quoted in the report).
    physical : SpilloverStudy, optional
        The same study on the physical link (section 7).

    Returns
    -------
    str
        The Markdown text.
    """
    s = study.settings
    N = s["intervals"]
    v = verdicts(study)
    band = tuple(s.get("damping_band_at_mode") or v.zeta_band)
    grids = s.get("convergence_intervals", [])
    lines = [
        "# Spillover: the paper's PDE-based control against designs on an ODE truncation",
        "",
        f"Regenerate with `{command}` (the same study with its JSON and CSV: `vfm spillover --out DIR`). "
        f"Every number below comes from that run: FD truth N = {N} (and N = {', '.join(map(str, grids))} for "
        f"convergence), modal truth n = {s['modal_truth_modes']}, design orders n = {s['modes']}, truth damping "
        f"eta = {s.get('eta', 0):g} s, zeta = {s.get('zeta', 0):g} unless stated.",
        "",
        "The paper (Section 4, last paragraph) claims: *\"compared to the traditional ODE model with modal "
        "truncation, there is no control spillover problem in the proposed control method based on the "
        "infinite dimensional PDE model.\"*",
        "",
        "## Verdict",
        "",
    ]
    for item in v.items:
        lines.append(f"* **{item.heading}.** {item.text}")
    lines += [
        "",
        "## 1. Critical structural damping (the headline)",
        "",
        "A stability verdict on an undamped truth says little: real links are damped. For every design and "
        "realisation, the table gives the smallest structural damping of the truth's link for which the closed "
        "loop is stable: Kelvin-Voigt (moment EI_eff (w_xx + eta w_xxt), every clamped mode damped at "
        "eta omega^2 / 2) and, separately, modal damping (ratio zeta on every clamped-link mode). "
        f"0 = stable undamped; `> max` = unstable over the whole range tried (eta up to {s['eta_range'][1]:g} s, "
        f"zeta up to {s['zeta_range'][1]:g}); `<= min` = stable already at the smallest value tried "
        f"({s['eta_range'][0]:g} s, {s['zeta_range'][0]:g}). Found by bisection in log scale on the spectral "
        f"abscissa to {s['bisection_rtol']:.0%}. *Stable* means spectral abscissa <= {s['stability_rtol']:g} "
        f"max|s|: the undamped residual modes of a passive loop are marginal (rounding puts their real parts at "
        f"about +/-1e-9 1/s), the rigid-body modes are controlled in every loop, and every unstable loop grows at "
        f"least {v.tolerance_margin:.3g} times faster than its own tolerance.",
        "",
        f"*Real links* (shaded in the figure, on the main grid N = {N}): modal damping ratios of light metal "
        f"structures are about "
        f"{v.zeta_band[0]:.1%} to {v.zeta_band[1]:.0%} in their first modes (sources below). Kelvin-Voigt damping "
        f"gives mode k the ratio eta omega_k / 2, so a ratio zeta on mode k is eta = 2 zeta / omega_k; over the "
        f"first two clamped modes of this link that is eta = {v.eta_band[0]:.2g} to {v.eta_band[1]:.2g} s. "
        "Kelvin-Voigt damping grows with frequency (the ratio of mode k is proportional to omega_k), which real "
        "metals do not show; the modal-zeta column is the conservative one for instabilities in high modes.",
        "",
        f"The table quotes each value on the finest grid (N = {grids[-1] if grids else N}) only where it is "
        "converged (section 2); a value decided by an unresolved eigenvalue or not agreeing on the last two grids "
        "is marked so and quoted nowhere. *Unstable mode*: the eigenvalue that decides the undamped abscissa, its "
        "frequency |Im s| and whether it is resolved and inside the validity band. *Ratio at the mode*: the "
        "damping ratio the critical eta (eta omega_u / 2, scaled to the link the mode sees) and the critical zeta "
        f"give that mode; *vs band*: that ratio against {band[0]:.2%} to {band[1]:.2%} "
        f"({'the materials of this link' if s.get('parameter_set') == 'physical' else 'light metal links: a reference, not the paper link, whose material is not stated'}), "
        "only where the mode is resolved and inside the validity band (an instability outside it decides nothing).",
        "",
        "| loop | undamped abscissa [1/s] | unstable mode | critical eta [s] | critical zeta [-] | "
        "ratio at the mode (eta / zeta) | vs band (eta / zeta) |",
        "|---|---|---|---|---|---|---|",
    ]
    records = {id(r.evaluation): r for r in entry_records(study)}
    entries = _fd_entries(study)
    for ev, st in entries:
        r = records[id(ev)]
        at = r.at_mode or {}
        ratio = "-" if r.mode is None else f"{_fmt(at.get('eta'), 2)} / {_fmt(at.get('zeta'), 2)}"
        classes = "-" if r.classes is None else f"{r.classes['eta']} / {r.classes['zeta']}"
        lines.append(f"| {_label(ev)} | {_converged_cell(st, 'abscissa', ev)} | {_mode_cell(r.mode)} | "
                     f"{_converged_cell(st, 'eta', ev)} | {_converged_cell(st, 'zeta', ev)} | {ratio} | {classes} |")
    lines += ["", f"![critical damping]({figure_dir}/critical_damping.png)", "",
              "Sources of the band: " + " ".join(f"[{i + 1}] {src}" for i, src in enumerate(DAMPING_SOURCES)), ""]

    lines += [
        "## 2. Convergence in N",
        "",
        f"Each value on N = {' / '.join(map(str, grids))}; converged when the last two agree to "
        f"{s['convergence_rtol']:.0%} (spectral abscissae below 1e-3 1/s count as marginal and agree). "
        "A value is also *not converged* when the eigenvalue that decides it is not resolved: its rate or "
        f"frequency differs by more than {s.get('resolution_rtol', 0.05):.0%} between the last two grids, or it "
        f"lies above {s.get('resolution_fraction', 0.145):.3g} of the coarser grid's top frequency (where the "
        "scheme's bending stencil errs by more than 5 %), or, for a truncation design, the modal truth disagrees "
        "where it resolves it. Such instabilities belong to the grid, not to the link.",
        "",
        "| loop | undamped abscissa [1/s] | critical eta [s] | critical zeta [-] |",
        "|---|---|---|---|",
    ]
    for ev, st in entries:
        lines.append(f"| {_label(ev)} | " + " | ".join(_conv_cells(st)) + " |")
    lines += ["", f"![convergence]({figure_dir}/convergence_in_N.png)", ""]
    lines += [
        "### Unstable eigenvalues: the link's and the grid's",
        "",
        f"Every unstable eigenvalue of each loop on its finest grid (N = {grids[-1] if grids else N}), undamped, "
        "resolved (the link's: the rate and frequency of its nearest eigenvalue on the next coarser grid agree and "
        "it lies low in the grid) apart from the unresolved ones (the grid's). The validity band ends at "
        f"{_fmt(s.get('validity_cutoff_rad_s'), 4)} rad/s for the paper's laws (EI) and "
        f"{_fmt(s.get('validity_cutoff_short_circuit_rad_s'), 4)} rad/s for the truncation designs (EI_eff): the "
        f"Euler-Bernoulli link errs by more than {s.get('validity_tolerance', 0.05):.0%} against a Timoshenko link "
        f"(shear coefficient {_fmt(s.get('validity_shear_coefficient'), 4)}, Poisson's ratio "
        f"{_fmt(s.get('validity_poisson'))}, L/a = {_fmt(s.get('slenderness'))}) above it. Sampled loops: "
        "s = log(z)/T gives the frequency modulo 2 pi/T, a lower bound of the physical one, so none is placed "
        "inside the band on it.",
        "",
        "| loop | resolved: rate [1/s] at frequency [rad/s] | unresolved: count, fastest rate [1/s] at frequency "
        "[rad/s] |",
        "|---|---|---|",
    ]
    for ev, st in entries:
        res = None if st is None else st.resolution
        if res is None:
            lines.append(f"| {_label(ev)} | - | - |")
            continue
        good = "; ".join(f"{_fmt(a, 4)} at {_fmt(w, 4)}" for a, w in res.resolved_unstable) or "none"
        bad = res.unresolved_unstable
        lines.append(f"| {_label(ev)} | {good} | "
                     + (f"{len(bad)}, {_fmt(bad[0][0], 4)} at {_fmt(bad[0][1], 4)}" if bad else "none") + " |")
    lines += [""]

    lines += [
        "## 3. Truncation designs on the truth",
        "",
        "Each controller is designed on the n-mode assumed-modes model (actuators tau, u_m, u_L) and closed "
        "around the undamped truth. The spillover measures are dimensionless, in the truth's mass-normalised "
        f"modal coordinates eta_k, with the reference modal energy E_ref = {s['reference_energy_J']:g} J (a mode "
        "of energy E_ref has amplitude sqrt(2 E_ref)/omega_k): *B_R* (control spillover) = |phi_k^T B U| / "
        "(omega_k sqrt(2 E_ref)), the square root of the static energy the reference inputs U (10 N m, 40 N, "
        "1 N) put into residual mode k over E_ref; *C_R* (observation spillover) = the signal-to-noise ratio of "
        "residual mode k at energy E_ref in the controller's measurements (noise 1e-3 rad, 1e-3 m, 1e-4 m, "
        "1e-3 1/m; rates in the same numbers per second). *sqrt(zeta) H2* [s^-1/2]: the open-loop H2 norm from "
        "the reference-scaled actuators to the residual energy amplitudes omega_k eta_k / sqrt(2 E_ref) for a "
        "light uniform modal damping zeta, times sqrt(zeta): independent of zeta, so it is the zeta -> 0 limit "
        "in which the stability columns are computed (one damping assumption, none, in every column). "
        "`shift`: the largest move of a residual eigenvalue +/- i omega_k relative to omega_k.",
        "",
        "| design | truth | abscissa design [1/s] | abscissa truth [1/s] | min residual damping | shift | "
        "max B_R | max C_R | sqrt(zeta) H2 [s^-1/2] | critical eta [s] | critical zeta |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    pairs = [(d, st) for d, st in study.entries() if hasattr(d, "eigenvalues_design")]
    for d, st in sorted(pairs, key=lambda r: (r[0].kind, not r[0].settings.get("strain", False),
                                              r[0].settings.get("observer_scale", 0), r[0].truth_model,
                                              r[0].design_modes)):
        lines.append(
            f"| {_label(d)} | {d.truth_model} {d.truth_size} | {_fmt(d.spectral_abscissa_design)} | "
            f"{'stable' if d.stable_truth else _fmt(d.spectral_abscissa_truth)} | "
            f"{_fmt(_noise_free(d.residual_min_damping))} | {_fmt(d.residual_shift)} | "
            f"{_fmt(float(np.max(d.control_spillover, initial=0)))} | "
            f"{_fmt(float(np.max(d.observation_spillover, initial=0)))} | {_fmt(d.h2_residual)} | "
            f"{_crit_text(st.eta if st else None)} | {_crit_text(st.zeta if st else None)} |")
    lines += ["", f"![abscissa against n]({figure_dir}/abscissa_vs_modes.png)", "",
              f"![eigenvalue maps]({figure_dir}/eigenvalue_maps.png)", ""]
    if "comparators" in v.keys:
        lines += ["*Comparators* (LQG with a second-order Butterworth low-pass on every measurement, cutoff "
                  "5 times the highest design mode; collocated tip rate feedback u_L = -k w_L_t with the rigid-body "
                  "loops closed by the paper's PD gains; `vfm_analysis.spillover.comparators`): "
                  + v["comparators"].heading + ". " + v["comparators"].text, ""]

    from vfm_analysis.spillover.verdicts import family_pairs

    family = family_pairs(study)
    if family:
        lines += [
            "### Modal against balanced truncation",
            "",
            "The same LQR + Kalman design (weights on the physical signals theta, r, w_L and the inputs, so they "
            "do not depend on the coordinates; observer scale 1) on design models of equal order n from two "
            "families: the assumed-modes (modal) model, and a balanced truncation of the FD truth (rigid-body part "
            "kept exactly; flexible part balanced on its Gramians with a reference modal damping of "
            f"{s.get('balancing_damping', 0):g}, the design model being the same projection of the undamped plant). "
            "*Hankel bound*: the a-priori bound 2 sum of the discarded Hankel singular values of the scaled "
            "flexible part (dimensionless). Same truth, same measures, same critical-damping search.",
            "",
            "| n | sensors | modal: abscissa truth [1/s] | modal: critical zeta | balanced: abscissa truth [1/s] "
            "| balanced: critical zeta | Hankel bound |",
            "|---|---|---|---|---|---|---|",
        ]
        for p in family:
            lines.append(
                f"| {p.design_modes} | {'theta, r, w_L, strain' if p.strain else 'theta, r, w_L'} | "
                f"{'stable' if p.modal.stable_truth else _fmt(p.modal.spectral_abscissa_truth)} | "
                f"{_crit_text(p.modal_stability.zeta if p.modal_stability else None)} | "
                f"{'stable' if p.balanced.stable_truth else _fmt(p.balanced.spectral_abscissa_truth)} | "
                f"{_crit_text(p.balanced_stability.zeta if p.balanced_stability else None)} | "
                f"{_fmt(p.hankel_bound)} |")
        if study.subspace_angles:
            lines += ["", "Largest principal angle between the balanced and the modal design subspaces (energy "
                      "inner product; `vfm_analysis.spillover.angles`):", "",
                      "| n | sensors balanced towards | largest angle [degrees] |", "|---|---|---|"]
            for a in study.subspace_angles:
                lines.append(f"| {a.order} | {'theta, r, w_L, strain' if a.strain else 'theta, r, w_L'} | "
                             f"{_fmt(a.largest_deg, 2)} |")
        lines += ["", v["reduction_family"].heading + ". " + v["reduction_family"].text, ""]

    lines += ["## 4. The paper's control as modelled, on the FD truth", "",
              "Case 3 linearised at t -> infinity (each Pi(e, lambda) -> -2 lambda_inf e), with the voltage as "
              "the simulator applies it: v_xx of (26) in (11) and v_x(L) of (38) in (13); undamped link. "
              + v["paper_model"].text, "",
              "| N | spectral abscissa [1/s] | smallest damping ratio | critical eta [s] | critical zeta |",
              "|---|---|---|---|---|"]
    for p, st in sorted(((p, st) for p, st in study.entries()
                         if getattr(p, "variant", None) == "distributed"), key=lambda r: r[0].intervals):
        lines.append(f"| {p.intervals} | {_fmt(p.spectral_abscissa, 6)} | {_fmt(p.min_damping)} | "
                     f"{_crit_text(st.eta if st else None)} | {_crit_text(st.zeta if st else None)} |")
    lines += ["", f"![paper vs N]({figure_dir}/paper_vs_N.png)", "",
              "The smallest damping *ratio* falls as 1/N^2 only because the grid adds ever faster modes that "
              "all decay at the rate of the distributed damper; it is not a loss of stability.", ""]

    lines += ["## 5. Realisations of the voltage (26)", "",
              f"FD truth N = {N}, undamped. The voltage acts on the link only through the piezo's weak form "
              "-(b h_L/beta_L) int v delta(w_xx) dx, i.e. through v_xx, v(L) and v_x(L). *(26) as printed*: "
              "double integrals from x = 0; *from the free end*: int_x^L int_chi^L, which gives the same v_xx, "
              "v(L) = c2 w_xx(L) = 0 and v_x(L) = c2 w_xxx(L), i.e. (38) since c2 = h_L/b; *P = ...*: the voltage "
              "uniform on P equal patches, equal to the patch average; *collocated patch law*: each patch's "
              "voltage from its own mean curvature and curvature rate, v_p = c2 (kbar_p + T_d kbar_p_t), T_d "
              "matching kd4 on the first mode; *sampled*: theta, r, w_L and their rates measured continuously "
              "(Remark 1), the free-end voltage computed every T from sampled w with w_t = (w_k - w_k-1)/T and "
              "held (exact discrete-time loop); *c2 w_xx passive*: the same with the term c2 w_xx of (26), the "
              "layer's own open-circuit voltage by (12), supplied continuously by open electrodes or a charge "
              "drive, and only the kp4, kd4 parts sampled and held; *modal lowpass F Hz*: the sensed field first "
              "projected on the clamped-link modes below F (the study's rule F = f_s / 10 unless stated).", "",
              "| realisation | spectral abscissa [1/s] | smallest damping | spectral radius |", "|---|---|---|---|"]
    for p in study.paper:
        if p.variant == "distributed":
            continue
        lines.append(f"| {_label(p)} | {_fmt(p.spectral_abscissa)} | {_fmt(_noise_free(p.min_damping))} | "
                     f"{_fmt(p.spectral_radius, 6) if p.spectral_radius else '-'} |")
    if study.cutoff_map:
        lines += _map_table(study, v)
    if study.diagnostics:
        lines += ["", "The same with terms of (26) switched off (as printed, distributed; and sampled at the "
                  "highest rate):", "",
                  "| variant | spectral abscissa [1/s] | spectral radius |", "|---|---|---|"]
        for p in study.diagnostics:
            lines.append(f"| {p.name} | {_fmt(p.spectral_abscissa)} | "
                         f"{_fmt(p.spectral_radius, 6) if p.spectral_radius else '-'} |")
    if study.residual_energy:
        lines += ["", "## 6. Time domain: residual-mode energy in the nonlinear simulator", "",
                  f"The set-point manoeuvre of the paper (rest to theta_d, r_d), nonlinear FD model at "
                  f"N = {s['sim_intervals']}, gravity fed forward, undamped link. Share = energy of the "
                  "clamped-link modes beyond n over the link's vibration energy; *weighted* = int residual dt / "
                  "int total dt; *peak* = largest share while the link holds at least 1 % of its peak energy "
                  "(the figure draws the share only there); *final* = the share at the end of the run.", "",
                  "| run | n | status | weighted share | peak share | final share |", "|---|---|---|---|---|---|"]
        for r in study.residual_energy:
            status = r.status if r.status == "completed" else f"{r.status} at {r.stop_time:.3g} s"
            lines.append(f"| {r.name} | {r.design_modes} | {status} | {_fmt(r.weighted_share)} | "
                         f"{_fmt(r.peak_share)} | {_fmt(r.final_share)} |")
        lines += ["", f"![residual energy]({figure_dir}/residual_energy.png)"]
    if physical is not None:
        lines += [""] + _physical_section(study, physical)
    return "\n".join(lines) + "\n"


def _noise_free(x):
    """A damping ratio below 1e-8 is an undamped mode's rounding noise: shown as 0."""
    return 0.0 if x is not None and np.isfinite(x) and abs(x) < 1e-8 else x


def write(reports_dir: str | Path = "reports", *, progress: bool = True, params: Params | None = None,
          with_physical: bool = True, **study_options) -> Path:
    """Run the default spillover study and write ``spillover.md`` with its figures.

    On the paper's parameters (and ``with_physical``) the reduced study on the physical link
    (:data:`~vfm_analysis.spillover.settings.PHYSICAL_REDUCED`) runs too, its verdicts beside the paper's
    in section 7 and its JSON in ``spillover_physical.json`` beside the figures.

    Parameters
    ----------
    reports_dir : str or Path
        Where ``spillover.md`` and its figures go.
    progress : bool
        Progress on stderr.
    params : Params, optional
        The paper's by default.
    with_physical : bool
        Also run the physical link's reduced study.
    **study_options
        Overrides of :func:`~vfm_analysis.spillover.study.run`'s defaults.

    Returns
    -------
    Path
        The report written.
    """
    from vfm_analysis.model.params import physical as physical_params
    from vfm_analysis.model.params import preset_name
    from vfm_analysis.spillover.settings import PHYSICAL_REDUCED

    params = paper() if params is None else params
    reports_dir = Path(reports_dir)
    options = dict(DEFAULTS)
    options.update(study_options)
    _say(progress, "running the study (designs, truths, patches, sampling, nonlinear runs)")
    study = run(params, progress=progress, **options)
    physical = None
    if preset_name(params) == "paper" and with_physical:
        _say(progress, "running the reduced study on the physical link")
        physical = run(physical_params(), progress=progress, **PHYSICAL_REDUCED)
    figure_dir = reports_dir / FIGURE_DIR
    with result_files.atomic_directory(figure_dir, force=True, marker="spillover.json") as tmp:
        write_outputs(study, tmp)
        if physical is not None:
            (tmp / "spillover_physical.json").write_text(strict.dumps(physical.as_dict(), indent=1),
                                                         encoding="utf-8")
    return result_files.write_text_atomic(reports_dir / REPORT_NAME, render(study, FIGURE_DIR.as_posix(), physical=physical))
