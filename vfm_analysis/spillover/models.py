"""Control and observation spillover: truncation designs against the paper's PDE control.

A controller designed on an n-mode ODE truncation of the link is applied to
a *truth* model with many more modes (the linearised FD plant at large N, or
the modal plant with many modes). Following Balas (1978), the truth's modes
beyond the design's are its *residual modes*; the controller excites them
through the residual rows of the truth's input matrix (control spillover)
and sees them through the residual columns of its output matrix
(observation spillover).

Modal coordinates of a truth: the generalised eigenvectors of its undamped
plant, K phi = omega^2 M phi, mass-normalised (phi^T M phi = 1), sorted by
frequency; the first two are the rigid-body modes of theta and r. Mode k is
*residual* for an n-mode design when it is flexible mode number k > n.

Designs (:func:`lqr_observer`, :func:`modal_pd`) are linear output-feedback
controllers from the measured outputs to the actuators, as
``control.StateSpace`` objects with named signals, built on a design model
(any :class:`PlantModel`; :func:`design_plant` makes one from any reduced
second-order model); :func:`evaluate` closes them around a truth and returns
the :class:`DesignEvaluation` measures (dimensionless, in mass-normalised
modal coordinates). The paper's control is evaluated by
:func:`paper_on_truth` (as the simulator implements it: (11), (13), (38)),
by :func:`paper_patches` (its voltage (26) through the piezo's weak form:
double integrals as printed or from the free end, distributed or on P
patches, or the collocated patch law; :func:`realisation_matrices`) and by
:func:`paper_sampled` (the free-end law with w sampled, w_t by backward
differences and the voltage held, optionally with a spatial filter).

Every truth carries the link's structural damping of its ``params``
(``[plant] eta``, ``zeta``); :meth:`PlantModel.damped` changes it, and a
loop counts as stable when its spectral abscissa is at most
:func:`stability_tolerance`.

Examples
--------
>>> from vfm_analysis import paper
>>> truth = plant_model("fd", 40, paper())
>>> design = lqr_observer(plant_model("modal", 2, paper()), paper())
>>> ev = evaluate(design, truth)
>>> bool(ev.spectral_abscissa_design < 0)
True
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import control as ct
import numpy as np
import scipy.linalg

from vfm_analysis.linear import modal, models
from vfm_analysis.linear.analysis import spectral_abscissa  # noqa: F401 (one definition: of eigenvalues)
from vfm_analysis.model import fd
from vfm_analysis.model.params import Params, paper

__all__ = [
    "ACTUATORS",
    "PlantModel",
    "plant_model",
    "Controller",
    "lqr_observer",
    "modal_pd",
    "DesignEvaluation",
    "evaluate",
    "PaperEvaluation",
    "paper_on_truth",
    "paper_patches",
    "paper_sampled",
    "design_plant",
    "design_eigenvalues",
    "REALISATIONS",
    "SAMPLING_FILTERS",
    "REFERENCE_ENERGY",
    "STABILITY_RTOL",
    "stability_tolerance",
    "double_integral_matrix",
    "realisation_matrices",
    "realisation_eigenvalues",
    "sampled_closed_loop",
    "sampled_eigenvalues",
    "collocated_rate_time",
    "damping_ratios",
    "spectral_abscissa",
]

#: Point actuators of the truncation designs.
ACTUATORS = ("tau", "u_m", "u_L")
#: Points (as fractions of L) of the strain gauges used by the observer designs.
STRAIN_POINTS = (0.25, 0.5)
#: Reference modal energy [J] of the dimensionless spillover measures (the LQR's energy scale).
REFERENCE_ENERGY = 1e-6
# Energy [J] weighted like the tracking errors in the LQR cost.
_ENERGY_SCALE = 1e-6
# Sensor noise of theta [rad], r [m], w_L [m] and strain [1/m] assumed by the Kalman observer.
_SENSOR_NOISE = (1e-3, 1e-3, 1e-4)
_STRAIN_NOISE = 1e-3
# Rates [rad/s, m/s] of theta and r weighted like the errors.
_RIGID_RATE = 1.0
# Reference sizes of tau [N m], u_m [N], u_L [N] (the scale of the paper's peaks): the LQR's R and the
# input scale of the dimensionless control spillover.
_INPUT_SCALE = (10.0, 40.0, 1.0)


def damping_ratios(eigenvalues: np.ndarray) -> np.ndarray:
    """-Re(s)/|s| of each eigenvalue (1 for real stable ones, NaN at s = 0)."""
    s = np.asarray(eigenvalues)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(np.abs(s) > 0, -s.real / np.abs(s), np.nan)


# ------------------------------------------------------------------ plant models


@dataclass(frozen=True)
class PlantModel:
    """A linear plant about the set point, with its modal decomposition and sensors.

    Attributes
    ----------
    model : str
        ``"fd"`` or ``"modal"``.
    size : int
        N (FD intervals) or n (modes).
    second_order : vfm_analysis.linear.models.SecondOrderModel
        The ``plant`` configuration (gravity fed forward, EI_eff, no feedback).
    ops : vfm_analysis.linear.models.LinkOperators
        The link's operators in this model's coordinates.
    frequencies : ndarray (nq,)
        Undamped natural frequencies [rad/s], the first two (rigid) zero.
    shapes : ndarray (nq, nq)
        Mass-normalised mode shapes in the coordinates (columns).
    strain_rows : ndarray (len(STRAIN_POINTS), nq)
        w_xx at the strain-gauge points [1/m] per unit coordinate.
    params : Params
        The parameters it was built from; ``params.plant.eta``, ``zeta`` are
        the link's structural damping in ``second_order.damping``.
    reduction : str or None
        How the model was reduced when it serves as a design model
        (``"modal"``: truncated clamped-link modes); None for a truth.
    """

    model: str
    size: int
    second_order: models.SecondOrderModel
    ops: models.LinkOperators
    frequencies: np.ndarray
    shapes: np.ndarray
    strain_rows: np.ndarray
    params: Params = field(repr=False)
    reduction: str | None = None

    @property
    def eta(self) -> float:
        """Kelvin-Voigt time constant of the link in this model [s]."""
        return float(self.params.plant.eta)

    @property
    def zeta(self) -> float:
        """Modal damping ratio of the link in this model [-]."""
        return float(self.params.plant.zeta)

    def damped(self, eta: float | None = None, zeta: float | None = None) -> PlantModel:
        """The same model with the link's structural damping set to ``eta`` [s] and/or ``zeta`` [-]."""
        changes = {k: float(v) for k, v in (("eta", eta), ("zeta", zeta)) if v is not None}
        if not changes:
            return self
        params = self.params.replace(plant=changes)
        ops = (models.fd_operators(params.plant, self.size) if self.model == "fd"
               else models.modal_operators(params.plant, self.size))
        so = models.assemble("plant", ops, params)
        return dataclasses.replace(self, second_order=so, ops=ops, params=params)

    @property
    def nq(self) -> int:
        """Number of coordinates (theta, r and the link's)."""
        return self.size + 2

    def input_columns(self, names) -> np.ndarray:
        """Generalised-force columns of the named inputs (nq, k)."""
        inputs = self.second_order.inputs
        missing = [n for n in names if n not in inputs]
        if missing:
            raise ValueError(f"unknown input(s) {missing}; allowed: {', '.join(inputs)}")
        return self.second_order.input_matrix[:, [inputs.index(n) for n in names]]

    def measurement_rows(self, strain: bool = True) -> tuple[np.ndarray, tuple[str, ...]]:
        """Position rows of theta, r, w_L (and strains) and their names."""
        rows = [self.second_order.output_matrix]
        names = list(self.second_order.outputs)
        if strain:
            rows.append(self.strain_rows)
            names += [f"strain[{i}]" for i in range(1, len(STRAIN_POINTS) + 1)]  # at STRAIN_POINTS
        return np.vstack(rows), tuple(names)

    def mode_coordinates(self, basis: modal.ModeBasis) -> np.ndarray:
        """Coordinates (nq, k) of the analytic modes phi_1..phi_k of ``basis`` in this model."""
        c = np.zeros((self.nq, basis.count))
        if self.model == "fd":
            grid = fd.Grid.make(self.params.plant, self.size)
            c[2:] = basis.shape(grid.nodes).T
        else:
            if basis.count > self.size:
                raise ValueError(f"the design uses {basis.count} modes, the modal truth has only {self.size}")
            c[2 : 2 + basis.count] = np.eye(basis.count)
        return c

    def state_space(self, inputs, position_rows, velocity_rows, outputs, *, stiffness=None, damping=None):
        """First-order model x = (q, q_t) with the given inputs and output rows."""
        so = self.second_order
        K = so.stiffness if stiffness is None else stiffness
        D = so.damping if damping is None else damping
        B = self.input_columns(inputs)
        A, Bx = _first_order(so.mass, D, K, B)
        C = np.hstack([position_rows, velocity_rows])
        return ct.ss(A, Bx, C, np.zeros((C.shape[0], B.shape[1])), states=list(so.states),
                     inputs=list(inputs), outputs=list(outputs), name=f"{self.model}{self.size}")


