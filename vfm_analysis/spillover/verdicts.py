"""The verdicts of the spillover study, computed from its data.

:func:`verdicts` turns a :class:`~vfm_analysis.spillover.study.SpilloverStudy`
into a frozen :class:`SpilloverVerdicts`: each :class:`Verdict` has a
status computed from the numbers, a heading and a sentence built from them.
``reporting/spillover.py`` only formats them; a change in the data (a
planted instability, another damping, another grid) changes the verdicts.

The reference band of real structural damping: light metal structures
(aluminium, steel beams and built-up links) have modal damping ratios of
about 0.1 % to 2 % in their first modes (:data:`ZETA_BAND`; sources in
``reports/spillover.md``). A Kelvin-Voigt link gives mode k the ratio
eta omega_k / 2, so matching a ratio zeta on mode k means eta = 2 zeta /
omega_k; :func:`eta_band` takes the band over the first two clamped modes,
2 zeta_min / omega_2 .. 2 zeta_max / omega_1.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from vfm_analysis.linear import models
from vfm_analysis.model.physics import clamped_frequencies
from vfm_analysis.spillover import critical as cr
from vfm_analysis.spillover.models import _first_order
from vfm_analysis.spillover.settings import ZETA_BAND as _ZETA_BAND

__all__ = ["ZETA_BAND", "eta_band", "band_class", "Verdict", "SpilloverVerdicts", "verdicts", "link_block_rates",
           "FamilyPair", "family_pairs", "COINCIDE_DEG", "GROUPS", "COMPARATOR_KINDS", "EntryRecord", "entry_records",
           "NOT_CONVERGED", "converged_value"]

#: Modal damping ratios [-] of real light metal links in their first modes (reports/spillover.md cites them).
ZETA_BAND = _ZETA_BAND


def eta_band(plant) -> tuple[float, float]:
    """Kelvin-Voigt eta [s] equivalent to :data:`ZETA_BAND` on the first two clamped modes (2 zeta / omega_k).

    Parameters
    ----------
    plant : Plant
        The link's parameters (its clamped frequencies).

    Returns
    -------
    tuple of float
        (lowest, highest) eta [s].
    """
    w = clamped_frequencies(plant, 2)
    return 2.0 * ZETA_BAND[0] / w[1], 2.0 * ZETA_BAND[1] / w[0]


def band_class(value, band) -> str:
    """``"none needed"`` (0), ``"below"`` the band (any real link suffices), ``"within"``, ``"above"``
    (more than real links have) or ``"unstable"`` (None: not stabilised over the range tried).

    Parameters
    ----------
    value : float or None
        A critical damping (eta [s] or zeta [-]).
    band : tuple of float
        (lowest, highest) of the same kind.

    Returns
    -------
    str
        The class.
    """
    if value is None:
        return "unstable"
    if value == 0:
        return "none needed"
    if value <= band[0]:
        return "below"
    if value <= band[1]:
        return "within"
    return "above"


def link_block_rates(params, intervals: int) -> dict:
    """Eigenvalues of the link block of the paper's closed loop (hub and cart held) [1/s].

    Parameters
    ----------
    params : Params
        The parameters of the loop.
    intervals : int
        N of the FD grid.

    Returns
    -------
    dict
        ``slowest``: the two slowest eigenvalues (real when overdamped), ``overdamped``, the slowest
        decay rate among oscillatory ones with |Im s| > 100 rad/s (``slowest_oscillatory_decay``) and
        ``kd4_over_2rho`` of ``params`` [1/s].
    """
    so = models.second_order("proposed", "fd", params, intervals=intervals)
    M, D, K = so.mass[2:, 2:], so.damping[2:, 2:], so.stiffness[2:, 2:]
    A, _ = _first_order(M, D, K, np.zeros((M.shape[0], 1)))
    s = np.linalg.eigvals(A)
    s = s[np.argsort(-s.real)]
    fast = s[np.abs(s.imag) > 100.0]
    return {"slowest": [complex(v) for v in s[:2]],
            "overdamped": bool(np.all(np.abs(s[:2].imag) < 1e-9 * np.abs(s[:2]))),
            "slowest_oscillatory_decay": float(-np.max(fast.real)) if fast.size else float("nan"),
            "kd4_over_2rho": params.proposed.kd4 / (2.0 * params.plant.rho)}


@dataclass(frozen=True)
class Verdict:
    """One verdict: ``status`` decides the heading; ``text`` carries the numbers.

    Parameters
    ----------
    key : str
        Its name in :class:`SpilloverVerdicts`.
    status : str
        What the numbers decided (machine-readable).
    heading : str
        The sentence's bold heading.
    text : str
        The sentence with its numbers.
    """

    key: str
    status: str
    heading: str
    text: str


@dataclass(frozen=True)
class SpilloverVerdicts:
    """All verdicts of a study, in report order, and the reference damping bands.

    Parameters
    ----------
    items : tuple of Verdict
        In report order.
    zeta_band : tuple of float
        Modal damping ratios of real links [-].
    eta_band : tuple of float
        The equivalent Kelvin-Voigt eta [s].
    tolerance_margin : float
        The smallest ratio of an unstable loop's growth rate to its stability tolerance [-].
    """

    items: tuple
    zeta_band: tuple
    eta_band: tuple
    tolerance_margin: float

    def __getitem__(self, key: str) -> Verdict:
        for v in self.items:
            if v.key == key:
                return v
        raise KeyError(key)

    @property
    def keys(self) -> tuple:
        """The verdicts' keys, in report order."""
        return tuple(v.key for v in self.items)


