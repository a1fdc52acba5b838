"""Balanced truncation beside modal truncation: a second family of design models.

Modal truncation keeps the n lowest modes of the link. Balanced truncation
keeps the states that matter most between the actuators and the sensors:
those of the largest Hankel singular values (HSVs) of the plant's
input-output map. Both give a design model of order 2 (n + 2) (the rigid
states theta, r, their rates and 2 n flexible states), on which the same
LQR + Kalman design (:func:`~vfm_analysis.spillover.models.lqr_observer_first_order`)
is built and then closed around the same truth with the same measures
(:func:`~vfm_analysis.spillover.models.evaluate`).

The balanced model of a plant (:func:`balanced_models`):

* **Rigid part kept exactly.** In the plant's mass-normalised modal
  coordinates eta = Phi^T M q the gravity-compensated plant splits into
  the rigid-body modes of theta and r (double integrators) and the flexible
  modes; the rigid part is kept as it is.
* **Flexible part balanced.** The undamped flexible modes sit on the
  imaginary axis, where the Gramians do not exist; they are computed with
  the modal damping ratio ``reference_damping`` added to each flexible mode
  (by default :data:`BALANCING_DAMPING`), in the coordinates
  (omega_k eta_k, eta_k_t), with the actuators scaled by the input scales of
  the LQR weights (10 N m, 40 N, 1 N) and the sensors by their noise, so the
  HSVs are dimensionless. The square-root method (square-root factors of the
  Gramians, solved by scipy's Bartels-Stewart Lyapunov solver and factored
  by a symmetric eigendecomposition, then an SVD) gives the truncation
  matrices V, W (W^T V = I) of the 2 n leading states. The projection does
  not depend on which square-root factor is taken, and the method needs
  only scipy (the test suite checks it against slycot's ``ab09ad`` where
  slycot is installed).
* **The design model** is the Petrov-Galerkin projection of the plant itself
  (its own damping, zero by default) on those states: at full order it is a
  similarity transform of the plant, so a design on it is the design on the
  plant; truncated, its poles leave the imaginary axis by
  :attr:`BalancedModel.projection_abscissa` (the smaller, the closer the
  reference-damped balancing is to the undamped limit). The a-priori bound
  holds for the reference-damped flexible part:
  sup_w sigma_max(G(jw) - G_r(jw)) <= 2 sum of the discarded HSVs
  (:attr:`BalancedModel.hankel_bound`, in the scaled units).

Examples
--------
>>> from vfm_analysis import paper
>>> source = plant_model("fd", 20, paper())
>>> bm = balanced_model(source, 2, strain=False)
>>> bm.nstates, bool(bm.hankel_bound < bm.hankel_singular_values[0])
(8, True)
>>> c = lqr_observer_first_order(bm)
>>> ev = evaluate_design(c, source)
>>> bool(ev.spectral_abscissa_design < 0)
True
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field

import control as ct
import numpy as np
import scipy.linalg

from vfm_analysis.model.params import Params, paper
from vfm_analysis.spillover.models import (
    _SENSOR_NOISE,
    _STRAIN_NOISE,
    ACTUATORS,
    STRAIN_POINTS,
    Controller,
    DesignEvaluation,
    PlantModel,
    _close_loop,
    evaluate,
    lqr_observer_first_order,
    plant_model,
)
from vfm_analysis.spillover.settings import DEFAULTS

__all__ = [
    "gramian_factor",
    "INPUT_SCALES",
    "BALANCING_DAMPING",
    "ProjectedDesign",
    "projected",
    "BalancedModel",
    "modal_truncation",
    "balanced_models",
    "balanced_model",
    "evaluate_design",
    "ReducedDesignEvaluation",
    "balanced_designs",
    "modal_designs",
    "kelvin_voigt",
    "critical_damping",
]

#: Actuator scales [N m, N, N] of the LQR input weights; the balancing weights the inputs with them.
INPUT_SCALES = (10.0, 40.0, 1.0)
#: Modal damping ratio added to the undamped flexible modes for the Gramians. Small, so that the
#: projection of the undamped plant on the balanced states stays close to conservative: at N = 80
#: with strain its poles leave the imaginary axis by at most 1e-2 1/s up to n = 79 with 1e-4, but by
#: up to 4e2 1/s at n = 60 with 1e-2 (the half-power bands 2 zeta omega of the dense high modes overlap
#: and the balanced states mix them).
BALANCING_DAMPING = 1e-4


def gramian_factor(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """A square-root factor R of the controllability Gramian of a stable (A, B): W = R^T R.

    W solves A W + W A^T + B B^T = 0 (:func:`scipy.linalg.solve_continuous_lyapunov`,
    Bartels-Stewart); R = diag(sqrt(l)) Q^T from its symmetric eigendecomposition
    W = Q diag(l) Q^T, with the eigenvalues that rounding makes negative set to 0.
    The observability Gramian's factor is ``gramian_factor(A.T, C.T)``.

    Parameters
    ----------
    A : ndarray (n, n)
        A stable state matrix [1/s].
    B : ndarray (n, m)
        The input matrix.

    Returns
    -------
    ndarray (n, n)
        R, with R^T R the controllability Gramian.

    Examples
    --------
    >>> A = np.array([[-1.0, 0.0], [0.0, -2.0]]); B = np.array([[1.0], [1.0]])
    >>> R = gramian_factor(A, B)
    >>> np.allclose(R.T @ R, [[1 / 2, 1 / 3], [1 / 3, 1 / 4]])
    True
    """
    W = scipy.linalg.solve_continuous_lyapunov(A, -B @ B.T)
    lam, Q = np.linalg.eigh((W + W.T) / 2)
    return np.sqrt(np.clip(lam, 0.0, None))[:, None] * Q.T


# ------------------------------------------------------------------ first-order design models


@dataclass(frozen=True)
class ProjectedDesign:
    """A first-order design model: a Petrov-Galerkin projection of a plant.

    The design state z stands for the source's state x = (q, q_t) as
    x = V z; its dynamics are z_t = W^T (A x + B u) with W^T V = I.

    Parameters
    ----------
    source : PlantModel
        The plant whose coordinates define the physical signals (outputs
        theta [rad], r [m], w_L [m], strains [1/m]; inputs tau [N m], u_m [N],
        u_L [N]).
    right, left : ndarray (2 nq, nz)
        V and W.
    size : int
        The order n reported as ``design_modes`` (flexible modes, or pairs of
        balanced flexible states).
    name : str
        ``"modal"``, ``"fd"`` or ``"balanced"``.
    """

    source: PlantModel
    right: np.ndarray
    left: np.ndarray
    size: int
    name: str

    @property
    def reduction(self) -> str | None:
        """The family of the design model, ``"modal"`` or ``"balanced"`` (None for a full model)."""
        return self.name if self.name in ("modal", "balanced") else None

    @property
    def nstates(self) -> int:
        """Order nz of the design model."""
        return self.right.shape[1]

    def matrices(self, *, damping: np.ndarray | None = None, strain: bool = True):
        """(A, B, C) of the design model with actuators :data:`ACTUATORS` and the measured positions.

        ``damping`` replaces the source's damping matrix D (nq, nq) before
        the projection (the reference-damped model of a balanced one).

        Parameters
        ----------
        damping : ndarray (nq, nq), optional
            Damping matrix [N s/m ...] to use instead of the source's.
        strain : bool, optional
            Whether the strain gauges are among the measured outputs (default
            True).

        Returns
        -------
        A : ndarray (nz, nz)
            W^T A_source V [1/s].
        B : ndarray (nz, 3)
            W^T B_source, the actuators tau, u_m, u_L.
        C : ndarray (p, nz)
            C_source V, the measured positions (:meth:`outputs`).
        """
        Cp, _ = self.source.measurement_rows(strain)
        full = self.source.state_space(ACTUATORS, Cp, np.zeros_like(Cp), self.outputs(strain), damping=damping)
        return self.left.T @ full.A @ self.right, self.left.T @ full.B, full.C @ self.right

    def outputs(self, strain: bool = True) -> tuple[str, ...]:
        """Names of the measured signals.

        Parameters
        ----------
        strain : bool, optional
            Whether the strain gauges are included (default True).

        Returns
        -------
        tuple of str
            ``theta``, ``r``, ``w_L`` and, with strain, the gauges' names.
        """
        return self.source.measurement_rows(strain)[1]

    def system(self, *, strain: bool = True, damping: np.ndarray | None = None) -> ct.StateSpace:
        """The design model as a ``control.StateSpace`` (inputs tau, u_m, u_L; measured outputs).

        Parameters
        ----------
        strain : bool, optional
            Whether the strain gauges are among the outputs (default True).
        damping : ndarray (nq, nq), optional
            Damping matrix to use instead of the source's (see :meth:`matrices`).

        Returns
        -------
        control.StateSpace
            States ``z[0]..``, named ``<name><size>``.
        """
        A, B, C = self.matrices(damping=damping, strain=strain)
        return ct.ss(A, B, C, np.zeros((C.shape[0], B.shape[1])), inputs=list(ACTUATORS),
                     outputs=list(self.outputs(strain)), states=[f"z[{i}]" for i in range(A.shape[0])],
                     name=f"{self.name}{self.size}")

    def closed_loop(self, controller: Controller) -> np.ndarray:
        """Closed-loop A of ``controller`` around this design model (as ``_close_loop`` on a plant).

        Parameters
        ----------
        controller : vfm_analysis.spillover.models.Controller
            A design whose measurements are this model's outputs (its
            ``strain`` setting chooses them).

        Returns
        -------
        ndarray (nz + nk, nz + nk)
            The closed loop's state matrix [1/s] in (z, controller states).
        """
        strain = bool(controller.settings.get("strain", True))
        A, B, C = self.matrices(strain=strain)
        sysc = controller.system
        Ak, Bk, Ck, Dk = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (sysc.A, sysc.B, sysc.C, sysc.D))
        n, nk = A.shape[0], sysc.nstates
        Acl = np.zeros((n + nk, n + nk))
        Acl[:n, :n] = A + B @ Dk @ C
        if nk:
            Acl[:n, n:] = B @ Ck
            Acl[n:, :n] = Bk @ C
            Acl[n:, n:] = Ak
        return Acl


def projected(plant: PlantModel) -> ProjectedDesign:
    """A plant model as a first-order design model of itself (V = W = I).

    Parameters
    ----------
    plant : PlantModel
        The plant.

    Returns
    -------
    ProjectedDesign
        The plant with identity projections, named after its family.

    Examples
    --------
    >>> d = projected(plant_model("modal", 2))
    >>> d.name, d.size, d.nstates
    ('modal', 2, 8)
    """
    eye = np.eye(2 * plant.nq)
    return ProjectedDesign(plant, eye, eye.copy(), plant.size, plant.model)


def evaluate_design(controller: Controller, truth: PlantModel) -> DesignEvaluation:
    """:func:`~vfm_analysis.spillover.models.evaluate` for a design on any design model.

    ``evaluate`` itself computes every measure; for a design on a
    :class:`ProjectedDesign` it takes the design-model eigenvalues from
    :meth:`ProjectedDesign.closed_loop`. This wrapper only checks the design model's type.

    Parameters
    ----------
    controller : vfm_analysis.spillover.models.Controller
        The design; its ``design`` is a PlantModel or a ProjectedDesign.
    truth : PlantModel
        The plant it is closed around.

    Returns
    -------
    DesignEvaluation
        Every measure of :func:`~vfm_analysis.spillover.models.evaluate`.

    Raises
    ------
    ValueError
        When the controller's design model is of another type.
    """
    design = controller.design
    if not isinstance(design, (PlantModel, ProjectedDesign)):
        raise ValueError(f"controller.design must be a PlantModel or a ProjectedDesign, got {type(design).__name__}")
    return evaluate(controller, truth)


# ------------------------------------------------------------------ balanced truncation


@dataclass(frozen=True)
class BalancedModel(ProjectedDesign):
    """A balanced truncation of a plant: exact rigid part, 2 n balanced flexible states.

    Parameters
    ----------
    source : PlantModel
        The plant reduced (as in :class:`ProjectedDesign`).
    right, left : ndarray (2 nq, nz)
        V and W: the rigid part's modal columns, then the balanced ones.
    size : int
        The order n (pairs of balanced flexible states).
    name : str
        ``"balanced"``.
    hankel_singular_values : ndarray (2 N,)
        All HSVs of the reference-damped, scaled flexible part (dimensionless), descending.
    hankel_bound : float
        2 sum of the discarded HSVs: the a-priori bound on
        sup_w sigma_max of the scaled flexible error (dimensionless).
    reference_damping : float
        Modal damping ratio added to the flexible modes for the Gramians.
    strain : bool
        Whether the strain gauges are among the balanced outputs.
    input_scale, output_scale : ndarray
        The scales [N m, N, N] and [rad, m, m, 1/m...] of the balanced inputs and outputs.
    """

    hankel_singular_values: np.ndarray = field(default=None, repr=False)
    hankel_bound: float = 0.0
    reference_damping: float = BALANCING_DAMPING
    strain: bool = True
    input_scale: np.ndarray = field(default=None, repr=False)
    output_scale: np.ndarray = field(default=None, repr=False)

    @property
    def projection_abscissa(self) -> float:
        """max Re of the design model's open-loop poles [1/s] (0 for the undamped plant itself)."""
        return float(np.max(np.linalg.eigvals(self.matrices(strain=self.strain)[0]).real))

    def reference_damping_matrix(self) -> np.ndarray:
        """D (nq, nq) of the source plus ``reference_damping`` on each flexible mode [N s/m ...].

        Returns
        -------
        ndarray (nq, nq)
            D + M Phi_f diag(2 zeta_ref omega_k) Phi_f^T M, Phi_f the source's
            mass-normalised flexible modes.
        """
        src = self.source
        so = src.second_order
        M = so.mass
        phi = src.shapes[:, 2:]
        omega = src.frequencies[2:]
        return so.damping + M @ phi @ np.diag(2 * self.reference_damping * omega) @ phi.T @ M

    def scaled_system(self, *, reference: bool = True) -> ct.StateSpace:
        """The reduced model with inputs and outputs scaled as balanced (reference-damped by default).

        Parameters
        ----------
        reference : bool, optional
            Project the reference-damped source (default True) or the
            source's own damping.

        Returns
        -------
        control.StateSpace
            Inputs times :attr:`input_scale`, outputs over
            :attr:`output_scale` (dimensionless signals).
        """
        A, B, C = self.matrices(strain=self.strain, damping=self.reference_damping_matrix() if reference else None)
        B = B * self.input_scale[None, :]
        C = C / self.output_scale[:, None]
        return ct.ss(A, B, C, np.zeros((C.shape[0], B.shape[1])), inputs=list(ACTUATORS),
                     outputs=list(self.outputs(self.strain)), name=f"balanced{self.size}_scaled")

    def flexible_part(self, *, reference: bool = True) -> ct.StateSpace:
        """The scaled flexible states only (the balanced block, without the rigid part).

        Parameters
        ----------
        reference : bool, optional
            Reference-damped (default True) or the source's own damping.

        Returns
        -------
        control.StateSpace
            The 2 n balanced states of :meth:`scaled_system`.
        """
        sys = self.scaled_system(reference=reference)
        f = slice(4, sys.nstates)
        return ct.ss(sys.A[f, f], sys.B[f], sys.C[:, f], sys.D)

    def rigid_part(self) -> ct.StateSpace:
        """The scaled rigid states only: modal eta_1, eta_2 of theta, r and their rates.

        Returns
        -------
        control.StateSpace
            The four rigid states of :meth:`scaled_system` (own damping).
        """
        sys = self.scaled_system(reference=False)
        return ct.ss(sys.A[:4, :4], sys.B[:4], sys.C[:, :4], sys.D)