def _first_order(M, D, K, B):
    nq = M.shape[0]
    solved = np.linalg.solve(M, np.hstack([K, D, B]))
    A = np.zeros((2 * nq, 2 * nq))
    A[:nq, nq:] = np.eye(nq)
    A[nq:, :nq] = -solved[:, :nq]
    A[nq:, nq:] = -solved[:, nq : 2 * nq]
    Bx = np.zeros((2 * nq, B.shape[1]))
    Bx[nq:] = solved[:, 2 * nq :]
    return A, Bx


def design_plant(second_order: models.SecondOrderModel, ops: models.LinkOperators, params: Params,
                 strain_rows: np.ndarray, reduction: str) -> PlantModel:
    """A design model from any reduced second-order model of the free plant.

    Every design path (the measures of :func:`evaluate`, critical damping and
    convergence in N of :mod:`vfm_analysis.spillover.critical`) takes a
    :class:`PlantModel`, so a design built on another reduction (for instance
    balanced truncation) reuses them unchanged.

    Parameters
    ----------
    second_order : vfm_analysis.linear.models.SecondOrderModel
        The reduced plant: coordinates theta, r and the reduced link
        coordinates; inputs tau, u_m, u_L (and any piezo inputs).
    ops : vfm_analysis.linear.models.LinkOperators
        The link operators in the reduced coordinates (tip, mass, ...).
    params : Params
    strain_rows : ndarray (len(STRAIN_POINTS), nq)
        w_xx at the strain-gauge points per unit reduced coordinate [1/m].
    reduction : str
        Name of the reduction (``"modal"``, ``"balanced"``, ...).
    """
    so = second_order
    omega2, shapes = scipy.linalg.eigh(so.stiffness, so.mass)
    omega2 = np.clip(omega2, 0.0, None)
    order = np.argsort(omega2)
    return PlantModel(ops.model, int(ops.size), so, ops, np.sqrt(omega2[order]), shapes[:, order],
                      np.asarray(strain_rows, dtype=float), params, reduction)


def plant_model(model: str, size: int, params: Params | None = None) -> PlantModel:
    """The free plant (``linear`` configuration ``plant``) with its modes and strain sensors.

    The link's structural damping ``params.plant.eta``, ``zeta`` is in its
    damping matrix; the modes (:attr:`PlantModel.shapes`) are the undamped ones.
    A modal model is marked ``reduction = "modal"`` (a design model); an FD one None.

    Parameters
    ----------
    model : {"fd", "modal"}
    size : int
        Intervals N (FD) or modes n (modal).
    params : Params, optional
    """
    params = paper() if params is None else params
    if model == "fd":
        so = models.second_order("plant", "fd", params, intervals=size)
        ops = models.fd_operators(params.plant, size)
    elif model == "modal":
        so = models.second_order("plant", "modal", params, modes=size)
        ops = models.modal_operators(params.plant, size)
    else:
        raise ValueError(f"unknown model {model!r}; allowed: fd, modal")
    omega2, shapes = scipy.linalg.eigh(so.stiffness, so.mass)
    omega2 = np.clip(omega2, 0.0, None)
    order = np.argsort(omega2)
    L = params.plant.L
    points = np.array(STRAIN_POINTS) * L
    strain = np.zeros((points.size, size + 2))
    if model == "fd":
        grid = fd.Grid.make(params.plant, size)
        D = fd.curvature_matrix(grid.intervals, grid.dx)
        for i, xs in enumerate(points):
            # Linear interpolation of the nodal curvatures.
            strain[i, 2:] = [np.interp(xs, grid.x, D[:, j]) for j in range(size)]
    else:
        strain[:, 2:] = modal.mode_basis(params.plant, size).shape(points, 2).T
    return PlantModel(model, int(size), so, ops, np.sqrt(omega2[order]), shapes[:, order], strain, params,
                      "modal" if model == "modal" else None)


# ------------------------------------------------------------------ designs


@dataclass(frozen=True)
class Controller:
    """A linear controller from named measurements to the actuators.

    Attributes
    ----------
    name, kind : str
        Label and family (``lqr_observer``, ``modal_pd``).
    design_modes : int
        Number n of flexible modes of the design model.
    system : control.StateSpace
        Controller u = C xc + D y, xc_t = A xc + B y; inputs are the measured
        signals (positions then rates), outputs the actuator commands.
    measurement : callable
        ``f(plant_model) -> C`` (p, 2 nq): the measured signals of the
        controller's inputs on any truth, acting on the state (q, q_t).
    actuation : callable
        ``f(plant_model) -> (nq, k)`` generalised-force columns of the outputs.
    design : PlantModel
        The design model.
    input_scale : ndarray (k,)
        Reference size of each actuator command (its units), for the
        dimensionless control spillover.
    measurement_noise : ndarray (p,)
        Noise level of each measured signal (its units; rates in the same
        number per second), for the dimensionless observation spillover.
    """

    name: str
    kind: str
    design_modes: int
    system: ct.StateSpace
    measurement: object
    actuation: object
    design: PlantModel
    settings: dict = field(default_factory=dict)
    input_scale: np.ndarray | None = None
    measurement_noise: np.ndarray | None = None

    @property
    def reduction(self) -> str | None:
        """The design model's reduction (``"modal"`` for the truncation designs)."""
        return self.design.reduction


