"""Report: what the paper's law asks of real hardware (actuator authority, delay, model error, margins).

``write(reports_dir)`` runs :func:`vfm_analysis.studies.hardware.hardware_study`
(the study ``vfm hardware`` writes too) and renders ``hardware.md`` with the
figures in ``figures/hardware/``. The margins on N = 20 .. 320 (minutes) are
stored in ``data/hardware_margins.json`` and reused while their settings match
(``full`` recomputes them). Every sentence comes from the study's
sentence functions (:func:`~vfm_analysis.studies.hardware.authority_sentences`
and the others); this module only formats.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from vfm_analysis.studies import hardware as hw
from vfm_analysis.studies.noise import noise_sentences, noise_study

__all__ = ["write", "render", "MARGINS_FILE", "NOISE_FILE"]

#: The stored margins (the costly part: N up to 320), under the reports' data folder.
MARGINS_FILE = "hardware_margins.json"
#: The stored sensor-noise study (minutes of runs), under the reports' data folder.
NOISE_FILE = "hardware_noise.json"


def _margin_settings() -> dict:
    """The settings a stored margins table must have been computed with to be reused."""
    return {"intervals": list(hw.MARGIN_GRIDS), "voltage_intervals": list(hw.MARGIN_VOLTAGE_GRIDS),
            "points": hw.MARGIN_POINTS, "voltage_points": hw.MARGIN_VOLTAGE_POINTS}

_NAME = "hardware"
_CASES = ("proposed", "pid")
_CASE = {"proposed": "Case 3 (proposed)", "pid": "Case 2 (PID)"}
_UNIT = {"tau": "N m", "u_m": "N", "u_L": "N", "v": "V", "all_scaled": "-"}


def _f(x) -> str:
    """A table cell: 3 significant digits, '-' for None."""
    return "-" if x is None else f"{x:.3g}"


def _authority(data) -> list:
    n, n2 = data["intervals"], data["check_intervals"]
    lines = [f"| case | actuator | least limit (N = {n}) | least limit (N = {n2}) | peak demand (N = {n}) |",
             "|---|---|---|---|---|"]
    for case in _CASES:
        for t in hw.TARGETS:
            peak = data["peak_demand"][case].get(t) if t != "all_scaled" else 1.0
            lines.append(f"| {_CASE[case]} | {t} [{_UNIT[t]}] | {_f(data['least_authority'][case][t])} | "
                         f"{_f(data['least_authority_check'][case][t])} | {_f(peak)} |")
    return lines


def _curve_table(curve) -> list:
    grids = curve["intervals"]
    head = " | ".join(f"eta N = {n} [s]" for n in grids) + " | " + " | ".join(f"zeta N = {n}" for n in grids)
    lines = [f"| delay [s] | {head} |", "|---" * (1 + 2 * len(grids)) + "|"]
    for i, d in enumerate(curve["delays_s"]):
        cells = [_f(curve["critical_eta"][str(n)][i]) for n in grids] + \
                [_f(curve["critical_zeta"][str(n)][i]) for n in grids]
        lines.append(f"| {d:.3g} | " + " | ".join(cells) + " |")
    return lines


def _margins_table(m) -> list:
    lines = ["| N | channel | gain margin | phase margin [deg] | disk margin | delay margin [s] |",
             "|---|---|---|---|---|---|"]
    for n, d in m.items():
        for ch in ("tau", "u_m", "u_L"):
            x = d["inputs"][ch]
            gm = "inf" if x["gain_margin"] is None else _f(x["gain_margin"])
            lines.append(f"| {n} | {ch} | {gm} | {_f(x['phase_margin_deg'])} | {_f(x['disk_margin'])} | "
                         f"{_f(x['delay_margin_s'])} |")
        lines.append(f"| {n} | v | | | | {_f(d['inputs']['v']['delay_margin_s'])} |")
        lines.append(f"| {n} | tau, u_m, u_L together | | | {_f(d['multiloop_disk_margin'])} | |")
    return lines


def _f4(x) -> str:
    """A factor: 4 significant digits (enough decimals for 3 of f - 1 near 1), '-' for None."""
    return hw.factor_text(x)


def _errors_table(data) -> list:
    lines = ["| case | model error | linear range of f | funnels' range of f (N) | funnels' range of f (2N) |",
             "|---|---|---|---|---|"]
    for case in _CASES:
        for e, r in data["model_error"][case].items():
            lin = "no linear loop" if r["linear"] is None else f"[{_f4(r['linear'][0])}, {_f4(r['linear'][1])}]"
            lines.append(f"| {_CASE[case]} | {hw.MODEL_ERRORS[e]} | {lin} | [{_f4(r['funnels'][0])}, "
                         f"{_f4(r['funnels'][1])}] | [{_f4(r['funnels_2N'][0])}, {_f4(r['funnels_2N'][1])}] |")
    return lines


def render(data: dict, figures: dict) -> str:
    """The Markdown of the report.

    Parameters
    ----------
    data : dict
        The JSON data of :func:`~vfm_analysis.studies.hardware.hardware_study` (its sentences included).
    figures : dict
        ``{name: path}`` of the figures, relative to the report.

    Returns
    -------
    str
        The Markdown text.
    """
    s = data["settings"]
    cheb, samp = data["chebyshev_check"], data["sampled_check"]
    out = ["# What the paper's law asks of real hardware", "",
           "Regenerate with `vfm report --only hardware` (or `vfm report`); `vfm hardware --out DIR` writes the "
           "same study's numbers as JSON. The linearised loops are those of `vfm margins` on the FD model; the "
           f"nonlinear runs are the simulator's ({s['t_end']:g} s, N = {s['intervals']} with a check on "
           f"N = {2 * s['intervals']}). Grids and tolerances are chosen so that the study costs a few tens of "
           "seconds; each section states its own.", "",
           "## Least actuator authority", "",
           "The smallest symmetric limit of one actuator (the others unlimited), and the smallest common fraction of "
           "all four peak demands, for which the run completes with every funnel held; bisection in log(limit) to "
           f"a relative {s['authority_rtol']:g}.", ""]
    out += _authority(data) + [""] + [f"- {x}" for x in hw.authority_sentences(data)] + [""]
    if "funnels" in figures:
        out += [f"![The funnels of Case 3 with all four actuators at the critical common limit]({figures['funnels']})",
                ""]
    out += ["## The voltage's delay and the structural damping it needs", "",
            "The critical damping is the smallest Kelvin-Voigt time constant eta (or modal damping ratio zeta) of "
            "the link for which the loop with the piezo voltage delayed is stable, found as the spillover study "
            "finds it (`spillover.critical.critical_damping`: bisection in log scale to 5 %, eta in "
            "[1e-12, 1e-3] s, zeta in [1e-9, 1]; 0: stable undamped, '-': unstable up to the upper end). The delayed "
            "loop's eigenvalues are those of the Chebyshev collocation of the delay line of order "
            f"{s['chebyshev_order']} on FD grids N = {', '.join(map(str, s['curve_grids']))}.", "",
            "Error control: the critical values again with the collocation of twice the order, and by the exact "
            "sampled-data loop (the voltage sampled and held, the delay as whole periods):", ""]
    for case, c in cheb.items():
        out.append(f"- {_CASE[case]}, N = {c['intervals']}, delays {', '.join(f'{d:g}' for d in c['delays_s'])} s: "
                   f"eta {', '.join(_f(v) for v in c['eta'][0])} (order {c['order'][0]}), "
                   f"{', '.join(_f(v) for v in c['eta'][1])} (order {c['order'][1]}); zeta "
                   f"{', '.join(_f(v) for v in c['zeta'][0])}, {', '.join(_f(v) for v in c['zeta'][1])}.")
    steps = "; ".join(f"{k} steps {', '.join(_f(v) for v in row)}" for k, row in samp["sampled"].items())
    out.append(f"- {_CASE['proposed']}, N = {samp['intervals']}, delays "
               f"{', '.join(f'{d:g}' for d in samp['delays_s'])} s: eta {steps}; collocation "
               f"{', '.join(_f(v) for v in samp['chebyshev'])}.")
    out += [""] + [f"- {x}" for x in hw.check_sentences(data)] + [""]
    for case in _CASES:
        out += [f"### {_CASE[case]}", ""] + _curve_table(data["damping_delay"][case]) + [""]
        for which in ("eta", "zeta"):
            key = f"{case}_{which}"
            if key in figures:
                out += [f"![critical {which} against the voltage's delay, {_CASE[case]}]({figures[key]})", ""]
    out += [f"- {x}" for x in hw.delay_sentences(data)] + [""]
    out += ["## Model error in the controller", "",
            "The law runs with its own values ([controller]) on the paper's plant; f is the factor on the law's "
            f"values. Each end by bisection in log f to a relative {s['factor_rtol']:g} (of |log f| where that is "
            f"below 1), searched over [{s['factor_span'][0]:g}, {s['factor_span'][1]:g}]. The linear loop, on N = "
            f"{s['error_linear_intervals']}, is linearised about its rest state: with the law's rho, M, g, h_L or "
            "beta_L not the plant's, gravity is not cancelled and the loop rests off the set point (Case 3 with "
            "static errors, which its Pi terms answer only inside their final bounds lambda_i_inf; Case 2 with "
            "e = 0 held by its integrators and a static deflection), found by Newton's method continued from the "
            "plant's values (`linear.equilibrium`); 'no rest state' means that branch ends before the law's values. "
            "The funnels' ranges are those of the nonlinear run.", ""]
    out += _errors_table(data) + [""] + [f"- {x}" for x in hw.model_error_sentences(data)] + [""]
    out += ["## Stability margins", "",
            "Loop at a time at tau, u_m, u_L (python-control's `stability_margins` and `disk_margins`, balanced) "
            "and the three broken together (multiloop disk margin); delay margins by the frequency-domain "
            "crossings (at tau, u_m, u_L every crossing |L| = 1 from one Hamiltonian eigenproblem; at the voltage "
            "a scan, which can step over a pair of crossings), checked against the collocation of the delay line "
            f"(`vfm margins`); {s['margin_points']} "
            f"points of a log grid ({s['margin_voltage_points']} for the voltage) plus clusters around every "
            "eigenfrequency; on N = "
            f"{', '.join(map(str, s['margin_grids']))}, the voltage's delay margin where shown (an N x N "
            "eigenproblem at every frequency; stored in `reports/data/hardware_margins.json`, recomputed by "
            "`vfm report --full`). 'inf': no gain crossing upwards; '-': not computed.", ""]
    for case in _CASES:
        out += [f"### {_CASE[case]}", ""] + _margins_table(data["margins"][case]) + [""]
    out += [f"- {x}" for x in hw.margin_sentences(data)] + [""]
    if data.get("noise"):
        out += _noise_section(data["noise"], figures)
    return "\n".join(out)


def _noise_section(noise, figures) -> list:
    """The sensor-noise section: what was run, the shares, the figures, the sentences."""
    s = noise["settings"]
    refs = ", ".join(f"{n} {v:.3g}" for n, v in noise["reference_std"].items())
    out = ["## Sensor noise", "",
           f"White noise on one sensor at a time (`[sensors]`, held over one time step: its effect scales with "
           f"dt), at levels {', '.join(f'{x:g}' for x in s['levels'])} of that sensor's reference std (the funnel's "
           f"final width lambda_i_inf for a position, per 0.1 s for a rate: {refs}), seeds "
           f"{', '.join(map(str, s['seeds']))} at each level, N = {s['intervals']}, {s['t_end']:g} s; the rates "
           "measured, or formed by differences of the noisy positions. A grid sweep (`studies.sweep`) per case, "
           "way of forming the rates and sensor; the share is that of a level's runs that keep every funnel. "
           f"Stored in `reports/data/{NOISE_FILE}`, recomputed by `vfm report --full`.", "",
           "| case | rates | sensor | " + " | ".join(f"{x:g}" for x in s["levels"]) + " |",
           "|---|---|---|" + "---|" * len(s["levels"])]
    for case, by_rates in noise["share"].items():
        for rates, by_sensor in by_rates.items():
            for sensor, shares in by_sensor.items():
                out.append(f"| {_CASE[case]} | {rates} | {sensor} | " + " | ".join(f"{x:.2g}" for x in shares) + " |")
    out.append("")
    for case in _CASES:
        key = f"noise_{case}"
        if key in figures:
            out += [f"![share of runs keeping every funnel against the noise level, {_CASE[case]}]({figures[key]})", ""]
    out += [f"- {x}" for x in noise_sentences(noise)] + [""]
    return out


def write(reports_dir, *, progress: bool = True, full: bool = False) -> Path:
    """Run the hardware study and write ``hardware.md`` and ``figures/hardware/*.png``; returns the Markdown path.

    Parameters
    ----------
    reports_dir : path
        The reports directory.
    progress : bool
        A message on stderr.
    full : bool
        Recompute the margins on N = 20 .. 320 even when ``data/hardware_margins.json`` holds them for the
        same settings (the rest of the study always runs: a few tens of seconds).

    Returns
    -------
    Path
        The Markdown file written.
    """
    from vfm_analysis.plotting.hardware import critical_funnels_plot, damping_delay_plot, noise_share_plot
    from vfm_analysis.reporting.figures import save_figure
    from vfm_analysis.results import files
    from vfm_analysis.spillover.critical import single_threaded_blas

    reports_dir = Path(reports_dir)
    stored = reports_dir / "data" / MARGINS_FILE
    with single_threaded_blas():
        table = _stored(stored, _margin_settings(), full, progress)
        if table is None:
            if progress:
                print(f"hardware: the margins on N = {', '.join(map(str, hw.MARGIN_GRIDS))} (minutes)",
                      file=sys.stderr, flush=True)
            table = hw.margins_table(intervals=hw.MARGIN_GRIDS, voltage_intervals=hw.MARGIN_VOLTAGE_GRIDS,
                                     points=hw.MARGIN_POINTS, voltage_points=hw.MARGIN_VOLTAGE_POINTS)
            table = _store(stored, table)
        noise = _stored(reports_dir / "data" / NOISE_FILE, _noise_settings(), full, progress)
        if noise is None:
            if progress:
                print("hardware: the sensor-noise study (minutes)", file=sys.stderr, flush=True)
            noise = _store(reports_dir / "data" / NOISE_FILE, noise_study(settings=hw.STUDY_SETTINGS["noise"]))
        if progress:
            print("hardware: running the hardware study", file=sys.stderr, flush=True)
        data = hw.hardware_study(margins=table, noise=noise)
    fig_dir = reports_dir / "figures" / _NAME
    fig_dir.mkdir(parents=True, exist_ok=True)
    figures = {}
    run = hw.critical_limit_run("proposed", data, intervals=data["intervals"], t_end=data["settings"]["t_end"])
    if run is not None:
        share = data["least_authority"]["proposed"]["all_scaled"]
        drawn = critical_funnels_plot(run, title=f"Case 3, every actuator limited to {100 * share:.3g} % of its "
                                                 f"peak demand (N = {data['intervals']}): {run.status}")
        save_figure(drawn, fig_dir / "critical_funnels.png", previous=fig_dir / "critical_funnels.png")
        figures["funnels"] = f"figures/{_NAME}/critical_funnels.png"
    for case in _CASES:
        for which in ("eta", "zeta"):
            name = f"damping_delay_{case}_{which}.png"
            save_figure(damping_delay_plot(data["damping_delay"][case], which), fig_dir / name,
                        previous=fig_dir / name)
            figures[f"{case}_{which}"] = f"figures/{_NAME}/{name}"
    for case in _CASES:
        name = f"noise_{case}.png"
        save_figure(noise_share_plot(data["noise"], case), fig_dir / name, previous=fig_dir / name)
        figures[f"noise_{case}"] = f"figures/{_NAME}/{name}"
    return files.write_text_atomic(reports_dir / f"{_NAME}.md", render(data, figures))


def _store(path: Path, data: dict) -> dict:
    """Write ``data`` to ``path`` and return it as read back, so a fresh run renders what a later run
    renders from the stored file (its keys sorted), byte for byte."""
    from vfm_analysis.results import files, strict

    text = strict.json_text(data, indent=1, sort_keys=True, digits=None)
    path.parent.mkdir(parents=True, exist_ok=True)
    files.write_text_atomic(path, text)
    return json.loads(text)


def _noise_settings() -> dict:
    """The settings a stored noise study must have been computed with to be reused (as its JSON holds them)."""
    return {k: list(v) if isinstance(v, tuple) else v for k, v in hw.STUDY_SETTINGS["noise"].items()}


def _stored(path: Path, settings: dict, full: bool, progress: bool):
    """The data stored at ``path`` when its settings are ``settings`` (and not ``full``), else None."""
    if full or not path.is_file():
        return None
    data = json.loads(path.read_text(encoding="utf-8"))
    if data.get("settings") != settings:
        if progress:
            print(f"hardware: {path} was computed with other settings; recomputing", file=sys.stderr)
        return None
    return data