def _scales(strain: bool):
    noise = np.array(list(_SENSOR_NOISE) + ([_STRAIN_NOISE] * len(STRAIN_POINTS) if strain else []))
    return np.array(INPUT_SCALES), noise


def _check_order(n, size: int) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= n <= size:
        raise ValueError(f"orders must be integers from 1 to the source's {size} flexible modes, got {n!r}")
    return int(n)


def _modal_transforms(source: PlantModel):
    """x = T_r (eta_r, eta_r_t) + T_f xi and the inverse rows S_r, S_f; xi = (omega eta_f, eta_f_t).

    eta = Phi^T M q are the mass-normalised modal coordinates of the source
    (Phi^T M Phi = I); the first two modes are the rigid ones of theta and r.
    """
    so = source.second_order
    M = so.mass
    phi = source.shapes
    omega = source.frequencies
    nq = source.nq
    if not (omega[0] == 0 and omega[1] == 0 and omega[2] > 0):
        raise ValueError("the source must have exactly two rigid-body modes (theta, r) and flexible ones")
    phi_r, phi_f, w = phi[:, :2], phi[:, 2:], omega[2:]
    m = w.size
    T_r = np.zeros((2 * nq, 4))
    T_r[:nq, :2] = phi_r
    T_r[nq:, 2:] = phi_r
    S_r = np.zeros((4, 2 * nq))
    S_r[:2, :nq] = phi_r.T @ M
    S_r[2:, nq:] = phi_r.T @ M
    T_f = np.zeros((2 * nq, 2 * m))
    T_f[:nq, :m] = phi_f / w[None, :]
    T_f[nq:, m:] = phi_f
    S_f = np.zeros((2 * m, 2 * nq))
    S_f[:m, :nq] = w[:, None] * (phi_f.T @ M)
    S_f[m:, nq:] = phi_f.T @ M
    return T_r, S_r, T_f, S_f


