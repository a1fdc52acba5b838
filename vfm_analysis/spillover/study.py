"""The whole spillover study behind ``vfm spillover`` and ``reports/spillover.md``.

It gathers, for the given parameters (the paper's by default):

1. truncation designs (LQR with a Kalman observer, with and without strain
   gauges, over several observer bandwidths; collocated modal PD) on n-mode
   models, each evaluated on the FD truth (N intervals) and on a modal truth
   with many modes;
2. the paper's control, as modelled ((11), (13), (38)), on the FD truth for
   a range of N;
3. realisations of its voltage (26) through the piezo's weak form: as
   printed (double integrals from x = 0) and from the free end, distributed
   and as patch averages on P patches, and a collocated patch law; the
   free-end law sampled with zero-order hold, with and without a spatial
   filter of the sensed field;
4. for every design and realisation on an FD truth, the critical structural
   damping (Kelvin-Voigt eta and modal zeta, :mod:`vfm_analysis.spillover.critical`)
   and the undamped spectral abscissa and both critical dampings on the
   grids ``convergence_intervals``;
5. the residual-mode energy share in nonlinear simulations of the set-point
   manoeuvre (truncation designs against the paper's control).

Examples
--------
>>> study = run(intervals=20, modes=(2,), patches=(2,), paper_intervals=(10,),
...             observer_scales=(1.0,), sample_rates=(1e4,), modal_truth_modes=8,
...             convergence_intervals=(20, 40), simulate=False, progress=False)
>>> sorted({d["kind"] for d in study.as_dict()["designs"]})   # doctest: +NORMALIZE_WHITESPACE
['collocated_rate', 'lqg_rolloff', 'lqr_observer', 'modal_pd', 'paper', 'paper_patches',
 'paper_sampled', 'residual_mode_filter']
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field

import numpy as np

from vfm_analysis.model import fd
from vfm_analysis.model.params import Params, paper
from vfm_analysis.spillover import critical as cr
from vfm_analysis.spillover import execution as ex
from vfm_analysis.spillover import resolution as rs
from vfm_analysis.spillover.entries import (  # noqa: F401  (re-exported: the study's names)
    REAL_LINK_CLASSES,
    _eigenvalues,
    _link,
    damping_band,
    entry_name,
    real_links,
    unstable_mode,
    zeta_at_unstable_mode,
)
from vfm_analysis.spillover.models import (
    REALISATIONS,
    REFERENCE_ENERGY,
    SAMPLING_FILTERS,
    STABILITY_RTOL,
    DesignEvaluation,
    PaperEvaluation,
    lqr_observer,
    lqr_observer_first_order,
    modal_pd,
    paper_patches,
    paper_sampled,
    plant_model,
    stability_tolerance,
)
from vfm_analysis.spillover.settings import DEFAULTS
from vfm_analysis.spillover.simulation import (
    ResidualEnergy,
    paper_residual_energy,
    residual_energy,
    simulate_controller,
)

__all__ = ["Stability", "SpilloverStudy", "run", "rounded", "entry_name", "entry_status", "STATUSES", "JSON_DIGITS"]

#: Significant digits of every float in the JSON summary (committed outputs identical on every machine).
JSON_DIGITS = 4


def rounded(obj, digits: int = JSON_DIGITS):
    """``obj`` with every float rounded to ``digits`` significant digits (recursively).

    Parameters
    ----------
    obj : object
        A float, or dicts, lists and tuples of them (other values pass unchanged; non-finite floats -> None).
    digits : int
        Significant digits.

    Returns
    -------
    object
        The same structure, rounded (tuples as lists).
    """
    if isinstance(obj, bool) or obj is None:
        return obj
    if isinstance(obj, float):
        return float(f"{obj:.{digits}g}") if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: rounded(v, digits) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [rounded(v, digits) for v in obj]
    return obj


@dataclass(frozen=True)
class Stability:
    """Critical damping of one loop on its truth, and (FD truths) its convergence in N.

    Parameters
    ----------
    eta, zeta : CriticalDamping
        On the entry's truth.
    convergence : Convergence or None
        Undamped spectral abscissa and critical dampings on ``convergence_intervals``
        (None for modal truths).
    resolution : Resolution or None
        The undamped loop's unstable eigenvalues, resolved or not (see the field's comment).
    finest : ndarray or None
        The undamped eigenvalues on the finest grid [1/s].
    crossing : dict
        The eigenvalue deciding each critical damping (see the field's comment).
    """

    eta: cr.CriticalDamping
    zeta: cr.CriticalDamping
    convergence: cr.Convergence | None = None
    #: Which unstable eigenvalues are the link's and which the grid's (:mod:`~vfm_analysis.spillover.resolution`):
    #: on the grids of ``convergence`` (FD), against the finest FD grid (a modal truth), or on one grid only.
    resolution: object = None
    #: The loop's undamped eigenvalues [1/s] on its finest grid (to check a modal truth against).
    finest: object = field(default=None, repr=False, compare=False)
    #: The eigenvalue that decides each critical damping (``"eta"``, ``"zeta"``): the rightmost just below
    #: the finest grid's critical value, followed to the next grid (:func:`~vfm_analysis.spillover.resolution.
    #: crossing`); None where no eigenvalue decides it (stable undamped). A key absent: not computed (the
    #: undamped resolution vetoes the value, as for the rate).
    crossing: dict = field(default_factory=dict, compare=False)

    @property
    def converged_resolved(self) -> bool:
        """No unresolved eigenvalue decides any of the loop's values (True without a resolution to veto them)."""
        return all(self.resolved_for(w) for w in ("rate", "eta", "zeta"))

    def resolved_for(self, which: str) -> bool:
        """Whether the eigenvalue that decides ``which`` is resolved (True where nothing can veto it).

        Parameters
        ----------
        which : {"rate", "eta", "zeta"}
            The undamped spectral abscissa (decided by the undamped loop's rightmost eigenvalue) or a
            critical damping (decided by :attr:`crossing`, else by the undamped rightmost).

        Returns
        -------
        bool
        """
        if which not in ("rate", "eta", "zeta"):
            raise ValueError(f"which must be 'rate', 'eta' or 'zeta', got {which!r}")
        if which != "rate" and which in self.crossing:
            e = self.crossing[which]
            return e is None or e.resolved
        return self.resolution is None or self.resolution.converged

    def as_dict(self) -> dict:
        """The JSON object: critical eta [s] and zeta (rounded) with their ranges, and the convergence in N.

        Returns
        -------
        dict
            ``{"critical_damping": {...}, "convergence": {...} or None}``; ``critical_damping`` carries the
            eigenvalue deciding each value (``deciding_eigenvalue``, None where not computed).
        """
        deciding = {w: (None if self.crossing.get(w) is None else _mode_dict(self.crossing[w]))
                    for w in ("eta", "zeta") if w in self.crossing}
        return {
            "critical_damping": {"eta": cr._round(self.eta.value), "zeta": cr._round(self.zeta.value),
                                 "eta_max": self.eta.upper, "zeta_max": self.zeta.upper,
                                 "eta_min": self.eta.lower, "zeta_min": self.zeta.lower,
                                 "marginal": self.eta.marginal,
                                 "regains_instability": self.eta.regains_instability or self.zeta.regains_instability,
                                 "deciding_eigenvalue": deciding or None},
            "convergence": None if self.convergence is None else _convergence_dict(self.convergence, self),
        }


def _mode_dict(e) -> dict:
    """A tracked eigenvalue as the contract's ``unstable_mode`` object (rate [1/s], frequency [rad/s])."""
    return {"rate": rs._round(e.rate), "frequency_rad_s": rs._round(e.frequency_rad_s), "resolved": e.resolved,
            "within_validity": e.within_validity}


def _convergence_dict(convergence: cr.Convergence, stability: Stability) -> dict:
    """:meth:`Convergence.as_dict` with each ``converged`` flag false where an unresolved eigenvalue decides it:
    the undamped rightmost for the rate, the eigenvalue crossing last for a critical damping."""
    d = convergence.as_dict()
    which = {"spectral_abscissa": "rate", "eta": "eta", "zeta": "zeta"}
    d["converged"] = {k: bool(v and stability.resolved_for(which[k])) for k, v in d["converged"].items()}
    d["resolved"] = bool(stability.resolved_for("rate"))
    d["resolved_critical"] = {w: bool(stability.resolved_for(w)) for w in ("eta", "zeta")}
    return d


@dataclass(frozen=True)
class SpilloverStudy:
    """All results of the study (see the module docstring).

    ``design_stability[i]`` belongs to ``designs[i]`` and ``paper_stability[i]``
    to ``paper[i]``.

    Parameters
    ----------
    designs : tuple of DesignEvaluation
        The truncation designs and comparators, each on the FD then the modal truth.
    paper : tuple of PaperEvaluation
        The paper's law on its grids, then its realisations.
    residual_energy : tuple of ResidualEnergy
        The nonlinear runs' residual-mode energy.
    settings : dict
        The run's settings (serialised with the summary).
    diagnostics, design_stability, paper_stability, balanced, balanced_stability, subspace_angles, cutoff_map
        See the fields' comments.
    params : Params or None
        The run's parameters.
    """

    designs: tuple[DesignEvaluation, ...]
    paper: tuple[PaperEvaluation, ...]
    residual_energy: tuple[ResidualEnergy, ...]
    settings: dict = field(default_factory=dict)
    #: Variants of the as-printed law with some terms switched off, to find what destabilises it.
    diagnostics: tuple[PaperEvaluation, ...] = ()
    design_stability: tuple[Stability, ...] = ()
    paper_stability: tuple[Stability, ...] = ()
    #: LQR + Kalman designs on balanced truncations of the FD truth (observer scale 1), with their
    #: stability; empty where ``balanced=False``.
    balanced: tuple[DesignEvaluation, ...] = ()
    balanced_stability: tuple[Stability, ...] = ()
    #: Principal angles between the balanced and modal design subspaces, per order and sensor set
    #: (:func:`~vfm_analysis.spillover.angles.design_subspace_angles`); empty where ``balanced=False``.
    subspace_angles: tuple = ()
    #: The sample rate x cutoff map (:func:`~vfm_analysis.spillover.cutoff_map.cutoff_map_row`); empty if not run.
    cutoff_map: tuple = ()
    #: The parameters of the run (not serialised; the verdicts read kd4, rho and the clamped frequencies).
    params: Params | None = field(default=None, repr=False, compare=False)

    def entries(self):
        """(evaluation, Stability or None) for every design and every variant of the paper's law.

        Returns
        -------
        list of tuple
            The designs' pairs, then the paper's.
        """
        ds = self.design_stability or (None,) * len(self.designs)
        ps = self.paper_stability or (None,) * len(self.paper)
        return list(zip(self.designs, ds)) + list(zip(self.paper, ps))

    def as_dict(self) -> dict:
        """The JSON summary ``{"designs": [...], "residual_energy": [...], "settings": {...}}``.

        Every entry has a unique ``name`` (the design with its observer, strain
        gauges and truth), an explicit ``status`` (:func:`entry_status`), the
        contract of issue 20 (``passive_piezo``, ``filter``, ``unstable_mode``,
        ``resolved_unstable``, ``critical_damping.zeta_at_unstable_mode``;
        ``convergence.converged.*`` false where an unresolved eigenvalue decides
        the value) and, where its critical damping was searched, ``real_links``:
        the damping ratio at the unstable mode against the link's band, decided
        only by a resolved instability inside the validity band
        (:func:`~vfm_analysis.spillover.entries.real_links`). The settings carry
        ``validity_cutoff_rad_s`` and ``parameter_set``. Floats are rounded to
        :data:`JSON_DIGITS` significant digits; a spectral abscissa within the
        rounding tolerance of 0 is written as 0.

        Returns
        -------
        dict
            ``designs``, ``residual_energy``, ``diagnostics``, ``subspace_angles``, ``cutoff_map``, ``settings``.
        """
        from vfm_analysis.model.params import paper
        from vfm_analysis.spillover.verdicts import ZETA_BAND, eta_band

        pl = (self.params or paper()).plant
        eband = eta_band(pl)
        band = damping_band(self.params or paper())
        entries = []
        for ev, st in self.entries() + list(zip(self.balanced, self.balanced_stability)):
            d = ev.as_dict()
            d["name"] = entry_name(d)
            tol = STABILITY_RTOL * float(max(abs(ev.eigenvalues_truth if hasattr(ev, "eigenvalues_truth")
                                                 else ev.eigenvalues).max(), 1.0))
            for key in ("spectral_abscissa_truth", "spectral_abscissa_design"):
                if d.get(key) is not None and abs(d[key]) <= tol:
                    d[key] = 0.0
            for key in ("residual_min_damping", "min_damping"):
                if d.get(key) is not None and abs(d[key]) < 1e-8:
                    d[key] = 0.0  # an undamped mode: its ratio is rounding noise
            if d.get("reduction") == "balanced":
                d["hankel_bound"] = ev.settings.get("hankel_bound")
            d.setdefault("passive_piezo", None)
            if not isinstance(d.get("filter"), dict):
                d["filter"] = None if d.get("filter") is None else {"kind": d["filter"], "cutoff_hz": None}
            cutoff = self.settings.get("validity_cutoff_rad_s" if _link(ev) == "EI"
                                       else "validity_cutoff_short_circuit_rad_s")
            mode = unstable_mode(ev, st, cutoff)
            d["unstable_mode"] = mode
            d["resolved_unstable"] = [] if st is None or st.resolution is None else \
                [list(p) for p in st.resolution.resolved_unstable]
            if st is not None:
                d.update(st.as_dict())
                at_mode = zeta_at_unstable_mode(ev, st, pl)
                d["critical_damping"]["zeta_at_unstable_mode"] = at_mode
                d["real_links"] = real_links(mode, at_mode, band)
            else:
                d.update({"critical_damping": None, "convergence": None, "real_links": None})
            d["status"] = entry_status(d["stable_truth"], st)
            entries.append(d)
        names = [d["name"] for d in entries]
        if len(set(names)) != len(names):  # a study this code cannot tell apart: refuse rather than mislead
            repeated = sorted({n for n in names if names.count(n) > 1})
            raise ValueError(f"spillover entries share a name: {repeated[:3]}")
        energy = [
            {"name": r.name, "design_modes": r.design_modes, "status": r.status, "stop_time": r.stop_time,
             "peak_share": r.peak_share, "energy_weighted_share": r.weighted_share}
            for r in self.residual_energy
        ]
        diagnostics = [dict(p.as_dict(), name=p.name) for p in self.diagnostics]
        settings = dict(self.settings, zeta_band=list(ZETA_BAND), eta_band=list(eband), statuses=list(STATUSES),
                        damping_band_at_mode=list(band), real_links_classes=list(REAL_LINK_CLASSES))
        settings.setdefault("parameter_set", None)
        settings.setdefault("validity_cutoff_rad_s", None)
        angles = [a.as_dict() for a in self.subspace_angles]
        out = rounded({"designs": entries, "residual_energy": energy, "diagnostics": diagnostics,
                       "subspace_angles": angles, "cutoff_map": [p.as_dict() for p in self.cutoff_map],
                       "settings": settings})
        json.dumps(out)  # fail here rather than in a half-written file
        return out


#: The explicit statuses of a loop in the JSON summary (:func:`entry_status`).
STATUSES = ("stable", "stabilised", "not stabilised")


def entry_status(stable_truth: bool, stability: Stability | None) -> str:
    """``"stable"`` (on its undamped truth), ``"stabilised"`` (by some eta or zeta of the range searched)
    or ``"not stabilised"`` (unstable over both ranges, or no damping searched).

    Parameters
    ----------
    stable_truth : bool
        Stable on its undamped truth.
    stability : Stability or None
        Its critical dampings, if searched.

    Returns
    -------
    str
        One of :data:`STATUSES`.

    Examples
    --------
    >>> entry_status(True, None)
    'stable'
    >>> entry_status(False, None)
    'not stabilised'
    """
    if stable_truth:
        return "stable"
    if stability is not None and (stability.eta.value is not None or stability.zeta.value is not None):
        return "stabilised"
    return "not stabilised"


@dataclass(frozen=True)
class _Grids:
    """What the resolution of a loop needs: the grids' top frequencies and the validity bands.

    ``top`` and ``band`` are keyed by the link's rigidity: ``"EI"`` (the paper's laws restore it) and
    ``"EI_eff"`` (the short-circuit link the truncation designs act on).
    """

    top: dict
    band: dict
    modal_top: float

    def link(self, loop_or_entry) -> str:
        """``"EI"`` for a realisation of the paper's law, ``"EI_eff"`` for a truncation design."""
        return "EI" if str(getattr(loop_or_entry, "kind", "")).startswith("paper") \
            or getattr(loop_or_entry, "variant", None) is not None else "EI_eff"


class _Recording:
    """A loop that keeps the eigenvalues it solves on an undamped FD truth of a new grid (the convergence's).

    :func:`~vfm_analysis.spillover.critical.convergence` solves every grid once undamped before its
    searches; those spectra are what the resolution compares, so it costs no eigenvalue problem more.
    """

    def __init__(self, loop, skip: int, damping: tuple):
        self.loop, self.skip, self.damping, self.spectra = loop, int(skip), damping, {}

    def __getattr__(self, name):
        return getattr(self.loop, name)

    @property
    def matrix(self):
        """The wrapped loop's ``matrix``, only where the search may take its decisions on it.

        :func:`~vfm_analysis.spillover.critical.critical_damping` decides from a loop's matrix only when
        its class defines the matrix its eigenvalues come from; the wrapper must not hide a loop that
        does not (its decisions would be taken on an inherited matrix of another loop).
        """
        kind = type(self.loop)
        own_eigenvalues = getattr(kind, "eigenvalues", None) is not cr.LoopSpec.eigenvalues
        own_matrix = getattr(kind, "matrix", None) is not cr.LoopSpec.matrix
        if not (hasattr(self.loop, "matrix") and (own_matrix or not own_eigenvalues)):
            raise AttributeError("matrix")
        return self.loop.matrix

    def eigenvalues(self, truth):
        s = self.loop.eigenvalues(truth)
        if truth.size != self.skip and truth.size not in self.spectra and (truth.eta, truth.zeta) == self.damping:
            self.spectra[truth.size] = np.asarray(s)
        return s


def _aliased(resolution, placed=frozenset()):
    """A sampled loop's resolution with its unplaced eigenvalues judged on their principal value only.

    The ``placed`` ones (:func:`~vfm_analysis.spillover.aliasing.physical_spectra`: the physical branch
    read from the eigenvector) stand as they are. For the others s = log(z) / T gives |Im s| <= pi / T:
    the physical frequency is |Im s + 2 pi j / T| for an unknown integer j, so |s| is a lower bound of
    it. Beyond the band on that bound is certain; inside it is not (``within_validity`` None); and being
    below the grid's fraction is never certain, so an unplaced eigenvalue is unresolved.
    """
    unstable = tuple(e if complex(e.rate, e.frequency_rad_s) in placed else
                     dataclasses.replace(e, within_validity=None if e.within_validity else e.within_validity,
                                         below_fraction=False)
                     for e in resolution.unstable)
    return dataclasses.replace(resolution, unstable=unstable)


def _crossings(loop, params, conv: cr.Convergence, grids: _Grids, link: str) -> dict:
    """The eigenvalue that decides each critical damping of ``loop`` on the last two grids of ``conv``.

    At the finest grid's critical value divided by 1 + :data:`~vfm_analysis.spillover.critical.BISECTION_RTOL`
    (below the search's last unstable point: the loop is unstable there), or at the top of the range
    where it is not stabilised, the rightmost eigenvalue on the finest grid, and its nearest counterpart
    on the coarser grid at the same damping (:func:`~vfm_analysis.spillover.resolution.crossing`; a sampled
    loop's on their physical branch). None where the finest grid is stable undamped; a value stable
    already at the smallest damping tried is decided by the undamped rightmost (the key is left out).
    """
    from vfm_analysis.spillover import aliasing

    out = {}
    n_coarse, n_fine = conv.intervals[-2:]
    sampled = loop.kind == "paper_sampled" and loop.sample_rate is not None
    for which in ("eta", "zeta"):
        c = getattr(conv, which)[-1]
        if c.value == 0:
            out[which] = None
            continue
        if c.value is not None and c.value <= c.lower:
            continue
        value = c.upper if c.value is None else c.value / (1.0 + cr.BISECTION_RTOL)
        truths = {n: plant_model("fd", int(n), params).damped(**{which: value}) for n in (n_coarse, n_fine)}
        if sampled:
            period = 1.0 / loop.sample_rate
            maps = {n: aliasing.one_period_map(loop, truths[n]) for n in truths}
            with np.errstate(divide="ignore", invalid="ignore"):
                z = np.linalg.eigvals(maps[n_fine])
                z = z[np.abs(z) > 1e-300]
                s = np.log(z.astype(complex)) / period
        else:
            with np.errstate(divide="ignore", invalid="ignore"):
                s = loop.eigenvalues(truths[n_fine])
        s = s[np.isfinite(s) & (s.imag >= 0)]
        fine = complex(s[int(np.argmax(s.real))])
        if sampled:
            passive = bool(getattr(loop, "passive_piezo", False))
            u = aliasing.unwrap(maps[n_fine], period, [fine], truths[n_fine], passive_piezo=passive)[0]
            zc = aliasing._eigenvalue(maps[n_coarse], np.exp(fine * period))
            uc = aliasing.unwrap(maps[n_coarse], period, [np.log(zc) / period], truths[n_coarse],
                                 passive_piezo=passive)[0]
            fine_s, coarse_s = u.physical, uc.physical
        else:   # the coarser grid's eigenvalue nearest the finest one, by inverse iteration shifted there
            fine_s, coarse_s = fine, aliasing._eigenvalue(loop.matrix(truths[n_coarse])[0], fine)
        e = rs.crossing(fine_s, coarse_s, (n_coarse, n_fine), grids.top[link][n_coarse], validity=grids.band[link])
        if sampled and not u.placed:
            e = dataclasses.replace(e, below_fraction=False, within_validity=None if e.within_validity else False)
        out[which] = e
    return out


def _stability(loop: cr.LoopSpec, truth, params, convergence_intervals, evaluation, grids: _Grids | None = None
               ) -> Stability:
    # The evaluation solved the loop's eigenproblem on the truth: both searches start from its eigenvalues.
    eig = evaluation.eigenvalues_truth if hasattr(evaluation, "eigenvalues_truth") else evaluation.eigenvalues
    undamped = cr.abscissa_of(eig)
    eta = cr.critical_damping(loop, truth, "eta", undamped=undamped)
    zeta = cr.critical_damping(loop, truth, "zeta", undamped=undamped)
    conv = None
    resolution = None
    crossing = {}
    finest = np.asarray(eig)
    if truth.model == "fd" and convergence_intervals:
        a = evaluation.spectral_abscissa_truth if hasattr(evaluation, "spectral_abscissa_truth") \
            else evaluation.spectral_abscissa
        recording = _Recording(loop, truth.size, (truth.eta, truth.zeta))
        conv = cr.convergence(recording, params, convergence_intervals,
                              known={truth.size: (a, eta, zeta, stability_tolerance(eig))})
        spectra = dict(recording.spectra)
        spectra[truth.size] = np.asarray(eig)
        spectra = {n: v for n, v in spectra.items() if n in set(convergence_intervals) | {truth.size}}
        finest = spectra[max(spectra)]
        if grids is not None and len(spectra) >= 2:
            link = grids.link(loop)
            placed = None
            if loop.kind == "paper_sampled":
                from vfm_analysis.spillover.aliasing import physical_spectra

                spectra, placed = physical_spectra(loop, params, spectra)
            resolution = rs.resolve(spectra, {n: grids.top[link][n] for n in spectra}, validity=grids.band[link])
            if placed is not None:
                resolution = _aliased(resolution, placed)
            if len(conv.intervals) >= 2:
                crossing = _crossings(loop, params, conv, grids, link)
    return Stability(eta, zeta, conv, resolution, finest, crossing)


def run(params: Params | None = None, *, intervals: int = DEFAULTS["intervals"], modes=DEFAULTS["modes"],
        patches=DEFAULTS["patches"], paper_intervals=DEFAULTS["paper_intervals"],
        observer_scales=DEFAULTS["observer_scales"], sample_rates=DEFAULTS["sample_rates"],
        sampling_filters=DEFAULTS["sampling_filters"], piezo_forms=DEFAULTS["piezo_forms"],
        cutoff_map: bool = DEFAULTS["cutoff_map"], comparator_modes=DEFAULTS["comparator_modes"],
        convergence_intervals=DEFAULTS["convergence_intervals"],
        modal_truth_modes: int = DEFAULTS["modal_truth_modes"], sim_intervals: int = DEFAULTS["sim_intervals"],
        simulate: bool = True, balanced: bool = True, progress: bool | str = True,
        workers: int | None = None) -> SpilloverStudy:
    """Run the spillover study.

    Parameters
    ----------
    params : Params, optional
        The paper's by default; ``[plant] eta``, ``zeta`` give the truths'
        (and design models') structural damping.
    intervals : int
        N of the FD truth for the truncation designs and the realisations.
    modes : sequence of int
        Design orders n.
    patches : sequence of int
        Patch counts P (each must divide ``intervals`` and every N of ``convergence_intervals``).
    paper_intervals : sequence of int
        N for the paper's control (as modelled) on the FD truth.
    observer_scales : sequence of float
        Observer bandwidth factors of the LQR/Kalman designs.
    sample_rates : sequence of float
        Sampling rates [Hz] of the sampled law.
    sampling_filters : sequence
        Filters of the sampled law's sensed field (see ``SAMPLING_FILTERS``).
    piezo_forms : sequence of bool
        Forms of the sampled law: False, the whole voltage (26) sampled and held; True, its c2 w_xx
        part supplied by the layer itself (open electrodes or a charge drive), only the kp4, kd4 parts
        sampled (:mod:`~vfm_analysis.spillover.passive`).
    cutoff_map : bool
        Map the filtered sampled law over ``sample_rates`` x cutoffs (100 Hz .. f_s / 2 and the rule's,
        :func:`~vfm_analysis.spillover.cutoff_map.map_cutoffs`) in every piezo form, on the N = ``intervals``
        grid, with the critical modal zeta where it is unstable.
    comparator_modes : sequence of int
        Orders of the comparators (:mod:`~vfm_analysis.spillover.comparators`: LQG with roll-off, collocated
        tip rate feedback), evaluated as the truncation designs are; empty for none.
    convergence_intervals : sequence of int
        FD grids of the convergence study of every rate and critical damping
        (empty: none).
    modal_truth_modes : int
        Modes of the modal truth (must exceed every n).
    sim_intervals : int
        N of the nonlinear simulations (time-domain measure).
    simulate : bool
        Run the nonlinear simulations.
    balanced : bool, optional
        Add the LQR + Kalman designs on balanced truncations of the FD truth
        (:mod:`vfm_analysis.spillover.reduction`, observer scale 1, the same
        orders, with and without strain), measured by the same code (default True).
    progress : bool or {"bar", "lines"}
        Progress on stderr: True is a bar on a terminal and a line at least
        every :data:`~vfm_analysis.spillover.execution.PROGRESS_INTERVAL` s
        otherwise (:class:`~vfm_analysis.spillover.execution.Progress`).
    workers : int, optional
        Processes that share the loops (default: the cores, at most
        :data:`~vfm_analysis.spillover.execution.MAX_WORKERS`, for a study
        of more than a few seconds, else 1). Every loop is
        computed by the same code whatever the number, one BLAS thread each,
        and the results are put back in the serial order: the study is the
        same (``tests/test_spillover.py`` compares 1 and 2 workers).

    Returns
    -------
    SpilloverStudy
        Every result of the study.
    """
    params = paper() if params is None else params
    modes = tuple(int(n) for n in modes)
    convergence_intervals = tuple(int(n) for n in convergence_intervals)
    for name, values in (("modes", modes), ("paper_intervals", paper_intervals), ("patches", patches)):
        if not values or any(isinstance(v, bool) or int(v) != v or v < 1 for v in values):
            raise ValueError(f"{name} must be positive integers, got {list(values)!r}")
    if any(n < 4 for n in convergence_intervals):
        raise ValueError(f"convergence_intervals must be integers of at least 4, got {list(convergence_intervals)!r}")
    comparator_modes = tuple(comparator_modes)
    if any(isinstance(v, bool) or int(v) != v or v < 1 for v in comparator_modes):
        raise ValueError(f"comparator_modes must be positive integers, got {list(comparator_modes)!r}")
    comparator_modes = tuple(int(v) for v in comparator_modes)
    if comparator_modes and modal_truth_modes <= max(comparator_modes):
        raise ValueError(f"modal_truth_modes = {modal_truth_modes} must exceed the largest comparator order "
                         f"{max(comparator_modes)}")
    if modal_truth_modes <= max(modes):
        raise ValueError(f"modal_truth_modes = {modal_truth_modes} must exceed the largest design order {max(modes)}")
    for n in (intervals, *convergence_intervals):
        bad = [p for p in patches if n % p]
        if bad:
            raise ValueError(f"patches {bad} do not divide intervals = {n}")
    from numbers import Real

    try:
        rates = [] if isinstance(sample_rates, str) else list(sample_rates)
    except TypeError:  # a single number, None
        rates = []
    if not rates or any(not isinstance(r, Real) or isinstance(r, bool) or not (r > 0 and math.isfinite(r))
                        for r in rates):
        raise ValueError(f"sample_rates must be a non-empty sequence of positive finite rates [Hz], "
                         f"got {sample_rates!r}")
    sample_rates = tuple(rates)
    bad_filters = [f for f in sampling_filters if f not in SAMPLING_FILTERS]
    if bad_filters:
        raise ValueError(f"unknown sampling filter(s) {bad_filters}; allowed: {', '.join(map(str, SAMPLING_FILTERS))}")
    piezo_forms = tuple(piezo_forms)
    if not piezo_forms or any(not isinstance(f, bool) for f in piezo_forms) or len(set(piezo_forms)) != len(piezo_forms):
        raise ValueError(f"piezo_forms must be distinct booleans (False: all sampled, True: c2 w_xx passive), "
                         f"got {list(piezo_forms)!r}")
    if workers is not None and (isinstance(workers, bool) or int(workers) != workers or workers < 1):
        raise ValueError(f"workers must be a positive integer, got {workers!r}")
    with cr.single_threaded_blas():
        plan = _plan(params, intervals, modes, patches, paper_intervals, observer_scales, sample_rates,
                     tuple(sampling_filters), piezo_forms, convergence_intervals, modal_truth_modes,
                     sim_intervals, simulate, balanced, bool(cutoff_map), comparator_modes)
        if workers is None:  # a small study is done before worker processes would have started
            workers = ex.default_workers() if sum(plan.costs) >= _PARALLEL_FROM else 1
        with ex.Progress(progress, len(plan.tasks), "spillover") as bar:
            results = ex.execute(plan.tasks, workers=workers, costs=plan.costs, progress=bar)
    return plan.assemble(results)


@dataclass(frozen=True)
class _Plan:
    """The study's independent computations and how their results make a :class:`SpilloverStudy`."""

    tasks: list
    costs: list
    assemble: object


def _loop_task(loop, truth, params, convergence_intervals, grids=None):
    """``() -> (evaluation, Stability)`` of one loop on one truth."""
    def task():
        ev = loop.evaluate(truth)
        return ev, _stability(loop, truth, params, convergence_intervals, ev, grids)

    return task


#: Total estimated cost (:func:`_cost`: the default study, 4e11, takes 300 CPU-seconds) from which the study's
#: default is to share its tasks among the cores.
_PARALLEL_FROM = 5e9


def _cost(states: int, convergence_intervals, *, sampled: bool = False, critical: bool = True) -> float:
    """Rough cost of a task (dense eigenproblems of the loop on each grid), to start the longest first."""
    grids = [states] + [2 * n + (n if sampled else 0) for n in convergence_intervals if 2 * n > states]
    per_grid = 12.0 if critical else 1.0
    return per_grid * sum(float(m) ** 3 for m in grids) * (3.0 if sampled else 1.0)


def _grids(params, truths, grid_sizes) -> _Grids:
    """Top frequencies of every FD grid and the validity bands, for both rigidities (:class:`_Grids`)."""
    from vfm_analysis.model.timoshenko import validity_band

    pl = params.plant
    rigidity = {"EI": pl.EI, "EI_eff": pl.EI_eff}
    top = {k: {int(n): rs.top_frequency(pl, int(n), EI=v) for n in sorted(set(grid_sizes))}
           for k, v in rigidity.items()}
    band = {k: validity_band(pl, EI=v) for k, v in rigidity.items()}
    return _Grids(top, band, float(truths[1].frequencies[-1]))


def _map_tasks(fd_truth, params, intervals, sample_rates, piezo_forms) -> list:
    """(task, cost) of each row of the sample rate x cutoff map: the row on ``fd_truth``, its cells next to
    the stability boundary (and the rule's) rechecked on a grid twice as fine."""
    from vfm_analysis.spillover.cutoff_map import cutoff_map_row

    def map_task(rate, form):
        return lambda: cutoff_map_row(fd_truth, rate, passive_piezo=form,
                                      check=plant_model("fd", 2 * intervals, params))

    states = 2 * intervals + 4
    cost = (8 * _cost(states + intervals, (), sampled=True, critical=False)
            + 4 * _cost(2 * states + 2 * intervals, (), sampled=True, critical=False))
    return [(map_task(rate, form), cost) for form in piezo_forms for rate in sample_rates]


def _plan(params, intervals, modes, patches, paper_intervals, observer_scales, sample_rates, sampling_filters,
          piezo_forms, convergence_intervals, modal_truth_modes, sim_intervals, simulate, balanced,
          cutoff_map=False, comparator_modes=()) -> _Plan:
    """Build the truths, designs and loops; list every evaluation as a task (the order of the study)."""
    from vfm_analysis.spillover.passive import SampledLoopSpec

    truths = (plant_model("fd", intervals, params), plant_model("modal", modal_truth_modes, params))
    fd_truth = truths[0]
    grids = _grids(params, truths, (intervals, *convergence_intervals, *paper_intervals))
    controllers = []
    for n in modes:
        design = plant_model("modal", n, params)
        for strain in (True, False):
            for scale in observer_scales:
                controllers.append(lqr_observer(design, params, observer_scale=scale, strain=strain))
        controllers.append(modal_pd(design, params))
    loops = ([cr.LoopSpec.weak_form(r, p) for r in ("as_printed", "free_end") for p in (None, *patches)]
             + [cr.LoopSpec.weak_form("collocated_patches", p) for p in patches]
             + [SampledLoopSpec.make(rate, f, passive_piezo=form) for form in piezo_forms for f in sampling_filters
                for rate in sample_rates])
    sims = [c for c in controllers if c.kind == "modal_pd" or
            (c.settings.get("observer_scale") == 1.0)] if simulate else []
    if comparator_modes:
        from vfm_analysis.spillover.comparators import comparator_designs

        controllers += comparator_designs(params, comparator_modes)
    balanced_controllers = []
    angles = []
    if balanced:
        from vfm_analysis.spillover import reduction
        from vfm_analysis.spillover.angles import design_subspace_angles

        for strain in (True, False):
            models = reduction.balanced_models(fd_truth, modes, strain=strain)
            balanced_controllers += [lqr_observer_first_order(bm, params, observer_scale=1.0, strain=strain)
                                     for bm in models]
            # The subspaces the two families design on: the comparison separates them only if they differ.
            angles += design_subspace_angles(fd_truth, modes, strain=strain, balanced=models)

    tasks, costs = [], []

    def add(task, cost):
        tasks.append(task)
        costs.append(cost)
        return len(tasks) - 1

    fd_states = 2 * intervals + 4
    design_ids = []
    for c in controllers:
        loop = cr.LoopSpec.design(c)
        for truth in truths:
            conv = convergence_intervals if truth.model == "fd" else ()
            states = 2 * truth.nq + c.system.nstates
            design_ids.append(add(_loop_task(loop, truth, params, conv, grids), _cost(states, conv)))
    paper_ids = []
    for n in paper_intervals:
        truth = plant_model("fd", int(n), params)
        paper_ids.append(add(_loop_task(cr.LoopSpec.paper_law(), truth, params, ()), _cost(2 * int(n) + 8, ())))
    for loop in loops:
        sampled = loop.kind == "paper_sampled"
        paper_ids.append(add(_loop_task(loop, fd_truth, params, convergence_intervals, grids),
                             _cost(fd_states + (intervals if sampled else 0), convergence_intervals,
                                   sampled=sampled)))

    def diagnostics():
        out = []
        for label, gains in (("kp4 = 0", {"kp4": 0.0}), ("kd4 = 0", {"kd4": 0.0}),
                             ("kp4 = kd4 = 0", {"kp4": 0.0, "kd4": 0.0})):
            varied = params.replace(proposed=gains)
            weak = paper_patches(intervals, None, varied, realisation="as_printed")
            out.append(dataclasses.replace(weak, name=f"{weak.name}, {label}"))
            held = paper_sampled(intervals, float(max(sample_rates)), varied)
            out.append(dataclasses.replace(held, name=f"{held.name}, {label}"))
        return out

    diagnostics_id = add(diagnostics, 6 * _cost(fd_states + intervals, (), critical=False))

    def simulations():
        # One task: the simulator's compiled kernels are loaded (or compiled) once.
        energies = []
        sim_truth = plant_model("fd", sim_intervals, params)
        grid = fd.Grid.make(params.plant, sim_intervals)
        for c in sims:
            t, _, _, w, w_t, status, stop = simulate_controller(c, params, intervals=sim_intervals, truth=sim_truth)
            label = c.name + (" strain" if c.settings.get("strain") else "") if c.kind == "lqr_observer" else c.name
            energies.append(residual_energy(label, t, w, w_t, grid, params.plant, c.design_modes, status, stop))
        energies.extend(paper_residual_energy(params, intervals=sim_intervals, design_modes=modes))
        return energies

    # The nonlinear runs may compile the kernels (a cold cache: about ten seconds): among the first to start.
    simulations_id = add(simulations, max(costs)) if simulate else None
    balanced_ids = [add(_loop_task(cr.LoopSpec.design(c), fd_truth, params, convergence_intervals, grids),
                        _cost(fd_states + c.system.nstates, convergence_intervals))
                    for c in balanced_controllers]
    map_ids = [add(task, cost) for task, cost in _map_tasks(fd_truth, params, intervals, sample_rates, piezo_forms)
               ] if cutoff_map else []

    settings = dict(intervals=intervals, modes=list(modes), patches=list(patches),
                    paper_intervals=[int(n) for n in paper_intervals], observer_scales=list(observer_scales),
                    sample_rates=[float(r) for r in sample_rates], sampling_filters=list(sampling_filters),
                    piezo_forms=list(piezo_forms), comparator_modes=list(comparator_modes),
                    cutoff_map=bool(cutoff_map), map_intervals=intervals if cutoff_map else None,
                    map_check_intervals=2 * intervals if cutoff_map else None,
                    map_cutoffs_hz=[100.0, 300.0, 1000.0, 3000.0, 10000.0, 30000.0] if cutoff_map else None,
                    map_rule="hold_lag_cutoff_hz" if cutoff_map else None,
                    realisations=list(REALISATIONS), convergence_intervals=list(convergence_intervals),
                    modal_truth_modes=modal_truth_modes, sim_intervals=sim_intervals, simulate=simulate,
                    eta=params.plant.eta, zeta=params.plant.zeta,
                    eta_range=[cr.ETA_MIN, cr.ETA_MAX], zeta_range=[cr.ZETA_MIN, cr.ZETA_MAX],
                    bisection_rtol=cr.BISECTION_RTOL, convergence_rtol=cr.CONVERGENCE_RTOL,
                    stability_rtol=STABILITY_RTOL, reference_energy_J=REFERENCE_ENERGY,
                    json_digits=JSON_DIGITS)
    if balanced:
        from vfm_analysis.spillover import reduction

        settings.update(balanced=True, balancing_damping=reduction.BALANCING_DAMPING)

    from vfm_analysis.model.params import preset_name

    band = grids.band["EI"]
    settings.update(parameter_set=preset_name(params), validity_cutoff_rad_s=band.cutoff_rad_s,
                    validity_cutoff_short_circuit_rad_s=grids.band["EI_eff"].cutoff_rad_s,
                    validity_tolerance=band.tolerance, validity_shear_coefficient=band.kappa,
                    validity_poisson=band.nu, slenderness=band.slenderness,
                    resolution_fraction=rs.RESOLUTION_FRACTION, resolution_rtol=rs.AGREEMENT_RTOL,
                    damping_band_at_mode=list(damping_band(params)))

    def assemble(results) -> SpilloverStudy:
        designs = _resolve_designs([results[i] for i in design_ids], grids)
        papers = _resolve_papers([results[i] for i in paper_ids], len(paper_intervals), grids)
        bal = [_resolve_alone(ev, st, grids) for ev, st in (results[i] for i in balanced_ids)]
        return SpilloverStudy(designs=tuple(ev for ev, _ in designs), paper=tuple(ev for ev, _ in papers),
                              residual_energy=tuple(results[simulations_id]) if simulate else (),
                              settings=settings, diagnostics=tuple(results[diagnostics_id]),
                              design_stability=tuple(st for _, st in designs),
                              paper_stability=tuple(st for _, st in papers),
                              balanced=tuple(ev for ev, _ in bal), balanced_stability=tuple(st for _, st in bal),
                              params=params, subspace_angles=tuple(angles),
                              cutoff_map=tuple(p for i in map_ids for p in results[i]))

    return _Plan(tasks, costs, assemble)


def _resolve_alone(ev, st, grids: _Grids):
    """(ev, st) with a resolution on its own grid where none was made (one grid: nothing resolved)."""
    if st is None or st.resolution is not None:
        return ev, st
    return ev, dataclasses.replace(st, resolution=rs.unresolvable(_eigenvalues(ev), validity=grids.band[grids.link(ev)],
                                                                  intervals=getattr(ev, "truth_size", None)))


def _resolve_designs(pairs, grids: _Grids):
    """The designs, each on the FD truth then the modal truth: each truth checks the other (``rs.with_modal``)."""
    out = list(pairs)
    for i in range(0, len(out) - 1, 2):   # the plan adds each controller on the FD truth, then on the modal one
        j = i + 1
        (fd_ev, fd_st), (m_ev, m_st) = out[i], out[j]
        if (fd_ev.truth_model, m_ev.truth_model) != ("fd", "modal") or fd_st is None or m_st is None:
            continue
        if fd_st.resolution is not None:
            out[i] = (fd_ev, dataclasses.replace(fd_st, resolution=rs.with_modal(
                fd_st.resolution, m_ev.eigenvalues_truth, grids.modal_top)))
        reference = fd_st.finest if fd_st.convergence is not None else None  # one FD grid resolves nothing
        out[j] = (m_ev, dataclasses.replace(m_st, resolution=rs.resolve_against(
            m_ev.eigenvalues_truth, grids.modal_top, reference, validity=grids.band["EI_eff"])))
    return [_resolve_alone(ev, st, grids) for ev, st in out]


def _resolve_papers(pairs, count: int, grids: _Grids):
    """The paper's law on its ``count`` grids, each resolved on the grids up to its own; then the realisations."""
    out = list(pairs)
    spectra = {}
    for i in range(count):
        ev, st = out[i]
        spectra[ev.intervals] = np.asarray(ev.eigenvalues)
        if len(spectra) >= 2:
            out[i] = (ev, dataclasses.replace(st, resolution=rs.resolve(
                dict(spectra), {n: grids.top["EI"][n] for n in spectra}, validity=grids.band["EI"])))
    return [_resolve_alone(ev, st, grids) for ev, st in out]


def summary_rows(study: SpilloverStudy) -> dict[str, list]:
    """Tables for the report: spectral abscissae by design order and truth.

    Parameters
    ----------
    study : SpilloverStudy
        The study.

    Returns
    -------
    dict
        (kind, strain, observer scale, truth model, truth size) -> the designs of that row.
    """
    rows = {}
    for d in study.designs:
        key = (d.kind, d.settings.get("strain"), d.settings.get("observer_scale"), d.truth_model, d.truth_size)
        rows.setdefault(key, []).append(d)
    return rows