def _g(x, digits=3) -> str:
    if x is None:
        return "none up to the maximum"
    return f"{x:.{digits}g}"


def _crit(st, which):
    return None if st is None else getattr(st, which).value


#: A value whose grids disagree or whose deciding eigenvalue is unresolved (or known on one grid only).
NOT_CONVERGED = "not converged"


def converged_value(st, which: str):
    """The finest grid's value of ``which`` where it is converged and resolved, else :data:`NOT_CONVERGED`.

    Parameters
    ----------
    st : Stability or None
        A loop's stability with its convergence in N.
    which : {"rate", "eta", "zeta"}
        The undamped spectral abscissa [1/s] or a critical damping (eta [s], zeta [-]; None: not
        stabilised over the range searched).

    Returns
    -------
    float, None or str
        The value, or :data:`NOT_CONVERGED` (one grid only, grids disagreeing, or decided by an
        unresolved eigenvalue): a sentence never quotes a coarse grid's value.
    """
    c = None if st is None else st.convergence
    if c is None:
        return NOT_CONVERGED
    ok = {"rate": c.abscissa_converged, "eta": c.eta_converged, "zeta": c.zeta_converged}[which]
    resolved = st.resolved_for(which) if hasattr(st, "resolved_for") else True
    if not (ok and resolved):
        return NOT_CONVERGED
    return c.abscissa_reported[-1] if which == "rate" else getattr(c, which)[-1].value


def _conv_range(stabilities, which: str, unit: str = "") -> str:
    """:func:`_range` of the converged values only, saying how many are left out as not converged."""
    values = [converged_value(s, which) for s in stabilities]
    kept = [v for v in values if v is not NOT_CONVERGED]
    left = len(values) - len(kept)
    if not kept:
        return f"not converged ({left} of {left})" if left else "-"
    return _range(kept, unit) + (f" ({left} not converged, left out)" if left else "")


def _conv_g(st, which: str, digits: int = 3) -> str:
    """One converged value formatted (:func:`_g`), or "not converged"."""
    v = converged_value(st, which)
    return NOT_CONVERGED if v is NOT_CONVERGED else _g(v, digits)


def _range(values, unit="") -> str:
    vals = [v for v in values if v is not None]
    if not vals:
        return "unstable up to the maximum" if values else "-"
    lo, hi = min(vals), max(vals)
    return f"{_g(lo)}{unit}" if _g(lo) == _g(hi) else f"{_g(lo)} to {_g(hi)}{unit}"


#: Below this largest principal angle [degrees] the balanced and modal design subspaces count as the same
#: subspace: a unit vector of one has at most sin(1 deg) = 1.7 % of its length outside the other, less than
#: the 5 % tolerances of the study, so no difference between the two families' designs can be attributed to
#: the choice of states.
COINCIDE_DEG = 1.0

#: Design kinds of :mod:`~vfm_analysis.spillover.comparators`.
COMPARATOR_KINDS = ("lqg_rolloff", "collocated_rate", "residual_mode_filter")

#: The loop groups of the counts (:func:`entry_records`), in report order.
GROUPS = ("truncation", "comparators", "paper", "distributed realisation", "patches", "collocated patches",
          "sampled, all held", "sampled, c2 w_xx passive")


@dataclass(frozen=True)
class EntryRecord:
    """One loop of a study with what its verdicts read: its group, unstable mode, damping at the mode, classes.

    Parameters
    ----------
    evaluation : DesignEvaluation or PaperEvaluation
        The study's entry.
    stability : Stability or None
        Its critical damping, convergence and resolution.
    group : str
        One of :data:`GROUPS`.
    mode : dict or None
        The contract's ``unstable_mode`` (:func:`~vfm_analysis.spillover.entries.unstable_mode`).
    at_mode : dict or None
        :func:`~vfm_analysis.spillover.entries.zeta_at_unstable_mode`.
    classes : dict or None
        ``real_links`` (:func:`~vfm_analysis.spillover.entries.real_links`).
    """

    evaluation: object
    stability: object
    group: str
    mode: dict | None
    at_mode: dict | None
    classes: dict | None


def _group(ev) -> str:
    variant = getattr(ev, "variant", None)
    if variant is None:
        return "comparators" if ev.kind in COMPARATOR_KINDS else "truncation"
    if variant == "distributed":
        return "paper"
    if variant == "sampled":
        return "sampled, c2 w_xx passive" if getattr(ev, "passive_piezo", False) else "sampled, all held"
    if ev.patches is None:
        return "distributed realisation"
    return "collocated patches" if ev.realisation == "collocated_patches" else "patches"


def entry_records(study) -> list[EntryRecord]:
    """An :class:`EntryRecord` per loop of ``study`` (designs, the paper's law, balanced designs).

    Parameters
    ----------
    study : SpilloverStudy
        The study.

    Returns
    -------
    list of EntryRecord
        In the order of ``study.entries()``, then the balanced designs.
    """
    from vfm_analysis.model.params import paper
    from vfm_analysis.spillover import entries as st_mod

    params = getattr(study, "params", None) or paper()
    band = st_mod.damping_band(params)
    out = []
    pairs = study.entries() + list(zip(study.balanced, study.balanced_stability or (None,) * len(study.balanced)))
    for ev, st in pairs:
        key = "validity_cutoff_rad_s" if st_mod._link(ev) == "EI" else "validity_cutoff_short_circuit_rad_s"
        mode = st_mod.unstable_mode(ev, st, study.settings.get(key))
        at_mode = None if st is None else st_mod.zeta_at_unstable_mode(ev, st, params.plant)
        classes = None if st is None else st_mod.real_links(mode, at_mode, band)
        out.append(EntryRecord(ev, st, _group(ev), mode, at_mode, classes))
    return out