def modal_truncation(source: PlantModel, n: int) -> ProjectedDesign:
    """The n lowest modes of a plant (rigid part and flexible modes 1..n) as a design model.

    The modal truncation of the same plant that :func:`balanced_model`
    reduces (for the FD truth: its own modes, not the analytic ones of
    ``plant_model("modal", n)``); at n = N a similarity transform of it.

    Parameters
    ----------
    source : PlantModel
        The plant to truncate.
    n : int
        Flexible modes kept, 1 to the source's size.

    Returns
    -------
    ProjectedDesign
        Of order 2 (n + 2), named ``"modal"``.

    Raises
    ------
    ValueError
        When ``source`` is not a PlantModel, n is out of range, or the
        source has not exactly two rigid-body modes.

    Examples
    --------
    >>> d = modal_truncation(plant_model("fd", 10), 3)
    >>> d.name, d.nstates
    ('modal', 10)
    """
    if not isinstance(source, PlantModel):
        raise ValueError(f"source must be a PlantModel, got {type(source).__name__}")
    n = _check_order(n, source.size)
    T_r, S_r, T_f, S_f = _modal_transforms(source)
    m = source.size
    keep = np.r_[0:n, m : m + n]
    return ProjectedDesign(source, np.hstack([T_r, T_f[:, keep]]), np.hstack([S_r.T, S_f[keep].T]), n, "modal")


