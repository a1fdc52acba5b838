"""The record of constants read by the compiled simulation kernel, with named offsets.

:class:`KernelConstants` is a frozen dataclass with one typed field per
constant, in the order of the flat ``float64`` array the kernel reads
(:meth:`KernelConstants.pack`). The kernel indexes that array through the
module-level offsets ``K_<FIELD>`` below, which numba folds to
compile-time integers, so the names cost nothing at run time. A test checks
that every offset is the position of its field.

Examples
--------
>>> from vfm_analysis import paper
>>> from vfm_analysis.model import fd
>>> p = paper()
>>> k = KernelConstants.from_params(p, fd.Grid.make(p.plant, 10)).pack()
>>> k.size == N_CONST, float(k[K_THETA_D]) == p.setpoint.theta_d
(True, True)
"""

from __future__ import annotations

from dataclasses import astuple, dataclass, fields

import numpy as np

__all__ = ["N_CONST", "OFFSETS", "KernelConstants"]


@dataclass(frozen=True)
class KernelConstants:
    """Constants of one run as the kernel reads them (SI units).

    With a ``[controller]`` table the law-only fields ``rho``, ``M``, ``c1`` and ``softening`` are the
    law's (``softening`` is then (b h_L/beta_L) c2_tip_ratio c2, the tip term of (38)) and ``EI`` is
    EI_eff plus the law's curvature feedback (b h_L/beta_L) c2.

    Parameters
    ----------
    I_h : float
        Hub inertia [kg m^2].
    m_tot : float
        m + M + rho L, the mass the cart force moves [kg].
    S1 : float
        sum mu_j x_j, first moment of the link's node masses [kg m].
    g : float
        Gravity [m/s^2].
    EI_eff, EI : float
        Short-circuit (v = 0) and open-electrode (D_y = 0) flexural rigidity [N m^2].
    rho : float
        Link mass per length [kg/m].
    M : float
        Tip mass [kg].
    L : float
        Link length [m].
    piezo_gain : float
        b h_L / beta_L, load per length per unit v_xx [N/V].
    softening : float
        h_L^2 / beta_L, the piezo's share of EI [N m^2].
    theta_d, r_d : float
        Set point [rad], [m].
    lambda1_0, lambda1_inf, l1, lambda2_0, lambda2_inf, l2, lambda3_0, lambda3_inf, l3 : float
        Performance functions (16): initial and final bounds [rad, m, m] and rates [1/s].
    kp1, kd1, kp2, kd2, kp3, kd3, kp4, kd4 : float
        Gains of the proposed law (23)-(26).
    k1, k2, k3, k4, k5, k6, k7, k8, k9, k10, k11, k12 : float
        Gains of the PID law (62)-(65).
    pid_gravity_sign : float
        +1 for the compensating gravity term of (65), -1 for the sign as printed.
    pid_boundary : float
        1 when the PID law applies the boundary voltage (38), else 0.
    c1 : float
        Gain c1 of (26), beta_L / (h_L b) (see ``Plant.c1``).
    dx : float
        Grid spacing L / N [m].
    eta : float
        Kelvin-Voigt time constant of the link [s] (0: undamped).
    u_tau, u_m, u_L : float
        The inputs of the plant-only case (code 3) [N m], [N], [N]; set per evaluation.
    g_law, S1_law : float
        The gravity [m/s^2] and first moment [kg m] the laws' feed-forward assumes (``[controller]``).
    piezo_ratio : float
        (b h_L/beta_L of the plant) times the law's c1: the load per unit of the proposed law's
        kp4 w + kd4 w_t - g rho c [-] (exactly 1 when the law's piezo values are the plant's).
    tip_extra : float
        Tip force per unit w_xxx(L) that (38) adds to the proposed law's c2 w_xx, (c2_tip_ratio - 1)
        (b h_L/beta_L) c2 [N m^2] (0 by default).
    """

    I_h: float
    m_tot: float
    S1: float
    g: float
    EI_eff: float
    EI: float
    rho: float
    M: float
    L: float
    piezo_gain: float
    softening: float
    theta_d: float
    r_d: float
    lambda1_0: float
    lambda1_inf: float
    l1: float
    lambda2_0: float
    lambda2_inf: float
    l2: float
    lambda3_0: float
    lambda3_inf: float
    l3: float
    kp1: float
    kd1: float
    kp2: float
    kd2: float
    kp3: float
    kd3: float
    kp4: float
    kd4: float
    k1: float
    k2: float
    k3: float
    k4: float
    k5: float
    k6: float
    k7: float
    k8: float
    k9: float
    k10: float
    k11: float
    k12: float
    pid_gravity_sign: float
    pid_boundary: float
    c1: float
    dx: float
    eta: float = 0.0
    u_tau: float = 0.0
    u_m: float = 0.0
    u_L: float = 0.0
    g_law: float = float("nan")
    S1_law: float = float("nan")
    piezo_ratio: float = 1.0
    tip_extra: float = 0.0

    @classmethod
    def from_params(cls, params, grid) -> KernelConstants:
        """The constants of ``params`` (a :class:`~vfm_analysis.model.params.Params`) on ``grid``.

        Parameters
        ----------
        params : Params
            The run's parameters (plant, gains, set point, performance, choices).
        grid : Grid
            The FD grid of the run (:class:`vfm_analysis.model.fd.Grid`).

        Returns
        -------
        KernelConstants
            The constants, the law's own numbers where ``[controller]`` gives them.
        """
        pl = params.plant
        pr = params.proposed
        pid = params.pid
        bounds = [float(b) for b in np.ravel(params.performance.bounds())]
        law = params.controller.resolved(pl)
        if params.controller.is_plant(pl):  # the paper's law: the plant's own numbers, bit for bit
            rho, M, g, c1, soft, EI, S1, ratio = pl.rho, pl.M, pl.g, pl.c1, pl.h_L**2 / pl.beta_L, pl.EI, \
                grid.first_moment, 1.0
        else:
            rho, M, g = law.rho, law.M, law.g
            c1, c2 = law.beta_L / (law.h_L * pl.b), law.h_L / pl.b
            soft = pl.piezo_gain * law.c2_tip_ratio * c2
            EI = pl.EI_eff + pl.piezo_gain * c2
            S1 = rho * float(grid.weights @ grid.nodes) + M * pl.L  # sum mu x with the law's rho and M
            ratio = pl.piezo_gain * c1
        tip_extra = (law.c2_tip_ratio - 1.0) * pl.piezo_gain * law.h_L / pl.b
        # mypy cannot count the starred bounds and gains of this positional NamedTuple call (false positives).
        return cls(  # type: ignore[call-arg, misc]
            pl.I_h, pl.m + pl.M + pl.rho * pl.L, grid.first_moment, pl.g, pl.EI_eff, EI, rho, M, pl.L,
            pl.piezo_gain, soft, params.setpoint.theta_d, params.setpoint.r_d, *bounds,
            pr.kp1, pr.kd1, pr.kp2, pr.kd2, pr.kp3, pr.kd3, pr.kp4, pr.kd4,
            *[getattr(pid, f"k{i}") for i in range(1, 13)],
            1.0 if params.choices.pid_gravity_sign == "compensating" else -1.0,
            1.0 if params.choices.pid_boundary_voltage == "law38" else 0.0,
            c1, grid.dx, pl.eta, g_law=g, S1_law=S1, piezo_ratio=ratio, tip_extra=tip_extra,
        )

    def pack(self) -> np.ndarray:
        """The flat array of the kernel, in field order.

        Returns
        -------
        ndarray, shape (N_CONST,)
            The fields as floats, at the offsets of :data:`OFFSETS`.
        """
        return np.array(astuple(self), dtype=float)


