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
``control.StateSpace`` objects with named signals, built on the design
model; :func:`evaluate` closes them around a truth and returns the
:class:`DesignEvaluation` measures. The paper's control is evaluated by
:func:`paper_on_truth` (as the simulator implements it), by
:func:`paper_patches` (voltage uniform on P piezo patches) and by
:func:`paper_sampled` (w_t by backward differences of samples, voltage held).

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

from dataclasses import dataclass, field

import control as ct
import numpy as np
import scipy.linalg

from vfm_analysis.model import fd
from vfm_analysis.linear import models as linear
from vfm_analysis.linear import modal
from vfm_analysis.linear.analysis import spectral_abscissa  # noqa: F401 (one definition: of eigenvalues)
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
    "damping_ratios",
    "spectral_abscissa",
]

#: Point actuators of the truncation designs.
ACTUATORS = ("tau", "u_m", "u_L")
#: Points (as fractions of L) of the strain gauges used by the observer designs.
STRAIN_POINTS = (0.25, 0.5)
#: Modal damping assumed only to make the open-loop H2 norm of the residual modes finite.
REFERENCE_DAMPING = 0.01
# Energy [J] weighted like the tracking errors in the LQR cost.
_ENERGY_SCALE = 1e-6
# Sensor noise of theta [rad], r [m], w_L [m] and strain [1/m] assumed by the Kalman observer.
_SENSOR_NOISE = (1e-3, 1e-3, 1e-4)
_STRAIN_NOISE = 1e-3
# Rates [rad/s, m/s] of theta and r weighted like the errors.
_RIGID_RATE = 1.0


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
    second_order : linear.SecondOrderModel
        The ``plant`` configuration (gravity fed forward, EI_eff, no feedback).
    ops : linear.LinkOperators
        The link's operators in this model's coordinates.
    frequencies : ndarray (nq,)
        Undamped natural frequencies [rad/s], the first two (rigid) zero.
    shapes : ndarray (nq, nq)
        Mass-normalised mode shapes in the coordinates (columns).
    strain_rows : ndarray (len(STRAIN_POINTS), nq)
        w_xx at the strain-gauge points [1/m] per unit coordinate.
    """

    model: str
    size: int
    second_order: linear.SecondOrderModel
    ops: linear.LinkOperators
    frequencies: np.ndarray
    shapes: np.ndarray
    strain_rows: np.ndarray
    params: Params = field(repr=False)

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


def plant_model(model: str, size: int, params: Params | None = None) -> PlantModel:
    """The free plant (``linear`` configuration ``plant``) with its modes and strain sensors.

    Parameters
    ----------
    model : {"fd", "modal"}
    size : int
        Intervals N (FD) or modes n (modal).
    params : Params, optional
    """
    params = paper() if params is None else params
    if model == "fd":
        so = linear.second_order("plant", "fd", params, intervals=size)
        ops = linear.fd_operators(params.plant, size)
    elif model == "modal":
        so = linear.second_order("plant", "modal", params, modes=size)
        ops = linear.modal_operators(params.plant, size)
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
    return PlantModel(model, int(size), so, ops, np.sqrt(omega2[order]), shapes[:, order], strain, params)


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
    """

    name: str
    kind: str
    design_modes: int
    system: ct.StateSpace
    measurement: object
    actuation: object
    design: PlantModel
    settings: dict = field(default_factory=dict)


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
    R = np.diag([1 / 10.0**2, 1 / 40.0**2, 1 / 1.0**2])
    K, _, _ = ct.lqr(A, B, Q, R)
    noise = np.array(list(_SENSOR_NOISE) + ([_STRAIN_NOISE] * len(STRAIN_POINTS) if strain else []))
    # Outputs scaled to unit noise keep the Riccati equation well conditioned.
    process = observer_scale * B @ B.T
    L_scaled, _, _ = ct.lqe(A, np.eye(A.shape[0]), C / noise[:, None], 0.5 * (process + process.T),
                            np.eye(noise.size))
    L_gain = np.asarray(L_scaled) / noise[None, :]
    K = np.asarray(K)
    Ac = A - B @ K - L_gain @ C
    system = ct.ss(Ac, L_gain, -K, np.zeros((3, C.shape[0])), inputs=list(names), outputs=list(ACTUATORS),
                   states=[f"xhat[{i}]" for i in range(Ac.shape[0])], name=f"lqr_observer_n{design.size}")

    def measurement(truth: PlantModel):
        rows = truth.measurement_rows(strain)[0]
        return np.hstack([rows, np.zeros_like(rows)])

    def actuation(truth: PlantModel):
        return truth.input_columns(ACTUATORS)

    return Controller(f"lqr_observer n={design.size}", "lqr_observer", design.size, system, measurement,
                      actuation, design, {"observer_scale": observer_scale, "strain": strain})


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
        rows = np.zeros((2 + n, truth.nq))
        rows[0, 0] = rows[1, 1] = 1.0
        c = truth.mode_coordinates(basis)
        rows[2:, 2:] = (truth.ops.mass @ c[2:]).T / m_star
        return scipy.linalg.block_diag(rows, rows)  # positions and rates through the same filters

    def actuation(truth: PlantModel):
        cols = np.zeros((truth.nq, 2 + n))
        cols[0, 0] = cols[1, 1] = 1.0
        c = truth.mode_coordinates(basis)
        cols[2:, 2:] = truth.ops.mass @ c[2:] / m_star
        return cols

    return Controller(f"modal_pd n={n}", "modal_pd", n, system, measurement, actuation, design,
                      {"damping": damping})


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
        Per residual mode: ||phi_k^T B|| over the controller's actuators and
        ||C phi_k|| over its position (and rate) measurements (Balas' B_R, C_R).
    h2_residual : float
        H2 norm from the actuators to the residual modal coordinates, open
        loop, with the reference damping :data:`REFERENCE_DAMPING` [m/N...].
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

    @property
    def stable_design(self) -> bool:
        return self.spectral_abscissa_design < 0

    @property
    def stable_truth(self) -> bool:
        return self.spectral_abscissa_truth < 0

    def as_dict(self, residual_listed: int = 10) -> dict:
        """JSON-ready measures (the first ``residual_listed`` residual modes listed)."""
        return {
            "name": self.name,
            "kind": self.kind,
            "design_modes": self.design_modes,
            "patches": None,
            "truth": {"model": self.truth_model,
                      "intervals": self.truth_size if self.truth_model == "fd" else None,
                      "modes": self.truth_size if self.truth_model == "modal" else None},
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
    eig_design = np.linalg.eigvals(_close_loop(controller, controller.design))
    eig_truth = np.linalg.eigvals(_close_loop(controller, truth))
    residual = np.arange(2 + n, truth.nq)
    shapes = truth.shapes[:, residual]
    omega = truth.frequencies[residual]
    B = controller.actuation(truth)
    C = controller.measurement(truth)
    nq = truth.nq
    b_res = shapes.T @ B  # modal inputs of the residual modes
    control = np.linalg.norm(b_res, axis=1)
    # A mode seen through position rows (amplitude 1) and rate rows (amplitude omega).
    observation = np.hypot(np.linalg.norm(C[:, :nq] @ shapes, axis=0),
                           omega * np.linalg.norm(C[:, nq:] @ shapes, axis=0))
    # Each residual mode, eta_tt + 2 z w eta_t + w^2 eta = b u, has H2^2 = |b|^2 / (4 z w^3).
    h2 = float(np.sqrt(np.sum(control**2 / (4 * REFERENCE_DAMPING * omega**3)))) if omega.size else 0.0
    shift = 0.0
    for w_k in omega:
        shift = max(shift, np.min(np.abs(eig_truth - 1j * w_k)) / w_k)
    high = eig_truth[np.abs(eig_truth) >= 0.9 * omega[0]] if omega.size else np.array([])
    min_damping = float(np.min(damping_ratios(high))) if high.size else np.nan
    return DesignEvaluation(
        controller.name, controller.kind, n, truth.model, truth.size,
        float(np.max(eig_design.real)), float(np.max(eig_truth.real)), eig_design, eig_truth,
        omega, control, observation, h2, float(shift), min_damping, dict(controller.settings),
    )


# ------------------------------------------------------------------ the paper's control


@dataclass(frozen=True)
class PaperEvaluation:
    """The paper's control (Case 3 linearised) on a truth, in one actuation variant.

    Attributes
    ----------
    name : str
    variant : str
        ``distributed`` (as the simulator: (11) with v_xx, (13) with (38)),
        ``patches`` (P uniform patches) or ``sampled`` (backward differences,
        zero-order hold).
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

    @property
    def stable(self) -> bool:
        return self.spectral_abscissa < 0

    def as_dict(self) -> dict:
        kind = "paper" if self.variant == "distributed" else f"paper_{self.variant}"
        return {
            "name": self.name,
            "kind": kind,
            "design_modes": None,
            "patches": self.patches,
            "sample_rate_hz": self.sample_rate,
            "truth": {"model": "fd", "intervals": self.intervals, "modes": None},
            "spectral_abscissa_design": None,
            "spectral_abscissa_truth": self.spectral_abscissa,
            "stable_truth": self.stable,
            "min_damping": _finite_or_none(self.min_damping),
            "spectral_radius": self.spectral_radius,
        }


def _flexible_min_damping(eigenvalues, floor: float = 1.0) -> float:
    s = eigenvalues[np.abs(eigenvalues) > floor]
    return float(np.min(damping_ratios(s))) if s.size else np.nan


def paper_on_truth(intervals: int, params: Params | None = None) -> PaperEvaluation:
    """Case 3 linearised at t -> infinity on the FD truth with N intervals, as simulated."""
    params = paper() if params is None else params
    A = linear.state_space("proposed", "fd", params, intervals=intervals).A
    eig = np.linalg.eigvals(A)
    return PaperEvaluation(f"paper N={intervals}", "distributed", intervals, None, None, eig,
                           float(np.max(eig.real)), _flexible_min_damping(eig))


def _rigid_and_tip_feedback(params: Params, so: linear.SecondOrderModel, ops) -> tuple[np.ndarray, np.ndarray]:
    """Stiffness and damping of (23)-(25) linearised (Pi -> -2 lambda_inf e) on theta, r, w_L."""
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


def _double_integral_matrix(grid: fd.Grid) -> np.ndarray:
    """II: int_0^x int_0^chi w at the grid points per unit w_1..w_N (trapezoidal, as observables)."""
    from vfm_analysis.simulation.observables import double_integral

    n = grid.intervals
    eye = np.zeros((n, n + 1))
    eye[:, 1:] = np.eye(n)
    return double_integral(eye, grid.x).T


def paper_patches(intervals: int, patches: int | None, params: Params | None = None) -> PaperEvaluation:
    """The paper's law with the voltage uniform on P equal piezo patches.

    Each patch carries the average over the patch of v(x, t) of (26) without
    its gravity term (gravity is fed forward): kp4 c1 II[w] + kd4 c1 II[w_t]
    + c2 w_xx. A piecewise-constant voltage acts through the piezo's weak
    form, the generalised force -(b h_L/beta_L) int v delta(w_xx) dx (moment
    pairs at the patch ends); v_x(L) = 0 inside the last patch, so (38) is
    not available and the link keeps EI_eff. ``patches=None`` applies v(x, t)
    of (26) point by point through the same weak form (a distributed voltage
    that is not required to vanish at L, as the paper's (11), (13) implicitly
    require; model.md 8.3).
    """
    params = paper() if params is None else params
    pl = params.plant
    g = params.proposed
    grid = fd.Grid.make(pl, intervals)
    so = linear.second_order("plant", "fd", params, intervals=intervals)
    ops = linear.fd_operators(pl, intervals)
    K, D = _rigid_and_tip_feedback(params, so, ops)
    curv = fd.curvature_matrix(grid.intervals, grid.dx)
    nuc = np.full(grid.intervals + 1, grid.dx)
    nuc[0] = nuc[-1] = grid.dx / 2
    II = _double_integral_matrix(grid)
    if patches is None:
        shape = np.eye(grid.intervals + 1)
    else:
        if isinstance(patches, bool) or not isinstance(patches, (int, np.integer)) or patches < 1:
            raise ValueError(f"patches must be a positive integer, got {patches!r}")
        average, spread = _patch_operators(grid, int(patches))
        shape = spread @ average
    # Generalised force -pg curv^T diag(nuc) shape v_grid.
    act = pl.piezo_gain * curv.T @ (nuc[:, None] * shape)
    K[2:, 2:] += act @ (g.kp4 * pl.c1 * II + pl.c2 * curv)
    D[2:, 2:] += act @ (g.kd4 * pl.c1 * II)
    A, _ = _first_order(so.mass, D, K, np.zeros((so.mass.shape[0], 1)))
    eig = np.linalg.eigvals(A)
    label = "distributed (26), weak form" if patches is None else f"{patches} patches"
    return PaperEvaluation(f"paper {label} N={intervals}", "patches", intervals, patches, None, eig,
                           float(np.max(eig.real)), _flexible_min_damping(eig))


def paper_sampled(intervals: int, sample_rate: float, params: Params | None = None) -> PaperEvaluation:
    """The paper's law with w_t by backward differences of samples and the voltage held.

    theta, r, w_L and their rates are measured directly (Remark 1: encoder,
    tachometer, laser and speed sensors) and fed back continuously. The
    distributed voltage is computed every T = 1/sample_rate from the
    sampled w(x, t_k): w_xx and w_xxx(L) by the spatial differences of the
    scheme, w_t by (w_k - w_{k-1}) / T, and held over the period (zero-order
    hold). The closed loop is exact in discrete time: x_{k+1} = Phi x_k +
    Gamma F_k with the previous sample as an extra state.
    """
    params = paper() if params is None else params
    if not np.isfinite(sample_rate) or sample_rate <= 0:
        raise ValueError(f"sample_rate must be positive, got {sample_rate!r}")
    pl = params.plant
    g = params.proposed
    T = 1.0 / sample_rate
    so = linear.second_order("plant", "fd", params, intervals=intervals)
    ops = linear.fd_operators(pl, intervals)
    K, D = _rigid_and_tip_feedback(params, so, ops)
    nq = so.mass.shape[0]
    n = intervals
    # Held generalised forces on the link nodes.
    Bf = np.zeros((nq, n))
    Bf[2:] = np.eye(n)
    A, B = _first_order(so.mass, D, K, Bf)
    nx = A.shape[0]
    # Van Loan: Phi = e^{AT}, Gamma = int_0^T e^{As} ds B.
    block = np.zeros((nx + n, nx + n))
    block[:nx, :nx] = A * T
    block[:nx, nx:] = B * T
    E = scipy.linalg.expm(block)
    Phi, Gamma = E[:nx, :nx], E[:nx, nx:]
    # F_k = -nu (kp4 w_k + kd4 (w_k - w_{k-1})/T) - (h^2/beta) Khat w_k  (the simulator's (26) with (38)).
    nu = np.diag(ops.overlap)
    Fw = -np.diag(nu) * (g.kp4 + g.kd4 / T) - (pl.h_L**2 / pl.beta_L) * ops.bending
    Fprev = np.diag(nu) * (g.kd4 / T)
    Sel = np.zeros((n, nx))
    Sel[:, 2 : 2 + n] = np.eye(n)
    Acl = np.zeros((nx + n, nx + n))
    Acl[:nx, :nx] = Phi + Gamma @ Fw @ Sel
    Acl[:nx, nx:] = Gamma @ Fprev
    Acl[nx:, :nx] = Sel
    z = np.linalg.eigvals(Acl)
    z = z[np.abs(z) > 1e-300]
    s = np.log(z.astype(complex)) / T
    radius = float(np.max(np.abs(z)))
    return PaperEvaluation(f"paper sampled {sample_rate:g} Hz N={intervals}", "sampled", intervals, None,
                           float(sample_rate), s, float(np.max(s.real)), _flexible_min_damping(s), radius)