def _counts_text(records) -> str:
    """"n loops: s stable undamped, w with a resolved instability inside the validity band, ..." (computed)."""
    from vfm_analysis.spillover.resolution import verdict_counts

    c = verdict_counts([{"unstable_mode": r.mode} for r in records])
    parts = [f"{c.stable} stable undamped" if c.stable else None,
             f"{c.unstable_within} unstable with a resolved instability inside the validity band"
             if c.unstable_within else None,
             f"{c.unstable_beyond} unstable with a resolved instability beyond it" if c.unstable_beyond else None,
             f"{c.unresolved} decided by an unresolved eigenvalue (left out of the verdicts)" if c.unresolved else None]
    return f"{len(records)} loop{'s' if len(records) != 1 else ''}: " + (", ".join(p for p in parts if p) or "none")


_LINK_WORDS = {"none needed": "stable undamped", "unresolved": "decided by an unresolved eigenvalue",
               "beyond validity": "unstable beyond the validity band", "below": "stabilised by a ratio at the "
               "unstable mode below the band", "within": "needing a ratio at the unstable mode within the band",
               "above": "needing a ratio at the unstable mode above the band",
               "unstable": "not stabilised over the range tried"}


def _link_classes_text(records, which: str = "zeta") -> str:
    counts = {}
    for r in records:
        if r.classes is not None:
            counts[r.classes[which]] = counts.get(r.classes[which], 0) + 1
    return "; ".join(f"{counts[c]} {_LINK_WORDS[c]}" for c in _LINK_WORDS if counts.get(c))