def lqr_observer(design: PlantModel, params: Params | None = None, *, observer_scale: float = 1.0,
                 strain: bool = True) -> Controller:
    """LQR state feedback with a Kalman observer, designed on an n-mode model.

    The traditional ODE-truncation design: actuators tau, u_m, u_L;
    measurements theta, r, w_L and (``strain``) w_xx at :data:`STRAIN_POINTS`.
    Weights (Bryson's rule): errors of 0.01 rad, 0.01 m, 1e-4 m at the tip,
    rates of 1 rad/s and 1 m/s, the link's vibration energy at 1e-6 J;
    inputs of 10 N m, 40 N, 1 N (the scale of the paper's peaks). Kalman: unit-variance disturbances at the three inputs times
    ``observer_scale`` (larger = faster observer), sensor noise 1e-3 rad,
    1e-3 m, 1e-4 m, 1e-3 1/m.

    Parameters
    ----------
    design : PlantModel
        The design model (normally ``plant_model("modal", n)``).
    observer_scale : float
        Scales the assumed process noise, and with it the observer bandwidth.
    strain : bool
        Also measure strain.
    """
    params = design.params if params is None else params
    if not np.isfinite(observer_scale) or observer_scale <= 0:
        raise ValueError(f"observer_scale must be positive, got {observer_scale!r}")
    nq = design.nq
    Cp, names = design.measurement_rows(strain)
    zeros = np.zeros_like(Cp)
    plant = design.state_space(ACTUATORS, Cp, zeros, names)
    A, B, C = plant.A, plant.B, plant.C
    # State weights: tracking errors on theta, r, w_L plus the elastic energy of the modes.
    so = design.second_order
    Q = np.zeros((2 * nq, 2 * nq))
    for row, scale in zip(so.output_matrix, (0.01, 0.01, 1e-4)):
        Q[:nq, :nq] += np.outer(row, row) / scale**2
    # The link's vibration energy (elastic plus kinetic relative to the rigid motion) is
    # weighted like the errors above; the rigid rates get a light weight so as not to slow the manoeuvre.
    Q[2:nq, 2:nq] += so.stiffness[2:, 2:] / _ENERGY_SCALE
    Q[nq + 2 :, nq + 2 :] += so.mass[2:, 2:] / _ENERGY_SCALE
    Q[nq, nq] += 1.0 / _RIGID_RATE**2
    Q[nq + 1, nq + 1] += 1.0 / _RIGID_RATE**2
    Q = 0.5 * (Q + Q.T)
    R = np.diag(1.0 / np.square(_INPUT_SCALE))
    # scipy's Riccati solver, not python-control's default: with slycot installed that is sb02md, which
    # leaves relative residuals of 0.1-1 on these models (n >= 4), so the designs would depend on it.
    K, _, _ = ct.lqr(A, B, Q, R, method="scipy")
    noise = np.array(list(_SENSOR_NOISE) + ([_STRAIN_NOISE] * len(STRAIN_POINTS) if strain else []))
    # Outputs scaled to unit noise keep the Riccati equation well conditioned.
    process = observer_scale * B @ B.T
    L_scaled, _, _ = ct.lqe(A, np.eye(A.shape[0]), C / noise[:, None], 0.5 * (process + process.T),
                            np.eye(noise.size), method="scipy")
    L_gain = np.asarray(L_scaled) / noise[None, :]
    K = np.asarray(K)
    Ac = A - B @ K - L_gain @ C
    system = ct.ss(Ac, L_gain, -K, np.zeros((3, C.shape[0])), inputs=list(names), outputs=list(ACTUATORS),
                   states=[f"xhat[{i}]" for i in range(Ac.shape[0])], name=f"lqr_observer_n{design.size}")

    def measurement(truth: PlantModel):
        """Output rows (p, 2 nq) on ``truth``: theta, r, w_L (and strains) from the positions, none from the rates."""
        rows = truth.measurement_rows(strain)[0]
        return np.hstack([rows, np.zeros_like(rows)])

    def actuation(truth: PlantModel):
        """Generalised-force columns (nq, 3) of ``tau``, ``u_m``, ``u_L`` on ``truth``."""
        return truth.input_columns(ACTUATORS)

    return Controller(f"lqr_observer n={design.size}", "lqr_observer", design.size, system, measurement,
                      actuation, design, {"observer_scale": observer_scale, "strain": strain},
                      input_scale=np.array(_INPUT_SCALE), measurement_noise=noise)


