"""Parameters of the vehicle-mounted flexible manipulator and of its controllers.

Every group is a frozen dataclass whose defaults are the paper's (Xing & Liu,
JSV 2018, Tables 1-3 and Section 4; see ``shared/docs/model.md``). The
groups are collected in :class:`Params`, which loads from and saves to TOML
with keys named by the paper's symbols.

Examples
--------
>>> from vfm_analysis.model.params import paper, to_toml, from_toml
>>> p = paper()
>>> round(p.plant.EI_eff, 12)
0.12
>>> from_toml(to_toml(p)) == p
True
"""

from __future__ import annotations

import difflib
import math
import tomllib
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

__all__ = [
    "Plant",
    "Performance",
    "SetPoint",
    "Initial",
    "ProposedGains",
    "PIDGains",
    "Numerics",
    "Choices",
    "Actuators",
    "ControllerModel",
    "Sensors",
    "Params",
    "check_initial_errors",
    "paper",
    "physical",
    "PRESETS",
    "preset",
    "preset_name",
    "load",
    "from_toml",
    "to_toml",
    "PAPER_DT",
    "PAPER_INTERVALS",
]

PAPER_INTERVALS = 10
PAPER_DT = 2e-4


@dataclass(frozen=True)
class Plant:
    """Physical constants of the plant (Table 1; SI units).

    Parameters
    ----------
    L : float
        Link length [m].
    rho : float
        Mass per unit length of the smart link [kg/m].
    M : float
        Tip payload mass [kg].
    EI : float
        Flexural rigidity of the smart link [N m^2].
    I_h : float
        Hub inertia [kg m^2].
    m : float
        Cart mass [kg].
    a : float
        Link thickness [m] (not used by the equations).
    b : float
        Width of link and piezo layers [m].
    c1p, c2p : float
        Piezo layer thicknesses [m] (not used by the equations).
    h_L : float
        Piezo coupling per unit length [V m^2, as printed].
    beta_L : float
        Impermittivity per unit length [m^3/F, as printed].
    g : float
        Gravity [m/s^2] (not printed by the paper; 9.8 is used).
    eta : float
        Kelvin-Voigt (strain-rate) damping time constant of the link [s]: the
        bending moment is EI (w_xx + eta w_xxt). 0, the paper's undamped
        model, by default.
    zeta : float
        Modal damping ratio [-] given to every mode of the clamped link. 0 by
        default.
    """

    L: float = 0.6
    rho: float = 0.08
    M: float = 0.03
    EI: float = 0.2
    I_h: float = 0.2
    m: float = 0.5
    a: float = 0.08
    b: float = 0.1
    c1p: float = 0.008
    c2p: float = 0.004
    h_L: float = 2.0
    beta_L: float = 50.0
    g: float = 9.8
    eta: float = 0.0
    zeta: float = 0.0

    @property
    def EI_eff(self) -> float:
        """Short-circuit (v = 0) flexural rigidity EI - h_L^2/beta_L [N m^2]; open electrodes keep EI."""
        return self.EI - self.h_L**2 / self.beta_L

    @property
    def c1(self) -> float:
        """beta_L / (h_L b), the gain from v_xx to the distributed load [see (26)]."""
        return self.beta_L / (self.h_L * self.b)

    @property
    def c2(self) -> float:
        """h_L / b, the curvature gain of the voltage law (26)."""
        return self.h_L / self.b

    @property
    def piezo_gain(self) -> float:
        """b h_L / beta_L: load per unit length per unit v_xx in (11) [N/V]."""
        return self.b * self.h_L / self.beta_L


@dataclass(frozen=True)
class Performance:
    """Performance functions (16), Table 2.

    ``lambda_i(t) = (lambdai_0 - lambdai_inf) exp(-li t) + lambdai_inf`` for the
    errors e1 = theta - theta_d [rad], e2 = r - r_d [m], e3 = w(L) [m]; the
    decay rates l1, l2, l3 are in 1/s.

    Parameters
    ----------
    lambda1_0, lambda1_inf : float
        Initial and final bound on the joint-angle error e1 [rad].
    l1 : float
        Decay rate of the bound on e1 [1/s].
    lambda2_0, lambda2_inf : float
        Initial and final bound on the cart-position error e2 [m].
    l2 : float
        Decay rate of the bound on e2 [1/s].
    lambda3_0, lambda3_inf : float
        Initial and final bound on the tip deflection e3 [m].
    l3 : float
        Decay rate of the bound on e3 [1/s].
    """

    lambda1_0: float = 0.4
    lambda1_inf: float = 0.002
    l1: float = 1.6
    lambda2_0: float = 1.2
    lambda2_inf: float = 0.003
    l2: float = 1.8
    lambda3_0: float = 0.002
    lambda3_inf: float = 2e-5
    l3: float = 2.0

    def bounds(self) -> tuple[tuple[float, float, float], ...]:
        """The three funnels as ``((lambda_0, lambda_inf, l), ...)`` for i = 1, 2, 3.

        Returns
        -------
        tuple of tuple of float
            One ``(lambda_i0, lambda_iinf, l_i)`` triple per error, in the
            units of that error (rad, m, m) and 1/s.
        """
        return (
            (self.lambda1_0, self.lambda1_inf, self.l1),
            (self.lambda2_0, self.lambda2_inf, self.l2),
            (self.lambda3_0, self.lambda3_inf, self.l3),
        )