def verdicts(study, params=None) -> SpilloverVerdicts:
    """Compute the verdicts of ``study`` (its ``params``, the paper's by default, give the band and kd4).

    Parameters
    ----------
    study : SpilloverStudy
        The study.
    params : Params, optional
        Used where the study carries none.

    Returns
    -------
    SpilloverVerdicts
        Every verdict, computed from the study's numbers.
    """
    from vfm_analysis.model.params import paper

    params = getattr(study, "params", None) or (paper() if params is None else params)
    zband = ZETA_BAND
    eband = eta_band(params.plant)
    entries = study.entries()
    records = entry_records(study)
    record = {id(r.evaluation): r for r in records}
    band = tuple(study.settings.get("damping_band_at_mode") or ()) or _study_band(params)
    items = []

    # 1. The paper's loop as modelled, on every N.
    papers = [(e, s) for e, s in entries if getattr(e, "variant", None) == "distributed"]
    Ns = [e.intervals for e, _ in papers]
    paper_ok = bool(papers) and all(e.stable for e, _ in papers)
    abscissae = [e.spectral_abscissa for e, _ in papers]
    n_link = max(Ns) if Ns else study.settings.get("intervals", 80)
    rates = link_block_rates(params, int(n_link))
    slow = rates["slowest"]
    slow_text = (f"the first two link modes are overdamped, with slow branches at {slow[0].real:.3g} and "
                 f"{slow[1].real:.3g} 1/s" if rates["overdamped"] else
                 f"the slowest link eigenvalues are {slow[0]:.3g} and {slow[1]:.3g} 1/s")
    items.append(Verdict(
        "paper_model", "holds" if paper_ok else "fails",
        "Holds for the law as the paper models it" if paper_ok else "Fails even for the law as the paper models it",
        f"With v_xx of (26) in (11) and v_x(L) of (38) in (13), the linearised Case 3 loop on the FD truth is "
        f"{'stable' if paper_ok else 'not stable'} on every N tried ({', '.join(map(str, Ns))}) with no "
        f"structural damping; its spectral abscissa is {_range(abscissae, ' 1/s')} (a rigid-body mode). With hub "
        f"and cart held (N = {n_link}), {slow_text}; the oscillatory link modes (|Im s| > 100 rad/s) decay at "
        f"{rates['slowest_oscillatory_decay']:.4g} 1/s or faster, kd4/(2 rho) = {rates['kd4_over_2rho']:.4g} 1/s of "
        f"these parameters."))

    # 2. Realisations of (26) without patches.
    def find(realisation, patches=None, kind="paper_patches"):
        """The first patches entry and its stability with ``realisation`` and ``patches``; (None, None) if none."""
        for e, s in entries:
            if getattr(e, "variant", None) == "patches" and e.realisation == realisation and e.patches == patches:
                return e, s
        return None, None

    fe, _ = find("free_end")
    ap, aps = find("as_printed")
    if fe is not None:
        same = [p for p, _ in papers if p.intervals == fe.intervals]
        equal = bool(same) and abs(fe.spectral_abscissa - same[0].spectral_abscissa) <= 1e-9 * max(
            1.0, abs(same[0].spectral_abscissa))
        ap_text = ""
        if ap is not None:
            ap_text = (f" Read as printed (double integrals from x = 0), the same law is "
                       f"{'stable' if ap.stable else 'unstable'} (spectral abscissa {ap.spectral_abscissa:.3g} 1/s at "
                       f"N = {ap.intervals}; critical damping eta {_conv_g(aps, 'eta')}, zeta "
                       f"{_conv_g(aps, 'zeta')} on the finest converged grid): it differs from the free-end "
                       f"reading by a linear function of x, which acts only at the free end, as the moment v(L) "
                       f"and the shear force v_x(L) - c2 w_xxx(L).")
        items.append(Verdict(
            "realisation", "free_end_is_paper" if (equal and fe.stable) else "free_end_differs",
            "(26) read from the free end is the paper's closed loop" if (equal and fe.stable)
            else "(26) read from the free end is not the paper's closed loop",
            f"Through the piezo's weak form, the voltage of (26) with its double integrals taken from the free end "
            f"gives spectral abscissa {fe.spectral_abscissa:.6g} 1/s at N = {fe.intervals}"
            f"{', the same closed loop as (11), (13), (38)' if equal else ', not the closed loop of (11), (13), (38)'}"
            f" (tests/test_spillover.py: equal matrices to rounding)." + ap_text))

    # 3. Truncation designs on the FD truth.
    fd_designs = [(e, s) for e, s in entries if hasattr(e, "eigenvalues_design") and e.truth_model == "fd"
                  and e.kind not in COMPARATOR_KINDS]
    spill = [(e, s) for e, s in fd_designs if e.stable_design and not _stable_truth(e)]
    lqr = [(e, s) for e, s in fd_designs if e.kind == "lqr_observer"]
    pd = [(e, s) for e, s in fd_designs if e.kind == "modal_pd"]
    pd_ok = bool(pd) and all(_crit(s, "eta") == 0 and _crit(s, "zeta") == 0 for _, s in pd)
    strain = [(e, s) for e, s in lqr if e.settings.get("strain")]
    plain = [(e, s) for e, s in lqr if not e.settings.get("strain")]
    text = (f"{len(spill)} of {len(fd_designs)} truncation designs that are stable on their n-mode model are unstable "
            f"on the undamped FD truth (N = {study.settings.get('intervals')}).")
    for label, group in (("With strain gauges", strain), ("With theta, r, w_L only", plain)):
        if group:
            rates = _conv_range([s for _, s in group], "rate", " 1/s")
            etas = _conv_range([s for _, s in group], "eta", " s")
            zetas = _conv_range([s for _, s in group], "zeta")
            text += (f" {label}, the LQR + Kalman designs grow at {rates} undamped and need eta {etas} or zeta "
                     f"{zetas} (converged values of the finest grid; judged at the unstable mode: "
                     f"{_link_classes_text([record[id(e)] for e, _ in group])}).")
    if pd:
        text += (" The collocated modal PD is " + ("stable undamped on every truth (marginally: the residual modes it "
                 "neither senses nor drives stay undamped)" if pd_ok else "not stable undamped on every truth") + ".")
    items.append(Verdict("truncation", "spills" if spill else "no_spillover",
                         "Truncation designs do spill over" if spill else "No truncation design spills over", text))

    # 4. Patches and the collocated law.
    patch_rows = [(e, s) for e, s in entries if getattr(e, "variant", None) == "patches" and e.patches]
    text = ""
    status = []
    for realisation, label in (("as_printed", "As patch averages of (26) as printed"),
                               ("free_end", "As patch averages of (26) from the free end"),
                               ("collocated_patches", "With the collocated patch law")):
        rows = [(e, s) for e, s in patch_rows if e.realisation == realisation]
        if not rows:
            continue
        stable = [e.patches for e, _ in rows if e.stable]
        zs = _conv_range([s for _, s in rows], "zeta")
        status.append(f"{realisation}:{len(stable)}/{len(rows)}")
        etas = _conv_range([s for _, s in rows], "eta", " s")
        text += (f" {label} (P = {', '.join(str(e.patches) for e, _ in rows)}), {len(stable)} of {len(rows)} layouts "
                 f"are stable undamped; critical zeta {zs}, eta {etas} (converged values of the finest grid; "
                 f"judged at the unstable mode: "
                 f"{_link_classes_text([record[id(e)] for e, _ in rows])}).")
    unstable_patches = [e for e, _ in patch_rows if not e.stable and e.realisation != "collocated_patches"]
    items.append(Verdict("patches", ";".join(status),
                         "Patch averages of the paper's law are unstable" if unstable_patches
                         else "Patch averages of the paper's law are stable", text.strip()))

    # 5. Sampling.
    sampled = [(e, s) for e, s in entries if getattr(e, "variant", None) == "sampled"]
    if sampled:
        items.append(_sampled_verdict(sampled, record, band, study.settings))

    # 5b. The sample rate x cutoff map and the rule that picks the cutoff.
    if getattr(study, "cutoff_map", ()):
        items.append(_map_verdict(study.cutoff_map))

    # 5c. The comparators a practitioner would use against spillover.
    comparators = [r for r in records if r.group == "comparators" and r.evaluation.truth_model == "fd"]
    if comparators:
        items.append(_comparator_verdict(comparators, band))

    # 6. Convergence in N.
    conv = [(e, s) for e, s in entries if s is not None and s.convergence is not None]
    not_conv = []
    vetoed = 0
    for e, s in conv:
        c = s.convergence
        for name, ok in (("rate", c.abscissa_converged), ("eta", c.eta_converged), ("zeta", c.zeta_converged)):
            resolved = s.resolved_for(name) if hasattr(s, "resolved_for") else True
            if not (ok and resolved):
                vetoed += bool(ok)
                not_conv.append(f"{re.sub(r',? N=[0-9]+$', '', e.name)} ({name}"
                                f"{'' if ok else ', grids disagree'}{'' if resolved else ', unresolved'})")
    grids = study.settings.get("convergence_intervals", [])
    total = 3 * len(conv)
    items.append(Verdict(
        "convergence", "converged" if not not_conv else f"{len(not_conv)}/{total} not converged",
        "Every rate and critical damping is converged in N" if not not_conv
        else "Not every rate and critical damping is converged in N",
        f"Each of {len(conv)} loops on the FD truth was recomputed on N = {', '.join(map(str, grids))}; a value is "
        f"converged when the last two grids agree to {cr.CONVERGENCE_RTOL:.0%} (rates below {cr.RATE_FLOOR:g} 1/s "
        f"count as marginal) and the eigenvalue that decides it is resolved (for the rate the undamped loop's "
        f"rightmost, for a critical damping the one that crosses last, just below the critical value; a sampled "
        f"loop's on the physical branch its eigenvector gives): its rate and frequency agree on the "
        f"last two grids and it lies below the fraction of the grid's top frequency where the scheme errs by 5 %, "
        f"and, for a truncation design, the modal truth agrees where it resolves it. {vetoed} values whose grids "
        f"agree are decided by an unresolved eigenvalue. {total - len(not_conv)} of {total} values are converged"
        + (": all." if not not_conv else "; not converged: " + ", ".join(not_conv) + ".")))

    # 7. Counts: resolved instabilities only, inside and beyond the validity band.
    cutoff = study.settings.get("validity_cutoff_rad_s")
    cutoff_sc = study.settings.get("validity_cutoff_short_circuit_rad_s")
    by_group = {g: [r for r in records if r.group == g] for g in GROUPS}
    by_group = {g: rs for g, rs in by_group.items() if rs}
    from vfm_analysis.spillover.resolution import verdict_counts

    total = verdict_counts([{"unstable_mode": r.mode} for r in records])
    resolved_lists = []
    for r in records:   # the ones that can decide a verdict: resolved and inside the band
        if r.mode is not None and r.mode["resolved"] and r.mode["within_validity"]:
            resolved_lists.append(f"{_record_name(r)}: {r.mode['rate']:.4g} 1/s at {r.mode['frequency_rad_s']:.4g} "
                                  f"rad/s ({'inside' if r.mode['within_validity'] else 'beyond'} the band)")
    st_ = study.settings
    band_text = (f"the Euler-Bernoulli link errs by at most {st_.get('validity_tolerance', 0.05):.0%} "
                 f"against a Timoshenko link (shear coefficient {st_.get('validity_shear_coefficient', 0):.4g}, "
                 f"Poisson's ratio {st_.get('validity_poisson', 0):g}, L/a = "
                 f"{st_.get('slenderness', 0):.3g}) up to {_g(cutoff, 4)} rad/s with EI (the paper's laws) "
                 f"and {_g(cutoff_sc, 4)} rad/s with EI_eff (the truncation designs' link)") if cutoff else \
        "no validity band was computed"
    items.append(Verdict(
        "counts", f"{total.unstable_within}/{total.unstable_beyond}/{total.unresolved}",
        ("Resolved instabilities inside the validity band: " + str(total.unstable_within)) if total.unstable_within
        else "No resolved instability lies inside the validity band",
        f"Each loop's deciding eigenvalue on its finest grid, counted only when resolved, apart inside and beyond "
        f"the validity band ({band_text}). " + "; ".join(f"{g}: {_counts_text(rs)}" for g, rs in by_group.items())
        + "." + (" Resolved inside the band: " + "; ".join(resolved_lists) + "." if resolved_lists else "")))

    family = family_pairs(study)
    if family:
        items.append(_family_verdict(family, zband, getattr(study, "subspace_angles", ())))

    # Margin of the stability tolerance: the smallest ratio, over the unstable loops, of growth rate to tolerance.
    ratios = [_abscissa(e) / _tolerance(e) for e, _ in entries if not _stable_truth(e)]
    margin = min(ratios) if ratios else float("inf")

    # 8. The answer to the paper's claim: what the tables show, no further.
    realisable = [r for r in records if r.group in ("patches", "collocated patches", "sampled, all held",
                                                    "sampled, c2 w_xx passive")]
    c = verdict_counts([{"unstable_mode": r.mode} for r in realisable])
    hard = [r for r in realisable if r.mode is not None and r.mode["resolved"] and r.mode["within_validity"]
            and r.classes is not None and r.classes["zeta"] in ("above", "unstable")]
    if not paper_ok:
        answer_status = "fails"
    elif hard:
        answer_status = "holds_ideal_only"
    elif c.unstable_within:
        answer_status = "holds_with_damping"
    elif c.unstable_beyond or c.unresolved:
        answer_status = "undecided"
    else:
        answer_status = "holds"
    stable_names = [_short(r.evaluation) for r in realisable if r.mode is None]
    sampled_pairs = _passive_flips(records)
    answer_text = (
        f"The paper's loop as modelled is {'stable' if paper_ok else 'not stable'} undamped on every grid "
        f"(N = {', '.join(map(str, Ns))}). Of the {len(realisable)} realisable versions tried (patch voltages, "
        f"collocated patches, sampling in both piezo forms), {_counts_text(realisable).split(': ', 1)[1]}. "
        + (f"{len(hard)} of them {'needs' if len(hard) == 1 else 'need'} more damping at the unstable mode than "
           f"the band {band[0]:.2%} to {band[1]:.2%} gives, or {'is' if len(hard) == 1 else 'are'} not "
           f"stabilised. " if hard else "")
        + ("An instability beyond the validity band or decided by the grid says nothing about a real link: there "
           "the model, not the law, is in question. " if (c.unstable_beyond or c.unresolved) else "")
        + (f"Supplying c2 w_xx by the layer itself makes {sampled_pairs[0]} of {sampled_pairs[1]} sampled loops "
           f"that are unstable with all of it held stable undamped. " if sampled_pairs[1] else "")
        + "These tables are one parameter set, one observer recipe and one choice per realisation; they do not "
          "generalise beyond them.")
    if stable_names:
        answer_text += " Stable without damping: " + ", ".join(stable_names) + "."
    if paper_ok:
        answer_text += (" That controllers and observers designed on a truncated model of a flexible structure can be "
                        "destabilised by their spillover into the residual modes is classical (M. J. Balas, "
                        "\"Feedback control of flexible systems\", IEEE Trans. Automat. Control 23 (1978) 673-679).")
    if any(r.mode is not None for r in realisable if r.group.startswith("sampled")) and paper_ok:
        answer_text += (" That an undamped PDE loop stable without delay can be destabilised by arbitrarily small "
                        "delays in its feedback is known (R. Datko, J. Lagnese, M. P. Polis, \"An example on the "
                        "effect of time delays in boundary feedback stabilization of wave equations\", SIAM J. "
                        "Control Optim. 24 (1986) 152-156).")
    items.append(Verdict(
        "answer", answer_status,
        {"holds_ideal_only": "The claim holds for the idealised law, not for every realisable version of it "
                             "inside the model's validity",
         "holds_with_damping": "The claim holds for the idealised law; realisable versions need some damping "
                               "inside the model's validity",
         "undecided": "The claim holds for the idealised law; the realisable versions' instabilities lie beyond "
                      "the model's validity or belong to the grid, so this model cannot decide them",
         "holds": "The claim holds for every realisable version tried",
         "fails": "The claim fails"}[answer_status], answer_text))
    return SpilloverVerdicts(tuple(items), zband, eband, float(margin))