def balanced_models(source: PlantModel, orders, *, strain: bool = True,
                    reference_damping: float = BALANCING_DAMPING) -> tuple[BalancedModel, ...]:
    """Balanced truncations of a plant model to several orders (one balancing).

    Parameters
    ----------
    source : PlantModel
        The plant to reduce (normally the FD truth, ``plant_model("fd", N)``).
    orders : sequence of int
        Orders n: the models keep the rigid part and 2 n balanced flexible states.
    strain : bool
        Balance towards theta, r, w_L and the strain gauges (True) or the first three only.
    reference_damping : float
        Modal damping ratio added to every flexible mode for the Gramians
        (may be 0 if the source's own damping makes every flexible mode decay).

    Returns
    -------
    tuple of BalancedModel
        One per order, in the order of ``orders``, from the same Gramians.

    Raises
    ------
    ValueError
        For orders outside 1..N, a negative or non-finite reference damping,
        or a flexible part that does not decay.
    """
    if not isinstance(source, PlantModel):
        raise ValueError(f"source must be a PlantModel, got {type(source).__name__}")
    orders = [_check_order(n, source.size) for n in np.atleast_1d(orders).tolist()] if np.size(orders) else []
    if not orders:
        raise ValueError("orders must name at least one order")
    if not np.isfinite(reference_damping) or reference_damping < 0:
        raise ValueError(f"reference_damping must be finite and >= 0, got {reference_damping!r}")
    T_r, S_r, T_f, S_f = _modal_transforms(source)
    nq = source.nq
    u_scale, y_scale = _scales(strain)
    base = BalancedModel(source, np.eye(2 * nq), np.eye(2 * nq), source.size, "balanced",
                         reference_damping=float(reference_damping), strain=bool(strain),
                         input_scale=u_scale, output_scale=y_scale)
    D_ref = base.reference_damping_matrix()
    Cp, names = source.measurement_rows(strain)
    full = source.state_space(ACTUATORS, Cp, np.zeros_like(Cp), names, damping=D_ref)
    A_f = S_f @ full.A @ T_f
    B_f = S_f @ full.B * u_scale[None, :]
    C_f = full.C @ T_f / y_scale[:, None]
    coupling = np.abs(S_r @ full.A @ T_f).max() + np.abs(S_f @ full.A @ T_r).max()
    if coupling > 1e-9 * max(1.0, np.abs(A_f).max()):
        raise ValueError(f"the source's damping couples its rigid and flexible modes ({coupling:.3g}); "
                         "balanced truncation here needs them decoupled")
    if np.max(np.linalg.eigvals(A_f).real) >= 0:
        raise ValueError("the flexible part does not decay: give reference_damping > 0")
    Rc = gramian_factor(A_f, B_f)  # Wc = Rc^T Rc
    Ro = gramian_factor(A_f.T, C_f.T)  # Wo = Ro^T Ro
    U, hsv, Zt = np.linalg.svd(Ro @ Rc.T)
    # SLICOT's default for the minimal order (ab09ad): HSVs below (number of states) eps sigma_1 are rounding.
    resolved = int(np.sum(hsv > hsv.size * np.finfo(float).eps * hsv[0]))
    models = []
    for n in orders:
        r = 2 * n
        if r > resolved:
            raise ValueError(f"orders: n = {n} keeps {r} balanced states, but only {resolved} Hankel singular values "
                             f"are above the rounding level (n <= {resolved // 2} allowed here)")
        V_b = Rc.T @ Zt[:r].T / np.sqrt(hsv[:r])[None, :]
        W_b = Ro.T @ U[:, :r] / np.sqrt(hsv[:r])[None, :]
        V = np.hstack([T_r, T_f @ V_b])
        W = np.hstack([S_r.T, S_f.T @ W_b])
        models.append(dataclasses.replace(base, right=V, left=W, size=n, hankel_singular_values=hsv.copy(),
                                          hankel_bound=float(2 * np.sum(hsv[r:]))))
    return tuple(models)


