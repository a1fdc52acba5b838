"""Report: does the paper's PDE-based control avoid spillover? (``reports/spillover.md``)

:func:`write_outputs` turns a :class:`~vfm_analysis.spillover.study.SpilloverStudy`
into files (JSON summary, CSV table, figures); ``vfm spillover`` uses it.
:func:`write` runs the default study and writes the Markdown report with the
verdict; ``vfm report`` calls it. Every number in the report comes from the
study run by that command.
"""

from __future__ import annotations

import csv
import io as _stringio
import json
import sys
from pathlib import Path

import numpy as np

from vfm_analysis.results import files as io
from vfm_analysis.model.params import Params, paper
from vfm_analysis.spillover.settings import DEFAULTS
from vfm_analysis.spillover.study import SpilloverStudy, run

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
    if d.kind == "lqr_observer":
        strain = "theta, r, w_L + strain" if d.settings.get("strain") else "theta, r, w_L"
        return f"LQR + Kalman ({strain}), observer x{d.settings.get('observer_scale'):g}"
    return f"modal PD, collocated (zeta {d.settings.get('damping'):g})"


def table_csv(study: SpilloverStudy) -> str:
    """One CSV row per design and truth, and per variant of the paper's control."""
    buf = _stringio.StringIO()
    fields = ["name", "kind", "design_modes", "patches", "sample_rate_hz", "truth_model", "truth_size",
              "spectral_abscissa_design", "spectral_abscissa_truth", "residual_min_damping", "residual_shift",
              "control_spillover_max", "observation_spillover_max", "h2_residual", "min_damping"]
    writer = csv.DictWriter(buf, fieldnames=fields)
    writer.writeheader()
    for entry in study.as_json()["designs"]:
        row = {k: entry.get(k) for k in fields}
        row["truth_model"] = entry["truth"]["model"]
        row["truth_size"] = entry["truth"]["intervals"] or entry["truth"]["modes"]
        writer.writerow(row)
    return buf.getvalue()


