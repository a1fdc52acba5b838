"""The result of one simulation run: a frozen, sampled trajectory."""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np

from vfm_analysis.model.params import Params

__all__ = ["SimulationResult", "STATUSES"]

STATUSES = ("completed", "funnel_breach", "diverged", "interrupted")


@dataclass(frozen=True)
class SimulationResult:
    """Sampled trajectory of one run (SI units, radians).

    Attributes
    ----------
    case : str
        ``open``, ``pid`` or ``proposed``.
    status : str
        ``completed``, ``funnel_breach``, ``diverged`` or ``interrupted``.
    message : str
        Human-readable account of how the run ended.
    stop_time : float or None
        Time [s] at which a run that did not complete stopped.
    t : ndarray (S,)
        Sample times [s].
    x : ndarray (N+1,)
        Grid points [m] (x_0 = 0 is the clamp).
    theta, theta_t, r, r_t : ndarray (S,)
        Joint angle [rad], rate [rad/s], cart position [m], speed [m/s].
    w, w_t : ndarray (S, N+1)
        Deflection [m] and its rate [m/s] at all grid points.
    tau, u_m, u_L : ndarray (S,)
        Joint torque [N m], cart force [N], tip force [N].
    v : ndarray (S, N+1)
        Piezo voltage of the law as written [V] (for plots).
    e, lam : ndarray (3, S)
        Errors e1 [rad], e2 [m], e3 [m] and their bounds lambda_i(t).
    energy : ndarray (S,)
        Total energy E_k + E_p with EI_eff [J].
    lyapunov : ndarray (S,)
        V(t) of (27)-(30) with the proposed gains; NaN where an error is
        outside its bound (V3 undefined there).
    funnel_held : tuple of bool
        Whether |e_i| < lambda_i at every step, for i = 1, 2, 3.
    first_crossing : tuple of (float or None)
        First time [s] each bound was crossed.
    dt, intervals, wall_s, steps
        Time step [s], N, wall-clock time [s], steps taken.
    params : Params
        The parameters of the run.
    integrator : str
        ``rk4`` or ``implicit``: the time integrator that ran.
    """

    case: str
    status: str
    message: str
    stop_time: float | None
    t: np.ndarray
    x: np.ndarray
    theta: np.ndarray
    theta_t: np.ndarray
    r: np.ndarray
    r_t: np.ndarray
    w: np.ndarray
    w_t: np.ndarray
    tau: np.ndarray
    u_m: np.ndarray
    u_L: np.ndarray
    v: np.ndarray
    e: np.ndarray
    lam: np.ndarray
    energy: np.ndarray
    lyapunov: np.ndarray
    funnel_held: tuple
    first_crossing: tuple
    dt: float
    intervals: int
    wall_s: float
    steps: int
    params: Params = field(repr=False)
    integrator: str = "rk4"

    def __post_init__(self) -> None:
        if self.status not in STATUSES:
            raise ValueError(f"status {self.status!r} is not one of {STATUSES}")
        n = self.t.size
        for name in ("theta", "theta_t", "r", "r_t", "tau", "u_m", "u_L", "energy", "lyapunov"):
            if getattr(self, name).shape != (n,):
                raise ValueError(f"{name} must have shape ({n},)")
        for name in ("w", "w_t", "v"):
            if getattr(self, name).shape != (n, self.x.size):
                raise ValueError(f"{name} must have shape ({n}, {self.x.size})")
        for a in (self.t, self.x, self.theta, self.theta_t, self.r, self.r_t, self.w, self.w_t,
                  self.tau, self.u_m, self.u_L, self.v, self.e, self.lam, self.energy, self.lyapunov):
            a.setflags(write=False)

    @property
    def w_L(self) -> np.ndarray:
        """Tip deflection w(L, t) [m]."""
        return self.w[:, -1]

    @property
    def steps_per_second(self) -> float:
        """Time steps per wall-clock second."""
        return self.steps / self.wall_s if self.wall_s > 0 else float("inf")

    def arrays(self) -> dict[str, np.ndarray]:
        """The arrays under the names used in ``result.npz``."""
        out = {
            "t": self.t, "x": self.x, "theta": self.theta, "theta_t": self.theta_t,
            "r": self.r, "r_t": self.r_t, "w": self.w, "w_t": self.w_t,
            "tau": self.tau, "u_m": self.u_m, "u_L": self.u_L, "v": self.v,
        }
        for i in range(3):
            out[f"e{i + 1}"] = self.e[i]
        for i in range(3):
            out[f"lambda{i + 1}"] = self.lam[i]
        out["energy"] = self.energy
        out["lyapunov"] = self.lyapunov
        return out

    def summary(self) -> dict:
        """JSON-ready summary: settings, final and peak errors, funnels, input ranges."""
        def f(v):
            return None if v is None else float(v)
        summary = {
            "case": self.case,
            "status": self.status,
            "message": self.message,
            "stop_time": f(self.stop_time),
            "intervals": self.intervals,
            "dt": self.dt,
            "integrator": self.integrator,
            "t_end": self.params.numerics.t_end,
            "t_last": float(self.t[-1]),
            "steps": self.steps,
            "wall_s": self.wall_s,
            "steps_per_second": self.steps_per_second,
            "final_errors": {f"e{i + 1}": float(self.e[i, -1]) for i in range(3)},
            "max_abs_errors": {f"e{i + 1}": float(np.max(np.abs(self.e[i]))) for i in range(3)},
            "funnel_held": {f"e{i + 1}": bool(self.funnel_held[i]) for i in range(3)},
            "first_crossing_s": {f"e{i + 1}": f(self.first_crossing[i]) for i in range(3)},
            "inputs": {
                name: {"min": float(np.min(a)), "max": float(np.max(a))}
                for name, a in (("tau", self.tau), ("u_m", self.u_m), ("u_L", self.u_L), ("v", self.v))
            },
        }
        json.dumps(summary)  # fail here, not half-way through a write
        return summary
