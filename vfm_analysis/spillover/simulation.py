"""Truncation designs in the nonlinear simulator, and the residual-mode energy.

A :class:`~vfm_analysis.spillover.models.Controller` (designed on an n-mode model
about the set point) drives the nonlinear FD model of the simulator through
the set-point manoeuvre of the paper (from rest at theta = r = 0 to
theta_d, r_d), with the gravity feed-forward of (23)-(26). The link's
energy is split over the clamped-link modes of the FD grid (mass-normalised
generalised eigenvectors of EI_eff Khat and the node masses); the share
carried by the modes beyond the design's n is the time-domain measure of
spillover.

The time stepping is the simulator's (classical RK4 with the joint 2 x 2
solve of :func:`vfm_analysis.model.fd.accelerations`), driven from Python because
the controller is an arbitrary state-space system: a few seconds per run
at N = 20.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from vfm_analysis.model import fd
from vfm_analysis.model.params import Params, paper
from vfm_analysis.simulation.simulate import default_dt, simulate
from vfm_analysis.spillover.models import Controller, PlantModel, plant_model

__all__ = ["ResidualEnergy", "clamped_modes", "residual_energy", "simulate_controller", "paper_residual_energy"]


def clamped_modes(grid: fd.Grid, plant) -> tuple[np.ndarray, np.ndarray]:
    """(omega [rad/s], shapes (N, N)) of the clamped FD link, mass-normalised."""
    K = plant.EI_eff * fd.stiffness_matrix(grid)
    omega2, shapes = scipy.linalg.eigh(K, np.diag(grid.masses))
    return np.sqrt(np.clip(omega2, 0, None)), shapes


@dataclass(frozen=True)
class ResidualEnergy:
    """Modal split of the link's energy along a run.

    Attributes
    ----------
    name : str
    t : ndarray (S,)
        Sample times [s].
    residual, total : ndarray (S,)
        Energy [J] of the modes beyond ``design_modes`` and of all modes
        (elastic with EI_eff plus kinetic relative to the rigid motion).
    design_modes : int
    status : str
        The run's status (``completed``, ``diverged``).
    stop_time : float or None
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
    """Split sampled nodal w, w_t (S, N) over the clamped modes; residual = modes beyond ``design_modes``."""
    omega, shapes = clamped_modes(grid, plant)
    eta = (w * grid.masses) @ shapes
    eta_t = (w_t * grid.masses) @ shapes
    energy = 0.5 * (eta_t**2 + (omega * eta) ** 2)
    return ResidualEnergy(name, np.asarray(t), energy[:, design_modes:].sum(axis=1), energy.sum(axis=1),
                          design_modes, status, stop_time)


def simulate_controller(controller: Controller, params: Params | None = None, *, intervals: int = 20,
                        t_end: float = 4.0, sample_rate: float = 200.0, truth: PlantModel | None = None):
    """Run a linear controller on the nonlinear FD model through the set-point manoeuvre.

    Returns
    -------
    (t, theta, r, w, w_t, status, stop_time)
        Sampled trajectory (w, w_t at the free nodes) and how the run ended.
    """
    params = paper() if params is None else params
    pl = params.plant
    grid = fd.Grid.make(pl, intervals)
    truth = plant_model("fd", intervals, params) if truth is None else truth
    n = grid.intervals
    nq = n + 2
    C = controller.measurement(truth)
    act = controller.actuation(truth)
    sysc = controller.system
    Ak, Bk, Ck, Dk = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (sysc.A, sysc.B, sysc.C, sysc.D))
    nk = sysc.nstates
    dt = default_dt(params, intervals)
    if nk:
        fastest = np.max(np.abs(np.linalg.eigvals(Ak)))
        dt = min(dt, 2.0 / fastest)  # inside RK4's stability region for the controller too
    steps = int(np.ceil(t_end / dt))
    dt = t_end / steps
    every = max(1, int(round(1.0 / (sample_rate * dt))))
    khat = fd.stiffness_matrix(grid)
    m_tot = pl.m + pl.M + pl.rho * pl.L
    S1 = grid.first_moment
    thd, rd = params.setpoint.theta_d, params.setpoint.r_d
    out_w = np.zeros(n)

    def deriv(y):
        q, q_t, xc = y[:nq], y[nq : 2 * nq], y[2 * nq :]
        dev = np.concatenate([[q[0] - thd, q[1] - rd], q[2:], q_t])
        meas = C @ dev
        u = (Ck @ xc if nk else 0.0) + Dk @ meas
        F = act @ u
        theta, w = q[0], q[2:]
        s, c = np.sin(theta), np.cos(theta)
        # Gravity feed-forward of (23)-(26): it cancels gravity exactly on every coordinate.
        tau = F[0] + pl.g * (S1 * c - s * (grid.masses @ w))
        f_w = -pl.EI_eff * (khat @ w) + F[2:] + grid.masses * pl.g * c
        th_tt, r_tt = fd.accelerations(s, c, q_t[0], w, q_t[2:], tau, F[1], f_w, grid.masses, grid.nodes,
                                       pl.I_h, m_tot, S1, pl.g, out_w)
        dy = np.empty_like(y)
        dy[:nq] = q_t
        dy[nq] = th_tt
        dy[nq + 1] = r_tt
        dy[nq + 2 : 2 * nq] = out_w
        if nk:
            dy[2 * nq :] = Ak @ xc + Bk @ meas
        return dy

    y = np.zeros(2 * nq + nk)
    y[0], y[1] = params.initial.theta, params.initial.r
    if controller.kind == "lqr_observer":
        # The observer starts from the measured errors of theta and r (its first two states).
        y[2 * nq], y[2 * nq + 1] = y[0] - thd, y[1] - rd
    samples = [y.copy()]
    status, stop = "completed", None
    for step in range(steps):
        k1 = deriv(y)
        k2 = deriv(y + 0.5 * dt * k1)
        k3 = deriv(y + 0.5 * dt * k2)
        k4 = deriv(y + dt * k3)
        y = y + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        if not np.all(np.isfinite(y)) or np.max(np.abs(y[2:nq])) > 10 * pl.L:
            status, stop = "diverged", (step + 1) * dt
            break
        if (step + 1) % every == 0:
            samples.append(y.copy())
    Y = np.array(samples)
    t = np.arange(Y.shape[0]) * every * dt
    return t, Y[:, 0], Y[:, 1], Y[:, 2:nq], Y[:, nq + 2 : 2 * nq], status, stop


def paper_residual_energy(params: Params | None = None, *, intervals: int = 20, design_modes=(1, 2, 3, 4, 6),
                          t_end: float = 4.0) -> list[ResidualEnergy]:
    """Residual-mode energy share of the paper's Case 3 run, for each n of ``design_modes``."""
    params = paper() if params is None else params
    res = simulate("proposed", params, intervals=intervals, t_end=t_end, sample_rate=200.0)
    grid = fd.Grid.make(params.plant, intervals)
    return [residual_energy(f"paper (modes > {n})", res.t, res.w[:, 1:], res.w_t[:, 1:], grid, params.plant, n,
                            res.status, res.stop_time) for n in design_modes]