@dataclass(frozen=True)
class SetPoint:
    """Desired joint angle theta_d [rad] and cart position r_d [m].

    Parameters
    ----------
    theta_d : float
        Desired joint angle [rad].
    r_d : float
        Desired cart position [m].
    """

    theta_d: float = 0.2
    r_d: float = 1.0


@dataclass(frozen=True)
class Initial:
    """Initial state (the paper starts from rest, everything zero).

    Parameters
    ----------
    theta, theta_t : float
        Joint angle [rad] and rate [rad/s].
    r, r_t : float
        Cart position [m] and speed [m/s].
    w_L : float
        Initial tip deflection [m]; the link takes the static shape of a
        cantilever under a tip load, w(x) = w_L (3 L x^2 - x^3) / (2 L^3),
        which meets the clamp and free-end conditions.
    """

    theta: float = 0.0
    theta_t: float = 0.0
    r: float = 0.0
    r_t: float = 0.0
    w_L: float = 0.0


@dataclass(frozen=True)
class ProposedGains:
    """Gains of the proposed control (23)-(26), Table 3 (SI units).

    Parameters
    ----------
    kp1, kd1 : float
        Proportional [N m/rad] and derivative [N m s/rad] gains of the joint
        torque tau (23) on e1 = theta - theta_d.
    kp2, kd2 : float
        Proportional [N/m] and derivative [N s/m] gains of the cart force u_m
        (24) on e2 = r - r_d.
    kp3, kd3 : float
        Proportional [N/m] and derivative [N s/m] gains of the tip force u_L
        (25) on e3 = w(L).
    kp4, kd4 : float
        Distributed spring [N/m^2] and damper [N s/m^2] that the voltage (26)
        puts on the link: (b h_L / beta_L) v_xx holds kp4 w + kd4 w_t.
    """

    kp1: float = 40.0
    kd1: float = 10.0
    kp2: float = 40.0
    kd2: float = 20.0
    kp3: float = 40.0
    kd3: float = 15.0
    kp4: float = 10.0
    kd4: float = 20.0


@dataclass(frozen=True)
class PIDGains:
    """Gains of the PID control with gravity compensation (62)-(65), Case 2.

    Parameters
    ----------
    k1, k2, k3 : float
        Proportional [N m/rad], derivative [N m s/rad] and integral
        [N m/(rad s)] gains of the joint torque tau (62) on e1.
    k4, k5, k6 : float
        Proportional [N/m], derivative [N s/m] and integral [N/(m s)] gains of
        the cart force u_m (63) on e2.
    k7, k8, k9 : float
        Proportional [N/m], derivative [N s/m] and integral [N/(m s)] gains of
        the tip force u_L (64) on e3 = w(L).
    k10, k11, k12 : float
        Gains of the voltage (65) on the double integrals of w, w_t and
        w - w(x, 0): v_xx = k10 w + k11 w_t + k12 (w - w(x, 0)) (no c1), in
        [V/m^3], [V s/m^3] and [V/m^3].
    """

    k1: float = 20.0
    k2: float = 10.0
    k3: float = 10.0
    k4: float = 20.0
    k5: float = 20.0
    k6: float = 2.0
    k7: float = 20.0
    k8: float = 15.0
    k9: float = 10.0
    k10: float = 10.0
    k11: float = 20.0
    k12: float = 10.0


@dataclass(frozen=True)
class Numerics:
    """Grid and time settings (the paper's: N = 10, dt = 2e-4 s, 4 s).

    Parameters
    ----------
    intervals : int
        Number N of equal intervals on the link (dx = L / N).
    dt : float or None
        Time step [s]; ``None`` picks a stable one from the scheme's
        stability bound (the paper's 2e-4 s on the paper's grid).
    t_end : float
        Simulated time [s].
    sample_rate : float
        Output sampling rate [Hz]; memory grows with samples, not steps.
    integrator : {"rk4", "implicit", "auto"}
        Time integrator (default ``"rk4"``, the paper's explicit scheme); see
        :func:`vfm_analysis.simulation.simulate.simulate`. A result's
        ``params.toml`` records the one that ran, so that rerunning it
        repeats the run.
    """

    intervals: int = PAPER_INTERVALS
    dt: float | None = None
    t_end: float = 4.0
    sample_rate: float = 1000.0
    integrator: str = "rk4"


@dataclass(frozen=True)
class Choices:
    """The paper's open points (model.md section 8), each a named switch.

    Parameters
    ----------
    pid_gravity_sign : {"compensating", "as_printed"}
        Sign of the gravity term of the PID voltage (65). The paper prints
        "+", which doubles gravity on the link; "compensating" (default)
        uses "-" as in (26).
    pid_boundary_voltage : {"law38", "zero"}
        v_x(L, t) under PID: the boundary law (38) (default) or zero.
    """

    pid_gravity_sign: str = "compensating"
    pid_boundary_voltage: str = "law38"


