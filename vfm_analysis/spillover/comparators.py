"""Fair comparators: truncation designs a practitioner would use against spillover.

Beside the LQR + Kalman observer and the modal PD of
:mod:`vfm_analysis.spillover.models`, two designs that the spillover
literature recommends as remedies, built on the same design models and
closed around the same truths by the same measures
(:func:`~vfm_analysis.spillover.reduction.evaluate_design`):

* :func:`lqg_rolloff` -- the LQR + Kalman design of
  :func:`~vfm_analysis.spillover.models.lqr_observer` with a second-order
  Butterworth low-pass on every measurement (Preumont, *Vibration Control
  of Active Structures*, 3rd ed., Springer 2011, sections 8.6 and 13.4 on
  roll-off against spillover; Balas, IEEE TAC 23 (1978) 673-679 for the
  spillover mechanism itself). The filter removes the residual modes from
  the observer's input above its cutoff, at the price of phase lag at the
  design modes, which the LQG does not know about.
* :func:`collocated_rate` -- direct velocity feedback at the tip, u_L =
  -k w_L_t, with the rigid-body loops closed by the paper's PD gains (kp1,
  kd1, kp2, kd2, as in :func:`~vfm_analysis.spillover.models.modal_pd`).
  The tip force and the tip deflection are dual (the column of u_L is the
  transpose of the row of w_L in every model, FD or modal) and so are tau,
  theta and u_m, r: the loop adds a symmetric positive semi-definite
  damping and stiffness to a conservative plant, so it cannot destabilise
  any mode of any truth (Balas, J. Optim. Theory Appl. 25 (1978) 415-436;
  Balas, IEEE TAC 24 (1979) 460-465, "direct velocity feedback";
  Preumont, section 13.2). For a single mode of mass-normalised shape phi it
  gives the damping ratio zeta = k phi(L)^2 / (2 omega).

:func:`comparator_designs` builds both for each design order and
:func:`comparator_evaluations` evaluates them on the study's truths (the FD
plant with N intervals and the modal plant with many modes).

Examples
--------
>>> from vfm_analysis import paper
>>> from vfm_analysis.spillover.models import plant_model
>>> c = collocated_rate(plant_model("modal", 1, paper()))
>>> c.system.input_labels
['theta', 'r', 'w_L', 'theta_t', 'r_t', 'w_L_t']
>>> ev = evaluate_design(c, plant_model("fd", 20, paper()))
>>> bool(ev.stable_truth)
True
"""

from __future__ import annotations

import dataclasses

import control as ct
import numpy as np
import scipy.linalg

from vfm_analysis.model.params import Params, paper
from vfm_analysis.spillover.models import (
    ACTUATORS,
    Controller,
    DesignEvaluation,
    PlantModel,
    lqr_observer,
    modal_pd,
    plant_model,
)
from vfm_analysis.spillover.reduction import evaluate_design
from vfm_analysis.spillover.settings import DEFAULTS

__all__ = [
    "ROLLOFF_MULTIPLE",
    "RATE_DAMPING",
    "butterworth_lowpass",
    "lqg_rolloff",
    "rate_gain",
    "first_flexible_mode",
    "collocated_rate",
    "RESIDUAL_MODES",
    "residual_mode_filter",
    "comparator_designs",
    "comparator_evaluations",
]

#: Default cutoff of the roll-off filter, as a multiple of the highest design mode's frequency.
ROLLOFF_MULTIPLE = 5.0
#: Damping ratio [-] the default tip rate gain gives the first flexible mode (modal_pd's default).
RATE_DAMPING = 0.2

_SQRT2 = float(np.sqrt(2.0))