def _study_band(params) -> tuple:
    from vfm_analysis.spillover.entries import damping_band

    return damping_band(params)


def _record_name(r) -> str:
    from vfm_analysis.spillover.entries import entry_name

    return entry_name(r.evaluation.as_dict())


def _mode_text(r, band) -> str:
    """Where a loop's unstable mode lies and what its critical damping means there (computed)."""
    if r.mode is None:
        return "no unstable mode"
    where = (f"unstable mode {r.mode['rate']:.3g} 1/s at {r.mode['frequency_rad_s']:.3g} rad/s on the finest grid, "
             + ("unresolved" if not r.mode["resolved"] else
                ("inside" if r.mode["within_validity"] else "beyond") + " the validity band"))
    at = r.at_mode or {}
    if r.mode["resolved"] and r.mode["within_validity"] and at.get("zeta") is not None:
        where += f", ratio {at['zeta']:.3g} at the mode: {r.classes['zeta']} the band {band[0]:.2%} to {band[1]:.2%}"
    return where


def _passive_flips(records) -> tuple[int, int]:
    """(sampled loops unstable all held whose passive twin is stable, sampled loops unstable all held with a twin)."""
    key = lambda e: (e.sample_rate, e.filter, getattr(e, "cutoff_hz", None), e.intervals)  # noqa: E731
    passive = {key(r.evaluation): r for r in records if r.group == "sampled, c2 w_xx passive"}
    held = [r for r in records if r.group == "sampled, all held" and r.mode is not None
            and key(r.evaluation) in passive]
    return sum(passive[key(r.evaluation)].mode is None for r in held), len(held)


