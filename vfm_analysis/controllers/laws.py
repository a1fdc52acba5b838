"""Control laws of the paper's three cases and the prescribed-performance tools.

* performance functions (16) and the error transformation (18)-(22);
* the prescribed-performance term Pi(e, lambda) of (23)-(25);
* Case 1 ``open`` (no control), Case 2 ``pid`` (62)-(65) with gravity
  compensation, Case 3 ``proposed`` (23)-(26) with the boundary voltage (38).

Each law gives the joint torque tau, the cart force u_m, the tip force u_L
and the generalised forces of the piezo voltage on the link nodes. The
voltage acts through v_xx in (11) (a distributed load -(b h_L/beta_L) v_xx,
weighted by the link's quadrature weights) and v_x(L) in (13) (a tip force
+(b h_L/beta_L) v_x(L)). The curvature part c2 w_xx of (26) together with
(38) is, in the weak form, exactly -(h_L^2/beta_L) Khat w: the piezo
softening cancels and the closed link has EI (model.md section 4).

The scalar helpers work on floats and on numpy arrays, and compile under
numba for the time-stepping kernel.

Examples
--------
>>> from vfm_analysis.controllers.laws import performance, transform, untransform
>>> lam, lam_t = performance(0.0, 0.4, 0.002, 1.6)
>>> round(float(lam), 12), round(float(lam_t), 12)
(0.4, -0.6368)
>>> round(float(untransform(transform(0.1, 0.4), 0.4)), 12)
0.1
"""

from __future__ import annotations

import numba
import numpy as np

from vfm_analysis.model.fd import apply_stiffness, tip_shear

__all__ = [
    "CASES",
    "performance",
    "transform",
    "untransform",
    "transform_rate",
    "pi_term",
    "law_inputs",
]

#: Case names and their integer codes in the kernel.
CASES = {"open": 0, "pid": 1, "proposed": 2}

# The packed constants of the compiled kernel: named offsets (see layout.KernelConstants).
from vfm_analysis.controllers.layout import (  # noqa: E402, F401 (re-exported: the first layout's names)
    K_C1,
    K_DX,
    K_EI,
    K_EIEFF,
    K_G,
    K_G_LAW,
    K_IH,
    K_L,
    K_M,
    K_MTOT,
    K_PERF,
    K_PG,
    K_PID,
    K_PID_BOUNDARY,
    K_PID_SIGN,
    K_PIEZO_RATIO,
    K_PROP,
    K_RD,
    K_RHO,
    K_S1,
    K_S1_LAW,
    K_SOFT,
    K_THD,
    K_TIP_EXTRA,
    N_CONST,
    KernelConstants,
)


def pack_constants(params, grid) -> np.ndarray:
    """Pack the parameters into the flat float array read by the kernel (:class:`KernelConstants`).

    Parameters
    ----------
    params : Params
        The run's parameters.
    grid : fd.Grid
        The FD grid.

    Returns
    -------
    ndarray (N_CONST,)
        The packed constants.
    """
    return KernelConstants.from_params(params, grid).pack()


@numba.njit(cache=True)
def performance(t, lambda_0, lambda_inf, rate):
    """Performance function (16) and its rate: (lambda(t), lambda_t(t)).

    Parameters
    ----------
    t : float or ndarray
        Time [s].
    lambda_0, lambda_inf : float
        The bound at t = 0 and as t -> inf.
    rate : float
        Its decay rate [1/s].

    Returns
    -------
    tuple
        lambda(t) and lambda_t(t).
    """
    decay = (lambda_0 - lambda_inf) * np.exp(-rate * t)
    return decay + lambda_inf, -rate * decay


@numba.njit(cache=True)
def transform(e, lam):
    """Transformed error (21): eps = 1/2 ln((lambda + e)/(lambda - e)), |e| < lambda.

    Parameters
    ----------
    e : float or ndarray
        The error.
    lam : float or ndarray
        Its bound lambda.

    Returns
    -------
    float or ndarray
        eps.
    """
    return np.arctanh(e / lam)  # = 1/2 ln((lambda + e)/(lambda - e)), accurate for tiny e


@numba.njit(cache=True)
def untransform(eps, lam):
    """Inverse of (21): e = lambda tanh(eps), (18).

    Parameters
    ----------
    eps : float or ndarray
        The transformed error.
    lam : float or ndarray
        The bound lambda.

    Returns
    -------
    float or ndarray
        e.
    """
    return lam * np.tanh(eps)


@numba.njit(cache=True)
def transform_rate(e, e_t, lam, lam_t):
    """eps_t of (22): (lambda e_t - lambda_t e) / (lambda^2 - e^2).

    Parameters
    ----------
    e, e_t : float or ndarray
        The error and its rate.
    lam, lam_t : float or ndarray
        The bound and its rate.

    Returns
    -------
    float or ndarray
        eps_t.
    """
    return (lam * e_t - lam_t * e) / (lam * lam - e * e)


@numba.njit(cache=True)
def pi_term(e, lam):
    """Prescribed-performance term 3/2 e^2 eps - 3/2 lambda e - 1/2 lambda^2 eps.

    Parameters
    ----------
    e : float or ndarray
        The error, |e| < lambda.
    lam : float or ndarray
        Its bound lambda.

    Returns
    -------
    float or ndarray
        Pi(e, lambda).
    """
    eps = transform(e, lam)
    return 1.5 * e * e * eps - 1.5 * lam * e - 0.5 * lam * lam * eps