@dataclass(frozen=True)
class Actuators:
    """Limits and transport delays of the four actuators (not in the paper: none by default).

    Parameters
    ----------
    tau_max, u_m_max, u_L_max : float or None
        Symmetric limits |tau| <= tau_max [N m], |u_m| <= u_m_max [N],
        |u_L| <= u_L_max [N]; None (the default, the key absent) or ``inf``
        (stored as None): no limit.
    v_max : float or None
        Limit on the piezo voltage [V], |v(x, t)| <= v_max pointwise on the
        grid; None or ``inf``: no limit.
    tau_delay, u_m_delay, u_L_delay, v_delay : float
        Transport delay of each actuator [s] (0, the default: none): the
        actuator applies the demand of t - delay, zero before t = delay. The
        simulator realises it in whole time steps (see
        :mod:`vfm_analysis.simulation.actuation`).
    """

    tau_max: float | None = None
    u_m_max: float | None = None
    u_L_max: float | None = None
    v_max: float | None = None
    tau_delay: float = 0.0
    u_m_delay: float = 0.0
    u_L_delay: float = 0.0
    v_delay: float = 0.0

    def __post_init__(self) -> None:
        for a in ACTUATOR_NAMES:  # inf is no limit, stored as None (absent), as JSON and TOML can hold it
            value = getattr(self, f"{a}_max")
            if isinstance(value, float) and value == math.inf:
                object.__setattr__(self, f"{a}_max", None)

    def limit(self, name: str) -> float:
        """The limit of one actuator in its unit; inf for none.

        Parameters
        ----------
        name : {"tau", "u_m", "u_L", "v"}
            The actuator.

        Returns
        -------
        float
            ``|demand| <= limit``: [N m] for tau, [N] for u_m and u_L, [V] for
            v; ``math.inf`` when the actuator has no limit.
        """
        value = getattr(self, f"{name}_max")
        return math.inf if value is None else float(value)

    @property
    def active(self) -> bool:
        """True when any limit is set or any delay positive."""
        return any(getattr(self, f"{a}_max") is not None or getattr(self, f"{a}_delay") > 0
                   for a in ACTUATOR_NAMES)


#: The actuators of :class:`Actuators`, in the order of the simulator's records.
ACTUATOR_NAMES = ("tau", "u_m", "u_L", "v")


@dataclass(frozen=True)
class ControllerModel:
    """The plant values the paper's laws use (their nominal model); None: the plant's own.

    The laws' feed-forward (gravity compensation), their voltage gains c1 =
    beta_L / (h_L b) and c2 = h_L / b (b is the plant's) and the boundary
    voltage (38) use these; the plant keeps ``[plant]``. So a law can run
    with nominal values on a different plant.

    Parameters
    ----------
    rho : float or None
        Link mass per length [kg/m] the law assumes.
    M : float or None
        Tip mass [kg] the law assumes.
    g : float or None
        Gravity [m/s^2] the law assumes.
    h_L, beta_L : float or None
        Piezo constants [V m^2], [m^3/F] the law assumes.
    c2_tip_ratio : float
        Factor on c2 in the tip term (38) only, v_x(L) = c2_tip_ratio c2
        w_xxx(L) [-]; 1 by default.
    """

    rho: float | None = None
    M: float | None = None
    g: float | None = None
    h_L: float | None = None
    beta_L: float | None = None
    c2_tip_ratio: float = 1.0

    def resolved(self, plant: Plant) -> ControllerModel:
        """Every value given: the plant's where this one is None.

        Parameters
        ----------
        plant : Plant
            The plant whose values fill the ones left None.

        Returns
        -------
        ControllerModel
            A copy with no None left.
        """
        return replace(self, **{k: getattr(plant, k) for k in _NOMINAL if getattr(self, k) is None})

    def is_plant(self, plant: Plant) -> bool:
        """True when the law's values are the plant's (and c2_tip_ratio = 1): the paper's law.

        Parameters
        ----------
        plant : Plant
            The plant the law runs on.

        Returns
        -------
        bool
            Whether the law's nominal model is exactly ``plant``.
        """
        r = self.resolved(plant)
        return r.c2_tip_ratio == 1.0 and all(getattr(r, k) == getattr(plant, k) for k in _NOMINAL)


#: The plant values a law may assume differently (:class:`ControllerModel`).
_NOMINAL = ("rho", "M", "g", "h_L", "beta_L")


