"""The whole spillover study behind ``vfm spillover`` and ``reports/spillover.md``.

It gathers, for the paper's parameters:

1. truncation designs (LQR with a Kalman observer, with and without strain
   gauges, over several observer bandwidths; collocated modal PD) on n-mode
   models, each evaluated on the FD truth (N intervals) and on a modal truth
   with many modes;
2. the paper's control on the FD truth for a range of N;
3. the paper's control with the voltage restricted to P piezo patches, and
   with w_t by backward differences of sampled measurements;
4. the residual-mode energy share in nonlinear simulations of the set-point
   manoeuvre (truncation designs against the paper's control).

Examples
--------
>>> study = run(intervals=20, modes=(2,), patches=(2,), paper_intervals=(10,),
...             observer_scales=(1.0,), sample_rates=(1e4,), modal_truth_modes=8,
...             simulate=False, progress=False)
>>> sorted({d["kind"] for d in study.as_json()["designs"]})
['lqr_observer', 'modal_pd', 'paper', 'paper_patches', 'paper_sampled']
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field

from vfm_analysis.model import fd
from vfm_analysis.model.params import Params, paper
from vfm_analysis.spillover.models import ( DesignEvaluation, PaperEvaluation, evaluate, lqr_observer, modal_pd, paper_on_truth, paper_patches, paper_sampled, plant_model, )
from vfm_analysis.spillover.settings import DEFAULTS
from vfm_analysis.spillover.simulation import ResidualEnergy, paper_residual_energy, residual_energy, simulate_controller

__all__ = ["SpilloverStudy", "run"]

@dataclass(frozen=True)
class SpilloverStudy:
    """All results of the study (see the module docstring)."""

    designs: tuple[DesignEvaluation, ...]
    paper: tuple[PaperEvaluation, ...]
    residual_energy: tuple[ResidualEnergy, ...]
    settings: dict = field(default_factory=dict)
    #: Variants of the paper's law with some terms switched off, to find what destabilises it.
    diagnostics: tuple[PaperEvaluation, ...] = ()

    def as_json(self) -> dict:
        """The JSON summary ``{"designs": [...], "residual_energy": [...], "settings": {...}}``."""
        entries = [d.as_dict() for d in self.designs] + [p.as_dict() for p in self.paper]
        energy = [
            {"name": r.name, "design_modes": r.design_modes, "status": r.status, "stop_time": r.stop_time,
             "peak_share": r.peak_share, "energy_weighted_share": r.weighted_share}
            for r in self.residual_energy
        ]
        diagnostics = [dict(p.as_dict(), name=p.name) for p in self.diagnostics]
        out = {"designs": entries, "residual_energy": energy, "diagnostics": diagnostics, "settings": self.settings}
        json.dumps(out)  # fail here rather than in a half-written file
        return out


def _progress(enabled: bool, total: int, desc: str):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, leave=False)


def run(params: Params | None = None, *, intervals: int = DEFAULTS["intervals"], modes=DEFAULTS["modes"],
        patches=DEFAULTS["patches"], paper_intervals=DEFAULTS["paper_intervals"],
        observer_scales=DEFAULTS["observer_scales"], sample_rates=DEFAULTS["sample_rates"],
        modal_truth_modes: int = DEFAULTS["modal_truth_modes"], sim_intervals: int = DEFAULTS["sim_intervals"],
        simulate: bool = True, progress: bool = True) -> SpilloverStudy:
    """Run the spillover study.

    Parameters
    ----------
    params : Params, optional
        The paper's by default.
    intervals : int
        N of the FD truth for the truncation designs and the patch/sampling variants.
    modes : sequence of int
        Design orders n.
    patches : sequence of int
        Patch counts P (each must divide ``intervals``).
    paper_intervals : sequence of int
        N for the paper's control on the FD truth.
    observer_scales : sequence of float
        Observer bandwidth factors of the LQR/Kalman designs.
    sample_rates : sequence of float
        Sampling rates [Hz] of the backward-difference implementation.
    modal_truth_modes : int
        Modes of the modal truth (must exceed every n).
    sim_intervals : int
        N of the nonlinear simulations (time-domain measure).
    simulate : bool
        Run the nonlinear simulations.
    progress : bool
        Progress bar on stderr.
    """
    params = paper() if params is None else params
    modes = tuple(int(n) for n in modes)
    for name, values in (("modes", modes), ("paper_intervals", paper_intervals), ("patches", patches)):
        if not values or any(isinstance(v, bool) or int(v) != v or v < 1 for v in values):
            raise ValueError(f"{name} must be positive integers, got {list(values)!r}")
    if modal_truth_modes <= max(modes):
        raise ValueError(f"modal_truth_modes = {modal_truth_modes} must exceed the largest design order {max(modes)}")
    bad = [p for p in patches if intervals % p]
    if bad:
        raise ValueError(f"patches {bad} do not divide intervals = {intervals}")
    truths = (plant_model("fd", intervals, params), plant_model("modal", modal_truth_modes, params))
    controllers = []
    for n in modes:
        design = plant_model("modal", n, params)
        for strain in (True, False):
            for scale in observer_scales:
                controllers.append(lqr_observer(design, params, observer_scale=scale, strain=strain))
        controllers.append(modal_pd(design, params))
    total = len(controllers) * len(truths) + len(paper_intervals) + len(patches) + 1 + len(sample_rates)
    sims = [c for c in controllers if c.kind == "modal_pd" or
            (c.settings.get("observer_scale") == 1.0)] if simulate else []
    total += len(sims) + (1 if simulate else 0)
    bar = _progress(progress, total, "spillover")

    def tick():
        if bar is not None:
            bar.update(1)

    designs = []
    for c in controllers:
        for truth in truths:
            designs.append(evaluate(c, truth))
            tick()
    papers = []
    for n in paper_intervals:
        papers.append(paper_on_truth(int(n), params))
        tick()
    for p in (None, *patches):
        papers.append(paper_patches(intervals, p, params))
        tick()
    for rate in sample_rates:
        papers.append(paper_sampled(intervals, float(rate), params))
        tick()
    diagnostics = []
    for label, gains in (("kp4 = 0", {"kp4": 0.0}), ("kd4 = 0", {"kd4": 0.0}), ("kp4 = kd4 = 0", {"kp4": 0.0, "kd4": 0.0})):
        varied = params.replace(proposed=gains)
        weak = paper_patches(intervals, None, varied)
        diagnostics.append(dataclasses.replace(weak, name=f"{weak.name}, {label}"))
        held = paper_sampled(intervals, float(max(sample_rates)), varied)
        diagnostics.append(dataclasses.replace(held, name=f"{held.name}, {label}"))
    energies = []
    if simulate:
        sim_truth = plant_model("fd", sim_intervals, params)
        grid = fd.Grid.make(params.plant, sim_intervals)
        for c in sims:
            t, _, _, w, w_t, status, stop = simulate_controller(c, params, intervals=sim_intervals, truth=sim_truth)
            label = c.name + (" strain" if c.settings.get("strain") else "") if c.kind == "lqr_observer" else c.name
            energies.append(residual_energy(label, t, w, w_t, grid, params.plant, c.design_modes, status, stop))
            tick()
        energies.extend(paper_residual_energy(params, intervals=sim_intervals, design_modes=modes))
        tick()
    if bar is not None:
        bar.close()
    settings = dict(intervals=intervals, modes=list(modes), patches=list(patches),
                    paper_intervals=[int(n) for n in paper_intervals], observer_scales=list(observer_scales),
                    sample_rates=[float(r) for r in sample_rates], modal_truth_modes=modal_truth_modes,
                    sim_intervals=sim_intervals, simulate=simulate)
    return SpilloverStudy(tuple(designs), tuple(papers), tuple(energies), settings, tuple(diagnostics))


def summary_rows(study: SpilloverStudy) -> dict[str, list]:
    """Tables for the report: spectral abscissae by design order and truth."""
    rows = {}
    for d in study.designs:
        key = (d.kind, d.settings.get("strain"), d.settings.get("observer_scale"), d.truth_model, d.truth_size)
        rows.setdefault(key, []).append(d)
    return rows