def write_outputs(study: SpilloverStudy, directory: Path) -> dict[str, Path]:
    """Write ``spillover.json``, ``spillover.csv`` and the figures into ``directory``."""
    import matplotlib.pyplot as plt

    from vfm_analysis import plotting

    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    files = {}
    (directory / "spillover.json").write_text(json.dumps(study.as_json(), indent=1), encoding="utf-8")
    files["json"] = directory / "spillover.json"
    (directory / "spillover.csv").write_text(table_csv(study), encoding="utf-8")
    files["csv"] = directory / "spillover.csv"

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.6), constrained_layout=True)
    plotting.spillover_abscissa(study.designs, ax=axes[0], truth_model="fd")
    axes[0].set_title(f"truncation designs on the FD truth (N = {study.settings['intervals']})")
    plotting.spillover_abscissa(study.designs, ax=axes[1], truth_model="modal")
    axes[1].set_title(f"on the modal truth (n = {study.settings['modal_truth_modes']})")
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
            plotting.spillover_eigenvalue_map(d, ax=ax)
            ax.set_title(_label(d) + f", n = {d.design_modes}", fontsize="small")
        files["eigenvalues"] = _save(fig, directory / "eigenvalue_maps.png")

    fig, ax = plt.subplots(figsize=(6.4, 4.2), constrained_layout=True)
    plotting.spillover_paper(study.paper, ax=ax)
    ax.set_title("the paper's control on the FD truth")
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


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def render(study: SpilloverStudy, figure_dir: str, command: str = REGENERATE) -> str:
    """The Markdown report (numbers from ``study``)."""
    s = study.settings
    N = s["intervals"]
    designs = study.designs
    lines = [
        "# Spillover: the paper's PDE-based control against designs on an ODE truncation",
        "",
        f"Regenerate with `{command}` (the same study with its JSON and CSV: `vfm spillover --out DIR`). "
        f"Every number below comes from that run "
        f"(FD truth N = {N}, modal truth n = {s['modal_truth_modes']}, design orders n = {s['modes']}).",
        "",
        "The paper (Section 4, last paragraph) claims: *\"compared to the traditional ODE model with modal "
        "truncation, there is no control spillover problem in the proposed control method based on the "
        "infinite dimensional PDE model.\"*",
        "",
    ]
    lines += _verdict(study)
    lines += ["", "## 1. Truncation designs on the truth", "",
              "Each controller is designed on the n-mode assumed-modes model (actuators tau, u_m, u_L) and "
              "closed around the truth. *Control spillover* is the norm of the residual modes' rows of the "
              "truth's input matrix in its mass-normalised modal coordinates (Balas' B_R), *observation "
              "spillover* the norm of their columns of the measurement matrix (C_R; rates weighted by omega). "
              "`shift` is the largest move of a residual eigenvalue +/- i omega_k relative to omega_k; "
              "`H2` is the open-loop H2 norm from the actuators to the residual modal coordinates with a "
              "reference damping of 1 %.", "",
              "| design | n | truth | abscissa design [1/s] | abscissa truth [1/s] | min residual damping | "
              "shift | max B_R | max C_R | H2 |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    for d in sorted(designs, key=lambda d: (d.kind, not d.settings.get("strain", False),
                                              d.settings.get("observer_scale", 0), d.truth_model, d.design_modes)):
        truth = f"{d.truth_model} {d.truth_size}"
        lines.append(
            f"| {_label(d)} | {d.design_modes} | {truth} | {_fmt(d.spectral_abscissa_design)} | "
            f"{_fmt(d.spectral_abscissa_truth)} | {_fmt(d.residual_min_damping)} | {_fmt(d.residual_shift)} | "
            f"{_fmt(float(np.max(d.control_spillover, initial=0)))} | "
            f"{_fmt(float(np.max(d.observation_spillover, initial=0)))} | {_fmt(d.h2_residual)} |")
    lines += ["", f"![abscissa against n]({figure_dir}/abscissa_vs_modes.png)", "",
              f"![eigenvalue maps]({figure_dir}/eigenvalue_maps.png)", ""]
    lines += ["## 2. The paper's control on the FD truth", "",
              "Case 3 linearised at t -> infinity (each Pi(e, lambda) -> -2 lambda_inf e), with the voltage as "
              "the simulator applies it: v_xx of (26) in (11) and v_x(L) of (38) in (13).", "",
              "| N | spectral abscissa [1/s] | smallest damping ratio | slowest flexible decay rate [1/s] |",
              "|---|---|---|---|"]
    for p in sorted((p for p in study.paper if p.variant == "distributed"), key=lambda p: p.intervals):
        decay = _slowest_flexible_decay(p)
        lines.append(f"| {p.intervals} | {_fmt(p.spectral_abscissa, 6)} | {_fmt(p.min_damping)} | {_fmt(decay, 4)} |")
    lines += ["", f"![paper vs N]({figure_dir}/paper_vs_N.png)", "",
              "The damping *ratio* of the highest mode falls as 1/N^2 because every flexible mode decays at "
              "the same rate kd4/(2 rho) = {:.4g} 1/s (the distributed damper kd4 acts on every wavelength "
              "alike): the ratio -Re/|s| shrinks only because |s| grows.".format(
                  paper().proposed.kd4 / (2 * paper().plant.rho)), ""]
    lines += ["## 3. Actuation and sensing the paper assumes away", "",
              f"FD truth N = {N}. *Patches*: the voltage is uniform on each of P equal piezo patches and "
              "equals the patch average of v(x, t) of (26) (gravity fed forward); it acts through the piezo's "
              "weak form -(b h_L/beta_L) int v delta(w_xx) dx (moment pairs at the patch ends), so v_x(L) = 0 "
              "and (38) is not available. *Distributed, weak form*: v(x, t) of (26) applied point by point "
              "through the same physics, which does not impose v(L) = 0 (model.md 8.3). *Sampled*: theta, r, "
              "w_L and their rates measured continuously (Remark 1), the distributed voltage computed every "
              "T from sampled w with w_t = (w_k - w_k-1)/T and held (exact discrete-time closed loop).", "",
              "| variant | P | sample rate [Hz] | spectral abscissa [1/s] | smallest damping | spectral radius |",
              "|---|---|---|---|---|---|"]
    for p in study.paper:
        if p.variant == "distributed":
            continue
        lines.append(f"| {p.name} | {_fmt(p.patches) if p.patches else '-'} | "
                     f"{_fmt(p.sample_rate) if p.sample_rate else '-'} | {_fmt(p.spectral_abscissa)} | "
                     f"{_fmt(p.min_damping)} | {_fmt(p.spectral_radius, 6) if p.spectral_radius else '-'} |")
    if study.diagnostics:
        lines += ["", "What destabilises it: the same variants with terms of (26) switched off.", "",
                  "| variant | spectral abscissa [1/s] | spectral radius |", "|---|---|---|"]
        for p in study.diagnostics:
            lines.append(f"| {p.name} | {_fmt(p.spectral_abscissa)} | "
                         f"{_fmt(p.spectral_radius, 6) if p.spectral_radius else '-'} |")
    if study.residual_energy:
        lines += ["", "## 4. Time domain: residual-mode energy in the nonlinear simulator", "",
                  f"The set-point manoeuvre of the paper (rest to theta_d, r_d), nonlinear FD model at "
                  f"N = {s['sim_intervals']}, gravity fed forward. Share = energy of the clamped-link modes "
                  "beyond n over the link's vibration energy; *weighted* = int residual dt / int total dt; "
                  "*peak* = largest share while the link holds at least 1 % of its peak energy.", "",
                  "| run | n | status | weighted share | peak share |", "|---|---|---|---|---|"]
        for r in study.residual_energy:
            status = r.status if r.status == "completed" else f"{r.status} at {r.stop_time:.3g} s"
            lines.append(f"| {r.name} | {r.design_modes} | {status} | {_fmt(r.weighted_share)} | "
                         f"{_fmt(r.peak_share)} |")
        lines += ["", f"![residual energy]({figure_dir}/residual_energy.png)"]
    lines += ["", "## What it means", ""] + _meaning(study)
    return "\n".join(lines) + "\n"


