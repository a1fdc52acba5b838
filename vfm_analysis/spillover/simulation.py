"""Truncation designs in the nonlinear simulator, and the residual-mode energy.

A :class:`~vfm_analysis.spillover.models.Controller` (designed on an n-mode model
about the set point) drives the nonlinear FD model of the simulator through
the set-point manoeuvre of the paper (from rest at theta = r = 0 to
theta_d, r_d), with the gravity feed-forward of (23)-(26). The link's
energy is split over the clamped-link modes of the FD grid (mass-normalised
generalised eigenvectors of EI_eff Khat and the node masses); the share
carried by the modes beyond the design's n is the time-domain measure of
spillover.

The time stepping is the simulator's generic path (the compiled plant, the
controller called per RK4 stage; :class:`SpilloverController` wraps a
design as a controller object).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from vfm_analysis.controllers.base import Controller as ControllerBase
from vfm_analysis.model import fd
from vfm_analysis.model.params import Params, paper
from vfm_analysis.simulation.simulate import default_dt, simulate
from vfm_analysis.spillover.models import Controller, PlantModel, plant_model

__all__ = ["ResidualEnergy", "clamped_modes", "residual_energy", "SpilloverController", "simulate_controller",
           "paper_residual_energy"]


def clamped_modes(grid: fd.Grid, plant) -> tuple[np.ndarray, np.ndarray]:
    """(omega [rad/s], shapes (N, N)) of the clamped FD link, mass-normalised.

    Parameters
    ----------
    grid : Grid
        The FD grid (node masses and Khat).
    plant : Plant
        Physical constants (EI_eff [N m^2] used).

    Returns
    -------
    omega : ndarray (N,)
        Natural frequencies of the clamped FD link [rad/s], increasing.
    shapes : ndarray (N, N)
        The modes as columns, shapes^T diag(masses) shapes = I [1/sqrt(kg)].
    """
    K = plant.EI_eff * fd.stiffness_matrix(grid)
    omega2, shapes = scipy.linalg.eigh(K, np.diag(grid.masses))
    return np.sqrt(np.clip(omega2, 0, None)), shapes


@dataclass(frozen=True)
class ResidualEnergy:
    """Modal split of the link's energy along a run.

    Parameters
    ----------
    name : str
        Label of the run (the design's name, or the paper's law).
    t : ndarray (S,)
        Sample times [s].
    residual, total : ndarray (S,)
        Energy [J] of the modes beyond ``design_modes`` and of all modes
        (elastic with EI_eff plus kinetic relative to the rigid motion).
    design_modes : int
        n, the modes the design kept: the residual is the modes beyond it.
    status : str
        The run's status (``completed``, ``diverged``).
    stop_time : float or None
        Time the run stopped [s] (None when it completed).
    """

    name: str
    t: np.ndarray
    residual: np.ndarray
    total: np.ndarray
    design_modes: int
    status: str
    stop_time: float | None

    @property
    def share(self) -> np.ndarray:
        """residual / total at each sample (0 where the link is at rest)."""
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(self.total > 1e-300, self.residual / self.total, 0.0)

    @property
    def significant(self) -> np.ndarray:
        """Samples where the link holds at least 1 % of its peak energy (below, the share is noise)."""
        return self.total >= 0.01 * np.max(self.total, initial=0.0)

    @property
    def significant_share(self) -> np.ndarray:
        """:attr:`share` where :attr:`significant`, NaN elsewhere (what :attr:`peak_share` maximises)."""
        return np.where(self.significant, self.share, np.nan)

    @property
    def peak_share(self) -> float:
        """Largest share once the link holds at least 1 % of its peak energy."""
        return float(np.max(self.share[self.significant], initial=0.0))

    @property
    def final_share(self) -> float:
        """The share at the last sample (the figure's right end)."""
        return float(self.share[-1]) if self.share.size else 0.0

    @property
    def weighted_share(self) -> float:
        """int residual dt / int total dt: the share of the vibration energy over the run."""
        whole = np.trapezoid(self.total, self.t) if self.t.size > 1 else 0.0
        return float(np.trapezoid(self.residual, self.t) / whole) if whole > 0 else 0.0


def residual_energy(name, t, w, w_t, grid, plant, design_modes, status="completed", stop_time=None):
    """Split sampled nodal w, w_t (S, N) over the clamped modes; residual = modes beyond ``design_modes``.

    Parameters
    ----------
    name : str
        Label of the run.
    t : ndarray (S,)
        Sample times [s].
    w, w_t : ndarray (S, N)
        Deflections [m] and rates [m/s] at the free nodes.
    grid : Grid
        The run's FD grid.
    plant : Plant
        Physical constants (EI_eff used for the modes).
    design_modes : int
        n: the modes 1..n are the design's, the others residual.
    status : str, optional
        The run's status (default ``"completed"``).
    stop_time : float, optional
        Time the run stopped [s] (None when it completed).

    Returns
    -------
    ResidualEnergy
        Residual and total modal energy [J] at each sample.
    """
    omega, shapes = clamped_modes(grid, plant)
    eta = (w * grid.masses) @ shapes
    eta_t = (w_t * grid.masses) @ shapes
    energy = 0.5 * (eta_t**2 + (omega * eta) ** 2)
    return ResidualEnergy(name, np.asarray(t), energy[:, design_modes:].sum(axis=1), energy.sum(axis=1),
                          design_modes, status, stop_time)


class SpilloverController(ControllerBase):
    """A truncation design (:class:`~vfm_analysis.spillover.models.Controller`) as a controller object.

    Its measurement rows and actuation columns are those of the FD ``truth``
    (of the simulator's grid); it measures the deviation (theta - theta_d,
    r - r_d, w, rates) and adds the gravity feed-forward of (23)-(26), which
    cancels gravity exactly on every coordinate. A run whose deflection
    exceeds 10 L is stopped as diverged (the output turns NaN).

    Parameters
    ----------
    controller : vfm_analysis.spillover.models.Controller
        The design.
    truth : PlantModel
        The FD truth model of the simulator's grid, whose measurement rows
        and actuation columns the design uses.
    """

    measurements = ("theta", "r", "w", "theta_t", "r_t", "w_t")
    actuators = ("tau", "u_m", "f_w")

    def __init__(self, controller: Controller, truth: PlantModel):
        self.design = controller
        self.name = controller.name
        self.truth = truth
        sysc = controller.system
        self.states = tuple(sysc.state_labels)
        self.Ak, self.Bk, self.Ck, self.Dk = (np.atleast_2d(np.asarray(m, dtype=float))
                                              for m in (sysc.A, sysc.B, sysc.C, sysc.D))
        self.C = controller.measurement(truth)
        self.act = controller.actuation(truth)

    def prepare(self, params, grid):
        """Keep the run's ``params`` and ``grid`` (for the set point and gravity) and return itself.

        Parameters
        ----------
        params : Params
            The run's parameters.
        grid : Grid
            The run's FD grid.

        Returns
        -------
        SpilloverController
            ``self``, holding both.
        """
        self.params = params
        self.grid = grid
        return self

    def fastest_rate(self) -> float:
        """max |eigenvalue of the controller's A| [1/s] (0 without states): bounds the time step.

        Returns
        -------
        float
            The largest modulus of the design's state-matrix eigenvalues [1/s].
        """
        return float(np.max(np.abs(np.linalg.eigvals(self.Ak)))) if self.states else 0.0

    def initial_state(self, params):
        """The controller's states at t = 0: zeros, an observer's theta and r errors [rad], [m] from ``params``.

        Parameters
        ----------
        params : Params
            The run's parameters (initial state and set point).

        Returns
        -------
        ndarray
            The design's states at t = 0.
        """
        x = np.zeros(len(self.states))
        if self.design.kind == "lqr_observer":
            # The observer starts from the measured errors of theta and r (its first two states).
            x[0], x[1] = params.initial.theta - params.setpoint.theta_d, params.initial.r - params.setpoint.r_d
        return x

    def _measured(self, m):
        sp = self.params.setpoint
        dev = np.concatenate([[m["theta"] - sp.theta_d, m["r"] - sp.r_d], m["w"], [m["theta_t"], m["r_t"]], m["w_t"]])
        return self.C @ dev

    def output(self, t, x, m):
        """The actuators ``tau`` [N m], ``u_m`` [N], ``f_w`` [N] with gravity feed-forward; NaN once diverged.

        Parameters
        ----------
        t : float
            Time [s].
        x : ndarray
            The design's states.
        m : dict
            The measurements of :attr:`measurements` (``w``, ``w_t`` at the
            free nodes).

        Returns
        -------
        dict
            ``tau``, ``u_m`` and ``f_w``; once a deflection exceeds 10 L,
            ``tau`` and ``u_m`` NaN (and no ``f_w``).
        """
        pl = self.params.plant
        if np.max(np.abs(m["w"])) > 10 * pl.L:
            nan = float("nan")
            return {"tau": nan, "u_m": nan}
        y = self._measured(m)
        u = self.Dk @ y + (self.Ck @ x if self.states else 0.0)
        F = self.act @ u
        s, c = np.sin(m["theta"]), np.cos(m["theta"])
        tau = F[0] + pl.g * (self.grid.first_moment * c - s * (self.grid.masses @ m["w"]))
        return {"tau": tau, "u_m": F[1], "f_w": F[2:] + self.grid.masses * pl.g * c}

    def dynamics(self, t, x, m):
        """The rates xc_t = A xc + B y of the controller's states, y the measured deviations.

        Parameters
        ----------
        t : float
            Time [s].
        x : ndarray
            The design's states.
        m : dict
            The measurements of :attr:`measurements`.

        Returns
        -------
        ndarray
            The states' rates, per second (empty without states).
        """
        if not self.states:
            return np.zeros(0)
        return self.Ak @ x + self.Bk @ self._measured(m)


def simulate_controller(controller: Controller, params: Params | None = None, *, intervals: int = 20,
                        t_end: float = 4.0, sample_rate: float = 200.0, truth: PlantModel | None = None):
    """Run a linear controller on the nonlinear FD model through the set-point manoeuvre.

    The run is the simulator's generic path (:func:`vfm_analysis.simulate` with a
    :class:`SpilloverController`), with the step inside RK4's stability region
    for the controller's fastest mode too.

    Parameters
    ----------
    controller : vfm_analysis.spillover.models.Controller
        The design.
    params : Params, optional
        Parameters (the paper's by default).
    intervals : int, optional
        N of the simulator's grid (default 20).
    t_end : float, optional
        Simulated time [s] (default 4).
    sample_rate : float, optional
        Output sampling rate [Hz] (default 200).
    truth : PlantModel, optional
        The FD truth of that grid (default built from ``params``).

    Returns
    -------
    (t, theta, r, w, w_t, status, stop_time)
        Sampled trajectory (w, w_t at the free nodes) and how the run ended.
    """
    params = paper() if params is None else params
    truth = plant_model("fd", intervals, params) if truth is None else truth
    wrapped = SpilloverController(controller, truth)
    dt = default_dt(params, intervals)
    fastest = wrapped.fastest_rate()
    if fastest:
        dt = min(dt, 2.0 / fastest)  # inside RK4's stability region for the controller too
    steps = int(np.ceil(t_end / dt))
    res = simulate(wrapped, params, intervals=intervals, dt=t_end / steps, t_end=t_end, sample_rate=sample_rate)
    return res.t, res.theta, res.r, res.w[:, 1:], res.w_t[:, 1:], res.status, res.stop_time


def paper_residual_energy(params: Params | None = None, *, intervals: int = 20, design_modes=(1, 2, 3, 4, 6),
                          t_end: float = 4.0) -> list[ResidualEnergy]:
    """Residual-mode energy share of the paper's Case 3 run, for each n of ``design_modes``.

    Parameters
    ----------
    params : Params, optional
        Parameters (the paper's by default).
    intervals : int, optional
        N of the simulator's grid (default 20).
    design_modes : sequence of int, optional
        The n to split at (default 1, 2, 3, 4, 6).
    t_end : float, optional
        Simulated time [s] (default 4).

    Returns
    -------
    list of ResidualEnergy
        One split of the same run per n, named ``paper (modes > n)``.
    """
    params = paper() if params is None else params
    res = simulate("proposed", params, intervals=intervals, t_end=t_end, sample_rate=200.0)
    grid = fd.Grid.make(params.plant, intervals)
    return [residual_energy(f"paper (modes > {n})", res.t, res.w[:, 1:], res.w_t[:, 1:], grid, params.plant, n,
                            res.status, res.stop_time) for n in design_modes]