def lqr_observer_first_order(design, params: Params | None = None, *, observer_scale: float = 1.0,
                             strain: bool = True) -> Controller:
    """The design of :func:`lqr_observer` on a first-order (projected) design model.

    The weights of :func:`lqr_observer` are quadratic forms of physical
    signals of the *source* plant: the errors of theta, r and w_L, the link's
    elastic and kinetic energy, the rigid rates, the three actuator inputs,
    the process noise at the actuators and the sensor noise of each
    measurement. A design model of state z with x = V z on the source's
    state x = (q, q_t) and the Petrov-Galerkin projection z_t = W^T (A V z + B u)
    (W^T V = I) gets them as Q_z = V^T Q_x V, measurement rows C V and input
    columns W^T B, so the design does not depend on the coordinates z: with
    V = W = I on a modal :class:`PlantModel` it is the design of
    :func:`lqr_observer`, and any invertible V gives the same closed loop.
    The Riccati equations are solved by scipy's solver and their residuals
    checked (:func:`lqr_observer` uses python-control's default solver,
    slycot's where installed, which is inaccurate on modal models with
    n >= 4; without slycot the two agree to rounding).

    Parameters
    ----------
    design : object
        The design model, with attributes ``source`` (a :class:`PlantModel`
        whose coordinates define the physical signals), ``right`` V and
        ``left`` W (2 nq, nz) with W^T V = I, ``size`` (the order n reported
        as ``design_modes``) and ``name`` (a label, e.g. ``"balanced"``).
    params : Params, optional
        Defaults to ``design.source.params``.
    observer_scale : float
        Scales the assumed process noise, and with it the observer bandwidth.
    strain : bool
        Also measure strain at :data:`STRAIN_POINTS`.

    Returns
    -------
    Controller
        Kind ``lqr_observer``; its ``design`` is ``design``, its measurement
        and actuation those of :func:`lqr_observer` on any truth.

    Examples
    --------
    >>> from types import SimpleNamespace
    >>> modal2 = plant_model("modal", 2, paper())
    >>> eye = np.eye(2 * modal2.nq)
    >>> c = lqr_observer_first_order(SimpleNamespace(source=modal2, right=eye, left=eye, size=2, name="modal"))
    >>> bool(np.allclose(c.system.D, 0)), c.system.nstates
    (True, 8)
    """
    source = design.source
    params = source.params if params is None else params
    if not np.isfinite(observer_scale) or observer_scale <= 0:
        raise ValueError(f"observer_scale must be positive, got {observer_scale!r}")
    V = np.asarray(design.right, dtype=float)
    W = np.asarray(design.left, dtype=float)
    nq = source.nq
    if V.shape != W.shape or V.ndim != 2 or V.shape[0] != 2 * nq or V.shape[1] < 1:
        raise ValueError(f"design.right and design.left must both be (2 nq = {2 * nq}, nz) matrices, "
                         f"got {V.shape} and {W.shape}")
    Cp, names = source.measurement_rows(strain)
    full = source.state_space(ACTUATORS, Cp, np.zeros_like(Cp), names)
    A = W.T @ full.A @ V
    B = W.T @ full.B
    C = full.C @ V
    # The weights of lqr_observer on the source's physical state (q, q_t), then mapped by V.
    so = source.second_order
    Qx = np.zeros((2 * nq, 2 * nq))
    for row, scale in zip(so.output_matrix, (0.01, 0.01, 1e-4)):
        Qx[:nq, :nq] += np.outer(row, row) / scale**2
    Qx[2:nq, 2:nq] += so.stiffness[2:, 2:] / _ENERGY_SCALE
    Qx[nq + 2 :, nq + 2 :] += so.mass[2:, 2:] / _ENERGY_SCALE
    Qx[nq, nq] += 1.0 / _RIGID_RATE**2
    Qx[nq + 1, nq + 1] += 1.0 / _RIGID_RATE**2
    Qx = 0.5 * (Qx + Qx.T)
    Q = V.T @ Qx @ V
    Q = 0.5 * (Q + Q.T)
    R = np.diag([1 / 10.0**2, 1 / 40.0**2, 1 / 1.0**2])
    # scipy's solver (with its balancing): slycot's sb02md, python-control's default when slycot is
    # installed, leaves a relative residual of 0.1-1 on the modal models with n >= 4.
    K, X, _ = ct.lqr(A, B, Q, R, method="scipy")
    K = np.asarray(K)
    noise = np.array(list(_SENSOR_NOISE) + ([_STRAIN_NOISE] * len(STRAIN_POINTS) if strain else []))
    process = observer_scale * B @ B.T
    process = 0.5 * (process + process.T)
    Cs = C / noise[:, None]
    L_scaled, P, _ = ct.lqe(A, np.eye(A.shape[0]), Cs, process, np.eye(noise.size), method="scipy")
    for name, res, size in (
        ("LQR", A.T @ X + X @ A - X @ B @ K + Q, max(np.abs(Q).max(), np.abs(X @ B @ K).max())),
        ("Kalman", A @ P + P @ A.T - P @ Cs.T @ Cs @ P + process, max(np.abs(process).max(), np.abs(P @ Cs.T @ Cs @ P).max())),
    ):
        # Backward-stable solutions leave 1e-15..1e-8 of the size of the terms here (the latter on the
        # stiff FD model at full order, N = 80); the failures this guards against leave 1e-1..1.
        if np.abs(res).max() > 1e-6 * size:
            raise RuntimeError(f"the {name} Riccati solution of the {design.name} n={design.size} design is inaccurate "
                               f"(relative residual {np.abs(res).max() / size:.2g})")
    L_gain = np.asarray(L_scaled) / noise[None, :]
    Ac = A - B @ K - L_gain @ C
    label = f"{design.name} n={design.size}"
    system = ct.ss(Ac, L_gain, -K, np.zeros((3, C.shape[0])), inputs=list(names), outputs=list(ACTUATORS),
                   states=[f"xhat[{i}]" for i in range(Ac.shape[0])], name=f"lqr_observer_{design.name}_n{design.size}")

    def measurement(truth: PlantModel):
        """Output rows (p, 2 nq) on ``truth``: theta, r, w_L (and strains) from the positions, none from the rates."""
        rows = truth.measurement_rows(strain)[0]
        return np.hstack([rows, np.zeros_like(rows)])

    def actuation(truth: PlantModel):
        """Generalised-force columns (nq, 3) of ``tau``, ``u_m``, ``u_L`` on ``truth``."""
        return truth.input_columns(ACTUATORS)

    settings = {"observer_scale": observer_scale, "strain": strain}
    if getattr(design, "hankel_bound", None) is not None:  # a balanced truncation's a-priori error bound
        settings["hankel_bound"] = float(design.hankel_bound)
    return Controller(f"lqr_observer {label}", "lqr_observer", int(design.size), system, measurement, actuation,
                      design, settings)


def modal_pd(design: PlantModel, params: Params | None = None, *, damping: float = 0.2) -> Controller:
    """Collocated modal PD on n modes: modal filters sense what modal actuation drives.

    theta and r get the paper's PD gains kp1, kd1, kp2, kd2 (Table 3). For
    each design mode k, the modal filter q_k = (int rho phi_k w + M phi_k(L)
    w(L)) / m* (m* = rho L + M) is fed back as the modal force m* 2 zeta
    omega_k q_k_t, applied through the same weights (distributed piezo load
    rho phi_k plus the tip force M phi_k(L)): sensor and actuator are
    collocated, so the closed loop is passive on any truth.
    """
    params = design.params if params is None else params
    if not 0 < damping < 2:
        raise ValueError(f"damping must be in (0, 2), got {damping!r}")
    basis = modal.mode_basis(params.plant, design.size)
    m_star = basis.modal_mass
    omega = basis.frequencies()
    g = params.proposed
    n = design.size
    names = ("theta", "r") + tuple(f"q[{k}]" for k in range(1, n + 1))
    # y = (theta, r, q_1..q_n, theta_t, r_t, q_t...) -> u = (tau, u_m, f_1..f_n)
    Dk = np.zeros((2 + n, 2 * (2 + n)))
    Dk[0, 0], Dk[0, 2 + n] = -g.kp1, -g.kd1
    Dk[1, 1], Dk[1, 3 + n] = -g.kp2, -g.kd2
    for k in range(n):
        Dk[2 + k, 2 + n + 2 + k] = -2.0 * damping * omega[k] * m_star
    outputs = ("tau", "u_m") + tuple(f"f[{k}]" for k in range(1, n + 1))
    system = ct.ss(np.zeros((0, 0)), np.zeros((0, Dk.shape[1])), np.zeros((Dk.shape[0], 0)), Dk,
                   inputs=list(names) + [f"{s}_t" for s in names], outputs=list(outputs), name=f"modal_pd_n{n}")

    def measurement(truth: PlantModel):
        """Output rows (2 (2 + n), 2 nq) on ``truth``: theta, r and the modal filters q_k, positions then rates."""
        rows = np.zeros((2 + n, truth.nq))
        rows[0, 0] = rows[1, 1] = 1.0
        c = truth.mode_coordinates(basis)
        rows[2:, 2:] = (truth.ops.mass @ c[2:]).T / m_star
        return scipy.linalg.block_diag(rows, rows)  # positions and rates through the same filters

    def actuation(truth: PlantModel):
        """Generalised-force columns (nq, 2 + n) on ``truth``: tau, u_m and the modal forces' weights."""
        cols = np.zeros((truth.nq, 2 + n))
        cols[0, 0] = cols[1, 1] = 1.0
        c = truth.mode_coordinates(basis)
        cols[2:, 2:] = truth.ops.mass @ c[2:] / m_star
        return cols

    noise = np.array(list(_SENSOR_NOISE[:2]) + [_SENSOR_NOISE[2]] * n)
    return Controller(f"modal_pd n={n}", "modal_pd", n, system, measurement, actuation, design,
                      {"damping": damping}, input_scale=np.array(list(_INPUT_SCALE[:2]) + [_INPUT_SCALE[2]] * n),
                      measurement_noise=np.concatenate([noise, noise]))


# ------------------------------------------------------------------ evaluation