def balanced_model(source: PlantModel, n: int, *, strain: bool = True,
                   reference_damping: float = BALANCING_DAMPING) -> BalancedModel:
    """The balanced truncation of order n of a plant (see :func:`balanced_models`).

    Parameters
    ----------
    source : PlantModel
        The plant to reduce.
    n : int
        Order: the model keeps the rigid part and 2 n balanced flexible states.
    strain : bool, optional
        Balance towards the strain gauges too (default True).
    reference_damping : float, optional
        Modal damping ratio added for the Gramians (default
        :data:`BALANCING_DAMPING`).

    Returns
    -------
    BalancedModel
        The truncation.
    """
    return balanced_models(source, [n], strain=strain, reference_damping=reference_damping)[0]


# ------------------------------------------------------------------ critical damping (to fold into the study's)


def kelvin_voigt(truth: PlantModel, eta: float) -> PlantModel:
    """The truth with Kelvin-Voigt damping eta [s] of the link: D_link += eta K_link.

    Stiffness-proportional: each clamped-link mode decays at eta omega_k^2 / 2
    (model.md 8b). Stands in for the plant's own damping model until the
    study's truth carries it.

    Parameters
    ----------
    truth : PlantModel
        The plant.
    eta : float
        Kelvin-Voigt time constant [s], finite and >= 0.

    Returns
    -------
    PlantModel
        A copy with the link's damping increased by eta times its stiffness.
    """
    if not np.isfinite(eta) or eta < 0:
        raise ValueError(f"eta must be finite and >= 0, got {eta!r}")
    so = truth.second_order
    D = so.damping.copy()
    D[2:, 2:] += eta * so.stiffness[2:, 2:]
    return dataclasses.replace(truth, second_order=dataclasses.replace(so, damping=D))