def butterworth_lowpass(cutoff: float, signals, *, name: str = "rolloff") -> ct.StateSpace:
    """A second-order Butterworth low-pass on each of the named signals.

    F(s) = wc^2 / (s^2 + sqrt(2) wc s + wc^2) per channel: DC gain 1, -3 dB
    at wc, -40 dB/decade above it. Realised in controllable form per
    channel, states ``{signal}_f`` and ``{signal}_f_t`` (the filtered signal
    and its rate), outputs ``{signal}_f``.

    Parameters
    ----------
    cutoff : float
        Cutoff wc [rad/s], positive and finite.
    signals : sequence of str
        The signals filtered (the inputs, in order).
    name : str
        The system's name.

    Returns
    -------
    control.StateSpace
        Inputs ``signals``, outputs ``{signal}_f``.

    Examples
    --------
    >>> f = butterworth_lowpass(100.0, ["w_L"])
    >>> round(float(abs(f(0.0))), 12), f.output_labels
    (1.0, ['w_L_f'])
    """
    wc = float(cutoff)
    if not np.isfinite(wc) or wc <= 0:
        raise ValueError(f"cutoff must be a positive finite frequency [rad/s], got {cutoff!r}")
    signals = list(signals)
    p = len(signals)
    if p == 0:
        raise ValueError("signals must name at least one signal, got none")
    block = np.array([[0.0, 1.0], [-wc**2, -_SQRT2 * wc]])
    A = np.kron(np.eye(p), block)
    B = np.kron(np.eye(p), np.array([[0.0], [wc**2]]))
    C = np.kron(np.eye(p), np.array([[1.0, 0.0]]))
    states = [s for sig in signals for s in (f"{sig}_f", f"{sig}_f_t")]
    return ct.ss(A, B, C, np.zeros((p, p)), inputs=signals, outputs=[f"{s}_f" for s in signals],
                 states=states, name=name)


