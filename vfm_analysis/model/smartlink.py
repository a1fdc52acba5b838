"""A physical smart link: a metal beam with piezoceramic layers, in the paper's per-unit-length constants.

The paper's link (Table 1) has E = EI / (b a^3 / 12) ~ 47 kPa and a density
rho / (a b) ~ 10 kg/m^3: no structural material. This module builds the
constants of (5)-(13) for a link that exists: an aluminium beam covered on
both faces by PZT-5A layers, and rescales the paper's link gains to it.

Geometry: the aluminium beam of the piezoelectric shunt-damping experiments
of Behrens, Moheimani and Fleming (J. Sound Vib. 266 (2003) 929-942, and
S. O. R. Moheimani and A. J. Fleming, Piezoelectric Transducers for
Vibration Control and Damping, Springer 2006, ch. 5): 640 mm long, 50 mm
wide, 3 mm thick. That beam carries two piezoceramic patches near one
end; here, as in the paper's Fig. 2, both faces are covered over the whole
length by layers of the patches' thickness, 0.25 mm. Aluminium: E = 70 GPa,
density 2700 kg/m^3. Only the geometry is borrowed: those experiments held
the beam simply supported, while this link is clamped at the hub and carries
the paper's tip payload, as the paper's. The dimensions have not been checked
against the article itself; check them there before citing this set as that
beam.

Piezoceramic: PZT-5A, the typical data-sheet values collected by A. Erturk
and D. J. Inman, Piezoelectric Energy Harvesting (Wiley 2011), Appendix E,
Table E.1: s11^E = 16.4e-12 m^2/N, d31 = -171e-12 m/V,
eps33^T = 1700 eps0, density 7750 kg/m^3. The reduced (beam) constants
follow (their eq. A.11, Table E.2: c11^E = 61.0 GPa, e31 = -10.4 C/m^2,
eps33^S = 13.3 nF/m):

    c11^E = 1 / s11^E,  e31 = d31 / s11^E,  eps33^S = eps33^T - d31^2 / s11^E,
    beta33^S = 1 / eps33^S,  h31 = e31 beta33^S,  c11^D = c11^E + e31^2 / eps33^S.

The paper's definitions. Its potential energy (6) and work (7) hold, per
unit length, EI/2 w_xx^2 + beta_L/2 D_y^2 + h_L D_y w_xx - b v D_y. The
energy density of a layer in the (S, D) form is c^D S^2 / 2 - h31 S D +
beta^S D^2 / 2, with S = -z w_xx and D uniform through the layer;
integrated over a layer of width b, thickness t_p, mid-plane at z_p from
the neutral axis, with v across its thickness, it gives exactly those
terms with

    beta_L = beta33^S b t_p,   h_L = |h31| b t_p z_p,

and (12) then reads D_y = eps33^S v / t_p - e31 z_p w_xx (the layer's own
constitutive law). The paper has one voltage and one D_y: one layer (the
upper) is the actuator; the other (the lower, the sensor of the paper's
Fig. 2) is read with open electrodes (D = 0) and adds c11^D stiffness. EI
is the rigidity at D_y = 0 (open electrodes) and EI_eff = EI - h_L^2 /
beta_L the short-circuit one.

Gains. Hub, cart and payload are the paper's, so the gains on the rigid
coordinates (kp1, kd1, kp2, kd2; k1 .. k6) are the paper's. Gains that act
on the link keep their dimensionless values in the link's own units
(stiffness EI / L^3 at a point, EI / L^4 per length; damping
sqrt(rho EI) / L and sqrt(rho EI) / L^2; time L^2 sqrt(rho / EI)), so that
the closed-loop link modes have the paper's dimensionless spring and
damping: kp3, k7 scale as EI / L^3; kd3, k8 as sqrt(rho EI) / L; kp4, k10
as EI / L^4; kd4, k11 as sqrt(rho EI) / L^2; k9 as EI / L^3 / T and k12 as
EI / L^4 / T with T = L^2 sqrt(rho / EI).

Damping. Aluminium alloys have material loss factors of about 1e-4 to 1e-3
(L. Cremer, M. Heckl and B. A. T. Petersson, Structure-Borne Sound, 3rd ed.,
Springer 2005, Table 3.1; B. J. Lazan, Damping of Materials and Members in
Structural Mechanics, Pergamon 1968); PZT-5A has a mechanical quality factor
Q_m of about 75-80 (data sheets; loss factor 1 / Q_m). By the modal strain
energy rule (E. E. Ungar and E. M. Kerwin, J. Acoust. Soc. Am. 34 (1962)
954-957) the link's loss factor is the stiffness-weighted sum and its modal
damping ratio half of it: :func:`material_damping_band`.

Examples
--------
>>> link = smart_link()
>>> round(link["EI"], 3), round(link["h_L"] ** 2 / link["beta_L"], 4)
(12.45, 0.2705)
"""

