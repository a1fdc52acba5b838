"""The closed loop's equilibrium when the law's own values ([controller]) are not the plant's.

With the law's rho, M, g (its gravity feed-forward) or h_L, beta_L (its
voltage gains c1, c2) not the plant's, gravity is no longer cancelled and the
set point (theta_d, r_d, w = 0) is no equilibrium. The loop then rests at a
shifted state: a static joint error e1 = theta - theta_d and deflection w
for the proposed law (23)-(26) (its Pi terms answer the static errors
nonlinearly; the cart error e2 is 0 since nothing but the law pushes the
cart at rest), and for PID (62)-(65) e1 = e2 = w_L = 0 with a static
deflection w and integral states z that hold the residual gravity.

The equilibrium solves, with every rate zero and lambda_i = lambda_i_inf,

    P(q) + G(q, z) = 0      (and, for PID, e1 = e2 = w_L = 0),

where P are the plant's static forces (elastic, with EI_eff, and gravity,
:func:`plant_at_rest`) and G the law's (:func:`vfm_analysis.controllers.paper.at_rest`),
by Newton's method with the analytic Jacobian (the loop's static stiffness),
continued from the plant's values (where the set point is the equilibrium)
to the law's along the straight line between them, the step halved where
Newton does not converge. The branch it follows is the one through the set
point; where that branch ends (a fold: the proposed law's Pi term has a
largest restoring force inside its funnel, so a residual load above it has no
equilibrium with |e_i| < lambda_i) no equilibrium is returned
(:class:`NoEquilibrium`). The linear models linearise about the result
(:func:`vfm_analysis.linear.models.assemble`); ``tests/test_equilibrium.py``
checks it against the settled state of a long damped simulation and the
linear loop against central differences of the simulator's right-hand side
about it.

Examples
--------
>>> from vfm_analysis import paper
>>> from vfm_analysis.linear.models import fd_operators
>>> p = paper().replace(controller={"rho": 0.0801})
>>> eq = equilibrium("proposed", fd_operators(p.plant, 10), p)
>>> 0 < abs(eq.errors[2]) < p.performance.lambda3_inf, eq.residual < 1e-12
(True, True)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vfm_analysis.controllers import paper as paper_laws
from vfm_analysis.model.params import ControllerModel

__all__ = ["Equilibrium", "NoEquilibrium", "equilibrium", "mass_at", "plant_at_rest", "MIN_STEP"]

#: The smallest continuation step (a fraction of the way from the plant's values to the law's).
MIN_STEP = 1e-7
_MAX_STEP = 0.25
_NEWTON_ITERATIONS = 12


class NoEquilibrium(ValueError):
    """The branch of equilibria through the set point ends before the law's values are reached."""


@dataclass(frozen=True)
class Equilibrium:
    """The closed loop at rest.

    Parameters
    ----------
    case : str
        ``pid`` or ``proposed``.
    q : ndarray (nq,)
        theta [rad], r [m] and the link coordinates [m].
    z : ndarray (nz,)
        The PID's integral states [rad s, m s, m s] (empty for the proposed law).
    errors : tuple of float
        e1 = theta - theta_d [rad], e2 = r - r_d [m], e3 = w_L [m].
    residual : float
        max |P + G| at ``q`` [N, N m] (and, for PID, of e1, e2, w_L).
    steps : int
        The continuation steps taken.
    """

    case: str
    q: np.ndarray
    z: np.ndarray
    errors: tuple
    residual: float
    steps: int

    @property
    def at(self) -> tuple:
        """(q, z), what the laws' ``linearisation(..., at=)`` takes."""
        return self.q, self.z


def plant_at_rest(params, ops, q) -> tuple[np.ndarray, np.ndarray]:
    """The plant's static generalised forces at q and their stiffness -dP/dq.

    Parameters
    ----------
    params : Params
        The plant (g, EI_eff; the operators carry its masses).
    ops : LinkOperators
        The link's operators (FD or modal).
    q : ndarray (nq,)
        theta [rad], r [m], link coordinates [m].

    Returns
    -------
    force : ndarray (nq,)
        -g (S1 cos(theta) - sin(theta) B) on theta (B = rho int w + M w_L), 0 on r, and on the link
        -EI_eff (bending) c - g cos(theta) (mass_sum) [N m, N, N].
    stiffness : ndarray (nq, nq)
        -d force / dq: EI_eff bending on the link and the gravity terms in theta.
    """
    pl = params.plant
    nq = ops.size + 2
    link = slice(2, nq)
    q = np.asarray(q, dtype=float)
    s, co = np.sin(q[0]), np.cos(q[0])
    c = q[link]
    B = float(ops.mass_sum @ c)
    P, K = np.zeros(nq), np.zeros((nq, nq))
    P[0] = -pl.g * (ops.first_moment * co - s * B)
    P[link] = -pl.EI_eff * (ops.bending @ c) - pl.g * co * ops.mass_sum
    K[0, 0] = -pl.g * (ops.first_moment * s + co * B)
    K[0, link] = K[link, 0] = -pl.g * s * ops.mass_sum
    K[link, link] = pl.EI_eff * ops.bending
    return P, K