def critical_damping(controller: Controller, truth_at: Callable[[float], PlantModel], *, eta_max: float = 1e-3,
                     eta_min: float = 1e-12, rtol: float = 1e-2):
    """Smallest eta [s] in [eta_min, eta_max] for which the controller is stable on ``truth_at(eta)``.

    Bisection (geometric) on the spectral abscissa of the closed loop,
    assuming one threshold. Returns 0.0 if stable undamped, None if unstable
    at ``eta_max``, else the smallest value found stable (to ``rtol``); a
    design still stable at ``eta_min`` returns ``eta_min``.

    This is a stand-in to be replaced by the study's bisection (with its
    eta and zeta) when that lands; its callable interface is the same.

    Parameters
    ----------
    controller : vfm_analysis.spillover.models.Controller
        The design.
    truth_at : callable
        ``truth_at(eta)``, the truth with Kelvin-Voigt damping eta [s].
    eta_max, eta_min : float, optional
        The range searched [s] (default 1e-3 and 1e-12).
    rtol : float, optional
        Relative width of the final bracket (default 1e-2).

    Returns
    -------
    float or None
        The critical eta [s]: 0.0 when stable undamped, None when unstable at
        ``eta_max``, else the smallest eta found stable (within ``rtol`` of
        the threshold, or ``eta_min`` when stable there, or the last stable
        decade when the threshold lies within a decade above ``eta_min``).
    """
    if not 0 < eta_min < eta_max or not np.isfinite(eta_max):
        raise ValueError(f"need 0 < eta_min < eta_max finite, got eta_min={eta_min!r}, eta_max={eta_max!r}")

    def stable(eta):
        """Whether every closed-loop eigenvalue on ``truth_at(eta)`` has a negative real part."""
        return np.max(np.linalg.eigvals(_close_loop(controller, truth_at(eta))).real) < 0

    if stable(0.0):
        return 0.0
    if not stable(eta_max):
        return None
    hi, lo = eta_max, None
    while lo is None:  # decades down to the first unstable value
        trial = hi / 10
        if trial < eta_min:
            return eta_min if stable(eta_min) else hi
        if stable(trial):
            hi = trial
        else:
            lo = trial
    while hi / lo > 1 + rtol:
        mid = np.sqrt(hi * lo)
        if stable(mid):
            hi = mid
        else:
            lo = mid
    return float(hi)


