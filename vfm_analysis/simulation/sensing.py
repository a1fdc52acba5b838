"""Sensor noise in the simulator (the ``[sensors]`` table).

What a noisy measurement is, precisely:

* **What is measured.** The state's positions and rates in the state's own
  layout: theta, r, the deflection w(x_1..x_N) (its last node is the tip
  deflection w_L, the e3 of the laws), theta_t, r_t and w_t(x_1..x_N) (its last
  node w_L_t). The noise is added to what the law sees, never to the plant's
  state: the fused laws of the RK4 kernel and of the implicit step read the
  measured values (their errors, feedback, gravity compensation, voltage and
  its curvature, and the integral states of the PID, which integrate the
  measured errors), while the plant's own forces (stiffness, gravity,
  inertia) use the true state; a controller of the user's receives the
  measured values in its measurements dict. The funnel monitor watches the
  true errors; the proposed law stops (funnel breach) where the error it
  measures reaches its bound, where (21) is undefined.
* **White noise held per sensor sample.** Each measurement of sensor sample k
  (the steps k m .. k m + m - 1, m = round(sample_period / dt), 1 by
  default) carries its own Gaussian sample of the table's standard deviation
  (``theta_std`` on theta, ``r_std`` on r, ``w_std`` on w at x_1..x_{N-1},
  ``w_L_std`` on w at x_N = L, and the ``*_t_std`` on the rates), independent
  across measurements and samples, held constant over the sample's steps (all
  RK4 stages, or the implicit step's midpoint). Its two-sided spectral
  density is therefore std^2 m dt: the same std disturbs a run with a shorter
  step or sensor period less, its effect on a slow loop scales as
  std sqrt(m dt).
* **Rates by differences** (``rates = "differences"``): the law sees, over
  sensor sample k, the backward difference quotient of the noisy positions
  (p(t_k) + xi_k - p(t_{k-1}) - xi_{k-1}) / (m dt), with t_k = k m dt; the
  sample before t = 0 is the initial position without noise (the plant at
  rest before the start). The rates' own stds must then be 0. This is a
  different law from the exact rates even without noise.
* **Seeded.** The samples are drawn, row after row (one row of 4 + 2N values
  per sensor sample, zero-std entries drawn too), from
  ``numpy.random.default_rng(seed)``: the same seed gives the same run bit for
  bit, however the run is cut into chunks, and the same seed at other stds
  gives the same samples scaled (common random numbers across noise levels).

A run whose stds are all 0 with measured rates takes the unchanged compiled
path: the kernels' sensor code is compiled out when its argument is None.

Examples
--------
>>> from vfm_analysis import simulate, paper
>>> p = paper().replace(sensors={"theta_std": 1e-4, "seed": 3})
>>> a = simulate("proposed", p, t_end=0.02)
>>> b = simulate("proposed", p, t_end=0.02)
>>> bool((a.tau == b.tau).all()), bool((a.tau != simulate("proposed", paper(), t_end=0.02).tau).any())
(True, True)
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from vfm_analysis.model.params import Params

__all__ = ["MAX_TABLE_BYTES", "NoiseSource", "SensorSettings", "sense", "settings"]

#: Largest noise table handed to a kernel in one call [bytes] (a stepper splits longer marches).
MAX_TABLE_BYTES = 4 * 2**20


@dataclass(frozen=True)
class SensorSettings:
    """The ``[sensors]`` table of one run, resolved on its grid and step.

    Parameters
    ----------
    std : ndarray (4 + 2N,)
        Standard deviation of each measurement, in the state's layout
        (theta [rad], r [m], w_1..w_N [m], theta_t [rad/s], r_t [m/s], w_t_1..w_t_N [m/s]).
    steps : int
        Steps per sensor sample, m (>= 1).
    period : float
        The sensor sample period applied, m dt [s].
    differences : bool
        True when the rates are the difference quotients of the noisy positions.
    seed : int
        The seed of the samples.
    """

    std: np.ndarray
    steps: int
    period: float
    differences: bool
    seed: int

    def config(self, k0: int) -> np.ndarray:
        """The kernels' configuration array for a table whose first row is sensor sample ``k0``.

        Parameters
        ----------
        k0 : int
            The sensor sample of the table's first row.

        Returns
        -------
        ndarray (4,)
            (differences flag, steps per sample, period [s], k0).
        """
        return np.array([1.0 if self.differences else 0.0, float(self.steps), self.period, float(k0)])


def settings(params: Params, intervals: int, dt: float) -> SensorSettings | None:
    """The resolved sensors of ``params`` on N = ``intervals`` and step ``dt`` [s]; None for exact measurements.

    Parameters
    ----------
    params : Params
        The run's parameters (its ``[sensors]`` table).
    intervals : int
        N, the nodes x_1..x_N measured.
    dt : float
        The run's time step [s].

    Returns
    -------
    SensorSettings or None
        None when every std is 0 and the rates are measured (the laws see the exact state).

    Raises
    ------
    ValueError
        A sensor sample period shorter than half a step (it would round to none).
    """
    s = params.sensors
    if not s.active:
        return None
    period = dt if s.sample_period is None else float(s.sample_period)
    m = int(round(period / dt))
    if m < 1:
        raise ValueError(f"sensors.sample_period = {period:g} s is under half the time step dt = {dt:g} s; the "
                         f"simulator holds the noise over whole steps: give at least {dt / 2:g} s or a shorter dt")
    n = int(intervals)
    std = np.zeros(4 + 2 * n)
    std[0], std[1] = s.theta_std, s.r_std
    std[2 : 1 + n], std[1 + n] = s.w_std, s.w_L_std
    std[2 + n], std[3 + n] = s.theta_t_std, s.r_t_std
    std[4 + n : 3 + 2 * n], std[3 + 2 * n] = s.w_t_std, s.w_L_t_std
    std.setflags(write=False)
    return SensorSettings(std, m, m * dt, s.rates == "differences", int(s.seed))


class NoiseSource:
    """The noise samples of one run, drawn in order and handed out by sensor sample.

    Parameters
    ----------
    s : SensorSettings
        The run's sensors.

    Examples
    --------
    >>> import numpy as np
    >>> s = SensorSettings(np.array([1.0, 0.0]), 1, 1e-3, False, 7)
    >>> a, b = NoiseSource(s), NoiseSource(s)
    >>> whole = a.rows(0, 5)
    >>> parts = np.vstack([b.rows(0, 2), b.rows(3, 5)])
    >>> bool((whole == parts).all()), whole.shape
    (True, (6, 2))
    """

    def __init__(self, s: SensorSettings):
        self.settings = s
        self.generator = np.random.default_rng(s.seed)
        self.start = 0  # the sensor sample of buf's first row
        self.buf = np.zeros((0, s.std.size))
        #: The differences' memory: [last sample k, previous noisy positions (2 + N), current ones (2 + N)].
        n_pos = (s.std.size - 4) // 2 + 2
        self.memory = np.full(1 + 2 * n_pos, np.nan)
        self.memory[0] = -1.0

    def start_positions(self, y: np.ndarray) -> None:
        """Set the noisy positions "before t = 0" to the initial positions ``y`` without noise (differences).

        Parameters
        ----------
        y : ndarray
            The run's initial state.
        """
        n_pos = (self.memory.size - 1) // 2
        self.memory[1 + n_pos :] = y[:n_pos]

    def rows(self, k_lo: int, k_hi: int) -> np.ndarray:
        """The samples of sensor samples ``k_lo`` .. ``k_hi`` (inclusive), one row each.

        Parameters
        ----------
        k_lo, k_hi : int
            The first and last sensor sample; ``k_lo`` is not before the previous call's.

        Returns
        -------
        ndarray (k_hi - k_lo + 1, 4 + 2N)
            std times standard normal samples, C-contiguous.
        """
        if k_lo < self.start:
            raise ValueError(f"sensor sample {k_lo} was already handed out and dropped (now at {self.start})")
        buf = self.buf[k_lo - self.start :]
        need = k_hi - k_lo + 1 - buf.shape[0]
        if need > 0:
            buf = np.vstack([buf, self.generator.standard_normal((need, self.settings.std.size))
                             * self.settings.std])
        self.buf, self.start = np.ascontiguousarray(buf), k_lo
        return self.buf[: k_hi - k_lo + 1]

    def kernel_argument(self, step0: int, n_steps: int) -> tuple:
        """The kernels' ``noise`` tuple for steps ``step0`` .. ``step0 + n_steps`` (the last one's first stage).

        Parameters
        ----------
        step0 : int
            The first step.
        n_steps : int
            Steps of the march (the table also holds the sample of the step after them).

        Returns
        -------
        tuple
            (configuration, table, memory), as :func:`sense` reads them.
        """
        m = self.settings.steps
        k0 = step0 // m
        return self.settings.config(k0), self.rows(k0, (step0 + n_steps) // m), self.memory

    def max_steps(self) -> int:
        """Most steps of one kernel call, so that its table stays under :data:`MAX_TABLE_BYTES`.

        Returns
        -------
        int
            A positive number of steps.
        """
        rows = max(2, MAX_TABLE_BYTES // (8 * self.settings.std.size))
        return (rows - 1) * self.settings.steps


@numba.njit(cache=True)
def sense(cfg, table, memory, step, start, state, out):
    """The measurements a law sees at ``step`` into ``out`` (4 + 2N entries, the state's layout).

    ``state`` is the state the law is evaluated at (an RK4 stage's, the
    implicit midpoint's); ``start`` says it is the state at the step's start,
    where rates by differences take the new sensor sample's positions (once per
    sample: a second call for the same sample changes nothing).

    Parameters
    ----------
    cfg : ndarray (4,)
        :meth:`SensorSettings.config`.
    table : ndarray (rows, 4 + 2N)
        The noise of the sensor samples from ``cfg[3]`` on.
    memory : ndarray
        The differences' memory (:attr:`NoiseSource.memory`), updated.
    step : int
        The global step.
    start : bool
        True at the step's start (the state of the step's first stage).
    state : ndarray
        The true state.
    out : ndarray
        Receives the measured positions and rates.
    """
    size = out.size
    n_pos = size // 2
    m = int(cfg[1])
    k = step // m
    row = table[k - int(cfg[3])]
    if cfg[0] == 0.0:
        for i in range(size):
            out[i] = state[i] + row[i]
        return
    if start and step % m == 0 and memory[0] != k:  # a new sensor sample: its noisy positions
        for i in range(n_pos):
            memory[1 + i] = memory[1 + n_pos + i]
            memory[1 + n_pos + i] = state[i] + row[i]
        memory[0] = k
    inv = 1.0 / cfg[2]
    for i in range(n_pos):
        out[i] = state[i] + row[i]
        out[n_pos + i] = (memory[1 + n_pos + i] - memory[1 + i]) * inv