def mass_at(ops, q) -> np.ndarray:
    """The mass matrix M(q) [kg, kg m, kg m^2] in (theta, r, link coordinates) at the state q.

    Parameters
    ----------
    ops : LinkOperators
        The link's operators.
    q : ndarray (nq,)
        theta [rad], r [m], link coordinates [m].

    Returns
    -------
    ndarray (nq, nq)
        M(q) (:func:`vfm_analysis.model.fd.mass_matrix` in the operators' coordinates).
    """
    nq = ops.size + 2
    link = slice(2, nq)
    q = np.asarray(q, dtype=float)
    s, co = np.sin(q[0]), np.cos(q[0])
    c = q[link]
    M = np.zeros((nq, nq))
    M[0, 0] = ops.hub_inertia + float(c @ ops.mass @ c)
    M[0, 1] = M[1, 0] = -(ops.first_moment * s + co * float(ops.mass_sum @ c))
    M[1, 1] = ops.total_mass
    M[0, link] = M[link, 0] = ops.moment
    M[1, link] = M[link, 1] = -s * ops.mass_sum
    M[link, link] = ops.mass
    return M


def _system(case, params, ops, y, lambdas, law):
    """The static residual R(y) and its Jacobian, y = (q, z)."""
    nq = ops.size + 2
    q, z = y[:nq], y[nq:]
    P, Kp = plant_at_rest(params, ops, q)
    G, Kl, Kz, _, _ = paper_laws.at_rest(case, params, ops, q, z if case == "pid" else None, lambdas, law)
    if case != "pid":
        return P + G, -(Kp + Kl)
    R = np.concatenate([P + G, [q[0] - params.setpoint.theta_d, q[1] - params.setpoint.r_d, ops.tip @ q[2:]]])
    J = np.zeros((nq + 3, nq + 3))
    J[:nq, :nq] = -(Kp + Kl)
    J[:nq, nq:] = -Kz
    J[nq, 0] = J[nq + 1, 1] = 1.0
    J[nq + 2, 2:nq] = ops.tip
    return R, J


def _newton(case, params, ops, y, lambdas, law):
    """Newton's method from y; (y, residual) or None when it does not converge.

    Converged: the update is below 1e-14 of the state, or it has stopped shrinking (by half) at below
    1e-9 of it, the floor that rounding sets on a fine grid's stiff link.
    """
    y = y.copy()
    previous = np.inf
    for _ in range(_NEWTON_ITERATIONS):
        R, J = _system(case, params, ops, y, lambdas, law)
        if not (np.all(np.isfinite(R)) and np.all(np.isfinite(J))):
            return None
        try:
            dy = np.linalg.solve(J, -R)
        except np.linalg.LinAlgError:
            return None
        y = y + dy
        size, scale = float(np.max(np.abs(dy))), 1.0 + float(np.max(np.abs(y)))
        if size <= 1e-14 * scale or (size <= 1e-9 * scale and size > 0.5 * previous):
            R, _ = _system(case, params, ops, y, lambdas, law)
            return (y, float(np.max(np.abs(R)))) if np.all(np.isfinite(R)) else None
        previous = size
    return None


def _blend(plant, law, s: float) -> ControllerModel:
    """The law's values a fraction s of the way from the plant's to ``law``'s."""
    values = {k: getattr(plant, k) + s * (getattr(law, k) - getattr(plant, k)) for k in paper_laws.EQUILIBRIUM_VALUES}
    if s == 1.0:
        values = {k: getattr(law, k) for k in paper_laws.EQUILIBRIUM_VALUES}
    return ControllerModel(**values, c2_tip_ratio=law.c2_tip_ratio)


def equilibrium(case: str, ops, params, lambdas=None) -> Equilibrium:
    """The equilibrium of the ``case`` loop with the law's values of ``params.controller`` (see the module docstring).

    Parameters
    ----------
    case : {"pid", "proposed"}
        The law.
    ops : LinkOperators
        The link's operators (FD or modal).
    params : Params
        Plant, gains, set point and the law's values.
    lambdas : sequence of 3 floats, optional
        Proposed only: the lambda_i of the Pi terms (lambda_i_inf by default).

    Returns
    -------
    Equilibrium
        The loop at rest on the branch through the set point.

    Raises
    ------
    NoEquilibrium
        When that branch ends (a fold, or the proposed law's errors reach their bounds) before the law's
        values are reached.
    """
    if case not in ("pid", "proposed"):
        raise ValueError(f"case must be 'pid' or 'proposed', got {case!r}")
    pl = params.plant
    law = params.controller.resolved(pl)
    nz = 3 if case == "pid" else 0
    y = np.zeros(ops.size + 2 + nz)
    y[0], y[1] = params.setpoint.theta_d, params.setpoint.r_d
    done, step, steps, residual = 0.0, _MAX_STEP, 0, 0.0
    if not paper_laws.set_point_breakers(params):
        done = 1.0  # the set point itself
    while done < 1.0:
        s = min(1.0, done + step)
        found = _newton(case, params, ops, y, lambdas, _blend(pl, law, s))
        if found is None:
            step /= 2.0
            if step < MIN_STEP:
                raise NoEquilibrium(f"no equilibrium of the {case} loop with the law's values "
                                    f"{_describe(law, pl)}: the branch through the set point ends about "
                                    f"{100 * done:.4g} % of the way from the plant's values to the law's")
            continue
        y, residual = found
        done, steps = s, steps + 1
        step = min(_MAX_STEP, 2.0 * step)
    nq = ops.size + 2
    q, z = y[:nq], y[nq:]
    errors = (float(q[0] - params.setpoint.theta_d), float(q[1] - params.setpoint.r_d), float(ops.tip @ q[2:]))
    return Equilibrium(case, q, z, errors, residual, steps)


def _describe(law, plant) -> str:
    """The law's values that differ from the plant's, as text."""
    return ", ".join(f"{k} = {getattr(law, k):g} (plant {getattr(plant, k):g})"
                     for k in paper_laws.EQUILIBRIUM_VALUES if getattr(law, k) != getattr(plant, k))