def _sampled_verdict(sampled, record, band, settings) -> Verdict:
    """The sampled law in both piezo forms: stability on the study's grid, converged values (computed)."""
    parts = []
    for e, s in sorted(sampled, key=lambda r: (bool(getattr(r[0], "passive_piezo", False)), str(r[0].filter),
                                               r[0].sample_rate)):
        form = ", c2 w_xx passive" if getattr(e, "passive_piezo", False) else ", all held"
        cutoff = getattr(e, "cutoff_hz", None)
        filt = "" if e.filter is None else f", {e.filter}" + (f" {cutoff:g} Hz" if cutoff else "")
        if e.stable:
            parts.append(f"{e.sample_rate:g} Hz{form}{filt}: stable undamped")
            continue
        rate, eta = _conv_g(s, "rate"), _conv_g(s, "eta")
        parts.append(f"{e.sample_rate:g} Hz{form}{filt}: growth {rate}{'' if rate == NOT_CONVERGED else ' 1/s'} "
                     f"undamped, stable from eta {eta}{'' if eta == NOT_CONVERGED else ' s'}"
                     f" or zeta {_conv_g(s, 'zeta')} ({_mode_text(record[id(e)], band)})")
    n_ok = sum(1 for e, _ in sampled if e.stable)
    grid_list = ", ".join(map(str, settings.get("convergence_intervals") or []))
    return Verdict(
        "sampled", f"{n_ok}/{len(sampled)}",
        "The sampled law is unstable undamped" if n_ok < len(sampled) else "The sampled law is stable",
        f"The free-end law with w sampled, w_t by backward differences and the voltage held (zero-order hold), "
        f"either all of it or (c2 w_xx passive) only its kp4, kd4 parts, the layer supplying c2 w_xx itself; "
        f"stable or not undamped on the N = {settings.get('intervals')} truth, the values quoted those of "
        f"the finest grid where converged (N = {grid_list}); critical damping: " + "; ".join(parts) + ".")