from __future__ import annotations

import math

__all__ = ["EPS0", "PZT5A", "ALUMINIUM", "GEOMETRY", "reduced_piezo_constants", "smart_link",
           "link_gain_scales", "rescale_link_gains", "material_damping_band"]

#: Permittivity of free space [F/m].
EPS0 = 8.854e-12

#: PZT-5A data-sheet values (Erturk & Inman 2011, Table E.1): s11^E [m^2/N], d31 [m/V],
#: eps33^T / eps0 [-], density [kg/m^3], mechanical quality factor Q_m [-] (range of data sheets).
PZT5A = {"s11E": 16.4e-12, "d31": -171e-12, "eps33T_rel": 1700.0, "density": 7750.0, "Qm": (75.0, 80.0)}

#: Aluminium: Young's modulus [Pa], density [kg/m^3], material loss factor range [-].
ALUMINIUM = {"E": 70e9, "density": 2700.0, "loss": (1e-4, 1e-3)}

#: The link [m]: length, width, aluminium thickness, piezo layer thickness (each face).
GEOMETRY = {"L": 0.64, "b": 0.05, "t_s": 3e-3, "t_p": 0.25e-3}


def reduced_piezo_constants(piezo: dict = PZT5A) -> dict:
    """The beam (1-D, plane-stress) constants of a piezoceramic from its data sheet.

    Parameters
    ----------
    piezo : dict, optional
        ``s11E`` [m^2/N], ``d31`` [m/V], ``eps33T_rel`` [-] of the data sheet
        (default :data:`PZT5A`).

    Returns
    -------
    dict
        ``c11E``, ``c11D`` [Pa], ``e31`` [C/m^2], ``eps33S`` [F/m],
        ``beta33S`` [m/F], ``h31`` [V/m], ``k31`` [-].

    Examples
    --------
    >>> c = reduced_piezo_constants()
    >>> round(c["c11E"] / 1e9, 1), round(c["e31"], 1), round(c["eps33S"] * 1e9, 1)
    (61.0, -10.4, 13.3)
    """
    s11, d31 = piezo["s11E"], piezo["d31"]
    eps_t = piezo["eps33T_rel"] * EPS0
    c11e = 1.0 / s11
    e31 = d31 / s11
    eps_s = eps_t - d31**2 / s11
    return {"c11E": c11e, "c11D": c11e + e31**2 / eps_s, "e31": e31, "eps33S": eps_s,
            "beta33S": 1.0 / eps_s, "h31": e31 / eps_s, "k31": abs(d31) / math.sqrt(s11 * eps_t)}


def smart_link(geometry: dict = GEOMETRY, piezo: dict = PZT5A, metal: dict = ALUMINIUM) -> dict:
    """Plant constants (L, rho, EI, a, b, c1p, c2p, h_L, beta_L) of the metal link with two piezo layers.

    The section is symmetric (equal layers on both faces), so the neutral axis is the metal's mid-plane
    and each layer's mid-plane is at z_p = (t_s + t_p) / 2. The upper layer is the actuator (h_L,
    beta_L); both layers add their open-electrode stiffness c11^D to EI.

    Parameters
    ----------
    geometry : dict, optional
        ``L``, ``b``, ``t_s``, ``t_p`` [m]: length, width, metal thickness and
        the thickness of each piezo layer (default :data:`GEOMETRY`).
    piezo : dict, optional
        The piezoceramic's data sheet, keys as :data:`PZT5A` (the default).
    metal : dict, optional
        ``E`` [Pa], ``density`` [kg/m^3], ``loss`` (low, high) [-] of the metal
        (default :data:`ALUMINIUM`).

    Returns
    -------
    dict
        Values in SI units, keyed as :class:`~vfm_analysis.model.params.Plant`'s fields.
    """
    L, b, ts, tp = geometry["L"], geometry["b"], geometry["t_s"], geometry["t_p"]
    c = reduced_piezo_constants(piezo)
    zp = 0.5 * (ts + tp)
    layer_I = b * tp**3 / 12.0 + b * tp * zp**2          # one layer about the neutral axis
    EI = metal["E"] * b * ts**3 / 12.0 + c["c11D"] * 2.0 * layer_I
    rho = metal["density"] * b * ts + piezo["density"] * 2.0 * b * tp
    return {"L": L, "rho": rho, "EI": EI, "a": ts + 2.0 * tp, "b": b, "c1p": tp, "c2p": tp,
            "h_L": abs(c["h31"]) * b * tp * zp, "beta_L": c["beta33S"] * b * tp}


