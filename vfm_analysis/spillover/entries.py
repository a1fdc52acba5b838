"""What each entry of the spillover study is, where its instability lies, what its damping means there.

Pure functions on a study's evaluations and :class:`~vfm_analysis.spillover.study.Stability` objects,
shared by the JSON summary (:meth:`~vfm_analysis.spillover.study.SpilloverStudy.as_dict`) and the
verdicts (:mod:`~vfm_analysis.spillover.verdicts`): an entry's unique name, its ``unstable_mode``, the
damping ratio each critical damping gives that mode, and its class against a band of real links.

Examples
--------
>>> real_links(None, None, (0.001, 0.02))
{'eta': 'none needed', 'zeta': 'none needed'}
"""

from __future__ import annotations

import numpy as np

from vfm_analysis.model.params import Params
from vfm_analysis.spillover import resolution as rs
from vfm_analysis.spillover.settings import ZETA_BAND

__all__ = ["damping_band", "unstable_mode", "zeta_at_unstable_mode", "REAL_LINK_CLASSES", "real_links",
           "entry_name"]


def damping_band(params: Params) -> tuple:
    """The band of damping ratios [-] a mode of this link has: its materials' for the physical set,
    else :data:`~vfm_analysis.spillover.settings.ZETA_BAND` (light metal links; the paper's link has no
    stated material, so the band is a reference there, not that link's own).

    Parameters
    ----------
    params : Params
        The study's parameters (their preset decides the band).

    Returns
    -------
    tuple of float
        (lowest, highest) damping ratio [-].
    """
    from vfm_analysis.model.params import preset_name

    if preset_name(params) == "physical":
        from vfm_analysis.model.smartlink import material_damping_band

        return tuple(float(v) for v in material_damping_band())
    return tuple(ZETA_BAND)


def unstable_mode(ev, st, cutoff_rad_s: float | None = None) -> dict | None:
    """The contract's ``"unstable_mode"`` of an entry: the eigenvalue that decides its spectral abscissa.

    From the entry's resolution (the finest grid's deciding eigenvalue, marked resolved or not). A loop
    unstable on its own truth without an unstable eigenvalue in its resolution (the finest grid finds
    it stable: the grids disagree; or no resolution) is given its own deciding eigenvalue, unresolved,
    inside the validity band when |s| <= ``cutoff_rad_s`` (None without a cutoff). None for a loop
    stable on its truth and on every grid it was solved on.

    Parameters
    ----------
    ev : evaluation
        The entry's evaluation on its truth.
    st : Stability or None
        Its critical damping and convergence (with the resolution), if searched.
    cutoff_rad_s : float, optional
        The validity band's upper end [rad/s].

    Returns
    -------
    dict or None
        ``{"rate", "frequency_rad_s", "resolved", "within_validity"}`` (rate [1/s], frequency [rad/s]).
    """
    res = None if st is None else st.resolution
    mode = None if res is None else res.unstable_mode()
    if mode is None and not _stable_entry(ev):
        mode = rs.unresolvable(_eigenvalues(ev)).unstable_mode()
        if mode is not None:
            modulus = float(np.hypot(mode["rate"], mode["frequency_rad_s"]))
            mode["within_validity"] = None if cutoff_rad_s is None else bool(modulus <= cutoff_rad_s)
    return mode


def _stable_entry(ev) -> bool:
    return bool(ev.stable_truth if hasattr(ev, "stable_truth") else ev.stable)


def _link(ev) -> str:
    """``"EI"`` for a realisation of the paper's law (it restores EI), ``"EI_eff"`` for a truncation design."""
    return "EI" if getattr(ev, "variant", None) is not None else "EI_eff"


def zeta_at_unstable_mode(ev, st, plant) -> dict | None:
    """Each critical damping as the damping ratio it gives the unstable mode (``damping_at_mode``).

    The critical values are the finest grid's (the convergence's last, else the truth's); omega_u is
    |s| of the undamped loop's deciding eigenvalue (``omega_rad_s``), and each ratio is taken at the
    eigenvalue that decides that critical damping (the one crossing last, ``st.crossing``, where it was
    computed, else the same omega_u): ``omega_eta_rad_s``, ``omega_zeta_rad_s``. For a sampled loop these
    are physical frequencies where the eigenvector places the branch
    (:mod:`~vfm_analysis.spillover.aliasing`). ``eta`` and ``zeta`` are the ratios the mode sees: on the Case 3
    link (EI, restored by the paper's laws) for their realisations, on the short-circuit link (EI_eff)
    for the truncation designs; ``*_short_circuit`` are eta omega_u / 2 and zeta themselves. None for a
    loop without an unstable mode.

    Parameters
    ----------
    ev : evaluation
        The entry's evaluation on its truth.
    st : Stability or None
        Its critical damping and convergence.
    plant : Plant
        The link's parameters (EI, EI_eff and the clamped frequencies).

    Returns
    -------
    dict or None
        ``{"omega_rad_s", "link", "omega_eta_rad_s", "eta", "eta_short_circuit", "omega_zeta_rad_s", "zeta",
        "zeta_short_circuit"}``: omega_u and the deciding frequencies [rad/s], the link the ratios refer
        to (``"EI"`` or ``"EI_eff"``) and the ratios [-].
    """
    res = st.resolution
    e = None if res is None else res.deciding
    if e is None:
        return None
    conv = st.convergence
    values = {w: (getattr(conv, w)[-1].value if conv is not None else getattr(st, w).value) for w in ("eta", "zeta")}
    link = _link(ev)
    out = {"omega_rad_s": e.modulus_rad_s, "link": link}
    crossing = (getattr(st, "crossing", None) or {}) if conv is not None else {}
    for which, value in values.items():
        # the mode the damping acts on: the eigenvalue that crosses last at the critical value, where known
        deciding = crossing.get(which) or e
        out[f"omega_{which}_rad_s"] = deciding.modulus_rad_s
        if value is None:
            out[which] = out[f"{which}_short_circuit"] = None
            continue
        d = rs.damping_at_mode(which, value, deciding.modulus_rad_s, plant.EI, plant.EI_eff)
        out[which] = d.zeta_case3 if link == "EI" else d.zeta_short_circuit
        out[f"{which}_short_circuit"] = d.zeta_short_circuit
    return out