def _map_verdict(points) -> Verdict:
    """Stability of the filtered sampled law over sample rate x cutoff, and whether the rule's cutoff is stable."""
    rows = {}
    for p in points:
        rows.setdefault((p.passive_piezo, p.sample_rate), []).append(p)
    parts, rule_bad, rule_n, rule_unresolved = [], 0, 0, 0
    for (passive, rate), row in sorted(rows.items()):
        row = sorted(row, key=lambda p: p.cutoff_hz)
        stable = [p for p in row if p.stable]
        first_bad = next((p for p in row if not p.stable), None)
        rule = next((p for p in row if p.origin == "rule"), None)
        unresolved = [p for p in row if p.resolved is False]
        text = (f"{rate:g} Hz{', c2 w_xx passive' if passive else ', all held'}: "
                + (f"stable undamped up to {max(p.cutoff_hz for p in stable):.4g} Hz" if stable
                   else "unstable at every cutoff"))
        if first_bad is not None:
            text += (f", unstable from {first_bad.cutoff_hz:.4g} Hz ({first_bad.kept_modes} modes kept, critical "
                     f"zeta {_g(first_bad.critical_zeta)})")
        if rule is not None:
            rule_n += 1
            rule_bad += not rule.stable
            rule_unresolved += rule.resolved is False
            text += (f"; the rule's {rule.cutoff_hz:.4g} Hz is {'stable' if rule.stable else 'unstable'}"
                     + (" (unresolved: the second grid differs)" if rule.resolved is False else ""))
        if unresolved:
            text += ("; unresolved (the second grid differs): "
                     + ", ".join(f"{p.cutoff_hz:.4g} Hz" for p in unresolved))
        parts.append(text)
    checked = [p for p in points if p.resolved is not None]
    changed = [p for p in checked if not p.resolved]
    status = ("rule_stable" if rule_bad == 0 else f"rule_fails:{rule_bad}/{rule_n}") + \
        (f";rule_unresolved:{rule_unresolved}" if rule_unresolved else "")
    heading = ("The hold-lag rule picks a cutoff at which the filtered sampled law is stable undamped at every rate"
               if rule_bad == 0 else f"The hold-lag rule's cutoff is unstable at {rule_bad} of {rule_n} rates")
    if rule_unresolved:
        heading += f" (on the first grid; at {rule_unresolved} rate{'s' if rule_unresolved != 1 else ''} the second " \
                   f"grid differs)"
    n = points[0].intervals
    grids = sorted({p.check_intervals for p in checked})
    check_text = (f"The cells next to each row's stability boundary and the rule's were solved again on N = "
                  f"{', '.join(map(str, grids))}: {len(checked) - len(changed)} of {len(checked)} keep their "
                  f"stability and critical zeta (within {cr.CONVERGENCE_RTOL:.0%})"
                  + (f"; {len(changed)} change and are marked unresolved" if changed else "")
                  + "; the other cells are on one grid only. ") if checked else \
        "One grid only: these points are not checked for convergence. "
    return Verdict("cutoff_map", status, heading,
                   f"The free-end law sampled with the modal low-pass at fixed cutoffs (100, 300, 1000, 3000, "
                   f"10000, 30000 Hz below f_s / 2, and f_s / 2), on the N = {n} grid, the critical zeta searched "
                   f"where unstable. " + check_text + "The rule "
                   "(vfm_analysis.spillover.passive.hold_lag_cutoff_hz) keeps the modes whose hold lag the law's "
                   "damper outweighs: to first order in the gains the held curvature gives a mode of frequency "
                   "omega the growth kappa omega sin(omega T / 2) / 2 and the held damper the decay "
                   "(kd4 / (2 rho)) cos(omega T), so the cutoff is where they balance (c2 w_xx held), or "
                   "omega T = pi / 2 where the damper's decay changes sign (c2 w_xx passive). "
                   + "; ".join(parts) + ".")


def _comparator_verdict(records, band) -> Verdict:
    """The LQG with roll-off and the collocated tip rate feedback on the FD truth (computed)."""
    parts = []
    unstable = 0
    for kind, label in (("lqg_rolloff", "LQG with a low-pass roll-off on the measurements"),
                        ("collocated_rate", "Collocated tip rate feedback"),
                        ("residual_mode_filter", "LQR + Kalman with a residual-mode filter (Balas 1978) of the "
                                                 "first residual modes")):
        rows = sorted((r for r in records if r.evaluation.kind == kind), key=lambda r: r.evaluation.design_modes)
        if not rows:
            continue
        bad = [r for r in rows if not _stable_truth(r.evaluation)]
        unstable += len(bad)
        text = (f"{label} (n = {', '.join(str(r.evaluation.design_modes) for r in rows)}): {len(rows) - len(bad)} of "
                f"{len(rows)} stable on the undamped FD truth")
        if bad:
            text += "; " + "; ".join(f"n = {r.evaluation.design_modes}: {_mode_text(r, band)}" for r in bad)
        parts.append(text)
    return Verdict("comparators", "stable" if not unstable else f"{unstable}/{len(records)} unstable",
                   "The comparators are stable on the undamped truth" if not unstable
                   else "Not every comparator is stable on the undamped truth",
                   "Truncation designs used against spillover, on the same design models, truths and measures "
                   "(vfm_analysis.spillover.comparators): " + ". ".join(parts) + ".")


def _short(e) -> str:
    if e.variant == "sampled":
        where = "" if e.filter is None else f" with the {e.filter.replace('_', ' ')}"
        form = " (c2 w_xx passive)" if getattr(e, "passive_piezo", False) else ""
        return f"sampled at {e.sample_rate:g} Hz{where}{form}"
    what = {"as_printed": "(26) as printed", "free_end": "(26) from the free end",
            "collocated_patches": "the collocated patch law"}[e.realisation]
    return f"{what} on {e.patches} patch{'es' if e.patches != 1 else ''}"