@dataclass(frozen=True)
class DesignEvaluation:
    """Measures of one truncation design on one truth.

    Attributes
    ----------
    spectral_abscissa_design, spectral_abscissa_truth : float
        max Re of the closed-loop eigenvalues on the design model and on the truth [1/s].
    eigenvalues_design, eigenvalues_truth : ndarray
        Closed-loop eigenvalues [1/s].
    residual_frequencies : ndarray
        Undamped frequencies of the truth's residual modes [rad/s].
    control_spillover, observation_spillover : ndarray
        Per residual mode, dimensionless, in mass-normalised modal
        coordinates (Balas' B_R, C_R): control = |phi_k^T B U| / (omega_k
        sqrt(2 E_ref)), the square root of the static modal energy under the
        reference inputs U (``Controller.input_scale``) over
        :data:`REFERENCE_ENERGY`; observation = the signal-to-noise ratio
        (``Controller.measurement_noise``) of the mode at energy E_ref,
        positions and rates together.
    h2_residual : float
        sqrt(zeta) times the open-loop H2 norm from the reference-scaled
        actuators to the residual modes' energy amplitudes omega eta /
        sqrt(2 E_ref), for light uniform modal damping zeta (independent of
        zeta, so it holds in the zeta -> 0 limit of the stability columns) [s^-1/2].
    residual_shift : float
        Largest distance from an open-loop residual eigenvalue +/- i omega_k
        to the nearest closed-loop eigenvalue on the truth, relative to omega_k.
    residual_min_damping : float
        Smallest damping ratio of the closed-loop truth eigenvalues at or above
        the first residual frequency (0.9 omega_{n+1}).
    """

    name: str
    kind: str
    design_modes: int
    truth_model: str
    truth_size: int
    spectral_abscissa_design: float
    spectral_abscissa_truth: float
    eigenvalues_design: np.ndarray
    eigenvalues_truth: np.ndarray
    residual_frequencies: np.ndarray
    control_spillover: np.ndarray
    observation_spillover: np.ndarray
    h2_residual: float
    residual_shift: float
    residual_min_damping: float
    settings: dict = field(default_factory=dict)
    truth_eta: float = 0.0
    truth_zeta: float = 0.0
    reduction: str | None = None

    @property
    def stable_design(self) -> bool:
        """Spectral abscissa on the design model within :func:`stability_tolerance` of 0 or below."""
        return self.spectral_abscissa_design <= stability_tolerance(self.eigenvalues_design)

    @property
    def stable_truth(self) -> bool:
        """Spectral abscissa on the truth within :func:`stability_tolerance` of 0 or below."""
        return self.spectral_abscissa_truth <= stability_tolerance(self.eigenvalues_truth)

    def as_dict(self, residual_listed: int = 10) -> dict:
        """JSON-ready measures (the first ``residual_listed`` residual modes listed)."""
        return {
            "name": self.name,
            "kind": self.kind,
            "design_modes": self.design_modes,
            "reduction": self.reduction,
            "realisation": None,
            "patches": None,
            "sample_rate": None,
            "truth": {"model": self.truth_model,
                      "intervals": self.truth_size if self.truth_model == "fd" else None,
                      "modes": self.truth_size if self.truth_model == "modal" else None,
                      "eta": self.truth_eta, "zeta": self.truth_zeta},
            "spectral_abscissa_design": self.spectral_abscissa_design,
            "spectral_abscissa_truth": self.spectral_abscissa_truth,
            "stable_design": self.stable_design,
            "stable_truth": self.stable_truth,
            "residual_min_damping": _finite_or_none(self.residual_min_damping),
            "residual_shift": _finite_or_none(self.residual_shift),
            "h2_residual": _finite_or_none(self.h2_residual),
            "control_spillover_max": float(np.max(self.control_spillover, initial=0.0)),
            "observation_spillover_max": float(np.max(self.observation_spillover, initial=0.0)),
            "control_spillover": [float(v) for v in self.control_spillover[:residual_listed]],
            "observation_spillover": [float(v) for v in self.observation_spillover[:residual_listed]],
            "residual_frequencies_rad_s": [float(v) for v in self.residual_frequencies[:residual_listed]],
            "settings": self.settings,
        }


def _finite_or_none(value):
    return float(value) if np.isfinite(value) else None


def _close_loop(controller: Controller, truth: PlantModel, *, stiffness=None, damping=None):
    """Closed-loop A matrix of a controller around a plant model."""
    so = truth.second_order
    K = so.stiffness if stiffness is None else stiffness
    D = so.damping if damping is None else damping
    A, B = _first_order(so.mass, D, K, controller.actuation(truth))
    C = controller.measurement(truth)
    sysc = controller.system
    Ak, Bk, Ck, Dk = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (sysc.A, sysc.B, sysc.C, sysc.D))
    nk = sysc.nstates
    n = A.shape[0]
    Acl = np.zeros((n + nk, n + nk))
    Acl[:n, :n] = A + B @ Dk @ C
    if nk:
        Acl[:n, n:] = B @ Ck
        Acl[n:, :n] = Bk @ C
        Acl[n:, n:] = Ak
    return Acl


def design_eigenvalues(controller: Controller, truth: PlantModel) -> np.ndarray:
    """Closed-loop eigenvalues [1/s] of a design around a truth (with the truth's damping)."""
    return np.linalg.eigvals(_close_loop(controller, truth))


def evaluate(controller: Controller, truth: PlantModel) -> DesignEvaluation:
    """Close a truncation design around a truth and measure its spillover.

    Parameters
    ----------
    controller : Controller
        From :func:`lqr_observer` or :func:`modal_pd`.
    truth : PlantModel
        The truth model (more modes than the design).
    """
    n = controller.design_modes
    if truth.size <= n and truth.model == "modal":
        raise ValueError(f"the truth must have more than the design's {n} modes, got {truth.size}")
    design = controller.design
    # A first-order design model (a balanced truncation, spillover.reduction) closes its own loop;
    # every measure on the truth below is the same whatever the design model.
    loop = design.closed_loop(controller) if hasattr(design, "closed_loop") else _close_loop(controller, design)
    eig_design = np.linalg.eigvals(loop)
    eig_truth = design_eigenvalues(controller, truth)
    residual = np.arange(2 + n, truth.nq)
    shapes = truth.shapes[:, residual]
    omega = truth.frequencies[residual]
    B = controller.actuation(truth)
    C = controller.measurement(truth)
    nq = truth.nq
    u_ref = np.ones(B.shape[1]) if controller.input_scale is None else controller.input_scale
    sigma = np.ones(C.shape[0]) if controller.measurement_noise is None else controller.measurement_noise
    # Dimensionless measures in mass-normalised modal coordinates eta_k (phi^T M phi = 1), with the
    # reference modal energy E_ref: a mode of energy E_ref has amplitude sqrt(2 E_ref)/omega_k.
    b_res = shapes.T @ (B * u_ref[None, :])  # modal forces of the reference inputs
    amp = np.sqrt(2.0 * REFERENCE_ENERGY)
    # Control: sqrt(static modal energy / E_ref) under the reference inputs, |b u| / (omega sqrt(2 E_ref)).
    control = np.linalg.norm(b_res, axis=1) / (omega * amp)
    # Observation: signal-to-noise of the mode at energy E_ref, positions (amplitude) and rates (omega x).
    Cs = C / sigma[:, None]
    observation = amp * np.hypot(np.linalg.norm(Cs[:, :nq] @ shapes, axis=0) / omega,
                                 np.linalg.norm(Cs[:, nq:] @ shapes, axis=0))
    # Each residual mode with light modal damping zeta, eta_tt + 2 zeta w eta_t + w^2 eta = b u, has
    # H2^2 = |b|^2 / (4 zeta w^3) to its coordinate; to the energy amplitude w eta / sqrt(2 E_ref):
    # |b|^2 / (8 E_ref zeta w). sqrt(zeta) H2 does not depend on zeta: the zeta -> 0 limit the stability
    # columns assume, with the same (light, uniform) damping assumption.
    h2 = float(np.sqrt(np.sum(np.linalg.norm(b_res, axis=1) ** 2 / (8.0 * REFERENCE_ENERGY * omega))))
    shift = 0.0
    for w_k in omega:
        shift = max(shift, np.min(np.abs(eig_truth - 1j * w_k)) / w_k)
    high = eig_truth[np.abs(eig_truth) >= 0.9 * omega[0]] if omega.size else np.array([])
    min_damping = float(np.min(damping_ratios(high))) if high.size else np.nan
    return DesignEvaluation(
        controller.name, controller.kind, n, truth.model, truth.size,
        float(np.max(eig_design.real)), float(np.max(eig_truth.real)), eig_design, eig_truth,
        omega, control, observation, h2, float(shift), min_damping, dict(controller.settings),
        truth.eta, truth.zeta, controller.reduction,
    )


