"""Sensor noise: the share of runs that keep every funnel against the noise level of each sensor.

For Case 2 and Case 3, each measurement's white noise (``[sensors]``, held over one time step: its effect
scales with dt, :mod:`vfm_analysis.simulation.sensing`) at a few levels, each level a fraction of a
reference standard deviation (the funnel's final width lambda_i_inf for a position, and that width per
0.1 s for a rate), the other sensors exact, several seeds per level; with the rates measured, and with the
rates formed by differences of the noisy positions (``rates = "differences"``). Each (case, rates, sensor)
is one grid sweep over (level, seed) run by :func:`vfm_analysis.studies.sweep.run` (dask where installed
and worth it); the share is the fraction of a level's runs whose ``funnel_held`` is True.

Examples
--------
>>> s = share_text([1.0, 1.0, 0.5, 0.0], [1e-3, 1e-2, 0.1, 1.0])
>>> s
'every run keeps its funnels up to 0.01, some from 0.1, none from 1'
"""

from __future__ import annotations

import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

from vfm_analysis.model.params import Params, paper
from vfm_analysis.simulation.simulate import simulate
from vfm_analysis.studies import sweep

__all__ = ["SENSORS", "DIFFERENCED", "LEVELS", "SEEDS", "NOISE_SETTINGS", "reference_std", "noise_study",
           "share_text", "noise_sentences"]

#: The sensors varied (one at a time) with the rates measured, and with the rates by differences.
SENSORS = ("theta_std", "r_std", "w_L_std", "w_std", "theta_t_std", "w_L_t_std")
DIFFERENCED = ("theta_std", "r_std", "w_L_std", "w_std")
#: Noise levels as fractions of each sensor's reference standard deviation (:func:`reference_std`).
LEVELS = (1e-3, 1e-2, 1e-1, 1.0)
#: Seeds per level.
SEEDS = (1, 2, 3)
#: What the study runs (its cost: minutes; the report stores it, `vfm report --full` recomputes it).
NOISE_SETTINGS = {"levels": LEVELS, "seeds": SEEDS, "intervals": 10, "t_end": 4.0, "sensors": SENSORS,
                  "differenced": DIFFERENCED}
_FUNNEL = {"theta": 1, "r": 2, "w_L": 3, "w": 3}


def reference_std(name: str, params: Params) -> float:
    """The reference standard deviation of sensor ``name``.

    Parameters
    ----------
    name : str
        A standard deviation of ``[sensors]`` (e.g. ``theta_std``, ``w_L_t_std``).
    params : Params
        Its performance bounds.

    Returns
    -------
    float
        lambda_i_inf of its funnel [rad, m] for a position, lambda_i_inf / (0.1 s) [rad/s, m/s] for a rate.
    """
    base = name[: -len("_std")]
    rate = base.endswith("_t")
    i = _FUNNEL[base[:-2] if rate else base]
    lam = getattr(params.performance, f"lambda{i}_inf")
    return lam / 0.1 if rate else lam


def _shares(case, params, name, rates, s) -> list:
    """The share of runs that keep every funnel, one per level, from one grid sweep over (level, seed)."""
    ref = reference_std(name, params)
    stds = [float(f"{lv * ref:.6g}") for lv in s["levels"]]
    spec = sweep.parse_spec({
        "sweep": {"case": case, "metrics": ["funnel_held"]},
        "fixed": {"numerics": {"t_end": float(s["t_end"]), "intervals": int(s["intervals"])},
                  "sensors": {"rates": rates}},
        "grid": {f"sensors.{name}": stds, "sensors.seed": [int(x) for x in s["seeds"]]},
    })
    spec = replace(spec, base=_with_base(spec.base, params))
    with tempfile.TemporaryDirectory() as tmp:
        out = sweep.run(spec, Path(tmp) / "noise", progress=False, log=None)
        table = sweep.read_table(out.table)
        level = np.asarray(table[f"sensors.{name}"].tolist(), dtype=float)
        held = [h is True for h in table["funnel_held"].tolist()]
    return [float(np.mean([h for h, v in zip(held, level) if v == std])) for std in stds]