def lqg_rolloff(design: PlantModel, params: Params | None = None, *, cutoff: float | None = None,
                multiple: float = ROLLOFF_MULTIPLE, observer_scale: float = 1.0, strain: bool = True,
                filter_in_design: bool = True) -> Controller:
    """LQG with roll-off: LQR + Kalman on an n-mode model, every measurement low-passed.

    Every measurement y passes :func:`butterworth_lowpass` F(s) before the
    observer, which attenuates the residual modes' observation spillover by
    (wc / omega)^2 above the cutoff wc (Preumont 2011, sections 8.6 and
    13.4; Balas 1978 for the spillover it acts against).

    With ``filter_in_design`` (the default, frequency-shaped LQG) the filter
    is part of the design model: the state feedback is the LQR gain of
    :func:`~vfm_analysis.spillover.models.lqr_observer` (its weights, on the
    plant's states; the filter's states are not fed back), and a Kalman
    observer of the plant and filter states is built from the filtered
    measurements with the noise model of ``lqr_observer`` (process noise
    ``observer_scale`` B B^T at the actuators, its sensor noise on the
    filtered signals). By the separation principle the loop on the design
    model has the eigenvalues of the LQR loop, of the filter and of the
    observer, so it is stable for any cutoff. Without it, the LQG of
    ``lqr_observer`` is put in series after the filter unchanged, which is
    stable on the design model only if the filter's phase lag at the loop's
    bandwidth is small.

    The default cutoff is ``multiple`` (:data:`ROLLOFF_MULTIPLE`) times the
    highest design mode's frequency omega_n: the design modes keep
    |F(i omega_n)| = 1 / sqrt(1 + ``multiple``^-4) of their signal (0.9992
    at 5) and the filter's phase lag there, atan(sqrt(2) x / (1 - x^2))
    with x = 1 / ``multiple`` (16 degrees at 5), stays small enough for the
    plain LQG after it; a residual mode at omega is attenuated by about
    (wc / omega)^2. A lower multiple attenuates more and lags more.

    Parameters
    ----------
    design : PlantModel
        The design model (normally ``plant_model("modal", n)``).
    params : Params, optional
        Defaults to ``design.params``.
    cutoff : float, optional
        The filter's cutoff wc [rad/s]; overrides ``multiple``.
    multiple : float
        wc / omega_n when ``cutoff`` is not given (positive).
    observer_scale, strain
        As in :func:`~vfm_analysis.spillover.models.lqr_observer`.
    filter_in_design : bool
        Design the observer on the plant with the filter (True) or use the
        plain LQG after the filter (False).

    Returns
    -------
    Controller
        Kind ``lqg_rolloff``, inputs the raw measurements (theta, r, w_L and
        strains), outputs tau, u_m, u_L; measurement and actuation those of
        ``lqr_observer``; ``settings["cutoff_rad_s"]`` the cutoff used.
    """
    omega_n = float(design.frequencies[1 + design.size])
    if cutoff is None:
        if not np.isfinite(multiple) or multiple <= 0:
            raise ValueError(f"multiple must be positive, got {multiple!r}")
        cutoff = float(multiple) * omega_n
    lqg = lqr_observer(design, params, observer_scale=observer_scale, strain=strain)
    names = list(lqg.system.input_labels)
    filt = butterworth_lowpass(cutoff, names, name="rolloff")
    filtered = [f"{s}_f" for s in names]
    if filter_in_design:
        # The design plant with its measurements through the filter: states (x, x_F), outputs F y.
        Cp, _ = design.measurement_rows(strain)
        plant = design.state_space(ACTUATORS, Cp, np.zeros_like(Cp), names)
        shaped = ct.series(plant, filt)
        A, B, C = (np.asarray(m) for m in (shaped.A, shaped.B, shaped.C))
        K = np.hstack([-np.asarray(lqg.system.C), np.zeros((len(ACTUATORS), filt.nstates))])
        noise = np.asarray(lqg.measurement_noise)
        process = observer_scale * B @ B.T
        L_scaled, _, _ = ct.lqe(A, np.eye(A.shape[0]), C / noise[:, None], 0.5 * (process + process.T),
                                np.eye(noise.size), method="scipy")
        L_gain = np.asarray(L_scaled) / noise[None, :]
        observer = ct.ss(A - B @ K - L_gain @ C, L_gain, -K, np.zeros((len(ACTUATORS), len(names))),
                         inputs=filtered, outputs=list(ACTUATORS),
                         states=[f"xhat[{i}]" for i in range(A.shape[0])], name="observer")
    else:
        sysk = lqg.system
        observer = ct.ss(sysk.A, sysk.B, sysk.C, sysk.D, inputs=filtered, outputs=list(ACTUATORS),
                         states=list(sysk.state_labels), name="lqg")
    system = ct.interconnect([filt, observer], inputs=names, outputs=list(ACTUATORS),
                             name=f"lqg_rolloff_n{design.size}")
    settings = dict(lqg.settings, cutoff_rad_s=float(cutoff), multiple=float(cutoff) / omega_n,
                    filter_in_design=bool(filter_in_design))
    return dataclasses.replace(lqg, name=f"lqg_rolloff n={design.size}", kind="lqg_rolloff", system=system,
                               settings=settings)


def rate_gain(design: PlantModel, damping: float = RATE_DAMPING) -> float:
    """Tip rate gain k [N s/m] that gives the first flexible mode the damping ratio ``damping``.

    From the single-mode closed form zeta = k phi_1(L)^2 / (2 omega_1)
    (phi_1 mass-normalised, first order in k): k = 2 zeta omega_1 /
    phi_1(L)^2, with omega_1 and phi_1 the first flexible mode of the
    design model with the rigid-body loops' PD stiffness (kp1, kp2) in
    place: the lowest mode whose kinetic energy lies mostly (more than half)
    in the link's coordinates.

    Parameters
    ----------
    design : PlantModel
        The design model.
    damping : float
        Target damping ratio in (0, 1).

    Returns
    -------
    float
        k [N s/m].
    """
    if not 0 < damping < 1:
        raise ValueError(f"damping must be in (0, 1), got {damping!r}")
    omega, phi_tip = first_flexible_mode(design)
    return float(2.0 * damping * omega / phi_tip**2)