@dataclass(frozen=True)
class Sensors:
    """White noise on what the laws measure (not in the paper: none by default).

    The noise is added to the measurements a law sees (never to the plant's
    state): ``theta``, ``r``, the deflection ``w`` at the nodes x_1..x_N (the
    field the distributed voltage, its curvature and the gravity
    compensation are formed from; its tip node is ``w_L``), and their rates.
    Each is a Gaussian sample of the given standard deviation, drawn
    independently per measurement and per sensor sample and held over the
    sensor sample period (default: the time step dt). White noise held over a
    period T has the two-sided spectral density std^2 T: the same std has a
    smaller effect on a run with a smaller step (see
    :mod:`vfm_analysis.simulation.sensing`).

    Parameters
    ----------
    theta_std : float
        Noise on the joint angle theta [rad] (0, the default: none).
    r_std : float
        Noise on the cart position r [m].
    w_L_std : float
        Noise on the tip deflection w_L = w(L) [m] (e3 and the tip node of the field).
    w_std : float
        Noise on the deflection w(x_j) [m] at the interior nodes x_1..x_{N-1}.
    theta_t_std, r_t_std, w_L_t_std, w_t_std : float
        Noise on the measured rates theta_t [rad/s], r_t [m/s], w_L_t [m/s]
        and w_t(x_j) [m/s] at the interior nodes (``rates = "measured"`` only).
    seed : int
        Seed of the noise (numpy's default Generator): the same seed gives the same run.
    rates : {"measured", "differences"}
        ``measured``: the rates are measured, each with its own noise;
        ``differences``: the law sees the backward difference quotients of the
        noisy positions over one sensor sample period (their noise only).
    sample_period : float or None
        The sensor sample period [s] the noise is held over (and the
        differences taken over); None (the default): the time step. The
        simulator realises it in whole steps.
    """

    theta_std: float = 0.0
    r_std: float = 0.0
    w_L_std: float = 0.0
    w_std: float = 0.0
    theta_t_std: float = 0.0
    r_t_std: float = 0.0
    w_L_t_std: float = 0.0
    w_t_std: float = 0.0
    seed: int = 0
    rates: str = "measured"
    sample_period: float | None = None

    @property
    def active(self) -> bool:
        """True when the laws see anything but the exact state (a std above 0 or rates by differences)."""
        return self.rates != "measured" or any(getattr(self, k) > 0 for k in SENSOR_STDS)


#: The standard deviations of :class:`Sensors`, positions then rates.
SENSOR_STDS = ("theta_std", "r_std", "w_L_std", "w_std", "theta_t_std", "r_t_std", "w_L_t_std", "w_t_std")
#: The values ``sensors.rates`` may take.
SENSOR_RATES = ("measured", "differences")


#: The time integrators a run may ask for (``numerics.integrator``).
INTEGRATORS = ("rk4", "implicit", "auto")

CHOICE_VALUES = {
    "pid_gravity_sign": ("compensating", "as_printed"),
    "pid_boundary_voltage": ("law38", "zero"),
}


@dataclass(frozen=True)
class Params:
    """All parameters of a run, grouped as in the TOML file.

    Parameters
    ----------
    plant : Plant
        Physical constants, ``[plant]``.
    performance : Performance
        Performance functions of the proposed law, ``[performance]``.
    setpoint : SetPoint
        Desired joint angle and cart position, ``[setpoint]``.
    initial : Initial
        Initial state, ``[initial]``.
    proposed : ProposedGains
        Gains of the proposed law, ``[proposed]``.
    pid : PIDGains
        Gains of the PID baseline, ``[pid]``.
    numerics : Numerics
        Grid and time settings, ``[numerics]``.
    choices : Choices
        The paper's open points, ``[choices]``.
    actuators : Actuators
        Actuator limits and delays, ``[actuators]``.
    controller : ControllerModel
        The plant values the laws assume, ``[controller]``.
    sensors : Sensors
        Noise on what the laws measure, ``[sensors]``.
    """

    plant: Plant = field(default_factory=Plant)
    performance: Performance = field(default_factory=Performance)
    setpoint: SetPoint = field(default_factory=SetPoint)
    initial: Initial = field(default_factory=Initial)
    proposed: ProposedGains = field(default_factory=ProposedGains)
    pid: PIDGains = field(default_factory=PIDGains)
    numerics: Numerics = field(default_factory=Numerics)
    choices: Choices = field(default_factory=Choices)
    actuators: Actuators = field(default_factory=Actuators)
    controller: ControllerModel = field(default_factory=ControllerModel)
    sensors: Sensors = field(default_factory=Sensors)

    def __post_init__(self) -> None:
        validate(self)

    def replace(self, **groups: Any) -> Params:
        """Copy with some values changed: ``p.replace(plant={"M": 0.05})``.

        Parameters
        ----------
        **groups : dict or group dataclass
            By group name (``plant``, ``numerics``, ...): a dict of the keys to
            change in that group (numpy scalars taken as Python numbers), or a
            whole new group object.

        Returns
        -------
        Params
            The changed copy, validated.

        Raises
        ------
        ValueError
            On an unknown group or key, or a value :func:`validate` refuses.
        """
        changed = {}
        for name, values in groups.items():
            if name not in _GROUPS:
                raise ValueError(_unknown("table", name, _GROUPS))
            current = getattr(self, name)
            if isinstance(values, dict):
                _check_keys(name, values, current)
                changed[name] = replace(current, **{k: _plain(name, k, v) for k, v in values.items()})
            else:
                changed[name] = values
        return replace(self, **changed)


_GROUPS = {f.name: f.type for f in fields(Params)}
_GROUP_CLASSES = {
    "plant": Plant,
    "performance": Performance,
    "setpoint": SetPoint,
    "initial": Initial,
    "proposed": ProposedGains,
    "pid": PIDGains,
    "numerics": Numerics,
    "choices": Choices,
    "actuators": Actuators,
    "controller": ControllerModel,
    "sensors": Sensors,
}

# Physical constants that must be strictly positive (g may be zero: a
# gravity-free check is a legitimate study).
_POSITIVE_PLANT = ("L", "rho", "M", "EI", "I_h", "m", "a", "b", "c1p", "c2p", "h_L", "beta_L")