def _abscissa(e) -> float:
    return e.spectral_abscissa_truth if hasattr(e, "spectral_abscissa_truth") else e.spectral_abscissa


def _eig(e):
    return e.eigenvalues_truth if hasattr(e, "eigenvalues_truth") else e.eigenvalues


def _tolerance(e) -> float:
    from vfm_analysis.spillover.models import stability_tolerance

    return stability_tolerance(_eig(e))


def _stable_truth(e) -> bool:
    return _abscissa(e) <= _tolerance(e)


@dataclass(frozen=True)
class FamilyPair:
    """A modal and a balanced LQR + Kalman design of the same order and sensors, on the same FD truth.

    Parameters
    ----------
    design_modes : int
        The order n.
    strain : bool
        Strain gauges measured.
    modal, modal_stability
        The modal design's evaluation and Stability.
    balanced, balanced_stability
        The balanced design's.
    """

    design_modes: int
    strain: bool
    modal: object
    modal_stability: object
    balanced: object
    balanced_stability: object

    @property
    def hankel_bound(self) -> float | None:
        """The balanced design's a-priori error bound (dimensionless), None if it has none."""
        return self.balanced.settings.get("hankel_bound")


def family_pairs(study) -> list[FamilyPair]:
    """Modal designs (observer scale 1, FD truth of the study's N) paired with the balanced designs.

    Parameters
    ----------
    study : SpilloverStudy
        The study.

    Returns
    -------
    list of FamilyPair
        One per balanced design with a modal twin.
    """
    N = study.settings.get("intervals")
    modal = {}
    for ev, st in zip(study.designs, study.design_stability or (None,) * len(study.designs)):
        if (ev.kind == "lqr_observer" and ev.truth_model == "fd" and ev.truth_size == N
                and ev.settings.get("observer_scale") == 1.0):
            modal[(ev.design_modes, bool(ev.settings.get("strain")))] = (ev, st)
    pairs = []
    for ev, st in zip(study.balanced, study.balanced_stability or (None,) * len(study.balanced)):
        key = (ev.design_modes, bool(ev.settings.get("strain")))
        if key in modal:
            pairs.append(FamilyPair(key[0], key[1], *modal[key], ev, st))
    return sorted(pairs, key=lambda p: (not p.strain, p.design_modes))


def _family_verdict(pairs, zband, angles=()) -> Verdict:
    """Is the spillover of the truncation designs a property of modal truncation or of finite-order design?

    Only if the two families design on different subspaces: where the largest principal angle between
    them is below :data:`COINCIDE_DEG`, the comparison cannot separate them and no conclusion is drawn.
    """
    differ = []
    for p in pairs:
        m_stable, b_stable = _stable_truth(p.modal), _stable_truth(p.balanced)
        m_class = band_class(_crit(p.modal_stability, "zeta"), zband)
        b_class = band_class(_crit(p.balanced_stability, "zeta"), zband)
        if m_stable != b_stable or m_class != b_class:
            differ.append(f"n = {p.design_modes}{' with strain' if p.strain else ''} (modal: "
                          f"{'stable' if m_stable else 'unstable'}, zeta {m_class}; balanced: "
                          f"{'stable' if b_stable else 'unstable'}, zeta {b_class})")
    unstable_b = sum(not _stable_truth(p.balanced) for p in pairs)
    orders = sorted({p.design_modes for p in pairs})
    text = (f"LQR + Kalman designs on balanced truncations (rigid part kept, flexible part balanced) of the same "
            f"orders n = {', '.join(map(str, orders))} and sensors as the modal designs, measured by the same code "
            f"on the same undamped FD truth: {unstable_b} of {len(pairs)} are unstable on it. Truth abscissa, "
            f"modal against balanced: " + "; ".join(
                f"n = {p.design_modes}{' strain' if p.strain else ''}: {_g(_abscissa(p.modal))} / "
                f"{_g(_abscissa(p.balanced))} 1/s" for p in pairs) + ".")
    largest = max((a.largest_deg for a in angles), default=None)
    if largest is not None:
        text += (f" The largest principal angle between the balanced and modal design subspaces (orders "
                 f"{', '.join(map(str, sorted({a.order for a in angles})))}, with and without strain) is "
                 f"{largest:.2g} degrees.")
    if largest is not None and largest < COINCIDE_DEG:
        return Verdict("reduction_family", "indistinguishable",
                       f"Balanced and modal truncation design on the same subspace (largest principal angle "
                       f"{largest:.2g} degrees): the comparison cannot separate the two families",
                       text + f" Below {COINCIDE_DEG:g} degree the two are the same design model up to the study's "
                              f"tolerances, so their agreement ({len(pairs) - len(differ)} of {len(pairs)} pairs "
                              "with the same verdict) says nothing about the choice of modal states; no conclusion "
                              "is drawn from it.")
    if not differ:
        return Verdict("reduction_family", "same",
                       "Balanced truncation spills over exactly as modal truncation does: the spillover belongs to "
                       "finite-order observer-based design on an undamped truth, not to the choice of modal states",
                       text + " Every pair has the same stability verdict and the same critical-damping class "
                              "against real links.")
    return Verdict("reduction_family", "differs",
                   f"The reduction family changes the verdict for {len(differ)} of {len(pairs)} designs",
                   text + " Pairs that differ: " + "; ".join(differ) + ".")