def first_flexible_mode(design: PlantModel) -> tuple[float, float]:
    """Frequency [rad/s] and tip value [m] of the first flexible mode with the rigid loops' PD stiffness.

    The modes of (K + diag(kp1, kp2, 0, ...), M), mass-normalised; the
    first flexible one is the lowest whose link coordinates carry more than
    half of its kinetic energy (phi_l^T M_ll phi_l > 1/2).

    Parameters
    ----------
    design : PlantModel
        The design model; ``design.params.proposed`` gives kp1, kp2.

    Returns
    -------
    tuple of float
        omega_1 [rad/s] and phi_1(L) [m per unit modal coordinate].
    """
    so = design.second_order
    g = design.params.proposed
    K = so.stiffness.copy()
    K[0, 0] += g.kp1
    K[1, 1] += g.kp2
    omega2, shapes = scipy.linalg.eigh(K, so.mass)
    link = np.einsum("ik,ij,jk->k", shapes[2:], so.mass[2:, 2:], shapes[2:])
    k = int(np.flatnonzero(link > 0.5)[0])
    return float(np.sqrt(max(omega2[k], 0.0))), float(so.output_matrix[2] @ shapes[:, k])


def collocated_rate(design: PlantModel, params: Params | None = None, *, gain: float | None = None,
                    damping: float = RATE_DAMPING) -> Controller:
    """Direct velocity feedback at the tip, u_L = -k w_L_t, with the paper's PD on theta and r.

    Sensor and actuator are collocated and dual (Balas 1979, "direct
    velocity feedback"; Preumont 2011, section 13.2): tau = -kp1 theta -
    kd1 theta_t, u_m = -kp2 r - kd2 r_t, u_L = -k w_L_t. On any truth whose
    u_L column is the transpose of its w_L row (every FD and modal plant
    here) the closed loop is M q_tt + (D + D_c) q_t + (K + K_c) q = 0 with
    D_c, K_c symmetric positive semi-definite, hence stable for any k >= 0
    and any number of residual modes; a mode with no tip motion and no
    theta or r motion is left undamped. The design model only fixes k
    (:func:`rate_gain`, from its first flexible mode); the law does not use
    its higher modes, so the controller is the same for every design order n.

    Parameters
    ----------
    design : PlantModel
        The design model (normally ``plant_model("modal", n)``).
    params : Params, optional
        Gains kp1, kd1, kp2, kd2 from ``params.proposed``; defaults to ``design.params``.
    gain : float, optional
        k [N s/m], non-negative; default :func:`rate_gain` of ``design`` at ``damping``.
    damping : float
        Target damping ratio of the first flexible mode for the default gain.

    Returns
    -------
    Controller
        Kind ``collocated_rate``, static (no states); inputs theta, r, w_L
        and their rates, outputs tau, u_m, u_L.
    """
    params = design.params if params is None else params
    k = rate_gain(design, damping) if gain is None else float(gain)
    if not np.isfinite(k) or k < 0:
        raise ValueError(f"gain must be a non-negative finite rate gain [N s/m], got {gain!r}")
    g = params.proposed
    pd = modal_pd(design, params)  # the reference sizes of tau and u_m and the sensors' noise
    Dk = np.zeros((3, 6))
    Dk[0, 0], Dk[0, 3] = -g.kp1, -g.kd1
    Dk[1, 1], Dk[1, 4] = -g.kp2, -g.kd2
    Dk[2, 5] = -k
    names = ["theta", "r", "w_L"]
    system = ct.ss(np.zeros((0, 0)), np.zeros((0, 6)), np.zeros((3, 0)), Dk,
                   inputs=names + [f"{s}_t" for s in names], outputs=list(ACTUATORS),
                   name=f"collocated_rate_n{design.size}")

    def measurement(truth: PlantModel):
        """Output rows (6, 2 nq) on ``truth``: theta, r, w_L from the positions, then their rates."""
        rows = truth.second_order.output_matrix
        zeros = np.zeros_like(rows)
        return np.vstack([np.hstack([rows, zeros]), np.hstack([zeros, rows])])

    def actuation(truth: PlantModel):
        """Generalised-force columns (nq, 3) of ``tau``, ``u_m``, ``u_L`` on ``truth``."""
        return truth.input_columns(ACTUATORS)

    noise = pd.measurement_noise[[0, 1, 2]]
    return Controller(f"collocated_rate n={design.size}", "collocated_rate", int(design.size), system,
                      measurement, actuation, design, {"gain": k, "damping": float(damping)},
                      input_scale=np.array([pd.input_scale[0], pd.input_scale[1], 1.0]),
                      measurement_noise=np.concatenate([noise, noise]))