def _plain(group: str, key: str, value: Any) -> Any:
    """A numpy scalar as the Python number it holds (np.float64(0.05) -> 0.05, np.int64(20) -> 20).

    Integers given for real-valued keys become floats, as in a TOML file. A
    numpy bool stays refused like a Python bool (validation names it).
    """
    if hasattr(value, "dtype") and getattr(value, "shape", None) == () and hasattr(value, "item"):
        kind = value.dtype.kind
        if kind in "iuf":
            value = value.item()  # a float32 keeps its own value (0.05 as float32 is 0.0500000007...)
    default = getattr(_GROUP_CLASSES[group](), key) if group in _GROUP_CLASSES else None
    if (isinstance(default, float) or group in ("controller", "actuators")
            or (group, key) == ("sensors", "sample_period")) and isinstance(value, int) \
            and not isinstance(value, bool):
        value = float(value)
    return value


def paper() -> Params:
    """The paper's parameter set (Tables 1-3, Section 4).

    Returns
    -------
    Params
        Every group at its default, the paper's values.
    """
    return Params()


def physical() -> Params:
    """A physical link beside the paper's: aluminium with PZT-5A layers (:mod:`vfm_analysis.model.smartlink`).

    The link (L, rho, EI, a, b, c1p, c2p, h_L, beta_L) is
    :func:`~vfm_analysis.model.smartlink.smart_link`: the 640 x 50 x 3 mm
    aluminium beam of Behrens, Moheimani & Fleming (J. Sound Vib. 266 (2003)
    929-942) covered on both faces by 0.25 mm PZT-5A layers (data sheet
    values of Erturk & Inman 2011, Table E.1), h_L and beta_L by the paper's
    per-unit-length definitions. Hub, cart, payload, funnels, set points and
    the gains on the rigid coordinates are the paper's; the gains on the link
    (kp3, kd3, kp4, kd4; k7 .. k12) keep the paper's dimensionless values in
    the link's units (:func:`~vfm_analysis.model.smartlink.rescale_link_gains`).
    Undamped, as the paper's set; the material band is
    :func:`~vfm_analysis.model.smartlink.material_damping_band`.

    Returns
    -------
    Params
        The physical set.

    Examples
    --------
    >>> p = physical()
    >>> round(p.plant.EI, 2), round(p.plant.EI_eff, 2), round(p.proposed.kp4, 1)
    (12.45, 12.18, 480.9)
    """
    from dataclasses import asdict

    from vfm_analysis.model.smartlink import rescale_link_gains, smart_link

    base = paper()
    link = smart_link()
    old = {"L": base.plant.L, "rho": base.plant.rho, "EI": base.plant.EI}
    return base.replace(plant=link, proposed=rescale_link_gains(asdict(base.proposed), old, link),
                        pid=rescale_link_gains(asdict(base.pid), old, link))


#: The shipped parameter sets, by name (``vfm params --preset NAME``).
PRESETS = {"paper": paper, "physical": physical}


def preset(name: str) -> Params:
    """The shipped parameter set ``name`` (one of :data:`PRESETS`).

    Parameters
    ----------
    name : {"paper", "physical"}
        The preset's name.

    Returns
    -------
    Params
        The preset.

    Raises
    ------
    ValueError
        On an unknown name.
    """
    if name not in PRESETS:
        raise ValueError(_unknown("preset", name, PRESETS))
    return PRESETS[name]()


def preset_name(p: Params) -> str | None:
    """The shipped set ``p`` is, up to numerics and structural damping (``"paper"``, ``"physical"``), else None.

    Parameters
    ----------
    p : Params
        The parameters to recognise.

    Returns
    -------
    str or None
        The name in :data:`PRESETS` of the set ``p`` equals once its
        numerics and its plant's ``eta`` and ``zeta`` are reset; None when
        it is none of them.

    Examples
    --------
    >>> preset_name(physical().replace(plant={"eta": 1e-5}, numerics={"intervals": 80}))
    'physical'
    >>> preset_name(paper().replace(plant={"M": 0.05})) is None
    True
    """
    def core(q: Params) -> Params:
        """``q`` without its numerics and structural damping."""
        return replace(q, plant=replace(q.plant, eta=0.0, zeta=0.0), numerics=Numerics())

    for name, make in PRESETS.items():
        if core(p) == core(make()):
            return name
    return None


def _unknown(kind: str, name: str, allowed) -> str:
    close = difflib.get_close_matches(name, list(allowed), n=1)
    hint = f" (did you mean '{close[0]}'?)" if close else ""
    return f"unknown {kind} '{name}'{hint}; allowed: {', '.join(allowed)}"


def _check_keys(group: str, values: dict, current) -> None:
    names = [f.name for f in fields(current)]
    for key in values:
        if key not in names:
            raise ValueError(_unknown(f"key in [{group}]", key, names))


def _check_number(group: str, key: str, value: Any, *, integer: bool = False) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        kind = "an integer" if integer else "a number"
        raise ValueError(f"{group}.{key} must be {kind}, got {value!r}")
    if integer and not isinstance(value, int):
        raise ValueError(f"{group}.{key} must be an integer, got {value!r}")
    if not math.isfinite(value):
        raise ValueError(f"{group}.{key} must be finite, got {value!r}")