# ------------------------------------------------------------------ the paper's control

#: Realisations of the distributed voltage (26) (model.md 8.3).
REALISATIONS = ("as_printed", "free_end", "collocated_patches")
#: Filters of the sensed field of the sampled law: none, or the modal (spatial) low-pass that keeps only
#: the clamped-link modes below the control bandwidth 2 pi f_s / 10 (the usual tenth of the sample rate).
SAMPLING_FILTERS = (None, "modal_lowpass")


@dataclass(frozen=True)
class PaperEvaluation:
    """The paper's control (Case 3 linearised) on an FD truth, in one realisation.

    Attributes
    ----------
    name : str
    variant : str
        ``distributed`` ((11) with v_xx, (13) with (38), as the simulator),
        ``patches`` (a realisation of the voltage through the piezo's weak
        form, distributed or on P patches) or ``sampled`` (zero-order hold).
    intervals : int
        N of the FD truth.
    patches : int or None
    sample_rate : float or None
        [Hz] for ``sampled``.
    eigenvalues : ndarray
        Continuous-time closed-loop eigenvalues [1/s] (for ``sampled``: the
        logarithms of the discrete eigenvalues divided by the period).
    spectral_abscissa : float [1/s]
    min_damping : float
        Smallest damping ratio over the flexible modes.
    spectral_radius : float or None
        ``sampled`` only: largest |eigenvalue| of the discrete closed loop.
    realisation : str
        One of :data:`REALISATIONS`.
    filter : str or None
        ``sampled`` only: one of :data:`SAMPLING_FILTERS`.
    truth_eta, truth_zeta : float
        The truth's structural damping [s], [-].
    """

    name: str
    variant: str
    intervals: int
    patches: int | None
    sample_rate: float | None
    eigenvalues: np.ndarray
    spectral_abscissa: float
    min_damping: float
    spectral_radius: float | None = None
    realisation: str = "free_end"
    filter: str | None = None
    truth_eta: float = 0.0
    truth_zeta: float = 0.0

    @property
    def stable(self) -> bool:
        """The spectral abscissa is at most the eigenvalues' :func:`stability_tolerance` [1/s]."""
        return self.spectral_abscissa <= stability_tolerance(self.eigenvalues)

    def as_dict(self) -> dict:
        """JSON-ready measures, keyed as :meth:`DesignEvaluation.as_dict` where shared (design-only ones None)."""
        kind = "paper" if self.variant == "distributed" else f"paper_{self.variant}"
        return {
            "name": self.name,
            "kind": kind,
            "design_modes": None,
            "reduction": None,
            "realisation": self.realisation,
            "patches": self.patches,
            "sample_rate": self.sample_rate,
            "sample_rate_hz": self.sample_rate,
            "filter": self.filter,
            "truth": {"model": "fd", "intervals": self.intervals, "modes": None,
                      "eta": self.truth_eta, "zeta": self.truth_zeta},
            "spectral_abscissa_design": None,
            "spectral_abscissa_truth": self.spectral_abscissa,
            "stable_truth": self.stable,
            "min_damping": _finite_or_none(self.min_damping),
            "spectral_radius": self.spectral_radius,
        }


#: Relative rounding level of a closed loop's eigenvalues: a loop counts as stable when its spectral
#: abscissa is at most STABILITY_RTOL times its largest |eigenvalue| (see :func:`stability_tolerance`).
STABILITY_RTOL = 1e-10


def stability_tolerance(eigenvalues) -> float:
    """Largest spectral abscissa [1/s] still counted as stable (rounding of marginal modes).

    A backward-stable eigensolver returns the eigenvalues of A + E with
    ||E|| ~ eps ||A||; an undamped (marginal) mode s = i omega then moves by
    up to about eps ||A|| kappa, with ||A|| ~ max|s|^2 / max|s| = max|s| in
    the first-order form and kappa the eigenvector conditioning (measured
    up to ~1e4 for these loops). eps kappa ~ 2e-12, so 1e-10 max|s| bounds
    the rounding with margin: at N = 320 (max|s| ~ 1.4e6 rad/s) it is
    1.4e-4 1/s, while every genuine growth rate of the study is above
    1e-3 1/s (checked by the study: :attr:`SpilloverVerdicts`). The
    rigid-body modes are controlled in every loop, so no eigenvalue is
    structurally at 0.
    """
    s = np.asarray(eigenvalues)
    s = s[np.isfinite(s)]
    return STABILITY_RTOL * float(np.max(np.abs(s), initial=1.0))


def _flexible_min_damping(eigenvalues, floor: float = 1.0) -> float:
    s = eigenvalues[np.abs(eigenvalues) > floor]
    return float(np.min(damping_ratios(s))) if s.size else np.nan


def _fd_truth(truth, intervals, params) -> PlantModel:
    if truth is not None:
        if truth.model != "fd":
            raise ValueError(f"the paper's law needs an FD truth, got a {truth.model!r} model")
        return truth
    params = paper() if params is None else params
    return plant_model("fd", intervals, params)


def _rigid_and_tip_feedback(params: Params, so: models.SecondOrderModel, ops) -> tuple[np.ndarray, np.ndarray]:
    """Stiffness and damping of (23)-(25) linearised (Pi -> -2 lambda_inf e) on theta, r, w_L.

    Starts from the plant's K and D (EI_eff and the link's structural damping).
    """
    g = params.proposed
    perf = params.performance
    K = so.stiffness.copy()
    D = so.damping.copy()
    K[0, 0] += g.kp1 + 2 * perf.lambda1_inf
    D[0, 0] += g.kd1
    K[1, 1] += g.kp2 + 2 * perf.lambda2_inf
    D[1, 1] += g.kd2
    tip = np.outer(ops.tip, ops.tip)
    K[2:, 2:] += (g.kp3 + 2 * perf.lambda3_inf) * tip
    D[2:, 2:] += g.kd3 * tip
    return K, D