def _verdict(study: SpilloverStudy) -> list[str]:
    fd_lqr = [d for d in study.designs if d.kind == "lqr_observer" and d.truth_model == "fd"]
    unstable_lqr = [d for d in fd_lqr if d.stable_design and not d.stable_truth]
    pd = [d for d in study.designs if d.kind == "modal_pd" and d.truth_model == "fd"]
    pd_ok = all(d.spectral_abscissa_truth < 1e-6 for d in pd)
    papers = [p for p in study.paper if p.variant == "distributed"]
    paper_ok = all(p.stable for p in papers)
    patches = [p for p in study.paper if p.variant == "patches"]
    patches_ok = [p for p in patches if p.stable]
    sampled = [p for p in study.paper if p.variant == "sampled"]
    sampled_ok = [p for p in sampled if p.stable]
    Ns = ", ".join(str(p.intervals) for p in sorted(papers, key=lambda p: p.intervals))
    spread = float(np.ptp([p.spectral_abscissa for p in papers])) if papers else float("nan")
    decays = [_slowest_flexible_decay(p) for p in papers] or [float("nan")]
    out = ["## Verdict", ""]
    out.append(
        f"* **Holds, for the law as the paper models it.** With the distributed voltage entering through v_xx "
        f"in (11) and v_x(L) by (38), the linearised Case 3 closed loop on the FD truth is "
        f"{'stable for every N tried (' + Ns + ')' if paper_ok else 'NOT stable for every N tried'}; "
        f"its spectral abscissa stays within {_fmt(spread)} 1/s of {_fmt(papers[0].spectral_abscissa, 6)} 1/s "
        f"for every N (the slowest motion is a rigid-body mode), and the slowest flexible mode decays at "
        + (f"{_fmt(min(decays), 4)} 1/s for every N" if _fmt(min(decays), 4) == _fmt(max(decays), 4)
           else f"{_fmt(min(decays), 4)} to {_fmt(max(decays), 4)} 1/s")
        + ", however many modes the grid resolves. "
        "There is no truncation, hence nothing residual to spill into: the feedback damps every wavelength "
        "alike (collocated, distributed sensing and actuation).")
    strain = [d for d in fd_lqr if d.settings.get("strain")]
    plain = [d for d in fd_lqr if not d.settings.get("strain")]
    worst_plain = max(plain, key=lambda d: d.spectral_abscissa_truth) if plain else None
    if worst_plain is not None:
        eig = worst_plain.eigenvalues_truth
        freq = abs(eig[np.argmax(eig.real)].imag)
    out.append(
        f"* **Truncation designs do spill over.** {len(unstable_lqr)} of {len(fd_lqr)} observer-based LQR "
        f"designs that are stable on their n-mode model are unstable on the FD truth. With strain gauges "
        f"(which see high modes through w_xx ~ beta^2) the truth's spectral abscissa reaches "
        f"{_fmt(min(d.spectral_abscissa_truth for d in strain))} to {_fmt(max(d.spectral_abscissa_truth for d in strain))} 1/s"
        + _strain_runs(study) + "; with theta, r, w_L only it is "
        f"{_fmt(min(d.spectral_abscissa_truth for d in plain))} to {_fmt(max(d.spectral_abscissa_truth for d in plain))} 1/s"
        + (f", the worst mode at {freq:.3g} rad/s, far above the design band" if worst_plain is not None else "")
        + " (observation spillover through w_L and control spillover through u_L together; first-order "
        "perturbation theory predicts the same shift, see tests/test_spillover.py). The collocated modal PD, "
        f"whose sensors and actuators share their weights, {'stays stable on every truth' if pd_ok else 'does not stay stable'}: "
        f"it has nonzero spillover measures, but collocation makes it passive, so spillover costs damping, "
        f"not stability.")
    out.append(
        f"* **Fails once the actuation the paper assumes away is made physical.** With the voltage on P "
        f"piezo patches (P = {', '.join(str(p.patches) for p in patches if p.patches)}), "
        f"{len(patches_ok)} of {len([p for p in patches if p.patches])} patch layouts are stable, and the "
        f"law (26) applied as a physical distributed voltage is "
        f"{'stable' if any(p.stable for p in patches if p.patches is None) else 'unstable'}: the double "
        f"integrals of (26) make v(L) and v_x(L) nonzero, which the paper's (11), (13) and (38) leave out "
        f"(model.md 8.3). With w_t by backward differences of samples and "
        f"the voltage held, {len(sampled_ok)} of {len(sampled)} sample rates tried "
        f"({', '.join(f'{p.sample_rate:g} Hz' for p in sampled)}) give a stable loop on the N = "
        f"{study.settings['intervals']} truth. " + _diagnosis(study)
        + " This is spillover by another route: a PDE-based law needs the whole field, and any realisable "
        "sensing and actuation truncates it.")
    return out