#: Residual modes estimated and cancelled by the residual-mode filter (the first ones above the design order).
RESIDUAL_MODES = 2


def residual_mode_filter(design: PlantModel, params: Params | None = None, *, residual: int = RESIDUAL_MODES,
                         observer_scale: float = 1.0, strain: bool = True) -> Controller:
    """The LQR + Kalman design with a residual-mode filter (Balas 1978): the first residual modes' output
    predicted from the commands and taken off the measurements before the observer.

    The design of :func:`~vfm_analysis.spillover.models.lqr_observer` on the n-mode model (its gain and
    observer unchanged) and a model of the next ``residual`` modes q_R of the same modal basis,
    M_RR q_R_tt + D_RR q_R_t + K_RR q_R = B_R u, driven by the controller's own commands u: the blocks of
    the (n + ``residual``)-mode model on those coordinates, the hub and cart held (their inertial coupling
    with the rigid motion left out: the filter is a model of the residual modes alone). The observer is
    fed y - C_R q_R, so the residual modes' observation spillover is cancelled to the accuracy of that
    model (M. J. Balas, "Active control of flexible systems", J. Optim. Theory Appl. 25 (1978) 415-436;
    "Feedback control of flexible systems", IEEE Trans. Automat. Control 23 (1978) 673-679, where the
    spillover terms it removes are defined). Controller states (xhat, q_R, q_R_t):

        xhat_t = A_k xhat + B_k (y - C_R q_R),  u = C_k xhat,
        (q_R, q_R_t)_t = A_R (q_R, q_R_t) + B_R u.

    Parameters
    ----------
    design : PlantModel
        The n-mode design model (normally ``plant_model("modal", n)``).
    params : Params, optional
        Defaults to ``design.params``.
    residual : int
        Residual modes filtered (positive).
    observer_scale, strain
        As in :func:`~vfm_analysis.spillover.models.lqr_observer`.

    Returns
    -------
    Controller
        Kind ``residual_mode_filter``, inputs and outputs those of ``lqr_observer``; its design model the
        (n + ``residual``)-mode model it knows; ``settings["residual_frequencies_rad_s"]`` the filtered
        modes' frequencies (hub and cart held).
    """
    params = design.params if params is None else params
    if isinstance(residual, bool) or int(residual) != residual or residual < 1:
        raise ValueError(f"residual must be a positive integer, got {residual!r}")
    residual = int(residual)
    n = int(design.size)
    lqg = lqr_observer(design, params, observer_scale=observer_scale, strain=strain)
    big = plant_model("modal", n + residual, params)
    so = big.second_order
    # The plant's own modes (K phi = omega^2 M phi, mass-normalised; hub and cart free): decoupled exactly.
    omega2, phi = scipy.linalg.eigh(np.asarray(so.stiffness), np.asarray(so.mass))
    m = residual
    phi_R = phi[:, -m:]                        # the highest m of the (n + m)-mode model: its residual modes
    Bu = phi_R.T @ np.asarray(big.input_columns(ACTUATORS))
    Dm = phi_R.T @ np.asarray(so.damping) @ phi_R
    Cp, names = big.measurement_rows(strain)
    if list(names) != list(lqg.system.input_labels):
        raise ValueError(f"the residual model measures {list(names)}, the design {list(lqg.system.input_labels)}")
    A_R = np.block([[np.zeros((m, m)), np.eye(m)], [-np.diag(omega2[-m:]), -Dm]])
    B_R = np.vstack([np.zeros((m, len(ACTUATORS))), Bu])
    C_R = np.hstack([np.asarray(Cp) @ phi_R, np.zeros((len(names), m))])
    Ak, Bk, Ck = (np.asarray(x) for x in (lqg.system.A, lqg.system.B, lqg.system.C))
    A = np.block([[Ak, -Bk @ C_R], [B_R @ Ck, A_R]])
    B = np.vstack([Bk, np.zeros((2 * m, Bk.shape[1]))])
    C = np.hstack([Ck, np.zeros((Ck.shape[0], 2 * m))])
    states = list(lqg.system.state_labels) + [f"qR[{i}]" for i in range(m)] + [f"qR_t[{i}]" for i in range(m)]
    system = ct.ss(A, B, C, np.zeros((Ck.shape[0], Bk.shape[1])), inputs=list(names), outputs=list(ACTUATORS),
                   states=states, name=f"residual_mode_filter_n{n}")
    omega = np.sqrt(np.clip(omega2[-m:], 0.0, None))
    settings = dict(lqg.settings, residual_modes=m, residual_frequencies_rad_s=sorted(float(w) for w in omega))
    return dataclasses.replace(lqg, name=f"residual_mode_filter n={n}", kind="residual_mode_filter",
                               system=system, design=big, settings=settings)


