"""The sampled law with the piezo's passive part: c2 w_xx supplied by the layer itself.

By (12) the term c2 w_xx of the voltage (26) is the voltage that makes
D_y = 0: the layer's own open-circuit voltage. Open electrodes (or a charge
drive) supply it continuously and exactly, with no sensing and no sampling
(model.md section 2). Only the parts that need a measurement, kp4 c1 II[w]
and kd4 c1 II[w_t] (and the gravity term, fed forward and cancelled in the
linearised loop, as in :func:`~vfm_analysis.spillover.models.sampled_eigenvalues`),
are sampled, differenced and held.

:func:`sampled_loop` builds the discrete closed loop of the free-end law
in either form, on an FD truth, from the building blocks of
:mod:`vfm_analysis.spillover.models`: the linearised (23)-(25) feedback,
the first-order plant, the weak-form forces of the free-end voltage (the
c2 w_xx part is (h_L^2/beta_L) Khat w, which restores EI; the rest is
nu (kp4 w + kd4 w_t) at the nodes). Exact in discrete time:

    x_{k+1} = Phi x_k + Gamma F_k,   F_k = Fw w_k + Fprev w_{k-1},

with Phi = e^(A T), Gamma = int_0^T e^(A s) ds B (Van Loan) and the
previous sample as extra states. ``passive_piezo=False`` is the existing
realisation (the whole voltage sampled and held; the matrices equal those
of ``sampled_eigenvalues``, which the tests check); ``passive_piezo=True``
moves the c2 w_xx part into the continuous A.

The spatial filter of the sensed field (``filter="modal_lowpass"``) keeps
the clamped-link modes below a cutoff: ``cutoff_hz`` (a fixed cutoff), or,
by default, the study's rule f_s / 10. In the passive form the filter acts
on the sampled part only (the layer's own voltage is not sensed).

Patches. On a patch with one electrode, open electrodes give zero net
charge, int_patch D_y dx = 0, so the layer's voltage is c2 times the patch's
mean curvature: exactly the c2 part of the averaged voltage of
:func:`~vfm_analysis.spillover.models.realisation_matrices` with patches,
which is continuous already. The two forms differ only where the voltage
is sampled (held) or filtered.

Examples
--------
>>> from vfm_analysis import paper
>>> from vfm_analysis.spillover.models import plant_model
>>> truth = plant_model("fd", 20, paper())
>>> s_active, _ = sampled_loop_eigenvalues(truth, 1e4)
>>> s_passive, _ = sampled_loop_eigenvalues(truth, 1e4, passive_piezo=True)
>>> round(float(s_active.real.max())), round(float(s_passive.real.max()), 2)   # growth rates [1/s], N = 20
(372, -2.13)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from vfm_analysis.model.params import Params
from vfm_analysis.spillover.critical import LoopSpec
from vfm_analysis.spillover.models import (
    SAMPLING_FILTERS,
    PaperEvaluation,
    PlantModel,
    _fd_truth,
    _flexible_min_damping,
    sampled_closed_loop,
)

__all__ = ["SampledLoop", "sampled_loop", "sampled_loop_eigenvalues", "lowpass_cutoff_hz", "hold_lag_cutoff_hz",
           "PassiveSampledEvaluation", "paper_sampled_passive", "SampledLoopSpec"]


def lowpass_cutoff_hz(sample_rate: float, cutoff_hz: float | None = None) -> float:
    """The spatial filter's cutoff [Hz]: ``cutoff_hz`` if given, else the study's rule f_s / 10.

    Parameters
    ----------
    sample_rate : float
        f_s [Hz].
    cutoff_hz : float, optional
        A fixed cutoff [Hz] (positive).

    Returns
    -------
    float
        The cutoff [Hz].

    Examples
    --------
    >>> lowpass_cutoff_hz(1e4), lowpass_cutoff_hz(1e4, 300.0)
    (1000.0, 300.0)
    """
    if cutoff_hz is None:
        return float(sample_rate) / 10.0
    if isinstance(cutoff_hz, bool) or not isinstance(cutoff_hz, (int, float)) or not np.isfinite(cutoff_hz) \
            or cutoff_hz <= 0:
        raise ValueError(f"cutoff_hz must be a positive number of Hz, got {cutoff_hz!r}")
    return float(cutoff_hz)


def hold_lag_cutoff_hz(params: Params, sample_rate: float, *, passive_piezo: bool) -> float:
    """The filter cutoff [Hz] below which the hold lag leaves every kept mode damped (a first-order rule).

    A mode of frequency omega (the link with EI, as under the law) sees the
    held terms late: the curvature part c2 w_xx by the hold's mean lag T / 2,
    the damper kd4 w_t (a backward difference, then held) by T. To first
    order in the gains the lagged stiffness kappa omega^2 (kappa =
    (h_L^2 / beta_L) / EI, its share of the modal stiffness) gives the mode
    the growth rate kappa omega sin(omega T / 2) / 2 and the lagged damper
    the decay rate (kd4 / (2 rho)) cos(omega T). The rule keeps the modes
    where the decay wins:

    * c2 w_xx sampled: (kd4 / (2 rho)) cos(omega T) = kappa omega sin(omega T / 2) / 2
      (for small omega T, 0.1 omega^2 T = kd4 / (2 rho) with the paper's kappa = 0.4);
    * c2 w_xx passive: cos(omega T) = 0, omega = pi / (2 T) (f_s / 4).

    The filter selects clamped-link modes by their frequency on EI_eff, so
    the root is returned as omega sqrt(EI_eff / EI) / (2 pi). The rule ignores
    the held kp4 (a growth rate kp4 T / (4 rho), 0.03 1/s for the paper's
    set) and the tip mass; the tests check it against the computed loops.

    Parameters
    ----------
    params : Params
    sample_rate : float
        f_s [Hz].
    passive_piezo : bool
        Whether c2 w_xx is the layer's own.

    Returns
    -------
    float
        The cutoff [Hz] (a clamped-link frequency on EI_eff).

    Examples
    --------
    >>> from vfm_analysis import paper
    >>> round(hold_lag_cutoff_hz(paper(), 1e4, passive_piezo=False)), round(hold_lag_cutoff_hz(paper(), 1e4,
    ...     passive_piezo=True))
    (424, 1936)
    """
    if isinstance(sample_rate, bool) or not isinstance(sample_rate, (int, float)) or not np.isfinite(sample_rate) \
            or sample_rate <= 0:
        raise ValueError(f"sample_rate must be a positive number of Hz, got {sample_rate!r}")
    pl, g = params.plant, params.proposed
    if g.kd4 <= 0:
        raise ValueError(f"the hold-lag rule needs proposed.kd4 > 0, got {g.kd4!r}")
    T = 1.0 / float(sample_rate)
    top = np.pi / (2.0 * T)
    if passive_piezo:
        omega = top
    else:
        kappa = (pl.h_L**2 / pl.beta_L) / pl.EI
        decay = g.kd4 / (2.0 * pl.rho)
        omega = brentq(lambda w: decay * np.cos(w * T) - 0.5 * kappa * w * np.sin(0.5 * w * T), 0.0, top,
                       xtol=1e-10, rtol=1e-12)
    return float(omega * np.sqrt(pl.EI_eff / pl.EI) / (2.0 * np.pi))


@dataclass(frozen=True)
class SampledLoop:
    """The discrete closed loop of the sampled free-end law.

    Parameters
    ----------
    matrix : ndarray (2 nq + N, 2 nq + N)
        The one-period map of (x_k, w_{k-1}).
    period : float
        T = 1 / f_s [s].
    passive_piezo : bool
        Whether c2 w_xx is the layer's own (continuous) or sampled with the rest.
    filter : str or None
        None or ``"modal_lowpass"``.
    cutoff_hz : float or None
        The filter's cutoff [Hz] (None without a filter).
    kept_modes : int or None
        Clamped-link modes the filter keeps.
    """

    matrix: np.ndarray
    period: float
    passive_piezo: bool
    filter: str | None
    cutoff_hz: float | None
    kept_modes: int | None


def sampled_loop(truth: PlantModel, sample_rate: float, *, passive_piezo: bool = False, filter: str | None = None,
                 cutoff_hz: float | None = None) -> SampledLoop:
    """The one-period map of the sampled free-end law on an FD truth (module text).

    Parameters
    ----------
    truth : PlantModel
        An FD truth (``plant_model("fd", N, params)``), with its structural damping.
    sample_rate : float
        f_s [Hz].
    passive_piezo : bool
        True: c2 w_xx supplied by the layer (continuous); only the kp4, kd4
        parts sampled and held. False: the whole voltage sampled (today's).
    filter : {None, "modal_lowpass"}
        Spatial filter of the sensed field.
    cutoff_hz : float, optional
        The filter's cutoff [Hz] (default f_s / 10); only with a filter.

    Returns
    -------
    SampledLoop
    """
    if truth.model != "fd":
        raise ValueError(f"the sampled law needs an FD truth, got a {truth.model!r} model")
    if isinstance(sample_rate, bool) or not isinstance(sample_rate, (int, float)) or not np.isfinite(sample_rate) \
            or sample_rate <= 0:
        raise ValueError(f"sample_rate must be a positive number of Hz, got {sample_rate!r}")
    if filter not in SAMPLING_FILTERS:
        raise ValueError(f"unknown filter {filter!r}; allowed: {', '.join(map(str, SAMPLING_FILTERS))}")
    if filter is None and cutoff_hz is not None:
        raise ValueError(f"cutoff_hz = {cutoff_hz!r} needs a filter (filter='modal_lowpass')")
    T = 1.0 / float(sample_rate)
    cutoff = lowpass_cutoff_hz(sample_rate, cutoff_hz) if filter == "modal_lowpass" else None
    Acl, kept = sampled_closed_loop(truth, T, passive_piezo=passive_piezo,
                                    filter_cutoff_rad_s=None if cutoff is None else 2 * np.pi * cutoff)
    return SampledLoop(Acl, T, bool(passive_piezo), filter, cutoff, kept)


def sampled_loop_eigenvalues(truth: PlantModel, sample_rate: float, *, passive_piezo: bool = False,
                             filter: str | None = None, cutoff_hz: float | None = None) -> tuple[np.ndarray, float]:
    """(s [1/s], spectral radius) of :func:`sampled_loop`: s = log(z) / T of its nonzero eigenvalues z.

    Parameters
    ----------
    truth : PlantModel
        An FD truth.
    sample_rate : float
        f_s [Hz].
    passive_piezo, filter, cutoff_hz
        As in :func:`sampled_loop`.

    Returns
    -------
    tuple
        (s [1/s], spectral radius of the one-period map [-]).
    """
    loop = sampled_loop(truth, sample_rate, passive_piezo=passive_piezo, filter=filter, cutoff_hz=cutoff_hz)
    z = np.linalg.eigvals(loop.matrix)
    radius = float(np.max(np.abs(z)))
    z = z[np.abs(z) > 1e-300]
    return np.log(z.astype(complex)) / loop.period, radius


@dataclass(frozen=True)
class PassiveSampledEvaluation(PaperEvaluation):
    """:class:`~vfm_analysis.spillover.models.PaperEvaluation` of a sampled loop, with its piezo form and filter.

    Parameters
    ----------
    name, variant, intervals, patches, sample_rate, eigenvalues, spectral_abscissa, min_damping, spectral_radius
        As in :class:`~vfm_analysis.spillover.models.PaperEvaluation`.
    realisation, filter, truth_eta, truth_zeta
        As in :class:`~vfm_analysis.spillover.models.PaperEvaluation`.
    passive_piezo : bool
        c2 w_xx supplied by the layer (True) or sampled with the rest (False).
    cutoff_hz : float or None
        The spatial filter's cutoff [Hz] (None without a filter).
    kept_modes : int or None
        Clamped-link modes the filter keeps.
    """

    passive_piezo: bool = False
    cutoff_hz: float | None = None
    kept_modes: int | None = None

    def as_dict(self) -> dict:
        """:meth:`PaperEvaluation.as_dict` with ``passive_piezo`` and ``filter`` as {kind, cutoff_hz} (or None).

        Returns
        -------
        dict
            The JSON entry.
        """
        out = super().as_dict()
        out["passive_piezo"] = self.passive_piezo
        out["filter"] = None if self.filter is None else {"kind": self.filter, "cutoff_hz": self.cutoff_hz}
        return out


def paper_sampled_passive(intervals: int | None = None, sample_rate: float = 1e4, params: Params | None = None, *,
                          passive_piezo: bool = True, filter: str | None = None, cutoff_hz: float | None = None,
                          truth: PlantModel | None = None) -> PassiveSampledEvaluation:
    """The sampled free-end law on an FD truth in either piezo form (:func:`sampled_loop`), evaluated.

    Parameters
    ----------
    intervals : int, optional
        N of the FD truth (when ``truth`` is not given).
    sample_rate : float
        f_s [Hz].
    params : Params, optional
        The parameters (when ``truth`` is not given).
    passive_piezo, filter, cutoff_hz
        As in :func:`sampled_loop`.
    truth : PlantModel, optional
        The FD truth.

    Returns
    -------
    PassiveSampledEvaluation
        Its eigenvalues s = log(z) / T and measures.

    Examples
    --------
    >>> from vfm_analysis import paper
    >>> ev = paper_sampled_passive(20, 1e5, paper())
    >>> ev.stable, ev.as_dict()["passive_piezo"]
    (True, True)
    """
    truth = _fd_truth(truth, intervals, params)
    loop = sampled_loop(truth, sample_rate, passive_piezo=passive_piezo, filter=filter, cutoff_hz=cutoff_hz)
    z = np.linalg.eigvals(loop.matrix)
    radius = float(np.max(np.abs(z)))
    z = z[np.abs(z) > 1e-300]
    s = np.log(z.astype(complex)) / loop.period
    form = "passive c2 w_xx" if passive_piezo else "all sampled"
    tag = "" if filter is None else f", {filter} {loop.cutoff_hz:g} Hz"
    return PassiveSampledEvaluation(
        f"paper sampled {sample_rate:g} Hz ({form}){tag} N={truth.size}", "sampled", truth.size, None,
        float(sample_rate), s, float(np.max(s.real)), _flexible_min_damping(s), radius, realisation="free_end",
        filter=filter, truth_eta=truth.eta, truth_zeta=truth.zeta, passive_piezo=bool(passive_piezo),
        cutoff_hz=loop.cutoff_hz, kept_modes=loop.kept_modes)


@dataclass(frozen=True)
class SampledLoopSpec(LoopSpec):
    """The sampled free-end law as a loop of the study, in either piezo form and with any filter cutoff.

    A :class:`~vfm_analysis.spillover.critical.LoopSpec` (kind ``"paper_sampled"``) whose eigenvalues and
    evaluation come from :func:`sampled_loop`: the critical-damping search and the convergence in N
    treat it as any other loop. ``passive_piezo=False`` with the default cutoff is the loop of
    ``LoopSpec.sampled`` (the same matrices).

    Parameters
    ----------
    kind, controller, realisation, patches, sample_rate, filter
        As in :class:`~vfm_analysis.spillover.critical.LoopSpec`.
    passive_piezo : bool
        c2 w_xx supplied by the layer (True) or sampled and held with the rest (False).
    cutoff_hz : float or None
        The spatial filter's cutoff [Hz] (None: the rule f_s / 10 of :func:`lowpass_cutoff_hz`); only
        with a filter.

    Examples
    --------
    >>> from vfm_analysis import paper
    >>> from vfm_analysis.spillover.models import plant_model
    >>> loop = SampledLoopSpec.make(1e4, passive_piezo=True)
    >>> bool(loop.eigenvalues(plant_model("fd", 16, paper())).real.max() < 0)
    True
    """

    passive_piezo: bool = False
    cutoff_hz: float | None = None

    @classmethod
    def make(cls, sample_rate: float, filter: str | None = None, *, passive_piezo: bool = False,
             cutoff_hz: float | None = None) -> SampledLoopSpec:
        """The loop sampled at ``sample_rate`` [Hz] (arguments as :func:`sampled_loop`).

        Parameters
        ----------
        sample_rate : float
            f_s [Hz].
        filter : {None, "modal_lowpass"}
            Spatial filter.
        passive_piezo : bool
            c2 w_xx the layer's own.
        cutoff_hz : float, optional
            The filter's cutoff [Hz].

        Returns
        -------
        SampledLoopSpec
            The loop.
        """
        if filter is None and cutoff_hz is not None:
            raise ValueError(f"cutoff_hz = {cutoff_hz!r} needs a filter (filter='modal_lowpass')")
        return cls("paper_sampled", realisation="free_end", sample_rate=float(sample_rate), filter=filter,
                   passive_piezo=bool(passive_piezo), cutoff_hz=None if cutoff_hz is None else float(cutoff_hz))

    def eigenvalues(self, truth: PlantModel) -> np.ndarray:
        """s = log(z) / T [1/s] of the one-period map on ``truth``.

        Parameters
        ----------
        truth : PlantModel
            An FD truth.

        Returns
        -------
        ndarray
            The eigenvalues [1/s] (principal values).
        """
        return sampled_loop_eigenvalues(truth, self.sample_rate, passive_piezo=self.passive_piezo,
                                        filter=self.filter, cutoff_hz=self.cutoff_hz)[0]

    def matrix(self, truth: PlantModel, discretisation: str = "van_loan") -> tuple[np.ndarray, float]:
        """(one-period map, T [s]) of this loop on ``truth``: its own piezo form and cutoff.

        The matrix :meth:`eigenvalues` solves (Van Loan; ``discretisation="inverse"`` as in
        :func:`~vfm_analysis.spillover.models.sampled_closed_loop`). Without it the critical-damping
        search would take its decisions on the inherited map, which has neither.

        Parameters
        ----------
        truth : PlantModel
            An FD truth.
        discretisation : {"van_loan", "inverse"}
            How Gamma is computed.

        Returns
        -------
        tuple
            (matrix, period).
        """
        period = 1.0 / float(self.sample_rate)
        cutoff = lowpass_cutoff_hz(self.sample_rate, self.cutoff_hz) if self.filter == "modal_lowpass" else None
        closed, _ = sampled_closed_loop(truth, period, passive_piezo=self.passive_piezo,
                                        filter_cutoff_rad_s=None if cutoff is None else 2 * np.pi * cutoff,
                                        discretisation=discretisation)
        return closed, period

    def evaluate(self, truth: PlantModel) -> PassiveSampledEvaluation:
        """:func:`paper_sampled_passive` on ``truth``.

        Parameters
        ----------
        truth : PlantModel
            An FD truth.

        Returns
        -------
        PassiveSampledEvaluation
            The loop's measures.
        """
        return paper_sampled_passive(sample_rate=self.sample_rate, passive_piezo=self.passive_piezo,
                                     filter=self.filter, cutoff_hz=self.cutoff_hz, truth=truth)