def _slowest_flexible_decay(p) -> float:
    """-max Re over the flexible modes (|Im| > 100 rad/s, well above the rigid-body dynamics) [1/s]."""
    flex = p.eigenvalues[np.abs(p.eigenvalues.imag) > 100.0]
    return float(-np.max(flex.real)) if flex.size else float("nan")


def _strain_runs(study: SpilloverStudy) -> str:
    runs = [r for r in study.residual_energy if r.name.endswith("strain")]
    if not runs:
        return ""
    diverged = [r for r in runs if r.status == "diverged"]
    if not diverged:
        return f", though its {len(runs)} nonlinear runs complete"
    last = max(r.stop_time for r in diverged)
    return f", and {len(diverged)} of its {len(runs)} nonlinear runs diverge, all by t = {last:.2g} s"


def _diagnosis(study: SpilloverStudy) -> str:
    """Which terms of (26) the diagnostics show to be the destabilising ones."""
    def stable(variant, label):
        found = [p for p in study.diagnostics if p.variant == variant and p.name.endswith(", " + label)]
        return found[0].stable if found else None

    parts = []
    if stable("patches", "kd4 = 0") and stable("patches", "kp4 = 0") is False:
        parts.append("the weak-form instability goes with kd4 (the double integral of w_t, whose boundary "
                     "terms at x = L feed the tip velocity back)")
    if stable("sampled", "kp4 = kd4 = 0") is False:
        parts.append("the sampled one remains with the curvature feedback c2 w_xx and (38) alone, which cancel "
                     "the piezo softening on every mode; held over a period, that stiffness lags and "
                     "destabilises the modes far above the Nyquist rate")
    if not parts:
        return "The diagnostics of section 3 do not single out one term of (26)."
    return "The diagnostics of section 3 locate the failures: " + "; ".join(parts) + "."


def _meaning(study: SpilloverStudy) -> list[str]:
    return [
        "* The paper's claim is true of its idealised model and false as an engineering statement. The "
        "absence of spillover comes from distributed, collocated sensing and actuation with no delay; it is "
        "not a property of designing on a PDE instead of an ODE.",
        "* An ODE-truncation design is safe on the truth when it is collocated (passive); an observer-based "
        "design is not, and the more its sensors see the high modes (strain), the worse.",
        "* Before implementing (23)-(26), check the patch layout and the sampling rate against the truth "
        "model with `vfm spillover --patches ... --intervals ...`: the FD truth resolves the modes that the "
        "hold and the patches destabilise.",
    ]


def write(reports_dir: str | Path = "reports", *, progress: bool = True, params: Params | None = None,
          **study_options) -> Path:
    """Run the default spillover study and write ``spillover.md`` with its figures."""
    params = paper() if params is None else params
    reports_dir = Path(reports_dir)
    options = dict(DEFAULTS)
    options.update(study_options)
    _say(progress, "running the study (designs, truths, patches, sampling, nonlinear runs)")
    study = run(params, progress=progress, **options)
    figure_dir = reports_dir / FIGURE_DIR
    with io.atomic_directory(figure_dir, force=True, marker="spillover.json") as tmp:
        write_outputs(study, tmp)
    return io.write_text_atomic(reports_dir / REPORT_NAME, render(study, FIGURE_DIR.as_posix()))