def comparator_designs(params: Params | None = None, orders=DEFAULTS["modes"], *, strain: bool = True,
                       multiple: float = ROLLOFF_MULTIPLE, damping: float = RATE_DAMPING) -> list[Controller]:
    """The comparators on ``plant_model("modal", n)`` for each order n: LQG with roll-off, rate feedback, then
    the LQR + Kalman design with a residual-mode filter.

    Parameters
    ----------
    params : Params, optional
        The paper's by default.
    orders : sequence of int
        Design orders n (default the study's).
    strain : bool
        Strain gauges for the LQG with roll-off.
    multiple : float
        Roll-off cutoff over the highest design mode's frequency.
    damping : float
        Damping ratio of the first flexible mode for the rate gain.

    Returns
    -------
    list of Controller
        Per order n: :func:`lqg_rolloff`, :func:`collocated_rate`, :func:`residual_mode_filter`.
    """
    params = paper() if params is None else params
    out = []
    for n in orders:
        design = plant_model("modal", int(n), params)
        out.append(lqg_rolloff(design, params, multiple=multiple, strain=strain))
        out.append(collocated_rate(design, params, damping=damping))
        out.append(residual_mode_filter(design, params, strain=strain))
    return out


def comparator_evaluations(params: Params | None = None, *, intervals=DEFAULTS["intervals"],
                           modal_truth_modes: int = DEFAULTS["modal_truth_modes"], orders=DEFAULTS["modes"],
                           strain: bool = True, multiple: float = ROLLOFF_MULTIPLE,
                           damping: float = RATE_DAMPING) -> list[DesignEvaluation]:
    """Each comparator of :func:`comparator_designs` on the study's truths.

    Parameters
    ----------
    params : Params, optional
        The paper's by default; its ``[plant] eta``, ``zeta`` damp the truths.
    intervals : int or sequence of int
        FD truths' N (default the study's).
    modal_truth_modes : int
        Modes of the modal truth; must exceed every order.
    orders, strain, multiple, damping
        As in :func:`comparator_designs`.

    Returns
    -------
    list of DesignEvaluation
        Per design (in the order of :func:`comparator_designs`), per truth:
        the FD truths in the order given, then the modal truth.
    """
    params = paper() if params is None else params
    orders = tuple(int(n) for n in orders)
    if orders and modal_truth_modes <= max(orders):
        raise ValueError(f"modal_truth_modes = {modal_truth_modes} must exceed the largest design order {max(orders)}")
    grids = (intervals,) if np.isscalar(intervals) else tuple(intervals)
    truths = [plant_model("fd", int(N), params) for N in grids] + [plant_model("modal", modal_truth_modes, params)]
    return [evaluate_design(c, t) for c in comparator_designs(params, orders, strain=strain, multiple=multiple,
                                                             damping=damping) for t in truths]
