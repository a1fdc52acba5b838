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

from vfm_analysis.linear import models as linear
from vfm_analysis.model.physics import clamped_frequencies
from vfm_analysis.spillover import critical as cr
from vfm_analysis.spillover.models import _first_order

__all__ = ["ZETA_BAND", "eta_band", "band_class", "Verdict", "SpilloverVerdicts", "verdicts", "link_block_rates",
           "FamilyPair", "family_pairs"]

#: Modal damping ratios [-] of real light metal links in their first modes (reports/spillover.md cites them).
ZETA_BAND = (0.001, 0.02)


def eta_band(plant) -> tuple[float, float]:
    """Kelvin-Voigt eta [s] equivalent to :data:`ZETA_BAND` on the first two clamped modes (2 zeta / omega_k)."""
    w = clamped_frequencies(plant, 2)
    return 2.0 * ZETA_BAND[0] / w[1], 2.0 * ZETA_BAND[1] / w[0]


def band_class(value, band) -> str:
    """``"none needed"`` (0), ``"below"`` the band (any real link suffices), ``"within"``, ``"above"``
    (more than real links have) or ``"unstable"`` (None: not stabilised over the range tried)."""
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

    Returns the two slowest eigenvalues (real when overdamped), the slowest
    decay rate among oscillatory ones with |Im s| > 100 rad/s, and
    kd4 / (2 rho) of ``params``.
    """
    so = linear.second_order("proposed", "fd", params, intervals=intervals)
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
    """One verdict: ``status`` decides the heading; ``text`` carries the numbers."""

    key: str
    status: str
    heading: str
    text: str


@dataclass(frozen=True)
class SpilloverVerdicts:
    """All verdicts of a study, in report order, and the reference damping bands."""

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


_BAND_WORDS = {"none needed": "no damping needed", "below": "below the band of real links",
               "within": "within the band of real links", "above": "above the band of real links",
               "unstable": "not reached over the range"}


def _g(x, digits=3) -> str:
    if x is None:
        return "none up to the maximum"
    return f"{x:.{digits}g}"


def _crit(st, which):
    return None if st is None else getattr(st, which).value


def _range(values, unit="") -> str:
    vals = [v for v in values if v is not None]
    if not vals:
        return "unstable up to the maximum" if values else "-"
    lo, hi = min(vals), max(vals)
    return f"{_g(lo)}{unit}" if _g(lo) == _g(hi) else f"{_g(lo)} to {_g(hi)}{unit}"


def _count_classes(values, band) -> dict:
    out = {}
    for v in values:
        c = band_class(v, band)
        out[c] = out.get(c, 0) + 1
    return out


def _classes_text(counts: dict) -> str:
    order = ("none needed", "below", "within", "above", "unstable")
    words = {"none needed": "stable undamped", "below": "stabilised by less damping than any real link has",
             "within": "needing damping within the band of real links",
             "above": "needing more damping than real links have",
             "unstable": "unstable over the whole range tried"}
    return "; ".join(f"{counts[c]} {words[c]}" for c in order if counts.get(c))


def verdicts(study, params=None) -> SpilloverVerdicts:
    """Compute the verdicts of ``study`` (its ``params``, the paper's by default, give the band and kd4)."""
    from vfm_analysis.model.params import paper

    params = getattr(study, "params", None) or (paper() if params is None else params)
    zband = ZETA_BAND
    eband = eta_band(params.plant)
    entries = study.entries()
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
                       f"N = {ap.intervals}; critical damping eta {_g(_crit(aps, 'eta'))}, zeta "
                       f"{_g(_crit(aps, 'zeta'))}): it differs from the free-end reading by a linear function of x, "
                       f"which acts only at the free end, as the moment v(L) and the shear force v_x(L) - c2 w_xxx(L).")
        items.append(Verdict(
            "realisation", "free_end_is_paper" if (equal and fe.stable) else "free_end_differs",
            "(26) read from the free end is the paper's closed loop" if (equal and fe.stable)
            else "(26) read from the free end is not the paper's closed loop",
            f"Through the piezo's weak form, the voltage of (26) with its double integrals taken from the free end "
            f"gives spectral abscissa {fe.spectral_abscissa:.6g} 1/s at N = {fe.intervals}"
            f"{', the same closed loop as (11), (13), (38)' if equal else ', not the closed loop of (11), (13), (38)'}"
            f" (tests/test_spillover.py: equal matrices to rounding)." + ap_text))

    # 3. Truncation designs on the FD truth.
    fd_designs = [(e, s) for e, s in entries if hasattr(e, "eigenvalues_design") and e.truth_model == "fd"]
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
            rates = _range([e.spectral_abscissa_truth for e, _ in group], " 1/s")
            etas = _range([_crit(s, "eta") for _, s in group], " s")
            zetas = [_crit(s, "zeta") for _, s in group]
            text += (f" {label}, the LQR + Kalman designs grow at {rates} undamped and need eta {etas} or zeta "
                     f"{_range(zetas)} ({_classes_text(_count_classes(zetas, zband))}).")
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
        zs = [_crit(s, "zeta") for _, s in rows]
        status.append(f"{realisation}:{len(stable)}/{len(rows)}")
        etas = _range([_crit(s, "eta") for _, s in rows], " s")
        text += (f" {label} (P = {', '.join(str(e.patches) for e, _ in rows)}), {len(stable)} of {len(rows)} layouts "
                 f"are stable undamped; critical zeta {_range(zs)}, eta {etas} "
                 f"({_classes_text(_count_classes(zs, zband))}).")
    unstable_patches = [e for e, _ in patch_rows if not e.stable and e.realisation != "collocated_patches"]
    items.append(Verdict("patches", ";".join(status),
                         "Patch averages of the paper's law are unstable" if unstable_patches
                         else "Patch averages of the paper's law are stable", text.strip()))

    # 5. Sampling.
    sampled = [(e, s) for e, s in entries if getattr(e, "variant", None) == "sampled"]
    if sampled:
        parts = []
        for e, s in sorted(sampled, key=lambda r: (str(r[0].filter), r[0].sample_rate)):
            filt = "" if e.filter is None else f", {e.filter}"
            if e.stable:
                parts.append(f"{e.sample_rate:g} Hz{filt}: stable undamped")
                continue
            parts.append(f"{e.sample_rate:g} Hz{filt}: growth {e.spectral_abscissa:.3g} 1/s undamped, stable from "
                         f"eta {_g(_crit(s, 'eta'))} s ({_BAND_WORDS[band_class(_crit(s, 'eta'), eband)]}) or from "
                         f"zeta {_g(_crit(s, 'zeta'))} ({_BAND_WORDS[band_class(_crit(s, 'zeta'), zband)]})")
        n_ok = sum(1 for e, _ in sampled if e.stable)
        items.append(Verdict(
            "sampled", f"{n_ok}/{len(sampled)}",
            "The sampled law is unstable undamped" if n_ok < len(sampled) else "The sampled law is stable",
            f"The free-end law with w sampled, w_t by backward differences and the voltage held (zero-order hold), "
            f"on the N = {study.settings.get('intervals')} truth; critical damping: " + "; ".join(parts) + "."))

    # 6. Convergence in N.
    conv = [(e, s) for e, s in entries if s is not None and s.convergence is not None]
    not_conv = []
    for e, s in conv:
        c = s.convergence
        for name, ok in (("rate", c.abscissa_converged), ("eta", c.eta_converged), ("zeta", c.zeta_converged)):
            if not ok:
                not_conv.append(f"{re.sub(r',? N=[0-9]+$', '', e.name)} ({name})")
    grids = study.settings.get("convergence_intervals", [])
    total = 3 * len(conv)
    items.append(Verdict(
        "convergence", "converged" if not not_conv else f"{len(not_conv)}/{total} not converged",
        "Every rate and critical damping is converged in N" if not not_conv
        else "Not every rate and critical damping is converged in N",
        f"Each of {len(conv)} loops on the FD truth was recomputed on N = {', '.join(map(str, grids))}; a value is "
        f"converged when the last two grids agree to {cr.CONVERGENCE_RTOL:.0%} (rates below {cr.RATE_FLOOR:g} 1/s "
        f"count as marginal). {total - len(not_conv)} of {total} values are converged"
        + (": all." if not not_conv else "; not converged: " + ", ".join(not_conv) + ".")))

    family = family_pairs(study)
    if family:
        items.append(_family_verdict(family, zband))

    # Margin of the stability tolerance: the smallest ratio, over the unstable loops, of growth rate to tolerance.
    ratios = [_abscissa(e) / _tolerance(e) for e, _ in entries if not _stable_truth(e)]
    margin = min(ratios) if ratios else float("inf")

    # 7. The answer to the paper's claim.
    realisable = [(e, s) for e, s in entries if getattr(e, "variant", None) in ("patches", "sampled")
                  and not (e.variant == "patches" and e.patches is None)]
    counts = _count_classes([_crit(s, "zeta") for _, s in realisable], zband)
    stable_names = [_short(e) for e, s in realisable if _crit(s, "zeta") == 0]
    hard = counts.get("unstable", 0) + counts.get("above", 0)
    if not paper_ok:
        answer_status = "fails"
    elif hard or counts.get("within", 0):
        answer_status = "holds_ideal_only"
    else:
        answer_status = "holds"
    answer_text = (
        f"The paper's loop as modelled has no spillover: {'stable' if paper_ok else 'not stable'} undamped on every "
        f"grid, with every wavelength damped alike by distributed, collocated, undelayed sensing and actuation. Of "
        f"the {len(realisable)} realisable versions tried here (patch voltages, collocated patches, sampling), "
        f"{_classes_text(counts)}, judged by the modal damping ratio zeta against the {ZETA_BAND[0]:.1%} to "
        f"{ZETA_BAND[1]:.0%} of real metal links; judged by Kelvin-Voigt damping (eta {eband[0]:.2g} to "
        f"{eband[1]:.2g} s, whose damping ratio grows with frequency), "
        f"{_classes_text(_count_classes([_crit(s, 'eta') for _, s in realisable], eband))}.")
    if stable_names:
        answer_text += " Stable without damping: " + ", ".join(stable_names) + "."
    items.append(Verdict(
        "answer", answer_status,
        {"holds_ideal_only": "The claim holds for the idealised law, not for every realisable version of it",
         "holds": "The claim holds, with the damping of real links, for every realisable version tried",
         "fails": "The claim fails"}[answer_status], answer_text))
    return SpilloverVerdicts(tuple(items), zband, eband, float(margin))


def _short(e) -> str:
    if e.variant == "sampled":
        where = "" if e.filter is None else f" with the {e.filter.replace('_', ' ')}"
        return f"sampled at {e.sample_rate:g} Hz{where}"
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
    """A modal and a balanced LQR + Kalman design of the same order and sensors, on the same FD truth."""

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
    """Modal designs (observer scale 1, FD truth of the study's N) paired with the balanced designs."""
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


def _family_verdict(pairs, zband) -> Verdict:
    """Is the spillover of the truncation designs a property of modal truncation or of finite-order design?"""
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
    if not differ:
        return Verdict("reduction_family", "same",
                       "Balanced truncation spills over exactly as modal truncation does: the spillover belongs to "
                       "finite-order observer-based design on an undamped truth, not to the choice of modal states",
                       text + " Every pair has the same stability verdict and the same critical-damping class "
                              "against real links.")
    return Verdict("reduction_family", "differs",
                   f"The reduction family changes the verdict for {len(differ)} of {len(pairs)} designs",
                   text + " Pairs that differ: " + "; ".join(differ) + ".")

