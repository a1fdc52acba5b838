"""The result of one simulation run: a frozen, sampled trajectory."""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np

from vfm_analysis.model.params import ACTUATOR_NAMES, Params
from vfm_analysis.simulation.actuation import RECORD_ARRAYS, ActuatorRecord, settings

__all__ = ["SimulationResult", "STATUSES", "VARIABLES"]

STATUSES = ("completed", "funnel_breach", "diverged", "interrupted", "controller_error")

#: ``{name: (units, long name, the paper's symbol)}`` of every array of a result (xarray attributes).
VARIABLES = {
    "t": ("s", "time", "t"),
    "x": ("m", "position along the link from the clamp", "x"),
    "theta": ("rad", "joint angle", "θ(t)"),
    "theta_t": ("rad/s", "joint angular rate", "θ̇(t)"),
    "r": ("m", "vehicle (cart) position", "r(t)"),
    "r_t": ("m/s", "vehicle (cart) speed", "ṙ(t)"),
    "w": ("m", "elastic deflection of the link", "w(x, t)"),
    "w_t": ("m/s", "deflection rate of the link", "ẇ(x, t)"),
    "w_L": ("m", "tip deflection", "w(L, t)"),
    "tau": ("N m", "joint torque", "τ(t)"),
    "u_m": ("N", "vehicle force", "u_m(t)"),
    "u_L": ("N", "tip force", "u_L(t)"),
    "v": ("V", "piezo voltage of the law", "v(x, t)"),
    "e1": ("rad", "joint angle error theta - theta_d", "e_1(t)"),
    "e2": ("m", "vehicle position error r - r_d", "e_2(t)"),
    "e3": ("m", "tip deflection error w(L, t)", "e_3(t)"),
    "lambda1": ("rad", "performance bound of e1", "λ_1(t)"),
    "lambda2": ("m", "performance bound of e2", "λ_2(t)"),
    "lambda3": ("m", "performance bound of e3", "λ_3(t)"),
    "energy": ("J", "total energy E_k + E_p", "E(t)"),
    "lyapunov": ("J", "Lyapunov function V1 + V2 + V3 of (27)-(30), J-like units (NaN outside a funnel)", "V(t)"),
    "dissipated": ("J", "work dissipated by the link's structural damping since t = 0 (0 undamped)", "W_d(t)"),
    # The actuation record (runs with [actuators] limits or delays only): demanded and applied inputs.
    "tau_demanded": ("N m", "joint torque the law demanded", "τ_d(t)"),
    "u_m_demanded": ("N", "vehicle force the law demanded", "u_m,d(t)"),
    "u_L_demanded": ("N", "tip force the law demanded", "u_L,d(t)"),
    "tau_applied": ("N m", "joint torque the actuator applied (delayed, then clipped)", "τ_a(t)"),
    "u_m_applied": ("N", "vehicle force the actuator applied (delayed, then clipped)", "u_m,a(t)"),
    "u_L_applied": ("N", "tip force the actuator applied (delayed, then clipped)", "u_L,a(t)"),
    "v_demanded": ("V", "piezo voltage the law demanded (double integrals from the free end)", "v_d(x, t)"),
    "v_applied": ("V", "piezo voltage applied (delayed, then clipped pointwise)", "v_a(x, t)"),
}