def _check_hardware(group: str, key: str, value: Any) -> None:
    """[actuators]: limits positive (None or inf: none), delays finite, >= 0; [controller]: None or positive."""
    if value is None and (group == "controller" or key.endswith("_max")):
        return
    if isinstance(value, bool) or not isinstance(value, (int, float)) or math.isnan(value):
        raise ValueError(f"{group}.{key} must be a number, got {value!r}")
    if key.endswith("_max"):
        if value <= 0:
            raise ValueError(f"{group}.{key} must be positive (inf: no limit), got {value!r}")
    elif not math.isfinite(value):
        raise ValueError(f"{group}.{key} must be finite, got {value!r}")
    elif key.endswith("_delay") and value < 0:
        raise ValueError(f"{group}.{key} must be non-negative (0: no delay), got {value!r}")
    elif group == "controller" and key != "g" and value <= 0:
        raise ValueError(f"{group}.{key} must be positive, got {value!r}")
    elif group == "controller" and value < 0:
        raise ValueError(f"{group}.{key} must be non-negative, got {value!r}")


def _check_sensor(key: str, value: Any) -> None:
    """[sensors]: stds finite and >= 0, seed a non-negative integer, rates named, sample_period None or > 0."""
    if key == "rates":
        if value not in SENSOR_RATES:
            raise ValueError(f"sensors.rates = {value!r} is not allowed; allowed: {', '.join(SENSOR_RATES)}")
        return
    if key == "seed":
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise ValueError(f"sensors.seed must be a non-negative integer, got {value!r}")
        return
    if key == "sample_period" and value is None:
        return
    if isinstance(value, bool) or not isinstance(value, (int, float)) or math.isnan(value):
        raise ValueError(f"sensors.{key} must be a number, got {value!r}")
    if not math.isfinite(value):
        raise ValueError(f"sensors.{key} must be finite, got {value!r}")
    if key == "sample_period" and value <= 0:
        raise ValueError(f"sensors.sample_period must be positive (absent: the time step), got {value!r}")
    if key.endswith("_std") and value < 0:
        raise ValueError(f"sensors.{key} must be non-negative (0: no noise), got {value!r}")


def validate(p: Params) -> None:
    """Refuse inconsistent parameters with a message naming the key.

    Parameters
    ----------
    p : Params
        The parameters to check (every :class:`Params` checks itself when
        built).

    Raises
    ------
    ValueError
        On a wrong type, a non-finite or non-positive physical constant,
        lambda_i0 <= lambda_iinf, l_i <= 0, an unknown choice or bad numerics.
        An initial error outside its performance bound is allowed here (the
        PID and linear studies may start anywhere); the proposed law refuses
        it when it is run (:func:`check_initial_errors`).
    """
    for group in _GROUPS:
        obj = getattr(p, group)
        if not isinstance(obj, _GROUP_CLASSES[group]):
            raise ValueError(f"[{group}] must be a {_GROUP_CLASSES[group].__name__}, got {type(obj).__name__}")
        for f in fields(obj):
            value = getattr(obj, f.name)
            if group == "choices":
                if value not in CHOICE_VALUES[f.name]:
                    raise ValueError(
                        f"choices.{f.name} = {value!r} is not allowed; allowed: "
                        + ", ".join(CHOICE_VALUES[f.name])
                    )
            elif group == "numerics" and f.name == "dt" and value is None:
                continue
            elif group in ("actuators", "controller"):
                _check_hardware(group, f.name, value)
            elif group == "sensors":
                _check_sensor(f.name, value)
            elif group == "numerics" and f.name == "integrator":
                if value not in INTEGRATORS:
                    raise ValueError(f"numerics.integrator = {value!r} is not allowed; allowed: "
                                     + ", ".join(INTEGRATORS))
            else:
                _check_number(group, f.name, value, integer=(group, f.name) == ("numerics", "intervals"))

    plant = p.plant
    for key in _POSITIVE_PLANT:
        if getattr(plant, key) <= 0:
            raise ValueError(f"plant.{key} must be positive, got {getattr(plant, key)!r}")
    if plant.g < 0:
        raise ValueError(f"plant.g must be non-negative, got {plant.g!r}")
    for key in ("eta", "zeta"):
        if getattr(plant, key) < 0:
            raise ValueError(f"plant.{key} must be non-negative, got {getattr(plant, key)!r}")
    if plant.EI_eff <= 0:
        raise ValueError(
            f"plant.EI - h_L^2/beta_L must be positive (short-circuit stiffness), got {plant.EI_eff!r}"
        )

    for i, (lam0, laminf, rate) in enumerate(p.performance.bounds(), start=1):
        if laminf <= 0:
            raise ValueError(f"performance.lambda{i}_inf must be positive, got {laminf!r}")
        if lam0 <= laminf:
            raise ValueError(
                f"performance.lambda{i}_0 = {lam0!r} must exceed lambda{i}_inf = {laminf!r}"
            )
        if rate <= 0:
            raise ValueError(f"performance.l{i} must be positive, got {rate!r}")

    for group in ("proposed", "pid"):
        for f in fields(getattr(p, group)):
            if getattr(getattr(p, group), f.name) < 0:
                raise ValueError(f"{group}.{f.name} must be non-negative, got {getattr(getattr(p, group), f.name)!r}")

    sensors = p.sensors
    if sensors.rates == "differences":
        for key in ("theta_t_std", "r_t_std", "w_L_t_std", "w_t_std"):
            if getattr(sensors, key) != 0:
                raise ValueError(f"sensors.{key} = {getattr(sensors, key)!r} needs sensors.rates = 'measured'; with "
                                 f"'differences' the rates are difference quotients of the noisy positions: "
                                 f"leave it 0")

    num = p.numerics
    if num.intervals < 4:
        raise ValueError(f"numerics.intervals must be at least 4, got {num.intervals!r}")
    if num.dt is not None and num.dt <= 0:
        raise ValueError(f"numerics.dt must be positive, got {num.dt!r}")
    if num.t_end <= 0:
        raise ValueError(f"numerics.t_end must be positive, got {num.t_end!r}")
    if num.sample_rate <= 0:
        raise ValueError(f"numerics.sample_rate must be positive, got {num.sample_rate!r}")



