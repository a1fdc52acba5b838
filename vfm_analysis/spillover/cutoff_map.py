"""The sample rate x filter cutoff map of the filtered sampled law, checked on a second grid.

Each row is one sample rate and piezo form (:mod:`~vfm_analysis.spillover.passive`): the free-end law
sampled with the modal low-pass at fixed cutoffs from 100 Hz to f_s / 2 and at the hold-lag rule's
cutoff (:func:`~vfm_analysis.spillover.passive.hold_lag_cutoff_hz`), its stability undamped and its
critical modal zeta where unstable (:func:`cutoff_map_row`); the cells next to the row's stability
boundary, and the rule's, are solved again on a finer grid (:func:`check_map_row`), and a cell that
changes there is unresolved.

Examples
--------
>>> from vfm_analysis import paper
>>> [(round(c), k) for c, k in map_cutoffs(1e3, paper(), passive_piezo=False)]
[(100, 'fixed'), (111, 'rule'), (300, 'fixed'), (500, 'nyquist')]
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from vfm_analysis.model.params import Params
from vfm_analysis.spillover.models import PlantModel
from vfm_analysis.spillover.passive import SampledLoopSpec, hold_lag_cutoff_hz

__all__ = ["MAP_CUTOFFS_HZ", "map_cutoffs", "MapPoint", "cutoff_map_row", "check_map_row"]


#: Fixed cutoffs [Hz] of the sample rate x cutoff map (each one kept where it is at most f_s / 2).
MAP_CUTOFFS_HZ = (100.0, 300.0, 1000.0, 3000.0, 10000.0, 30000.0)


def map_cutoffs(sample_rate: float, params: Params, *, passive_piezo: bool,
                fixed=MAP_CUTOFFS_HZ) -> tuple[tuple[float, str], ...]:
    """The cutoffs [Hz] of one row of the map, each with its origin: ``"fixed"``, ``"rule"``
    (:func:`hold_lag_cutoff_hz`) or ``"nyquist"`` (f_s / 2), ascending, without repeats.

    Parameters
    ----------
    sample_rate : float
        f_s [Hz].
    params : Params
        The parameters (for the rule).
    passive_piezo : bool
        The piezo form (for the rule).
    fixed : sequence of float
        The fixed cutoffs [Hz] (kept below f_s / 2).

    Returns
    -------
    tuple of (float, str)
        (cutoff [Hz], origin), ascending.

    Examples
    --------
    >>> from vfm_analysis import paper
    >>> [(round(c), k) for c, k in map_cutoffs(1e3, paper(), passive_piezo=False)]
    [(100, 'fixed'), (111, 'rule'), (300, 'fixed'), (500, 'nyquist')]
    """
    nyquist = 0.5 * float(sample_rate)
    rows = {float(c): "fixed" for c in fixed if c < nyquist}
    rows[nyquist] = "nyquist"
    rule = hold_lag_cutoff_hz(params, sample_rate, passive_piezo=passive_piezo)
    if rule <= nyquist:
        rows[float(rule)] = "rule"
    return tuple(sorted(rows.items()))


@dataclass(frozen=True)
class MapPoint:
    """One point of the sample rate x cutoff map: the filtered sampled law on one FD grid.

    Parameters
    ----------
    sample_rate : float
        f_s [Hz].
    passive_piezo : bool
        The piezo form.
    cutoff_hz : float
        The spatial filter's cutoff [Hz].
    origin : str
        ``"fixed"``, ``"rule"`` or ``"nyquist"`` (:func:`map_cutoffs`).
    kept_modes : int
        Clamped-link modes the filter keeps.
    intervals : int
        N of the FD grid.
    spectral_abscissa : float
        Undamped [1/s].
    stable : bool
        Within the stability tolerance undamped.
    critical_zeta : float or None
        The smallest modal damping ratio making it stable (0 when stable undamped; None: not found up
        to the search's maximum); searched only where it is unstable.
    frequency_rad_s : float or None
        |s| of the deciding eigenvalue, on the physical branch its eigenvector gives where placed
        (:mod:`~vfm_analysis.spillover.aliasing`), else its principal value (a lower bound).
    frequency_placed : bool or None
        Whether ``frequency_rad_s`` is on the physical branch (None for a stable cell).
    check_intervals : int or None
        N of the second grid the cell was rechecked on (None: not rechecked).
    check_stable : bool or None
        Its stability there.
    check_critical_zeta : float or None
        Its critical zeta there (searched where unstable on both grids).
    resolved : bool or None
        The second grid confirms the cell: the same stability and, where unstable, a critical zeta within
        :data:`~vfm_analysis.spillover.critical.CONVERGENCE_RTOL` (both None: not stabilised); None: not
        rechecked.
    """

    sample_rate: float
    passive_piezo: bool
    cutoff_hz: float
    origin: str
    kept_modes: int
    intervals: int
    spectral_abscissa: float
    stable: bool
    critical_zeta: float | None
    frequency_rad_s: float | None
    frequency_placed: bool | None = None
    check_intervals: int | None = None
    check_stable: bool | None = None
    check_critical_zeta: float | None = None
    resolved: bool | None = None

    def as_dict(self) -> dict:
        """JSON-ready fields.

        Returns
        -------
        dict
            The fields by name.
        """
        return dataclasses.asdict(self)


def _checked_cells(row) -> set:
    """Indices of a map row's cells to recheck: those next to a change of stability, and the rule's cell;
    without a change, the cell nearest to one (the highest cutoff if all are stable, the lowest if none)."""
    cells = {i for i, p in enumerate(row) if p.origin == "rule"}
    changes = [i for i in range(len(row) - 1) if row[i].stable != row[i + 1].stable]
    for i in changes:
        cells |= {i, i + 1}
    if not changes and row:
        cells.add(len(row) - 1 if row[-1].stable else 0)
    return cells


def check_map_row(row, truth: PlantModel) -> tuple[MapPoint, ...]:
    """A map row with the cells next to its stability boundary (and the rule's) rechecked on ``truth``.

    Each checked cell is solved again on the second grid: its stability, and where it is unstable on
    both grids its critical zeta (searched from the first grid's value). A cell whose stability
    changes, or whose critical zeta moves by more than
    :data:`~vfm_analysis.spillover.critical.CONVERGENCE_RTOL`, is unresolved (``resolved`` False).

    Parameters
    ----------
    row : sequence of MapPoint
        One row of :func:`cutoff_map_row` (one rate and piezo form), ascending in cutoff.
    truth : PlantModel
        The second FD truth (a finer grid).

    Returns
    -------
    tuple of MapPoint
        The row, checked cells filled in.
    """
    from vfm_analysis.spillover import critical as cr

    row = tuple(row)
    out = list(row)
    for i in sorted(_checked_cells(row)):
        p = row[i]
        loop = SampledLoopSpec.make(p.sample_rate, "modal_lowpass", passive_piezo=p.passive_piezo,
                                    cutoff_hz=p.cutoff_hz)
        a, tol = cr.abscissa_of(loop.eigenvalues(truth))
        stable = bool(a <= tol)
        zeta = None
        resolved = stable == p.stable
        if resolved and not stable:
            guess = p.critical_zeta if p.critical_zeta else None
            zeta = cr.critical_damping(loop, truth, "zeta", undamped=(a, tol), guess=guess).value
            resolved = (zeta is None and p.critical_zeta is None) or (
                zeta is not None and p.critical_zeta is not None
                and abs(zeta - p.critical_zeta) <= cr.CONVERGENCE_RTOL * abs(zeta))
        out[i] = dataclasses.replace(p, check_intervals=truth.size, check_stable=stable,
                                     check_critical_zeta=zeta, resolved=bool(resolved))
    return tuple(out)


def cutoff_map_row(truth: PlantModel, sample_rate: float, *, passive_piezo: bool,
                   fixed=MAP_CUTOFFS_HZ, check: PlantModel | None = None) -> tuple[MapPoint, ...]:
    """One row of the sample rate x cutoff map on ``truth``: stability at every cutoff of :func:`map_cutoffs`,
    and the critical modal zeta where it is unstable (:func:`~vfm_analysis.spillover.critical.critical_damping`).

    Parameters
    ----------
    truth : PlantModel
        The FD truth of the map.
    sample_rate : float
        f_s [Hz].
    passive_piezo : bool
        The piezo form.
    fixed : sequence of float
        The fixed cutoffs [Hz] (:func:`map_cutoffs`).
    check : PlantModel, optional
        A second (finer) FD truth on which :func:`check_map_row` rechecks the row's boundary cells.

    Returns
    -------
    tuple of MapPoint
        Ascending in cutoff.

    Examples
    --------
    >>> from vfm_analysis import paper
    >>> from vfm_analysis.spillover.models import plant_model
    >>> row = cutoff_map_row(plant_model("fd", 16, paper()), 1e3, passive_piezo=True)
    >>> [(round(p.cutoff_hz), p.stable) for p in row][:2]
    [(100, True), (194, True)]
    """
    from vfm_analysis.spillover import aliasing
    from vfm_analysis.spillover import critical as cr

    out = []
    for cutoff, origin in map_cutoffs(sample_rate, truth.params, passive_piezo=passive_piezo, fixed=fixed):
        loop = SampledLoopSpec.make(sample_rate, "modal_lowpass", passive_piezo=passive_piezo, cutoff_hz=cutoff)
        ev = loop.evaluate(truth)
        a, tol = cr.abscissa_of(ev.eigenvalues)
        stable = bool(a <= tol)
        crit = 0.0 if stable else cr.critical_damping(loop, truth, "zeta", undamped=(a, tol)).value
        s = ev.eigenvalues[np.isfinite(ev.eigenvalues)]
        top = complex(s[int(np.argmax(s.real))])
        frequency = placed = None
        if not stable:   # its physical branch, from the eigenvector (the principal value is only a lower bound)
            u = aliasing.unwrap(loop.matrix(truth)[0], 1.0 / float(sample_rate), [top], truth,
                                passive_piezo=passive_piezo)[0]
            frequency, placed = float(abs(u.physical)), u.placed
        out.append(MapPoint(float(sample_rate), bool(passive_piezo), float(cutoff), origin, int(ev.kept_modes),
                            truth.size, float(a), stable, crit, frequency, placed))
    return tuple(out) if check is None else check_map_row(out, check)