# ------------------------------------------------------------------ the two families side by side


@dataclass(frozen=True)
class ReducedDesignEvaluation:
    """A design's :class:`DesignEvaluation` with the family of its design model.

    Parameters
    ----------
    evaluation : DesignEvaluation
        The design's measures on the truth.
    reduction : str
        ``"modal"`` or ``"balanced"``.
    design_modes : int
        Order n of the design model (flexible modes or balanced pairs).
    hankel_bound : float or None
        Balanced only: the a-priori bound 2 sum of discarded HSVs (dimensionless, scaled signals).
    hankel_singular_values : ndarray or None
        Balanced only: every HSV of the reference-damped flexible part.
    critical_damping : float, None or NaN
        Smallest Kelvin-Voigt eta [s] found stable on the truth (0: stable
        undamped; None: unstable up to ``eta_max``); NaN if not computed.
    eta_max : float or None
        Top of the eta range searched.
    """

    evaluation: DesignEvaluation
    reduction: str
    design_modes: int
    hankel_bound: float | None = None
    hankel_singular_values: np.ndarray | None = field(default=None, repr=False)
    critical_damping: float | None = float("nan")
    eta_max: float | None = None

    @property
    def strain(self) -> bool:
        """Whether the design also measures strain (its ``strain`` setting)."""
        return bool(self.evaluation.settings.get("strain"))

    @property
    def spectral_abscissa_truth(self) -> float:
        """The evaluation's spectral abscissa of the closed loop on the truth [1/s]."""
        return self.evaluation.spectral_abscissa_truth

    @property
    def spectral_abscissa_design(self) -> float:
        """The evaluation's spectral abscissa of the closed loop on the design model [1/s]."""
        return self.evaluation.spectral_abscissa_design

    def as_dict(self, residual_listed: int = 10) -> dict:
        """The evaluation's JSON entry plus ``reduction``, ``design_modes`` and (balanced) ``hankel_bound``.

        Parameters
        ----------
        residual_listed : int, optional
            How many residual modes the entry lists (default 10; see
            :meth:`DesignEvaluation.as_dict`).

        Returns
        -------
        dict
            The entry, with ``critical_damping`` (``eta``, ``eta_max``) when it
            was computed.
        """
        out = self.evaluation.as_dict(residual_listed)
        out["reduction"] = self.reduction
        out["design_modes"] = self.design_modes
        if self.reduction == "balanced":
            out["hankel_bound"] = self.hankel_bound
        cd = self.critical_damping
        if cd is None or np.isfinite(cd):
            out["critical_damping"] = {"eta": cd, "eta_max": self.eta_max}
        return out