#: Classes of ``real_links`` (:func:`real_links`).
REAL_LINK_CLASSES = ("none needed", "unresolved", "beyond validity", "below", "within", "above", "unstable")


def real_links(mode: dict | None, at_mode: dict | None, band) -> dict:
    """The critical damping against a band of real links, where the instability can decide it.

    ``"none needed"`` (no unstable mode), ``"unresolved"`` (the deciding eigenvalue belongs to the grid),
    ``"beyond validity"`` (it lies where the Euler-Bernoulli link errs by more than the band's
    tolerance), else the ratio the mode sees (:func:`zeta_at_unstable_mode`) ``"below"``, ``"within"``
    or ``"above"`` ``band``, or ``"unstable"`` (not stabilised over the range searched).

    Parameters
    ----------
    mode : dict or None
        The entry's ``unstable_mode`` (:func:`unstable_mode`).
    at_mode : dict or None
        Its ``zeta_at_unstable_mode`` (:func:`zeta_at_unstable_mode`).
    band : tuple of float
        (lowest, highest) damping ratio of real links of this kind [-].

    Returns
    -------
    dict
        ``{"eta": class, "zeta": class}`` with the classes above.

    Examples
    --------
    >>> real_links(None, None, (0.001, 0.02))
    {'eta': 'none needed', 'zeta': 'none needed'}
    >>> real_links({"resolved": True, "within_validity": True}, {"eta": 0.05, "zeta": None}, (0.001, 0.02))
    {'eta': 'above', 'zeta': 'unstable'}
    >>> real_links({"resolved": True, "within_validity": False}, {"eta": 0.05, "zeta": 0.1}, (0.001, 0.02))
    {'eta': 'beyond validity', 'zeta': 'beyond validity'}
    """
    if mode is None:
        return {"eta": "none needed", "zeta": "none needed"}
    if not mode["resolved"]:
        return {"eta": "unresolved", "zeta": "unresolved"}
    if not mode.get("within_validity"):
        return {"eta": "beyond validity", "zeta": "beyond validity"}
    out = {}
    for which in ("eta", "zeta"):
        value = None if at_mode is None else at_mode.get(which)
        out[which] = "unstable" if value is None else rs.band_position(value, band)
    return out


def _eigenvalues(ev):
    return ev.eigenvalues_truth if hasattr(ev, "eigenvalues_truth") else ev.eigenvalues


def entry_name(entry: dict) -> str:
    """The unique name of a JSON entry: its design or law, then what tells it apart from its siblings
    (observer bandwidth, strain gauges, the truth it is closed around).

    Parameters
    ----------
    entry : dict
        A JSON entry (its ``name``, ``kind``, ``settings`` and ``truth``).

    Returns
    -------
    str
        The name, unique within a study.

    Examples
    --------
    >>> entry_name({"name": "lqr_observer n=1", "kind": "lqr_observer", "settings": {"strain": True,
    ...             "observer_scale": 0.01}, "truth": {"model": "fd", "intervals": 80, "modes": None}})
    'lqr_observer n=1, strain gauges, observer x0.01, on FD N = 80'
    """
    parts = [entry["name"]]
    settings = entry.get("settings") or {}
    if entry.get("kind") == "lqr_observer":
        parts.append("strain gauges" if settings.get("strain") else "no strain gauges")
        if settings.get("observer_scale") is not None:
            parts.append(f"observer x{settings['observer_scale']:g}")
    truth = entry["truth"]
    if not str(entry.get("kind", "")).startswith("paper"):  # the paper's laws carry their N in their name
        parts.append(f"on FD N = {truth['intervals']}" if truth["model"] == "fd" else f"on modal n = {truth['modes']}")
    return ", ".join(parts)