def paper_on_truth(intervals: int | None = None, params: Params | None = None, *,
                   truth: PlantModel | None = None) -> PaperEvaluation:
    """Case 3 linearised at t -> infinity on the FD truth with N intervals, as simulated.

    (11) with v_xx of (26) and (13) with (38): EI restored, the distributed
    spring kp4 and damper kd4; the truth's structural damping added.
    """
    truth = _fd_truth(truth, intervals, params)
    params = truth.params
    A = models.state_space("proposed", "fd", params, intervals=truth.size).A
    eig = np.linalg.eigvals(A)
    return PaperEvaluation(f"paper N={truth.size}", "distributed", truth.size, None, None, eig,
                           float(np.max(eig.real)), _flexible_min_damping(eig), realisation="free_end",
                           truth_eta=truth.eta, truth_zeta=truth.zeta)


def _patch_operators(grid: fd.Grid, patches: int):
    """Averaging (P, N+1) and spreading (N+1, P) matrices of P equal patches on the grid points."""
    n = grid.intervals
    if n % patches:
        raise ValueError(f"patches = {patches} must divide intervals = {n}")
    per = n // patches
    average = np.zeros((patches, n + 1))
    spread = np.zeros((n + 1, patches))
    for p in range(patches):
        lo, hi = p * per, (p + 1) * per
        w = np.full(per + 1, grid.dx)
        w[0] = w[-1] = grid.dx / 2
        average[p, lo : hi + 1] = w / (per * grid.dx)
        spread[lo : hi + 1, p] = 1.0
        if p > 0:
            spread[lo, p] = spread[lo, p - 1] = 0.5  # a node shared by two patches
    return average, spread


def double_integral_matrix(grid: fd.Grid, origin: str) -> np.ndarray:
    """(N+1, N): V = II w at the grid points, a discrete double integral of the nodal w_1..w_N.

    V is the solution of the central second difference (V_{i+1} - 2 V_i +
    V_{i-1}) / dx^2 = w_i started from one end with the Taylor values of
    V(end) = V_x(end) = 0, V_xx = w:

    ``origin="clamp"`` (the double integrals of (26) as printed, from x = 0)
        V_0 = 0, V_1 = dx^2 w_0 / 2 = 0, then forward;
    ``origin="free_end"`` (int_x^L int_chi^L)
        V_N = 0, V_{N-1} = dx^2 w_N / 2, then backward.

    Second-order accurate for smooth w (the trapezoidal double integral is
    another such rule); the free-end one is also what the piezo's discrete
    weak form needs to act like the paper's (11) and (13) with (38), which
    ``tests/test_spillover.py`` checks.
    """
    n = grid.intervals
    h2 = grid.dx**2
    wfull = np.zeros((n + 1, n))  # w at grid points 0..N per unit w_1..w_N
    wfull[1:] = np.eye(n)
    V = np.zeros((n + 1, n))
    if origin == "clamp":
        V[1] = 0.5 * h2 * wfull[0]
        for i in range(1, n):
            V[i + 1] = 2 * V[i] - V[i - 1] + h2 * wfull[i]
    elif origin == "free_end":
        V[n - 1] = 0.5 * h2 * wfull[n]
        for i in range(n - 1, 0, -1):
            V[i - 1] = 2 * V[i] - V[i + 1] + h2 * wfull[i]
    else:
        raise ValueError(f"origin must be 'clamp' or 'free_end', got {origin!r}")
    return V


def _check_patches(patches):
    if patches is None:
        return None
    if isinstance(patches, bool) or not isinstance(patches, (int, np.integer)) or patches < 1:
        raise ValueError(f"patches must be a positive integer, got {patches!r}")
    return int(patches)


def collocated_rate_time(params: Params) -> float:
    """T_d [s] of the collocated patch law, v_p = c2 (kbar_p + T_d kbar_p_t).

    Chosen so that, on the first clamped mode (wavenumber beta_1), the
    curvature-rate feedback (h_L^2/beta_L) T_d int phi''^2 equals the paper's
    distributed damper kd4 int phi^2 in the limit of many patches, i.e.
    T_d = kd4 / ((h_L^2/beta_L) beta_1^4) (int phi''^2 = beta^4 int phi^2 for
    a sinusoid-dominated shape).
    """
    from vfm_analysis.model.physics import frequency_roots

    pl = params.plant
    beta1 = frequency_roots(pl.M / (pl.rho * pl.L), 1)[0] / pl.L
    return params.proposed.kd4 / ((pl.h_L**2 / pl.beta_L) * beta1**4)


def realisation_matrices(truth: PlantModel, realisation: str, patches: int | None = None):
    """Closed-loop (M, D, K) of the paper's law in a realisation of its voltage, on an FD truth.

    The voltage v(x, t) acts through the piezo's weak form: generalised
    forces -(b h_L/beta_L) int v delta(w_xx) dx, discretely
    -(b h_L/beta_L) D^T diag(nuc) v at the grid points (the scheme's own
    curvature rows and weights), which with (23)-(25) linearised gives the
    closed loop. Gravity is fed forward (it cancels) and left out.

    ``as_printed`` / ``free_end``
        v = c2 w_xx + kp4 c1 II[w] + kd4 c1 II[w_t] with the double integrals
        from x = 0 (as printed) or from the free end
        (:func:`double_integral_matrix`); ``patches=P`` makes v uniform on P
        equal patches, equal to the patch average.
    ``collocated_patches``
        P patches, each with v_p = c2 (kbar_p + T_d kbar_p_t) from its own
        mean curvature kbar_p (:func:`collocated_rate_time`): sensor and
        actuator share the patch, the loop is passive.
    """
    if realisation not in REALISATIONS:
        raise ValueError(f"unknown realisation {realisation!r}; allowed: {', '.join(REALISATIONS)}")
    patches = _check_patches(patches)
    if realisation == "collocated_patches" and patches is None:
        raise ValueError("the collocated_patches realisation needs a number of patches")
    params = truth.params
    pl = params.plant
    g = params.proposed
    grid = fd.Grid.make(pl, truth.size)
    so = truth.second_order
    K, D = _rigid_and_tip_feedback(params, so, truth.ops)
    curv = fd.curvature_matrix(grid.intervals, grid.dx)
    nuc = np.full(grid.intervals + 1, grid.dx)
    nuc[0] = nuc[-1] = grid.dx / 2
    if patches is None:
        shape = np.eye(grid.intervals + 1)
    else:
        average, spread = _patch_operators(grid, patches)
        shape = spread @ average
    act = pl.piezo_gain * curv.T @ (nuc[:, None] * shape)  # force = -act @ v_grid
    if realisation == "collocated_patches":
        Td = collocated_rate_time(params)
        K[2:, 2:] += pl.c2 * act @ curv
        D[2:, 2:] += pl.c2 * Td * act @ curv
    else:
        II = double_integral_matrix(grid, "clamp" if realisation == "as_printed" else "free_end")
        K[2:, 2:] += act @ (g.kp4 * pl.c1 * II + pl.c2 * curv)
        D[2:, 2:] += act @ (g.kd4 * pl.c1 * II)
    return so.mass, D, K


def realisation_eigenvalues(truth: PlantModel, realisation: str, patches: int | None = None) -> np.ndarray:
    """Closed-loop eigenvalues [1/s] of :func:`realisation_matrices`."""
    M, D, K = realisation_matrices(truth, realisation, patches)
    A, _ = _first_order(M, D, K, np.zeros((M.shape[0], 1)))
    return np.linalg.eigvals(A)