def check_initial_errors(p: Params) -> None:
    """Refuse initial errors outside the performance bounds: Assumption 2, |e_i(0)| < lambda_i(0).

    The proposed law (23)-(26) is defined only inside its funnels, so every
    run of it checks this first; the other cases and the linear models do not
    need it.

    Parameters
    ----------
    p : Params
        The parameters whose initial state and set point give e_i(0).

    Raises
    ------
    ValueError
        Naming the initial error, its value and the bound.

    Examples
    --------
    >>> from vfm_analysis.model.params import paper
    >>> check_initial_errors(paper())
    >>> check_initial_errors(paper().replace(setpoint={"theta_d": 0.5}))  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    ValueError: initial error initial.theta - setpoint.theta_d = -0.5 is outside its performance bound ...
    """
    errors0 = (
        ("initial.theta - setpoint.theta_d", p.initial.theta - p.setpoint.theta_d, "lambda1_0",
         p.performance.lambda1_0),
        ("initial.r - setpoint.r_d", p.initial.r - p.setpoint.r_d, "lambda2_0", p.performance.lambda2_0),
        ("initial.w_L", p.initial.w_L, "lambda3_0", p.performance.lambda3_0),
    )
    for what, err, key, bound in errors0:
        if abs(err) >= bound:
            raise ValueError(
                f"initial error {what} = {err:g} is outside its performance bound "
                f"performance.{key} = {bound:g} (Assumption 2 needs |e_i(0)| < lambda_i(0))"
            )


# ---------------------------------------------------------------- TOML


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    raise TypeError(f"cannot write {value!r} to TOML")


_TABLE_NOTES = {
    "plant": "Table 1 (SI units); EI_eff = EI - h_L^2/beta_L is derived",
    "performance": "performance functions (16), Table 2",
    "setpoint": "theta_d [rad], r_d [m]",
    "initial": "initial state; w_L [m] gives the static tip-load shape",
    "proposed": "gains of the proposed control (23)-(26), Table 3",
    "pid": "gains of the PID control with gravity compensation (62)-(65)",
    "numerics": "grid and time; omit dt to pick a stable step from the stability bound",
    "choices": "the paper's open points (model.md section 8)",
    "actuators": "actuator limits (inf: none) and transport delays [s] (0: none); not in the paper",
    "controller": "the plant values the laws assume (absent: the plant's); c2_tip_ratio scales c2 in (38) only",
    "sensors": "white noise on what the laws measure (std per sensor sample; 0: none), its seed and how rates are "
               "formed; not in the paper",
}


def to_toml(p: Params) -> str:
    """Render parameters as a TOML document (``dt = None`` is left out).

    Parameters
    ----------
    p : Params
        The parameters to write.

    Returns
    -------
    str
        The document, one commented table per group; the ``[actuators]``,
        ``[controller]`` and ``[sensors]`` tables only when they differ from their defaults,
        and None values left out. :func:`from_toml` reads it back to ``p``.
    """
    lines = ["# vfm_analysis parameters (Xing & Liu, JSV 2018). Edit and load again with vfm_analysis.load "
             "(or as a config file)."]
    for group in _GROUPS:
        obj = getattr(p, group)
        if group in ("actuators", "controller", "sensors") and obj == _GROUP_CLASSES[group]():
            continue  # the paper's ideal hardware and exact model: files written before these tables stay as they were
        lines += ["", f"# {_TABLE_NOTES[group]}", f"[{group}]"]
        for f in fields(obj):
            value = getattr(obj, f.name)
            if value is None:
                continue
            lines.append(f"{f.name} = {_toml_value(value)}")
    return "\n".join(lines) + "\n"