@dataclass(frozen=True)
class SimulationResult:
    """Sampled trajectory of one run (SI units, radians).

    Parameters
    ----------
    case : str
        ``open``, ``pid`` or ``proposed``, or the name of the controller run.
    status : str
        ``completed``, ``funnel_breach``, ``diverged``, ``interrupted`` or
        ``controller_error`` (a controller of the user's raised, or returned
        something unusable; ``message`` names its exception and the time).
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
        Piezo voltage of the law as written [V] (for plots), of the true state: under sensor
        noise (``[sensors]``) the law applied the voltage of what it measured.
    e, lam : ndarray (3, S)
        Errors e1 [rad], e2 [m], e3 [m] and their bounds lambda_i(t).
    energy : ndarray (S,)
        Total energy E_k + E_p with EI_eff [J].
    lyapunov : ndarray (S,)
        V(t) of (27)-(30) with the proposed gains; NaN where an error is
        outside its bound (V3 undefined there).
    funnel_held : tuple of (bool or None)
        Whether |e_i| < lambda_i at every step, for i = 1, 2, 3: True only
        for a run that completed without crossing it, False once it was
        crossed, None (undecided) for a run that stopped before the end
        without crossing it.
    first_crossing : tuple of (float or None)
        First time [s] each bound was crossed.
    dt, intervals, wall_s, steps
        Time step [s], N, wall-clock time [s], steps taken.
    params : Params
        The parameters of the run.
    dissipated : ndarray (S,)
        Work done by the link's damping (Kelvin-Voigt eta, modal zeta) since
        t = 0 [J], integrated with the state by the same RK4 stages; zeros
        when undamped. For the open loop, energy + dissipated is conserved.
    integrator : str
        ``rk4`` or ``implicit``: the time integrator that ran.
    actuation : ActuatorRecord or None
        Demanded and applied inputs and the time each actuator spent at its
        limit, for a run with ``[actuators]`` limits or delays
        (:mod:`vfm_analysis.simulation.actuation`); None with ideal
        actuators. ``tau``, ``u_m``, ``u_L`` are always the inputs applied.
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
    dissipated: np.ndarray | None = field(default=None, repr=False)
    integrator: str = "rk4"
    actuation: ActuatorRecord | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if self.dissipated is None:
            object.__setattr__(self, "dissipated", np.zeros(self.t.size))
        if self.status not in STATUSES:
            raise ValueError(f"status {self.status!r} is not one of {STATUSES}")
        n = self.t.size
        for name in ("theta", "theta_t", "r", "r_t", "tau", "u_m", "u_L", "energy", "lyapunov", "dissipated"):
            if getattr(self, name).shape != (n,):
                raise ValueError(f"{name} must have shape ({n},)")
        for name in ("w", "w_t", "v"):
            if getattr(self, name).shape != (n, self.x.size):
                raise ValueError(f"{name} must have shape ({n}, {self.x.size})")
        for a in (self.t, self.x, self.theta, self.theta_t, self.r, self.r_t, self.w, self.w_t,
                  self.tau, self.u_m, self.u_L, self.v, self.e, self.lam, self.energy, self.lyapunov,
                  self.dissipated):
            a.setflags(write=False)

    @classmethod
    def from_arrays(cls, arrays: dict, summary: dict, params: Params) -> SimulationResult:
        """The result stored as ``result.npz`` arrays, a ``summary.json`` dict and its parameters.

        The inverse of :meth:`arrays` and :meth:`summary`: what
        ``vfm_analysis.results.files.load_result`` reads back becomes a
        result again (``StoredResult.to_result``), with :meth:`to_xarray`
        and :meth:`to_timeresponse`, without simulating again.

        Parameters
        ----------
        arrays : dict of str to ndarray
            The arrays under the names of :meth:`arrays` (SI units).
        summary : dict
            :meth:`summary` as written to ``summary.json`` (non-finite numbers
            may be null there).
        params : Params
            The parameters of the run.

        Examples
        --------
        >>> from vfm_analysis import simulate, paper
        >>> res = simulate("pid", paper(), t_end=0.01)
        >>> back = SimulationResult.from_arrays(res.arrays(), res.summary(), res.params)
        >>> back.case, back.status, bool((back.w == res.w).all()), back.funnel_held == res.funnel_held
        ('pid', 'completed', True, True)
        """
        def number(value, default=None):
            """``value`` as a float, ``default`` for null."""
            return default if value is None else float(value)

        def stored(name):
            """A float copy of the stored array ``name``."""
            return np.array(arrays[name], dtype=float)

        held = summary.get("funnel_held") or {}
        first = summary.get("first_crossing_s") or {}
        return cls(
            case=str(summary["case"]), status=str(summary["status"]), message=str(summary.get("message", "")),
            stop_time=number(summary.get("stop_time")), t=stored("t"), x=stored("x"),
            theta=stored("theta"), theta_t=stored("theta_t"), r=stored("r"), r_t=stored("r_t"),
            w=stored("w"), w_t=stored("w_t"), tau=stored("tau"), u_m=stored("u_m"), u_L=stored("u_L"),
            v=stored("v"), e=np.vstack([stored(f"e{i}") for i in (1, 2, 3)]),
            lam=np.vstack([stored(f"lambda{i}") for i in (1, 2, 3)]), energy=stored("energy"),
            lyapunov=stored("lyapunov"),
            funnel_held=tuple(None if held.get(f"e{i}") is None else bool(held[f"e{i}"]) for i in (1, 2, 3)),
            first_crossing=tuple(number(first.get(f"e{i}")) for i in (1, 2, 3)),
            dt=float(summary["dt"]), intervals=int(summary["intervals"]),
            wall_s=number(summary.get("wall_s"), 0.0), steps=int(summary["steps"]), params=params,
            dissipated=stored("dissipated") if "dissipated" in arrays else None,
            integrator=str(summary.get("integrator") or "rk4"),
            actuation=cls._stored_actuation(arrays, summary, params),
        )

    @staticmethod
    def _stored_actuation(arrays: dict, summary: dict, params: Params) -> ActuatorRecord | None:
        """The actuation record of stored arrays (None when they hold none: ideal actuators)."""
        if RECORD_ARRAYS[0] not in arrays:
            return None
        s = settings(params, float(summary["dt"]))
        if s is None:
            raise ValueError("the arrays hold an actuation record but the parameters have no [actuators] limits "
                             "or delays (files from different runs?)")
        return ActuatorRecord.from_arrays(arrays, s, summary.get("saturated_time") or {})

    @property
    def w_L(self) -> np.ndarray:
        """Tip deflection w(L, t) [m]."""
        return self.w[:, -1]

    @property
    def sample_rate(self) -> float | None:
        """Rate [Hz] of the samples in ``t``: a whole number of samples per ``t_end``.

        It is the requested ``params.numerics.sample_rate`` when that rate
        divides the run, else the nearest rate that does
        (``round(t_end * rate) / t_end``); None for a run shorter than one
        sampling interval (only the t = 0 sample).

        Examples
        --------
        >>> from vfm_analysis import simulate, paper
        >>> res = simulate("open", paper(), t_end=0.0105, sample_rate=1000.0)
        >>> res.sample_rate, float(res.t[-1])
        (952.3809523809523, 0.0105)
        """
        t_end = float(self.params.numerics.t_end)
        if self.t.size >= 2:
            every = max(1, int(round((self.t[1] - self.t[0]) / self.dt)))
            count = int(round(t_end / (every * self.dt)))
        else:
            count = int(round(t_end * self.params.numerics.sample_rate))
        return count / t_end if count >= 1 else None

    @property
    def steps_per_second(self) -> float:
        """Time steps per wall-clock second."""
        return self.steps / self.wall_s if self.wall_s > 0 else float("inf")

    def arrays(self) -> dict[str, np.ndarray]:
        """The arrays under the names used in ``result.npz``.

        With an actuation record (a run with ``[actuators]`` limits or delays), its
        arrays follow (:meth:`ActuatorRecord.arrays`: ``tau_demanded`` ... ``u_L_applied``
        and, when the voltage was formed, ``v_demanded``, ``v_applied``).

        Returns
        -------
        dict of str to ndarray
            The sampled arrays by name.
        """
        out = {
            "t": self.t, "x": self.x, "theta": self.theta, "theta_t": self.theta_t,
            "r": self.r, "r_t": self.r_t, "w": self.w, "w_t": self.w_t, "w_L": self.w_L,
            "tau": self.tau, "u_m": self.u_m, "u_L": self.u_L, "v": self.v,
        }
        for i in range(3):
            out[f"e{i + 1}"] = self.e[i]
        for i in range(3):
            out[f"lambda{i + 1}"] = self.lam[i]
        out["energy"] = self.energy
        out["lyapunov"] = self.lyapunov
        out["dissipated"] = self.dissipated
        if self.actuation is not None:  # demanded and applied inputs, after the trajectory's arrays
            out.update(self.actuation.arrays())
        return out

    def to_xarray(self):
        """The trajectory as an ``xarray.Dataset`` with coordinates ``t`` [s] and ``x`` [m].

        Every variable of ``result.npz`` (and ``w_L``) is a data variable with
        its ``units``, a ``long_name`` and the paper's ``symbol`` as
        attributes; the run's settings and status are dataset attributes
        (``params`` holds the parameter set as TOML). Write it with
        ``to_netcdf("result.nc")`` (``vfm simulate --format netcdf``). Needs
        xarray (``pip install "vfm_analysis[formats]"``).

        Returns
        -------
        xarray.Dataset
            The trajectory with its units and the run's attributes.

        Examples
        --------
        >>> from vfm_analysis import simulate, paper
        >>> ds = simulate("proposed", paper(), t_end=0.01).to_xarray()  # doctest: +SKIP
        >>> ds["w"].dims, ds["w"].attrs["units"]  # doctest: +SKIP
        (('t', 'x'), 'm')
        """
        try:
            import xarray as xr
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise ImportError('SimulationResult.to_xarray needs xarray: pip install "vfm_analysis[formats]"') from exc
        from vfm_analysis.model.params import to_toml

        arrays = self.arrays()
        data = {}
        for name, a in arrays.items():
            if name in ("t", "x"):
                continue
            dims = ("t", "x") if a.ndim == 2 else ("t",)
            units, long_name, symbol = VARIABLES[name]
            data[name] = (dims, np.array(a), {"units": units, "long_name": long_name, "symbol": symbol})
        coords = {name: (name, np.array(arrays[name]), dict(zip(("units", "long_name", "symbol"), VARIABLES[name])))
                  for name in ("t", "x")}
        nan = float("nan")
        attrs = {
            "title": f"vfm_analysis simulation, case {self.case}",
            "case": self.case, "status": self.status, "message": self.message,
            "stop_time": nan if self.stop_time is None else float(self.stop_time),
            "intervals": int(self.intervals), "dt": float(self.dt), "steps": int(self.steps),
            "t_end": float(self.params.numerics.t_end),
            "sample_rate": nan if self.sample_rate is None else float(self.sample_rate),
            "sample_rate_requested": float(self.params.numerics.sample_rate),
            # NetCDF has no booleans or nulls: 1 = the funnel held, 0 = it was crossed, -1 = undecided (a run
            # that stopped before the end without crossing it).
            "funnel_held": np.array([-1 if h is None else int(bool(h)) for h in self.funnel_held], dtype=np.int8),
            "funnel_held_values": "1 held, 0 crossed, -1 undecided (the run stopped before the end)",
            "first_crossing": np.array([nan if c is None else float(c) for c in self.first_crossing]),
            "params": to_toml(self.params),
        }
        return xr.Dataset(data, coords=coords, attrs=attrs)

    def to_timeresponse(self):
        """The run as a python-control ``TimeResponseData``.

        Outputs ``theta``, ``r``, ``w_L``; inputs ``tau``, ``u_m``, ``u_L``
        (the names of the linear models' signals, :mod:`vfm_analysis.linear.models`);
        states ``theta``, ``r``, ``w[1..N]``, ``theta_t``, ``r_t``,
        ``w_t[1..N]`` as in the FD ``StateSpace``; SI units. ``sysname`` is
        ``<case>_nonlinear_<N>``, so ``control.time_response_plot`` titles it
        cleanly.

        Returns
        -------
        control.TimeResponseData
            The run's outputs, inputs and states.

        Examples
        --------
        >>> from vfm_analysis import simulate, paper
        >>> resp = simulate("pid", paper(), t_end=0.01).to_timeresponse()
        >>> resp.output_labels, resp.input_labels, resp.outputs.shape
        (['theta', 'r', 'w_L'], ['tau', 'u_m', 'u_L'], (3, 11))
        """
        import control as ct

        n = self.x.size - 1
        states = np.vstack([self.theta, self.r, self.w[:, 1:].T, self.theta_t, self.r_t, self.w_t[:, 1:].T])
        names = (["theta", "r"] + [f"w[{j}]" for j in range(1, n + 1)] + ["theta_t", "r_t"]
                 + [f"w_t[{j}]" for j in range(1, n + 1)])
        return ct.TimeResponseData(
            np.array(self.t), np.vstack([self.theta, self.r, self.w_L]), states,
            np.vstack([self.tau, self.u_m, self.u_L]),
            output_labels=["theta", "r", "w_L"], input_labels=["tau", "u_m", "u_L"], state_labels=names,
            sysname=f"{self.case}_nonlinear_{n}", title=f"{self.case}: nonlinear FD model, N = {n}",
            plot_inputs=True,
        )

    def summary(self) -> dict:
        """JSON-ready summary: settings, final and peak errors, funnels, input ranges.

        Returns
        -------
        dict
            Plain values (str, float, int, bool, None, lists and dicts of them).
        """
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
            "sample_rate": self.sample_rate,
            "sample_rate_requested": float(self.params.numerics.sample_rate),
            "steps": self.steps,
            "wall_s": self.wall_s,
            "steps_per_second": self.steps_per_second,
            "final_errors": {f"e{i + 1}": float(self.e[i, -1]) for i in range(3)},
            "max_abs_errors": {f"e{i + 1}": float(np.max(np.abs(self.e[i]))) for i in range(3)},
            "funnel_held": {f"e{i + 1}": None if self.funnel_held[i] is None else bool(self.funnel_held[i])
                            for i in range(3)},
            "first_crossing_s": {f"e{i + 1}": f(self.first_crossing[i]) for i in range(3)},
            "inputs": {
                name: {"min": float(np.min(a)), "max": float(np.max(a))}
                for name, a in (("tau", self.tau), ("u_m", self.u_m), ("u_L", self.u_L), ("v", self.v))
            },
        }
        # Time [s] each actuator spent at its limit (0 with ideal actuators).
        sat = {} if self.actuation is None else self.actuation.saturated_time
        summary["saturated_time"] = {name: float(sat.get(name, 0.0)) for name in ACTUATOR_NAMES}
        json.dumps(summary)  # fail here, not half-way through a write
        return summary