def paper_patches(intervals: int | None = None, patches: int | None = None, params: Params | None = None, *,
                  realisation: str = "as_printed", truth: PlantModel | None = None) -> PaperEvaluation:
    """The paper's law in a realisation of its voltage (:func:`realisation_matrices`) on an FD truth.

    ``patches=None`` applies the distributed v(x, t) point by point through
    the weak form; with ``realisation="free_end"`` that is the paper's
    closed loop (11), (13), (38) exactly, with ``"as_printed"`` it leaves
    the moment v(L) and the force v_x(L) - c2 w_xxx(L) at the free end
    (model.md 8.3).
    """
    truth = _fd_truth(truth, intervals, params)
    eig = realisation_eigenvalues(truth, realisation, patches)
    where = "distributed" if patches is None else f"{patches} patches"
    label = {"as_printed": "(26) as printed", "free_end": "(26) from the free end",
             "collocated_patches": "collocated patch law"}[realisation]
    return PaperEvaluation(f"paper {label}, {where}, N={truth.size}", "patches", truth.size, patches, None, eig,
                           float(np.max(eig.real)), _flexible_min_damping(eig), realisation=realisation,
                           truth_eta=truth.eta, truth_zeta=truth.zeta)


def sampled_closed_loop(truth: PlantModel, period: float, *, passive_piezo: bool = False,
                        filter_cutoff_rad_s: float | None = None,
                        discretisation: str = "van_loan") -> tuple[np.ndarray, int | None]:
    """The one-period map of the free-end law with w sampled every ``period`` [s], w_t by backward
    differences and the voltage held, on an FD truth; and the modes the filter keeps (None: no filter).

    The state is (x_k, w_{k-1}); the held link forces are
    F_k = -nu (kp4 w_k + kd4 (w_k - w_{k-1})/T) - (h_L^2/beta_L) Khat w_k (exactly (26) with (38)
    through the weak form, see :func:`realisation_matrices`); with ``passive_piezo`` the last term,
    c2 w_xx, is supplied by the layer itself (open electrodes or a charge drive), continuous in the
    plant's stiffness, and only the kp4, kd4 parts are held. ``filter_cutoff_rad_s`` projects the
    sensed field on the clamped-link modes below that frequency. Phi = e^{AT} and
    Gamma = int_0^T e^{As} ds B by Van Loan's block exponential; ``discretisation="inverse"``
    instead takes Gamma = (Phi - I) A^-1 B with A^-1 B = (-K^-1 B_f, 0) (K is invertible: the rigid
    and tip feedback), an exponential of the plant's order only, about three times cheaper at
    N = 320 and equal to rounding (the critical-damping search's decisions away from the margin).
    """
    if discretisation not in ("van_loan", "inverse"):
        raise ValueError(f"discretisation must be 'van_loan' or 'inverse', got {discretisation!r}")
    params = truth.params
    pl = params.plant
    g = params.proposed
    T = period
    so = truth.second_order
    ops = truth.ops
    K, D = _rigid_and_tip_feedback(params, so, ops)
    piezo = (pl.h_L**2 / pl.beta_L) * ops.bending  # the c2 w_xx part through the weak form
    if passive_piezo:
        K = K.copy()
        K[2:, 2:] += piezo
    nq = so.mass.shape[0]
    n = truth.size
    Bf = np.zeros((nq, n))  # held generalised forces on the link nodes
    Bf[2:] = np.eye(n)
    A, B = _first_order(so.mass, D, K, Bf)
    nx = A.shape[0]
    if discretisation == "van_loan":
        block = np.zeros((nx + n, nx + n))
        block[:nx, :nx] = A * T
        block[:nx, nx:] = B * T
        E = scipy.linalg.expm(block)
        Phi, Gamma = E[:nx, :nx], E[:nx, nx:]
    else:
        Phi = scipy.linalg.expm(A * T)
        inverse_B = np.zeros((nx, n))
        inverse_B[:nq] = -np.linalg.solve(K, Bf)
        Gamma = (Phi - np.eye(nx)) @ inverse_B
    nu = np.diag(ops.overlap)
    Fw = -np.diag(nu) * (g.kp4 + g.kd4 / T)
    if not passive_piezo:
        Fw = Fw - piezo
    Fprev = np.diag(nu) * (g.kd4 / T)
    kept = None
    if filter_cutoff_rad_s is not None:
        omega2, phi = scipy.linalg.eigh(pl.EI_eff * ops.bending, ops.mass)
        keep = phi[:, np.sqrt(np.clip(omega2, 0, None)) < filter_cutoff_rad_s]
        W = keep @ keep.T @ ops.mass
        Fw, Fprev = Fw @ W, Fprev @ W
        kept = int(keep.shape[1])
    Sel = np.zeros((n, nx))
    Sel[:, 2 : 2 + n] = np.eye(n)
    Acl = np.zeros((nx + n, nx + n))
    Acl[:nx, :nx] = Phi + Gamma @ Fw @ Sel
    Acl[:nx, nx:] = Gamma @ Fprev
    Acl[nx:, :nx] = Sel
    return Acl, kept


def sampled_eigenvalues(truth: PlantModel, sample_rate: float, filter: str | None = None
                        ) -> tuple[np.ndarray, float]:
    """(s [1/s], spectral radius) of the sampled free-end law on an FD truth; see :func:`paper_sampled`."""
    if not np.isfinite(sample_rate) or sample_rate <= 0:
        raise ValueError(f"sample_rate must be positive, got {sample_rate!r}")
    if filter not in SAMPLING_FILTERS:
        raise ValueError(f"unknown filter {filter!r}; allowed: {', '.join(map(str, SAMPLING_FILTERS))}")
    cutoff = 2 * np.pi * sample_rate / 10 if filter == "modal_lowpass" else None
    Acl, _ = sampled_closed_loop(truth, 1.0 / sample_rate, filter_cutoff_rad_s=cutoff)
    T = 1.0 / sample_rate
    z = np.linalg.eigvals(Acl)
    radius = float(np.max(np.abs(z)))
    z = z[np.abs(z) > 1e-300]
    return np.log(z.astype(complex)) / T, radius


def paper_sampled(intervals: int | None = None, sample_rate: float = 1e4, params: Params | None = None, *,
                  filter: str | None = None, truth: PlantModel | None = None) -> PaperEvaluation:
    """The free-end realisation with w sampled, w_t by backward differences and the voltage held.

    theta, r, w_L and their rates are measured directly (Remark 1: encoder,
    tachometer, laser and speed sensors) and fed back continuously. The
    distributed voltage is computed every T = 1/sample_rate from the
    sampled w(x, t_k): w_xx and w_xxx(L) by the spatial differences of the
    scheme, w_t by (w_k - w_{k-1}) / T, and held over the period (zero-order
    hold); ``filter="modal_lowpass"`` first projects the sensed field on the
    clamped-link modes below 2 pi f_s / 10 (a spatial anti-aliasing filter:
    the modes above are neither sensed nor driven). The
    closed loop is exact in discrete time: x_{k+1} = Phi x_k + Gamma F_k
    with the previous sample as an extra state.
    """
    truth = _fd_truth(truth, intervals, params)
    s, radius = sampled_eigenvalues(truth, sample_rate, filter)
    tag = "" if filter is None else f", {filter}"
    return PaperEvaluation(f"paper sampled {sample_rate:g} Hz{tag} N={truth.size}", "sampled", truth.size, None,
                           float(sample_rate), s, float(np.max(s.real)), _flexible_min_damping(s), radius,
                           realisation="free_end", filter=filter, truth_eta=truth.eta, truth_zeta=truth.zeta)