def from_dict(data: dict, base: Params | None = None) -> Params:
    """Build parameters from nested tables, starting from ``base`` (the paper's).

    Parameters
    ----------
    data : dict
        ``{group: {key: value}}`` as read from TOML; integers are accepted
        where floats are expected.
    base : Params, optional
        The values of the keys ``data`` leaves out (default :func:`paper`).

    Returns
    -------
    Params
        ``base`` with the values of ``data``, validated.

    Raises
    ------
    ValueError
        On an unknown table or key, a table that is not a table, or a value
        :func:`validate` refuses.
    """
    base = paper() if base is None else base
    if not isinstance(data, dict):
        raise ValueError("the configuration must be a table of tables")
    groups = {}
    for name, values in data.items():
        if name not in _GROUPS:
            raise ValueError(_unknown("table", name, _GROUPS))
        if not isinstance(values, dict):
            raise ValueError(f"[{name}] must be a table, got {values!r}")
        current = getattr(base, name)
        _check_keys(name, values, current)
        cleaned = {}
        for key, value in values.items():
            default = getattr(_GROUP_CLASSES[name](), key)
            # TOML writes 40 for 40.0; accept integers where floats are expected.
            if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
                value = float(value)
            if (name == "numerics" and key == "dt" or name in ("controller", "actuators")
                    or (name, key) == ("sensors", "sample_period")) and isinstance(value, int) \
                    and not isinstance(value, bool):
                value = float(value)
            cleaned[key] = value
        groups[name] = replace(current, **cleaned) if cleaned else current
    return replace(base, **groups)


def parse_toml(text: str) -> dict:
    """``tomllib.loads`` with one-line ValueErrors: malformed text, a document nested too deeply.

    A leading UTF-8 byte order mark (written by some Windows editors) is
    accepted and dropped; TOML itself does not allow it.

    Parameters
    ----------
    text : str
        The TOML document.

    Returns
    -------
    dict
        The document's tables, as ``tomllib`` reads them.

    Raises
    ------
    ValueError
        When ``text`` is not a str or not valid TOML.
    """
    if not isinstance(text, str):
        raise ValueError(f"a TOML document must be text (str), got {type(text).__name__}")
    if text.startswith("\ufeff"):
        text = text[1:]
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"malformed TOML: {exc}") from None
    except RecursionError:
        raise ValueError("malformed TOML: tables or arrays nested too deeply") from None


def from_toml(text: str, base: Params | None = None) -> Params:
    """Parse a TOML document into :class:`Params` (missing keys keep defaults).

    Parameters
    ----------
    text : str
        The TOML document, as written by :func:`to_toml` or by hand.
    base : Params, optional
        The values of the keys the document leaves out (default
        :func:`paper`).

    Returns
    -------
    Params
        The parameters, validated.

    Raises
    ------
    ValueError
        On malformed TOML, an unknown table or key, or a refused value.

    Examples
    --------
    >>> from_toml("plant.M = 0.05").plant.M
    0.05
    >>> from_toml(123)
    Traceback (most recent call last):
    ...
    ValueError: a TOML document must be text (str), got int
    """
    return from_dict(parse_toml(text), base)


#: Largest config or spec file read [bytes]; the package's own are a few kB.
MAX_TOML_BYTES = 1_000_000


def read_toml_text(path: str | Path, what: str = "config") -> str:
    """The text of a TOML file, with one-line errors naming it as ``what`` (config, spec, ...).

    Only a regular file of at most :data:`MAX_TOML_BYTES` is read: a FIFO,
    a device (``/dev/zero``) or a huge file is refused at once, before any
    read that could block or exhaust memory. A UTF-8 byte order mark is
    dropped (see :func:`parse_toml`).

    Parameters
    ----------
    path : str or Path
        The file.
    what : str, optional
        What the file is, for the error messages (default ``"config"``).

    Returns
    -------
    str
        The file's text, decoded as UTF-8.

    Raises
    ------
    ValueError
        When the file is missing, a directory, not a regular file, over
        :data:`MAX_TOML_BYTES`, unreadable or not UTF-8.
    """
    import os
    import stat

    path = Path(path)
    try:
        info = os.stat(path)
    except FileNotFoundError:
        raise ValueError(f"{what} file {path} does not exist") from None
    except OSError as exc:
        raise ValueError(f"cannot read {what} {path}: {exc.strerror or exc}") from None
    if stat.S_ISDIR(info.st_mode):
        raise ValueError(f"{what} {path} is a directory, not a TOML file")
    if not stat.S_ISREG(info.st_mode):
        raise ValueError(f"{what} {path} is not a regular file (a device, FIFO or socket); give a TOML file")
    if info.st_size > MAX_TOML_BYTES:
        raise ValueError(f"{what} {path} is {info.st_size} bytes; at most {MAX_TOML_BYTES} are read")
    try:
        with open(path, "rb") as handle:
            data = handle.read(MAX_TOML_BYTES + 1)  # the file may have grown since the stat
    except OSError as exc:
        raise ValueError(f"cannot read {what} {path}: {exc.strerror or exc}") from None
    if len(data) > MAX_TOML_BYTES:
        raise ValueError(f"{what} {path} is over {MAX_TOML_BYTES} bytes; at most {MAX_TOML_BYTES} are read")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"cannot read {what} {path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    return text[1:] if text.startswith("\ufeff") else text


def load(path: str | Path, base: Params | None = None) -> Params:
    """Read a TOML parameter file; errors name the file and the key.

    Parameters
    ----------
    path : str or Path
        The TOML file (read by :func:`read_toml_text`).
    base : Params, optional
        The values of the keys the file leaves out (default :func:`paper`).

    Returns
    -------
    Params
        The parameters, validated.

    Raises
    ------
    ValueError
        Naming the file, on an unreadable file or a refused key or value.
    """
    path = Path(path)
    text = read_toml_text(path, "config")
    try:
        return from_toml(text, base)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None