def _default_truth(params, truth):
    return plant_model("fd", DEFAULTS["intervals"], params) if truth is None else truth


def _critical(controller, truth, critical, eta_max):
    if critical is None:
        return float("nan")
    return critical(controller, lambda eta: kelvin_voigt(truth, eta), eta_max=eta_max)


def _strains(strain):
    values = (strain,) if isinstance(strain, (bool, np.bool_)) else tuple(strain)
    if not values or any(not isinstance(s, (bool, np.bool_)) for s in values):
        raise ValueError(f"strain must be a bool or a sequence of bools, got {strain!r}")
    return values


def balanced_designs(params: Params | None = None, *, truth: PlantModel | None = None,
                     orders=DEFAULTS["modes"], strain=(True, False), observer_scale: float = 1.0,
                     source: PlantModel | None = None, reference_damping: float = BALANCING_DAMPING,
                     critical=None, eta_max: float = 1e-3) -> list[ReducedDesignEvaluation]:
    """LQR + Kalman designs on balanced truncations, evaluated on the truth.

    Parameters
    ----------
    params : Params, optional
        The paper's by default.
    truth : PlantModel, optional
        Default: the FD plant with the study's N (``DEFAULTS["intervals"]``).
    orders : sequence of int
        Orders n (default the study's modal orders).
    strain : bool or sequence of bool
        With strain gauges, without, or both (default).
    observer_scale : float
        As in :func:`~vfm_analysis.spillover.models.lqr_observer`.
    source : PlantModel, optional
        The plant that is reduced (default: the truth itself).
    reference_damping : float
        See :func:`balanced_models`.
    critical : callable, optional
        ``critical(controller, truth_at, eta_max=...)``, e.g. :func:`critical_damping`;
        ``truth_at(eta)`` is the truth with Kelvin-Voigt damping eta. None: not computed.
    eta_max : float
        Top of the eta range [s].

    Returns
    -------
    list of ReducedDesignEvaluation
        Per strain setting, per order.
    """
    params = paper() if params is None else params
    truth = _default_truth(params, truth)
    source = truth if source is None else source
    out = []
    for s in _strains(strain):
        for bm in balanced_models(source, orders, strain=s, reference_damping=reference_damping):
            c = lqr_observer_first_order(bm, params, observer_scale=observer_scale, strain=s)
            out.append(ReducedDesignEvaluation(evaluate_design(c, truth), "balanced", bm.size, bm.hankel_bound,
                                               bm.hankel_singular_values, _critical(c, truth, critical, eta_max),
                                               eta_max if critical is not None else None))
    return out


def modal_designs(params: Params | None = None, *, truth: PlantModel | None = None, orders=DEFAULTS["modes"],
                  strain=(True, False), observer_scale: float = 1.0, critical=None,
                  eta_max: float = 1e-3) -> list[ReducedDesignEvaluation]:
    """The study's modal designs, on ``plant_model("modal", n)``, through the same path as the balanced ones.

    The design is :func:`lqr_observer_first_order` on the modal model (the
    design of :func:`lqr_observer` with an accurate Riccati solution), the
    measures those of :func:`evaluate_design`.

    Parameters
    ----------
    params : Params, optional
        The paper's by default.
    truth : PlantModel, optional
        Default: the FD plant with the study's N (``DEFAULTS["intervals"]``).
    orders : sequence of int
        Modes n of the design models (default the study's).
    strain : bool or sequence of bool
        With strain gauges, without, or both (default).
    observer_scale : float
        As in :func:`~vfm_analysis.spillover.models.lqr_observer`.
    critical : callable, optional
        As in :func:`balanced_designs`; None: not computed.
    eta_max : float
        Top of the eta range [s].

    Returns
    -------
    list of ReducedDesignEvaluation
        Per strain setting, per order.
    """
    params = paper() if params is None else params
    truth = _default_truth(params, truth)
    out = []
    for s in _strains(strain):
        for n in orders:
            design = projected(plant_model("modal", int(n), params))
            c = lqr_observer_first_order(design, params, observer_scale=observer_scale, strain=s)
            out.append(ReducedDesignEvaluation(evaluate_design(c, truth), "modal", int(n), None, None,
                                               _critical(c, truth, critical, eta_max),
                                               eta_max if critical is not None else None))
    return out