def _with_base(base: Params, params: Params) -> Params:
    """``params`` with the sweep's fixed numerics and sensors (the study's base instead of the paper's)."""
    return params.replace(numerics={"t_end": base.numerics.t_end, "intervals": base.numerics.intervals},
                          sensors={"rates": base.sensors.rates})


def noise_study(params: Params | None = None, *, settings: dict | None = None) -> dict:
    """The shares of runs that keep every funnel, for both cases (see the module docstring).

    Parameters
    ----------
    params : Params, optional
        The base parameters (the paper's by default).
    settings : dict, optional
        Changes to :data:`NOISE_SETTINGS` (levels, seeds, intervals, t_end, sensors, differenced).

    Returns
    -------
    dict
        JSON-ready: ``settings``, ``reference_std`` {sensor: std}, ``without_noise`` {case: bool} and
        ``share`` {case: {"measured" | "differences": {sensor: [share per level]}}}.
    """
    params = paper() if params is None else params
    s = dict(NOISE_SETTINGS, **(settings or {}))
    data = {"settings": {k: list(v) if isinstance(v, tuple) else v for k, v in s.items()},
            "reference_std": {n: reference_std(n, params) for n in s["sensors"]}, "share": {}, "without_noise": {}}
    for case in ("proposed", "pid"):
        run = simulate(case, params, intervals=int(s["intervals"]), t_end=float(s["t_end"]))
        data["without_noise"][case] = bool(run.status == "completed" and all(h is True for h in run.funnel_held))
        data["share"][case] = {
            "measured": {n: _shares(case, params, n, "measured", s) for n in s["sensors"]},
            "differences": {n: _shares(case, params, n, "differences", s) for n in s["differenced"]}}
    return data


def share_text(shares, levels) -> str:
    """Where every run, some runs and no run keep their funnels, along the levels.

    Parameters
    ----------
    shares : sequence of float
        The share of runs keeping every funnel at each level [-].
    levels : sequence of float
        The levels [-], increasing.

    Returns
    -------
    str
        The clause of a sentence.
    """
    shares = [float(x) for x in shares]
    if all(x == 1.0 for x in shares):
        return f"every run keeps its funnels at every level up to {levels[-1]:g}"
    if all(x == 0.0 for x in shares):
        return f"no run keeps its funnels, even at {levels[0]:g}"
    parts = []
    first_loss = next(i for i, x in enumerate(shares) if x < 1.0)
    if first_loss > 0:
        parts.append(f"every run keeps its funnels up to {levels[first_loss - 1]:g}")
    some = [lv for x, lv in zip(shares, levels) if 0.0 < x < 1.0]
    if some:
        parts.append(f"some from {some[0]:g}")
    none = [i for i, x in enumerate(shares) if x == 0.0]
    if none and all(x == 0.0 for x in shares[none[0]:]):
        parts.append(f"none from {levels[none[0]]:g}")
    elif none:
        parts.append(f"none at {', '.join(f'{levels[i]:g}' for i in none)}")
    again = [lv for i, (x, lv) in enumerate(zip(shares, levels)) if x == 1.0 and i > first_loss]
    if again:
        parts.append(f"all again at {', '.join(f'{lv:g}' for lv in again)}")
    return ", ".join(parts)


def noise_sentences(data: dict) -> list:
    """Per case and way of forming the rates: for each sensor, where its noise costs the funnels.

    Parameters
    ----------
    data : dict
        :func:`noise_study`'s data.

    Returns
    -------
    list of str
        One sentence per case and way of forming the rates.
    """
    s = data["settings"]
    levels = list(s["levels"])
    names = {"proposed": "Case 3 (proposed)", "pid": "Case 2 (PID)"}
    out = []
    for case, by_rates in data["share"].items():
        for rates, by_sensor in by_rates.items():
            how = "rates measured" if rates == "measured" else "rates by differences of the noisy positions"
            parts = [f"{n}: {share_text(v, levels)}" for n, v in by_sensor.items()]
            base = data.get("without_noise", {}).get(case)
            alone = ("" if base is None else " the run without noise keeps them;" if base
                     else " the run without noise already loses them;")
            out.append(f"{names[case]}, {how} ({len(s['seeds'])} seeds a level, levels as fractions of each "
                       f"sensor's reference std):{alone} " + "; ".join(parts) + ".")
    return out
