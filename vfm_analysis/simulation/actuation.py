"""Actuator limits and transport delays in the simulator (the ``[actuators]`` table).

What a limited, delayed input is, precisely:

* **Limit.** Each point input is clipped symmetrically, applied =
  clip(demand, -limit, limit); the piezo voltage is clipped pointwise at the
  grid points x_0..x_N, v_app(x_i) = clip(v(x_i), -v_max, v_max). The voltage
  field is the law's voltage with its double integrals taken from the free
  end (model.md 8.3: the reading that realises (11), (13) and (38)), and it
  acts through the piezo's weak form, the generalised forces
  -(b h_L/beta_L) D^T diag(nuc) v at the link nodes (D the scheme's
  curvature rows, nuc their weights, as
  :func:`vfm_analysis.spillover.models.realisation_matrices`). Unclipped,
  that field gives exactly today's forces (up to rounding); the kernel adds
  the weak form of (applied - demanded) to the law's fused forces, so a
  limit that is never reached changes nothing, bit for bit.
* **Delay.** A delay d is realised in whole steps, m = round(d / dt) (the
  delay applied, m dt, is recorded; a positive delay under half a step is
  refused). The input applied at stage s (s = 1..4, times t_n + c_s dt) of
  step n is the demand the law formed at stage s of step n - m, zero for
  n < m (the history before t = 0 is zero). That is RK4 applied to the
  method-of-steps system of the delay equation: the delayed input is a
  stage value of the same scheme, so the order of the scheme is kept.
  The delay acts before the limit (the actuator saturates on the command it
  receives; the two commute, the clip being memoryless).
* **Saturated time** [s] of an actuator: the RK4 quadrature of "the
  actuator is at its limit" over the run, the stages weighted by
  dt (1/6, 1/3, 1/3, 1/6); for the voltage, "any grid point is at its limit".

A run without limits and delays takes the unchanged compiled path: the
kernel's actuator code is compiled out when its argument is None.

Examples
--------
>>> from vfm_analysis import simulate, paper
>>> res = simulate("proposed", paper().replace(actuators={"u_m_max": 20.0}), t_end=0.05)
>>> res.actuation.saturated_time["u_m"] > 0, float(abs(res.u_m).max())
(True, 20.0)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vfm_analysis.model.params import ACTUATOR_NAMES, Params

__all__ = ["ActuatorRecord", "ActuatorSettings", "POINT_ACTUATORS", "RECORD_ARRAYS", "VOLTAGE_RECORD_ARRAYS",
           "settings"]

#: The point actuators, in the kernel's order.
POINT_ACTUATORS = ("tau", "u_m", "u_L")
#: Names of a record's point-input arrays in ``result.npz`` (each of shape (S,)), in this order.
RECORD_ARRAYS = tuple(f"{a}_demanded" for a in POINT_ACTUATORS) + tuple(f"{a}_applied" for a in POINT_ACTUATORS)
#: Names of a record's voltage arrays in ``result.npz`` (each (S, N+1)), present when the voltage was formed.
VOLTAGE_RECORD_ARRAYS = ("v_demanded", "v_applied")


@dataclass(frozen=True)
class ActuatorSettings:
    """The ``[actuators]`` table of one run, resolved on its step.

    Parameters
    ----------
    limits : tuple of float
        Limits of tau [N m], u_m [N], u_L [N], v [V] (inf: none).
    steps : tuple of int
        Delays in whole steps m (0: none), same order.
    delays : tuple of float
        The delays applied, m dt [s].
    dt : float
        The step [s].
    """

    limits: tuple
    steps: tuple
    delays: tuple
    dt: float

    @property
    def voltage(self) -> bool:
        """True when the voltage is limited or delayed (the kernel forms its field)."""
        return math.isfinite(self.limits[3]) or self.steps[3] > 0


def settings(params: Params, dt: float) -> ActuatorSettings | None:
    """The resolved actuators of ``params`` on the step ``dt`` [s]; None for ideal actuators.

    Parameters
    ----------
    params : Params
        The run's parameters (its ``[actuators]`` table).
    dt : float
        The time step [s].

    Returns
    -------
    ActuatorSettings or None
        The limits and whole-step delays; None when no limit is set and no delay positive.

    Raises
    ------
    ValueError
        A positive delay shorter than half a step (it would round to none).
    """
    a = params.actuators
    if not a.active:
        return None
    limits, steps = [], []
    for name in ACTUATOR_NAMES:
        limits.append(a.limit(name))
        delay = float(getattr(a, f"{name}_delay"))
        m = int(round(delay / dt))
        if delay > 0 and m == 0:
            raise ValueError(f"actuators.{name}_delay = {delay:g} s is under half the time step dt = {dt:g} s; "
                             f"the simulator delays in whole steps: give at least {dt / 2:g} s or a shorter dt")
        steps.append(m)
    return ActuatorSettings(tuple(limits), tuple(steps), tuple(m * dt for m in steps), float(dt))


def kernel_arguments(s: ActuatorSettings, n: int, n_samples: int, v_tip: float) -> tuple:
    """The kernel's ``act`` tuple: (config, delay lines, voltage delay line, records, voltage records, saturated).

    Parameters
    ----------
    s : ActuatorSettings
        The run's actuators.
    n : int
        Intervals N.
    n_samples : int
        Samples of the run (rows of the records).
    v_tip : float
        The slope v_x(L) [V m] of the law's field beyond its c2 w_xx, per unit w_xxx(L).

    Returns
    -------
    tuple
        The arrays the kernel reads and writes (see :func:`~vfm_analysis.simulation.kernel._march_template`).
    """
    cfg = np.array([*s.limits, *map(float, s.steps), 1.0 if s.voltage else 0.0, float(v_tip)])
    hist = np.zeros((3, max(1, 4 * max(s.steps[:3]))))
    vhist = np.zeros((max(1, 4 * s.steps[3]), n + 1))
    rec = np.zeros((n_samples, 6))
    vrec = np.zeros((n_samples if s.voltage else 0, 2, n + 1))
    return cfg, hist, vhist, rec, vrec, np.zeros(4)


@dataclass(frozen=True)
class ActuatorRecord:
    """What the actuators were asked for and what they applied, at the result's samples.

    Parameters
    ----------
    demanded, applied : ndarray (S, 3)
        tau [N m], u_m [N], u_L [N] as the law asked for them at the sample
        and as the actuators gave them (delayed, then clipped). The result's
        ``tau``, ``u_m``, ``u_L`` are what the plant received: the same to
        rounding (the kernel adds applied - demanded to its own sum of the
        law, so that an input never limited or delayed stays bit for bit).
    v_demanded, v_applied : ndarray (S, N+1) or None
        The law's voltage [V] at x_0..x_N (double integrals from the free
        end) and the voltage applied; None when the voltage is neither
        limited nor delayed.
    saturated_time : dict
        {actuator: time [s] at its limit} for tau, u_m, u_L, v.
    limits, delays : dict
        {actuator: limit (inf: none)} and {actuator: delay applied [s]}.
    """

    demanded: np.ndarray
    applied: np.ndarray
    v_demanded: np.ndarray | None
    v_applied: np.ndarray | None
    saturated_time: dict
    limits: dict
    delays: dict

    def __post_init__(self) -> None:
        for a in (self.demanded, self.applied, self.v_demanded, self.v_applied):
            if a is not None:
                a.setflags(write=False)

    @classmethod
    def build(cls, s: ActuatorSettings, rec, vrec, saturated) -> ActuatorRecord:
        """The record of a run from the kernel's (or the generic path's) arrays, ``rec`` cut to its samples.

        Parameters
        ----------
        s : ActuatorSettings
            The run's actuators.
        rec : ndarray (S, 6)
            Demanded then applied (tau, u_m, u_L) per sample.
        vrec : ndarray (S, 2, N+1) or None
            Demanded and applied voltages (empty or None when the voltage was not formed).
        saturated : ndarray (4,)
            Time at the limit [s] of tau, u_m, u_L, v.

        Returns
        -------
        ActuatorRecord
            The record, its arrays copies.
        """
        rows = rec.shape[0]
        demanded, applied = rec[:, :3], rec[:, 3:]
        volt = vrec is not None and vrec.shape[0] > 0
        return cls(
            demanded=np.array(demanded), applied=np.array(applied),
            v_demanded=np.array(vrec[:rows, 0]) if volt else None,
            v_applied=np.array(vrec[:rows, 1]) if volt else None,
            saturated_time={name: float(saturated[i]) for i, name in enumerate(ACTUATOR_NAMES)},
            limits=dict(zip(ACTUATOR_NAMES, s.limits)), delays=dict(zip(ACTUATOR_NAMES, s.delays)),
        )

    def arrays(self) -> dict[str, np.ndarray]:
        """The record under its ``result.npz`` names: :data:`RECORD_ARRAYS`, then :data:`VOLTAGE_RECORD_ARRAYS`.

        The voltage arrays are there only when the voltage was formed (limited or delayed).

        Returns
        -------
        dict of str to ndarray
            The record's arrays by name.
        """
        out = {}
        for i, name in enumerate(RECORD_ARRAYS):
            out[name] = (self.demanded if i < 3 else self.applied)[:, i % 3]
        if self.v_demanded is not None:
            out["v_demanded"] = self.v_demanded
            out["v_applied"] = self.v_applied
        return out

    @classmethod
    def from_arrays(cls, arrays: dict, s: ActuatorSettings, saturated_time: dict) -> ActuatorRecord:
        """The record read back: the inverse of :meth:`arrays`, with the run's settings and saturated times.

        Parameters
        ----------
        arrays : dict of str to ndarray
            Holds every name of :data:`RECORD_ARRAYS` (and both or neither of
            :data:`VOLTAGE_RECORD_ARRAYS`); other names are ignored.
        s : ActuatorSettings
            The run's actuators (:func:`settings` of its parameters and step).
        saturated_time : dict
            {actuator: time at its limit [s]}, as ``summary.json`` holds it (absent names: 0).

        Returns
        -------
        ActuatorRecord
            The record, its arrays float copies of the stored ones.

        Examples
        --------
        >>> from vfm_analysis import simulate, paper
        >>> res = simulate("pid", paper().replace(actuators={"u_m_max": 5.0}), t_end=0.01)
        >>> rec = res.actuation
        >>> back = ActuatorRecord.from_arrays(rec.arrays(), settings(res.params, res.dt), rec.saturated_time)
        >>> bool((back.applied == rec.applied).all()), back.saturated_time == rec.saturated_time
        (True, True)
        """
        demanded = np.column_stack([np.asarray(arrays[name], dtype=float) for name in RECORD_ARRAYS[:3]])
        applied = np.column_stack([np.asarray(arrays[name], dtype=float) for name in RECORD_ARRAYS[3:]])
        volt = "v_demanded" in arrays
        return cls(
            demanded=demanded, applied=applied,
            v_demanded=np.array(arrays["v_demanded"], dtype=float) if volt else None,
            v_applied=np.array(arrays["v_applied"], dtype=float) if volt else None,
            saturated_time={name: float(saturated_time.get(name) or 0.0) for name in ACTUATOR_NAMES},
            limits=dict(zip(ACTUATOR_NAMES, s.limits)), delays=dict(zip(ACTUATOR_NAMES, s.delays)),
        )


class DelayLine:
    """The generic path's delay and limit of tau, u_m, u_L: the kernel's rule, in Python.

    Parameters
    ----------
    s : ActuatorSettings
        The run's actuators.
    """

    def __init__(self, s: ActuatorSettings):
        self.s = s
        self.lines = [np.zeros(max(1, 4 * m)) for m in s.steps[:3]]
        self.saturated = np.zeros(4)

    def apply(self, ev: int, stage: int, write: bool, demand) -> tuple:
        """The applied (tau, u_m, u_L) at the global stage ``ev`` (4 step + stage) for ``demand``.

        Parameters
        ----------
        ev : int
            The global stage, 4 step + stage.
        stage : int
            The RK4 stage (0..3), for the weight of the saturated time.
        write : bool
            Whether the stage's demand enters the delay lines (and counts in the saturated time).
        demand : tuple of float
            The law's (tau, u_m, u_L).

        Returns
        -------
        tuple of float
            The applied (tau, u_m, u_L): delayed, then clipped.
        """
        out = []
        weight = (1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0)[stage] * self.s.dt if write else 0.0
        for i, d in enumerate(demand):
            m = self.s.steps[i]
            if m:
                slot = ev % (4 * m)
                d_old = self.lines[i][slot]
                if write:
                    self.lines[i][slot] = d
                d = d_old
            lim = self.s.limits[i]
            if d > lim:
                d = lim
                self.saturated[i] += weight
            elif d < -lim:
                d = -lim
                self.saturated[i] += weight
            out.append(float(d))
        return tuple(out)