def link_gain_scales(L: float, rho: float, EI: float) -> dict:
    """The link's units of the gains that act on it, by gain name (see the module text).

    Parameters
    ----------
    L : float
        Link length [m].
    rho : float
        Mass per length [kg/m].
    EI : float
        Flexural rigidity [N m^2].

    Returns
    -------
    dict of str to float
        The unit of each link gain (``kp3``, ``kd3``, ``kp4``, ``kd4``,
        ``k7`` .. ``k12``): EI / L^3 or EI / L^4 for stiffness gains,
        sqrt(rho EI) / L or / L^2 for rate gains, and the stiffness unit over
        T = L^2 sqrt(rho / EI) for integral gains.
    """
    T = L**2 * math.sqrt(rho / EI)
    point_k, dist_k = EI / L**3, EI / L**4
    point_c, dist_c = math.sqrt(rho * EI) / L, math.sqrt(rho * EI) / L**2
    return {"kp3": point_k, "kd3": point_c, "kp4": dist_k, "kd4": dist_c,
            "k7": point_k, "k8": point_c, "k9": point_k / T, "k10": dist_k, "k11": dist_c, "k12": dist_k / T}


def rescale_link_gains(gains: dict, old: dict, new: dict) -> dict:
    """Gains with those that act on the link carried from plant ``old`` to plant ``new`` (same dimensionless value).

    ``old`` and ``new`` hold L, rho, EI; gains not named by :func:`link_gain_scales` are returned unchanged.

    Parameters
    ----------
    gains : dict of str to float
        Gains by name (``kp4``, ``k10``, ...; the others are kept).
    old, new : dict
        ``L`` [m], ``rho`` [kg/m] and ``EI`` [N m^2] of the two plants.

    Returns
    -------
    dict of str to float
        The gains for ``new``, in the order of ``gains``.

    Examples
    --------
    >>> old = {"L": 1.0, "rho": 1.0, "EI": 1.0}
    >>> rescale_link_gains({"kp4": 10.0, "kp1": 40.0}, old, {"L": 1.0, "rho": 1.0, "EI": 4.0})
    {'kp4': 40.0, 'kp1': 40.0}
    """
    s_old = link_gain_scales(old["L"], old["rho"], old["EI"])
    s_new = link_gain_scales(new["L"], new["rho"], new["EI"])
    return {k: (v * s_new[k] / s_old[k] if k in s_new else v) for k, v in gains.items()}


def material_damping_band(geometry: dict = GEOMETRY, piezo: dict = PZT5A, metal: dict = ALUMINIUM) -> tuple:
    """The modal damping ratio band (low, high) [-] of the link from its materials' loss factors.

    zeta = (1/2) sum_i (EI_i / EI) eta_i over the metal (eta from ``metal["loss"]``) and the two
    layers (eta = 1 / Q_m), the modal strain energy rule; the same for every bending mode.

    Parameters
    ----------
    geometry : dict, optional
        ``L``, ``b``, ``t_s``, ``t_p`` [m]: length, width, metal thickness and
        the thickness of each piezo layer (default :data:`GEOMETRY`).
    piezo : dict, optional
        The piezoceramic's data sheet, keys as :data:`PZT5A` (the default).
    metal : dict, optional
        ``E`` [Pa], ``density`` [kg/m^3], ``loss`` (low, high) [-] of the metal
        (default :data:`ALUMINIUM`).

    Returns
    -------
    tuple of float
        (low, high) modal damping ratio [-].

    Examples
    --------
    >>> low, high = material_damping_band()
    >>> round(100 * low, 2), round(100 * high, 2)
    (0.23, 0.28)
    """
    ts, tp, b = geometry["t_s"], geometry["t_p"], geometry["b"]
    c = reduced_piezo_constants(piezo)
    zp = 0.5 * (ts + tp)
    metal_EI = metal["E"] * b * ts**3 / 12.0
    piezo_EI = c["c11D"] * 2.0 * (b * tp**3 / 12.0 + b * tp * zp**2)
    total = metal_EI + piezo_EI
    lo_m, hi_m = metal["loss"]
    q_hi, q_lo = max(piezo["Qm"]), min(piezo["Qm"])
    low = 0.5 * (metal_EI * lo_m + piezo_EI / q_hi) / total
    high = 0.5 * (metal_EI * hi_m + piezo_EI / q_lo) / total
    return (low, high)