#: Offset of each field in the packed array.
OFFSETS = {f.name: i for i, f in enumerate(fields(KernelConstants))}
N_CONST = len(OFFSETS)

# Offsets as module constants (numba reads them as compile-time integers); tests check them against OFFSETS.
K_IH, K_MTOT, K_S1, K_G, K_EIEFF, K_EI, K_RHO, K_M, K_L, K_PG, K_SOFT = range(11)
K_THETA_D, K_R_D = 11, 12
K_PERF = 13  # lambda1_0, lambda1_inf, l1, lambda2_0, ..., l3
K_LAMBDA1_0, K_LAMBDA1_INF, K_L1 = 13, 14, 15
K_LAMBDA2_0, K_LAMBDA2_INF, K_L2 = 16, 17, 18
K_LAMBDA3_0, K_LAMBDA3_INF, K_L3 = 19, 20, 21
K_PROP = 22
K_KP1, K_KD1, K_KP2, K_KD2, K_KP3, K_KD3, K_KP4, K_KD4 = range(22, 30)
K_PID = 30
K_K1, K_K2, K_K3, K_K4, K_K5, K_K6, K_K7, K_K8, K_K9, K_K10, K_K11, K_K12 = range(30, 42)
K_PID_SIGN, K_PID_BOUNDARY, K_C1, K_DX = 42, 43, 44, 45
K_ETA = 46
K_U_TAU, K_U_M, K_U_L = 47, 48, 49
K_G_LAW, K_S1_LAW, K_PIEZO_RATIO, K_TIP_EXTRA = 50, 51, 52, 53
K_THD, K_RD = K_THETA_D, K_R_D  # the short names of the first layout