@numba.njit(cache=True)
def _gravity_torque(k, s, c, w, weights):
    """The gravity terms of (23)/(62): g rho L^2/2 c + M g L c - M g wL s - rho g s int w."""
    integral = 0.0
    for j in range(w.size):
        integral += weights[j] * w[j]
    n = w.size
    return k[K_G_LAW] * (k[K_S1_LAW] * c - s * (k[K_M] * w[n - 1] + k[K_RHO] * integral))


@numba.njit(cache=True)
def law_inputs(case, t, theta, r, w, theta_t, r_t, w_t, z, w0, k, weights, kappa, f_w):
    """Inputs of one case at one instant.

    Fills ``f_w`` with the generalised forces on the link nodes from the
    elastic stiffness, the piezo voltage and the tip force u_L, and returns
    ``(tau, u_m, u_L, breach)``. ``breach`` is i (1..3) when the proposed
    law's error e_i has reached its bound (where (21) is undefined), else 0.
    ``z`` holds the integral states of Case 2 (int e1, int e2, int e3).

    Parameters
    ----------
    case : int
        The law's code (:data:`CASES`).
    t : float
        Time [s].
    theta, r : float
        Joint angle [rad] and cart position [m].
    w : ndarray (N,)
        Deflections [m] at x_1..x_N.
    theta_t, r_t : float
        Their rates.
    w_t : ndarray (N,)
        Deflection rates [m/s].
    z : ndarray (3,)
        The integral states.
    w0 : ndarray (N,)
        The initial deflection [m] (the PID's k12 term).
    k : ndarray
        Packed constants (:func:`pack_constants`).
    weights : ndarray (N,)
        The grid's quadrature weights [m].
    kappa : ndarray (N+1,)
        Scratch for the curvatures.
    f_w : ndarray (N,)
        Receives the nodal forces [N].

    Returns
    -------
    tuple
        (tau [N m], u_m [N], u_L [N], breach).
    """
    n = w.size
    dx = k[K_DX]
    apply_stiffness(w, dx, kappa, f_w)  # f_w = Khat w for now
    s = np.sin(theta)
    c = np.cos(theta)
    g = k[K_G_LAW]  # the law's gravity ([controller]; the plant's by default)
    rho = k[K_RHO]
    e1 = theta - k[K_THD]
    e2 = r - k[K_RD]
    e3 = w[n - 1]
    tau = 0.0
    u_m = 0.0
    u_L = 0.0
    breach = 0
    if case == 0:
        for j in range(n):
            f_w[j] = -k[K_EIEFF] * f_w[j]
    elif case == 1:
        p = K_PID
        tau = -k[p] * e1 - k[p + 1] * theta_t - k[p + 2] * z[0] + _gravity_torque(k, s, c, w, weights)
        u_m = -k[p + 3] * e2 - k[p + 4] * r_t - k[p + 5] * z[1]
        u_L = -k[p + 6] * e3 - k[p + 7] * w_t[n - 1] - k[p + 8] * z[2] + k[K_M] * g * c
        pg = k[K_PG]
        sign = k[K_PID_SIGN]
        c1 = k[K_C1]
        shear = tip_shear(w, dx)
        for j in range(n):
            v_xx = k[p + 9] * w[j] + k[p + 10] * w_t[j] + k[p + 11] * (w[j] - w0[j]) - sign * g * rho * c1 * c
            f_w[j] = -k[K_EIEFF] * f_w[j] - pg * weights[j] * v_xx
        # Boundary voltage (38): v_x(L) = (h_L/b) w_xxx(L), a tip force (h_L^2/beta_L) w_xxx(L).
        f_w[n - 1] += k[K_PID_BOUNDARY] * k[K_SOFT] * shear
    else:
        q = K_PERF
        lam1, _ = performance(t, k[q], k[q + 1], k[q + 2])
        lam2, _ = performance(t, k[q + 3], k[q + 4], k[q + 5])
        lam3, _ = performance(t, k[q + 6], k[q + 7], k[q + 8])
        if abs(e1) >= lam1:
            breach = 1
        elif abs(e2) >= lam2:
            breach = 2
        elif abs(e3) >= lam3:
            breach = 3
        if breach != 0:
            return 0.0, 0.0, 0.0, breach
        p = K_PROP
        tau = -k[p] * e1 - k[p + 1] * theta_t + _gravity_torque(k, s, c, w, weights) + pi_term(e1, lam1)
        u_m = -k[p + 2] * e2 - k[p + 3] * r_t + pi_term(e2, lam2)
        u_L = -k[p + 4] * e3 - k[p + 5] * w_t[n - 1] + k[K_M] * g * c + pi_term(e3, lam3)
        # (26) with (38): -(b h/beta) v_xx weighted, plus the tip term, is
        # -nu (kp4 w + kd4 w_t - g rho c) - (h^2/beta) Khat w.
        for j in range(n):
            f_w[j] = -k[K_EI] * f_w[j] - weights[j] * k[K_PIEZO_RATIO] * (k[p + 6] * w[j] + k[p + 7] * w_t[j]
                                                                      - g * rho * c)
        if k[K_TIP_EXTRA] != 0.0:  # (38) with c2_tip_ratio other than 1
            f_w[n - 1] += k[K_TIP_EXTRA] * tip_shear(w, dx)
    f_w[n - 1] += u_L
    return tau, u_m, u_L, breach
