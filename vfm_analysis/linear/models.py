"""Linear models about the set point (theta_d, r_d, w = 0) as python-control objects.

Two families share one assembly:

* ``fd``: the Jacobian of the finite-difference semi-discretisation of
  :mod:`vfm_analysis.model.fd` (the simulator's model), for any number N of
  intervals; coordinates theta, r, w[1]..w[N] (nodal deflections);
* ``modal``: the truncated assumed-modes model, w = sum phi_k q_k with the
  clamped-link modes of :mod:`vfm_analysis.linear.modal`, Galerkin projection of
  the linearised (9)-(15) with every rigid-flexible coupling kept;
  coordinates theta, r, q[1]..q[n].

Both are written in second-order form about the set point,

    M qdd + D qd + K q + Kz z = B u,   zd = Ez q + Fz u,   y = C q,

(z: the integral states of Case 2) and turned into a ``control.StateSpace``
with states (q, q_t, z). The link's structural damping (``[plant] eta``,
Kelvin-Voigt, and ``zeta``, modal; both 0 by default, the paper's undamped
link) enters D in every configuration (:func:`structural_damping`). The link enters only through the operators of
:class:`LinkOperators`: the mass and coupling moments of the kinetic energy
T = 1/2 J0 theta_t^2 + 1/2 m_tot r_t^2 - S1 s0 theta_t r_t
+ 1/2 int rho w_t^2 + rho x theta_t w_t - rho s0 r_t w_t (+ M terms at the tip),
the bending form int w_xx^2, the plain overlap int w^2 (distributed springs
and dampers), the tip value w(L) and shear w_xxx(L), and the projection of
the piezo load.

Why the linearisation is this simple: at the set point all rates vanish, so
centrifugal and Coriolis terms are of second order; the mass matrix is
evaluated at w = 0, theta = theta_d (its derivatives multiply accelerations
that vanish at the equilibrium); and the gravity feed-forward of (23)-(26)
cancels gravity exactly for every theta and w (tau, u_L and the piezo load
rho g cos(theta) reproduce the gravity forces term by term), so gravity
leaves no stiffness either. The FD Jacobian built here is therefore exact;
``tests/test_linear.py`` checks it against central differences of the
simulator's compiled right-hand side.

Configurations (:data:`CASES`):

``clamped``
    Hub and cart held fixed, piezo off: the link alone with EI_eff; its
    eigenvalues are +/- i omega_k. Input u_L, output w_L.
``plant``
    The free plant with the gravity feed-forward of (23)-(26) and nothing
    else: EI_eff, the rigid-body modes of theta and r at 0. Inputs tau, u_m,
    u_L, ``v_xx`` (a piezo voltage of uniform curvature v_xx along the link
    [V/m^2], the same input in both families) and the family's own piezo
    inputs (FD: v_xx[j] at the nodes [V/m^2], with v_x(L) = 0 as in Case 1;
    modal: v_mode[k] = int v_xx phi_k dx [V/m]); compare the families
    through ``v_xx``, not through the per-node or per-mode inputs, which are
    different quantities.
``pid``
    Case 2 closed loop (62)-(65) with its integral states z1 = int e1,
    z2 = int e2, z3 = int e3; needs the compensating gravity sign (with the
    sign as printed w = 0 is no equilibrium).
``proposed``
    Case 3 closed loop (23)-(26) with (38), at t -> infinity: each
    Pi(e_i, lambda_i) becomes -2 lambda_i e_i with lambda_i = lambda_i_inf
    (or the ``lambdas`` given, for a frozen-time model).

The closed loops take the actuator disturbances tau, u_m, u_L (added to the
laws) and set-point deviations theta_d [rad], r_d [m] as inputs. Every
model's outputs are theta [rad], r [m], w_L [m] (clamped: w_L), deviations
from the set point.

Examples
--------
>>> from vfm_analysis import paper
>>> from vfm_analysis.linear.models import state_space
>>> sys = state_space("proposed", "fd", paper(), intervals=10)
>>> sys.nstates, sys.input_labels, sys.output_labels
(24, ['tau', 'u_m', 'u_L', 'theta_d', 'r_d'], ['theta', 'r', 'w_L'])
>>> bool(max(np.linalg.eigvals(sys.A).real) < 0)
True
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, cast

import numpy as np

from vfm_analysis.controllers import paper as paper_laws
from vfm_analysis.linear import equilibrium, modal
from vfm_analysis.model import fd
from vfm_analysis.model.params import Params, paper

__all__ = [
    "CASES",
    "MODELS",
    "DEFAULT_MODES",
    "LinkOperators",
    "SecondOrderModel",
    "fd_operators",
    "modal_operators",
    "structural_damping",
    "assemble",
    "second_order",
    "state_space",
    "subsystem",
    "rate_name",
]

CASES = ("clamped", "plant", "pid", "proposed")
MODELS = ("fd", "modal")
#: Modes of the modal model when none is given.
DEFAULT_MODES = 10


@dataclass(frozen=True)
class LinkOperators:
    """Discrete operators of the link in its coordinates c (nodal w or modal q).

    For a deflection w described by c, each operator is the discrete form of
    a continuous quantity; FD uses the trapezoidal weights of the simulator,
    modal the Galerkin integrals.

    Parameters
    ----------
    model : str
        ``"fd"`` or ``"modal"``.
    size : int
        N (intervals) or n (modes).
    names : tuple of str
        Coordinate names, ``w[1]..w[N]`` or ``q[1]..q[n]``.
    mass : ndarray (n, n)
        c_t^T mass c_t = int rho w_t^2 + M w_t(L)^2 [kg].
    overlap : ndarray (n, n)
        c^T overlap c = int w^2 dx [m].
    bending : ndarray (n, n)
        c^T bending c = int w_xx^2 dx [1/m^3].
    moment, mass_sum : ndarray (n,)
        rho int x w + M L w(L) [kg m] and rho int w + M w(L) [kg] per unit c.
    tip, tip_shear : ndarray (n,)
        w(L) = tip . c and w_xxx(L) = tip_shear . c [1/m^3].
    piezo : ndarray (n, k)
        The piezo inputs' generalised forces are -(b h_L/beta_L) piezo @ v.
    piezo_names : tuple of str
        Names of the k piezo inputs.
    hub_inertia, first_moment, total_mass : float
        J0 = I_h + int rho x^2 + M L^2 [kg m^2], S1 [kg m], m + M + rho L [kg].
    damping : ndarray (n, n)
        Structural damping of the link [N s/m per unit c]: the generalised
        forces are -damping @ c_t (see :func:`structural_damping`); zero when
        ``[plant] eta`` and ``zeta`` are 0.
    """

    model: str
    size: int
    names: tuple
    mass: np.ndarray
    overlap: np.ndarray
    bending: np.ndarray
    moment: np.ndarray
    mass_sum: np.ndarray
    tip: np.ndarray
    tip_shear: np.ndarray
    piezo: np.ndarray
    piezo_names: tuple
    hub_inertia: float
    first_moment: float
    total_mass: float
    damping: np.ndarray | None = None

    @property
    def structural_damping(self) -> np.ndarray:
        """The damping matrix, zeros when none was given."""
        return np.zeros((self.size, self.size)) if self.damping is None else self.damping


def structural_damping(plant, mass: np.ndarray, bending: np.ndarray) -> np.ndarray:
    """Damping matrix of the link from ``plant.eta`` and ``plant.zeta`` [N s/m per unit coordinate].

    Two standard models (model.md 8b), added:

    * Kelvin-Voigt (strain-rate): the dissipative moment eta EI_eff w_xxt, so
      that the damping is stiffness-proportional to the short-circuit link,
      eta EI_eff ``bending``; each mode of the clamped link then decays at
      eta omega_k^2 / 2 exactly (omega_k its undamped frequency).
    * Modal: C = M Phi diag(2 zeta omega_k) Phi^T M with Phi the mass-normalised
      modes of the clamped link (EI_eff ``bending`` Phi = M Phi diag(omega^2)),
      so that every clamped-link mode has the damping ratio zeta.

    Parameters
    ----------
    plant : Plant
        eta [s], zeta [-] and EI_eff [N m^2] are used.
    mass, bending : ndarray (n, n)
        The link's mass [kg] and bending form int w_xx^2 [1/m^3] in its coordinates.

    Returns
    -------
    ndarray (n, n)
        The symmetric damping matrix: the generalised forces are -D c_t;
        zeros when eta and zeta are 0.

    Examples
    --------
    >>> from vfm_analysis.model.params import Plant
    >>> ops = fd_operators(Plant(eta=1e-4), 10)
    >>> bool(np.allclose(ops.damping, 1e-4 * Plant().EI_eff * ops.bending))
    True
    """
    n = mass.shape[0]
    D = np.zeros((n, n))
    stiffness = plant.EI_eff * bending
    if plant.eta:
        D += plant.eta * stiffness
    if plant.zeta:
        import scipy.linalg

        omega2, phi = scipy.linalg.eigh(0.5 * (stiffness + stiffness.T), 0.5 * (mass + mass.T))
        omega = np.sqrt(np.clip(omega2, 0.0, None))
        mphi = mass @ phi
        D += (mphi * (2.0 * plant.zeta * omega)) @ mphi.T
        D = 0.5 * (D + D.T)
    return D


def fd_operators(plant, intervals: int) -> LinkOperators:
    """The simulator's FD operators on ``intervals`` equal cells.

    Parameters
    ----------
    plant : Plant
        Physical constants (L, rho, M, I_h, m, and eta, zeta, EI_eff for the
        damping).
    intervals : int
        N, the number of intervals (at least 4).

    Returns
    -------
    LinkOperators
        The operators in the nodal coordinates w[1]..w[N], with the
        trapezoidal weights of :class:`vfm_analysis.model.fd.Grid`.

    Examples
    --------
    >>> from vfm_analysis.model.params import Plant
    >>> ops = fd_operators(Plant(), 10)
    >>> ops.names[-1], round(ops.first_moment, 12)
    ('w[10]', 0.0324)
    """
    grid = fd.Grid.make(plant, intervals)
    n = grid.intervals
    khat = fd.stiffness_matrix(grid)
    tip = np.zeros(n)
    tip[-1] = 1.0
    return LinkOperators(
        model="fd",
        size=n,
        names=tuple(f"w[{j}]" for j in range(1, n + 1)),
        mass=np.diag(grid.masses),
        overlap=np.diag(grid.weights),
        bending=khat,
        moment=grid.masses * grid.nodes,
        mass_sum=grid.masses.copy(),
        tip=tip,
        # fd.tip_shear: w_xxx(L) = -kappa_{N-1}/dx, which is minus Khat's tip row.
        tip_shear=-khat[-1].copy(),
        piezo=np.diag(grid.weights),
        piezo_names=tuple(f"v_xx[{j}]" for j in range(1, n + 1)),
        hub_inertia=plant.I_h + float(grid.masses @ grid.nodes**2),
        first_moment=grid.first_moment,
        total_mass=plant.m + plant.M + plant.rho * plant.L,
        damping=structural_damping(plant, np.diag(grid.masses), khat),
    )


def modal_operators(plant, modes: int) -> LinkOperators:
    """The Galerkin operators of the first ``modes`` clamped-link modes.

    Parameters
    ----------
    plant : Plant
        Physical constants (L, rho, M, I_h, m, and eta, zeta, EI_eff for the
        damping).
    modes : int
        n, the number of modes (1 to :data:`vfm_analysis.linear.modal.MAX_MODES`).

    Returns
    -------
    LinkOperators
        The operators in the modal coordinates q[1]..q[n] [m] (each mode's
        modal mass rho L + M), from :func:`vfm_analysis.linear.modal.galerkin`.

    Examples
    --------
    >>> from vfm_analysis.model.params import Plant
    >>> ops = modal_operators(Plant(), 3)
    >>> ops.names, ops.piezo_names[0]
    (('q[1]', 'q[2]', 'q[3]'), 'v_mode[1]')
    """
    g = modal.galerkin(plant, modes)
    n = g.basis.count
    return LinkOperators(
        model="modal",
        size=n,
        names=tuple(f"q[{k}]" for k in range(1, n + 1)),
        mass=g.mass,
        overlap=g.overlap,
        bending=g.bending,
        moment=g.moment,
        mass_sum=g.mass_sum,
        tip=g.tip,
        tip_shear=g.tip_shear,
        piezo=np.eye(n),
        piezo_names=tuple(f"v_mode[{k}]" for k in range(1, n + 1)),
        hub_inertia=g.hub_inertia,
        first_moment=g.first_moment,
        total_mass=g.total_mass,
        damping=structural_damping(plant, g.mass, g.bending),
    )


def rate_name(name: str) -> str:
    """Name of the rate of a coordinate: ``theta`` -> ``theta_t``, ``w[3]`` -> ``w_t[3]``.

    Parameters
    ----------
    name : str
        A coordinate's name, with or without an index in brackets.

    Returns
    -------
    str
        ``_t`` inserted before the index (appended when there is none).
    """
    head, bracket, tail = name.partition("[")
    return f"{head}_t{bracket}{tail}"


@dataclass(frozen=True)
class SecondOrderModel:
    """M qdd + D qd + K q + Kz z = B u, zd = Ez q + Fz u, y = C q (SI units).

    Parameters
    ----------
    case, model : str
        Configuration (see :data:`CASES`) and family (``fd`` or ``modal``).
    size : int
        N or n.
    coordinates : tuple of str
        Names of q.
    mass, damping, stiffness : ndarray (nq, nq)
        M [kg, kg m, kg m^2], D [N s/m ...], K [N/m ...] in the units of q.
    input_matrix : ndarray (nq, m)
        B: generalised forces per unit input.
    inputs : tuple of str
        Names of u, one per column of B.
    output_matrix : ndarray (p, nq)
        C: outputs are positions.
    outputs : tuple of str
        Names of y, one per row of C.
    integrals : tuple of str
        Names of z (empty unless Case 2).
    integral_force, integral_rate, integral_input : ndarray
        Kz (nq, nz), Ez (nz, nq), Fz (nz, m).
    """

    case: str
    model: str
    size: int
    coordinates: tuple
    mass: np.ndarray
    damping: np.ndarray
    stiffness: np.ndarray
    input_matrix: np.ndarray
    inputs: tuple
    output_matrix: np.ndarray
    outputs: tuple
    integrals: tuple = ()
    integral_force: np.ndarray | None = None
    integral_rate: np.ndarray | None = None
    integral_input: np.ndarray | None = None

    @property
    def states(self) -> tuple:
        """State names: coordinates, their rates, then the integral states."""
        return self.coordinates + tuple(rate_name(c) for c in self.coordinates) + self.integrals

    def state_matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(A, B, C, D) of the first-order form in the states :attr:`states`.

        Returns
        -------
        A : ndarray (n, n)
            State matrix, n = 2 nq + nz, with M^-1 solved once.
        B : ndarray (n, m)
            Input matrix.
        C : ndarray (p, n)
            Output matrix (positions only).
        D : ndarray (p, m)
            Zero feedthrough.
        """
        nq = len(self.coordinates)
        nz = len(self.integrals)
        m = len(self.inputs)
        rhs = [self.stiffness, self.damping, self.input_matrix]
        if nz:
            assert self.integral_force is not None  # a model with integral states has their force matrix
            rhs.append(self.integral_force)
        solved = np.linalg.solve(self.mass, np.hstack(rhs))
        minv_k = solved[:, :nq]
        minv_d = solved[:, nq : 2 * nq]
        minv_b = solved[:, 2 * nq : 2 * nq + m]
        n = 2 * nq + nz
        A = np.zeros((n, n))
        A[:nq, nq : 2 * nq] = np.eye(nq)
        A[nq : 2 * nq, :nq] = -minv_k
        A[nq : 2 * nq, nq : 2 * nq] = -minv_d
        B = np.zeros((n, m))
        B[nq : 2 * nq] = minv_b
        if nz:
            A[nq : 2 * nq, 2 * nq :] = -solved[:, 2 * nq + m :]
            A[2 * nq :, :nq] = self.integral_rate
            B[2 * nq :] = self.integral_input
        C = np.zeros((len(self.outputs), n))
        C[:, :nq] = self.output_matrix
        D = np.zeros((len(self.outputs), m))
        return A, B, C, D

    def state_space(self):
        """The model as a ``control.StateSpace`` with named states, inputs and outputs.

        Returns
        -------
        control.StateSpace
            The matrices of :meth:`state_matrices`, states named by
            :attr:`states`, the system named ``<case>_<model>_<size>``.
        """
        import control as ct  # imported here: eigen-analysis alone does not need it (0.5-1.5 s)

        A, B, C, D = self.state_matrices()
        return ct.ss(A, B, C, D, states=list(self.states), inputs=list(self.inputs),
                     outputs=list(self.outputs), name=f"{self.case}_{self.model}_{self.size}")

    def input_index(self, name: str) -> int:
        """Column of the input ``name``; a ValueError lists the allowed names.

        Parameters
        ----------
        name : str
            One of :attr:`inputs`.

        Returns
        -------
        int
            Its column in :attr:`input_matrix`.
        """
        return _index("input", name, self.inputs)

    def output_index(self, name: str) -> int:
        """Row of the output ``name``; a ValueError lists the allowed names.

        Parameters
        ----------
        name : str
            One of :attr:`outputs`.

        Returns
        -------
        int
            Its row in :attr:`output_matrix`.
        """
        return _index("output", name, self.outputs)

    def frequency_response(self, omega, input: str, output: str) -> np.ndarray:
        """H(j omega) from one input to one output, complex, shape (K,).

        Solved in second-order form, (-omega^2 M + j omega D + K + Kz Ez/(j omega)) q
        = (B - Kz Fz/(j omega)) u, y = C q: the link block is banded for FD
        (the 5-point stencil), so a Schur complement on the two rigid
        coordinates makes each frequency O(N). Exact to rounding, unlike a
        Hessenberg form of the badly scaled first-order A.

        Parameters
        ----------
        omega : array_like
            Angular frequencies [rad/s], positive.
        input, output : str
            Signal names (see :attr:`inputs`, :attr:`outputs`).

        Returns
        -------
        ndarray, complex, shape (K,)
            H(j omega) at each frequency, in the output's unit per input unit
            (e.g. [m/N] from ``u_L`` to ``w_L``).

        Raises
        ------
        ValueError
            On frequencies not positive and finite, or an unknown signal.
        """
        omega = np.asarray(omega, dtype=float)
        if omega.ndim != 1 or omega.size == 0 or not np.all(np.isfinite(omega)) or np.any(omega <= 0):
            raise ValueError("omega must be a non-empty 1-D array of positive finite frequencies [rad/s]")
        j = self.input_index(input)
        i = self.output_index(output)
        s = 1j * omega
        nz = len(self.integrals)
        b = self.input_matrix[:, j]
        c = self.output_matrix[i].astype(complex)
        if nz:  # a model with integral states has their matrices
            assert self.integral_force is not None and self.integral_rate is not None
            assert self.integral_input is not None
            kz_ez = self.integral_force @ self.integral_rate
            kz_fz = self.integral_force @ self.integral_input[:, j]
        rigid = 2 if self.coordinates[:2] == ("theta", "r") else 0
        # P(s) = sum_k coef_k(s) mats_k, with coef = s^2, s, 1 (and 1/s for the integral states).
        mats = [self.mass, self.damping, self.stiffness] + ([kz_ez] if nz else [])
        powers = [2, 1, 0, -1][: len(mats)]
        n_link = len(self.coordinates) - rigid
        pattern = np.zeros((n_link, n_link), dtype=bool)
        for mat in mats:
            pattern |= mat[rigid:, rigid:] != 0
        rows, cols = np.nonzero(pattern)
        band = int(np.max(np.abs(rows - cols))) if rows.size else 0
        out = np.empty(omega.size, dtype=complex)
        if band >= n_link // 3:  # dense enough (modal): batched dense solves
            P = sum(s[:, None, None] ** p * mat[None] for p, mat in zip(powers, mats))
            rhs = np.broadcast_to(b, (s.size, b.size)).astype(complex)
            if nz:
                rhs = rhs - kz_fz[None, :] / s[:, None]
            return np.linalg.solve(P, rhs[..., None])[..., 0] @ c
        banded = [_band_storage(mat[rigid:, rigid:], band) for mat in mats]
        for k, sk in enumerate(s):
            coefs = [sk**p for p in powers]
            P_rr = sum(a * mat[:rigid, :rigid] for a, mat in zip(coefs, mats))
            P_rl = sum(a * mat[:rigid, rigid:] for a, mat in zip(coefs, mats))
            P_lr = sum(a * mat[rigid:, :rigid] for a, mat in zip(coefs, mats))
            ab = sum(a * m for a, m in zip(coefs, banded))
            rhs = b.astype(complex)
            if nz:
                rhs = rhs - kz_fz / sk
            out[k] = c @ _arrow_banded_solve(P_rr, P_rl, P_lr, ab, band, rhs, rigid)
        return out


def _band_storage(mat: np.ndarray, band: int) -> np.ndarray:
    """LAPACK band storage of a square matrix with half-bandwidth ``band``."""
    n = mat.shape[0]
    ab = np.zeros((2 * band + 1, n))
    for offset in range(-band, band + 1):
        diag = np.diagonal(mat, offset)
        if offset >= 0:
            ab[band - offset, offset:] = diag
        else:
            ab[band - offset, : n + offset] = diag
    return ab


def _arrow_banded_solve(P_rr, P_rl, P_lr, ab, band, rhs, rigid) -> np.ndarray:
    """Solve [[P_rr, P_rl], [P_lr, banded]] q = rhs by a Schur complement on the rigid block."""
    from scipy.linalg import solve_banded

    right = np.column_stack([P_lr, rhs[rigid:]])
    solved = solve_banded((band, band), ab, right, check_finite=False)
    if rigid == 0:
        return solved[:, 0]
    X, y = solved[:, :rigid], solved[:, rigid]
    schur = P_rr - P_rl @ X
    q_r = np.linalg.solve(schur, rhs[:rigid] - P_rl @ y)
    return np.concatenate([q_r, y - X @ q_r])


def _index(kind: str, name: str, names: tuple) -> int:
    if name in names:
        return names.index(name)
    raise ValueError(f"unknown {kind} {name!r}; allowed: {_name_list(names)}")


def _name_list(names) -> str:
    """Comma-separated names, runs like v_xx[1]..v_xx[N] shortened."""
    names = list(names)
    out = []
    i = 0
    while i < len(names):
        head = names[i].partition("[")[0]
        j = i
        while "[" in names[i] and j + 1 < len(names) and "[" in names[j + 1] and names[j + 1].partition("[")[0] == head:
            j += 1
        if j - i >= 2 and "[" in names[i]:
            out.append(f"{names[i]}..{names[j]}")
        else:
            out.extend(names[i : j + 1])
        i = j + 1
    return ", ".join(out)


def _check_case(case: str) -> None:
    if case not in CASES:
        raise ValueError(f"unknown case {case!r}; allowed: {', '.join(CASES)}")


def assemble(case: str, ops: LinkOperators, params: Params, *, lambdas=None) -> SecondOrderModel:
    """Second-order model of one configuration from the link operators.

    Parameters
    ----------
    case : {"clamped", "plant", "pid", "proposed"}
        Configuration (see the module docstring).
    ops : LinkOperators
        From :func:`fd_operators` or :func:`modal_operators`.
    params : Params
        Plant, gains, set point (theta_d fixes the couplings through sin theta_d).
    lambdas : sequence of 3 floats, optional
        Case 3 only: the lambda_i of the linearised Pi terms (default the
        lambda_i_inf of ``params.performance``, i.e. t -> infinity).

    Returns
    -------
    SecondOrderModel
        The configuration's model in the coordinates (theta, r) + ``ops.names``
        (``ops.names`` alone for ``clamped``).

    Raises
    ------
    ValueError
        On an unknown case, ``lambdas`` outside the proposed case or not three
        finite non-negative numbers, or a PID gravity sign with no
        equilibrium at w = 0.

    Examples
    --------
    >>> from vfm_analysis import paper
    >>> m = assemble("clamped", fd_operators(paper().plant, 8), paper())
    >>> m.coordinates[0], m.inputs, m.outputs
    ('w[1]', ('u_L',), ('w_L',))
    """
    _check_case(case)
    if lambdas is not None and case != "proposed":
        raise ValueError(f"lambdas apply to the proposed case only, got case {case!r}")
    pl = params.plant
    n = ops.size
    tip = ops.tip
    if case == "clamped":
        return SecondOrderModel(
            case, ops.model, n, ops.names,
            mass=ops.mass.copy(), damping=ops.structural_damping.copy(), stiffness=pl.EI_eff * ops.bending,
            input_matrix=tip[:, None].copy(), inputs=("u_L",),
            output_matrix=tip[None, :].copy(), outputs=("w_L",),
        )
    if case == "pid" and params.choices.pid_gravity_sign != "compensating":
        raise ValueError(
            "the pid linear model needs choices.pid_gravity_sign = 'compensating' "
            f"(with {params.choices.pid_gravity_sign!r} w = 0 is not an equilibrium)"
        )

    s0 = np.sin(params.setpoint.theta_d)
    nq = n + 2
    link = slice(2, nq)
    M = np.zeros((nq, nq))
    M[0, 0] = ops.hub_inertia
    M[0, 1] = M[1, 0] = -ops.first_moment * s0
    M[1, 1] = ops.total_mass
    M[0, link] = M[link, 0] = ops.moment
    M[1, link] = M[link, 1] = -s0 * ops.mass_sum
    M[link, link] = ops.mass
    D = np.zeros((nq, nq))
    D[link, link] = ops.structural_damping  # the link's own damping, under every control
    K = np.zeros((nq, nq))
    coords = ("theta", "r") + ops.names
    C = np.zeros((3, nq))
    C[0, 0] = 1.0
    C[1, 1] = 1.0
    C[2, link] = tip
    outputs = ("theta", "r", "w_L")

    # Actuator columns: tau on theta, u_m on r, u_L at the tip.
    actuators = np.zeros((nq, 3))
    actuators[0, 0] = 1.0
    actuators[1, 1] = 1.0
    actuators[link, 2] = tip

    if case == "plant":
        K[link, link] = pl.EI_eff * ops.bending
        piezo = np.zeros((nq, ops.piezo.shape[1]))
        piezo[link] = -pl.piezo_gain * ops.piezo
        # The input both families share: a voltage of uniform curvature v_xx along the link [V/m^2].
        # Its load -(b h_L/beta_L) v_xx acts on each coordinate through int phi dx, which is
        # (rho int phi + M phi(L) - M phi(L)) / rho = (mass_sum - M tip) / rho in either family.
        uniform = np.zeros((nq, 1))
        uniform[link, 0] = -pl.piezo_gain * (ops.mass_sum - pl.M * ops.tip) / pl.rho
        return SecondOrderModel(
            case, ops.model, n, coords, M, D, K,
            input_matrix=np.hstack([actuators, uniform, piezo]),
            inputs=("tau", "u_m", "u_L", "v_xx") + ops.piezo_names,
            output_matrix=C, outputs=outputs,
        )

    # The feedback of the paper's law, linearised by the law itself (controllers.paper): the one
    # home of each law, which the kernel (packed constants) and the voltage observable use too.
    inputs = ("tau", "u_m", "u_L", "theta_d", "r_d")
    K[link, link] = pl.EI_eff * ops.bending  # the plant's link; the law adds its own stiffness below
    lin, at_rest = _law_linearisation(case, ops, params, lambdas)
    if at_rest is not None:
        M, K = at_rest
    K += lin.stiffness
    D += lin.damping
    input_matrix = np.hstack([actuators, lin.setpoint_force])
    if case == "proposed":
        return SecondOrderModel(
            case, ops.model, n, coords, M, D, K,
            input_matrix=input_matrix, inputs=inputs,
            output_matrix=C, outputs=outputs,
        )
    # Case 2: the integral states z1_t = e1, z2_t = e2, z3_t = e3 = w_L.
    Fz = np.zeros((3, 5))
    Fz[0, 3] = -1.0
    Fz[1, 4] = -1.0
    return SecondOrderModel(
        case, ops.model, n, coords, M, D, K,
        input_matrix=input_matrix, inputs=inputs,
        output_matrix=C, outputs=outputs,
        integrals=("z1", "z2", "z3"), integral_force=lin.integral_force, integral_rate=lin.integral_rate,
        integral_input=Fz,
    )


def _law_linearisation(case, ops, params, lambdas):
    """The law's Linearisation, and (M, K) of the plant at the loop's equilibrium when the law's values move
    it off the set point (linear.equilibrium; None at the set point)."""
    lam = None
    if case == "proposed" and lambdas is not None:
        lam = np.asarray(lambdas, dtype=float)
        if lam.shape != (3,) or not np.all(np.isfinite(lam)) or np.any(lam < 0):
            raise ValueError(f"lambdas must be three finite non-negative numbers, got {lambdas!r}")
        lam = tuple(lam)
    if paper_laws.set_point_breakers(params):
        # The law's values move the loop's rest off the set point: linearise about that equilibrium,
        # with the mass matrix and the plant's gravity stiffness there.
        eq = equilibrium.equilibrium(case, ops, params, lambdas=lam)
        plant = (equilibrium.mass_at(ops, eq.q), equilibrium.plant_at_rest(params, ops, eq.q)[1])
        return paper_laws.about(case, params, ops, eq.at, lam), plant
    if lam is not None:
        return cast(Any, paper_laws.law(case)).linearisation(params, ops, lambdas=lam), None  # Proposed's takes them
    return paper_laws.law(case).linearisation(params, ops), None


def _resolve_size(model: str, params: Params, intervals, modes) -> int:
    if model not in MODELS:
        raise ValueError(f"unknown model {model!r}; allowed: {', '.join(MODELS)}")
    if model == "fd":
        if modes is not None:
            raise ValueError(f"modes = {modes!r} applies to the modal model only")
        n = params.numerics.intervals if intervals is None else intervals
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 4:
            raise ValueError(f"intervals must be an integer of at least 4, got {n!r}")
        return int(n)
    if intervals is not None:
        raise ValueError(f"intervals = {intervals!r} applies to the fd model only")
    n = DEFAULT_MODES if modes is None else modes
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= n <= modal.MAX_MODES:
        raise ValueError(f"modes must be an integer from 1 to {modal.MAX_MODES}, got {n!r}")
    return int(n)


def subsystem(system, input: str, output: str):
    """The single-input single-output part of a named ``control.StateSpace``, with a clean name.

    ``system[output, input]`` names its result ``<name>$indexed``, which
    python-control's ``bode_plot`` prints in titles; this names it
    ``<name> <input>-><output>`` instead.

    Parameters
    ----------
    system : control.StateSpace
        A model of :func:`state_space` (any system with named signals).
    input, output : str
        Signal names; a ValueError lists the allowed ones.

    Returns
    -------
    control.StateSpace
        The channel, named ``<name> <input>-><output>``.

    Examples
    --------
    >>> sys = state_space("clamped", "modal", modes=2)
    >>> subsystem(sys, "u_L", "w_L").name
    'clamped_modal_2 u_L->w_L'
    """
    inputs, outputs = list(system.input_labels), list(system.output_labels)
    _index("input", input, tuple(inputs))
    _index("output", output, tuple(outputs))
    part = system[outputs.index(output), inputs.index(input)]
    return part.copy(name=f"{system.name} {input}->{output}")


def second_order(case: str, model: str = "fd", params: Params | None = None, *,
                 intervals: int | None = None, modes: int | None = None, lambdas=None) -> SecondOrderModel:
    """Second-order linear model of a configuration; see :func:`state_space`.

    Parameters
    ----------
    case : {"clamped", "plant", "pid", "proposed"}
        Configuration (see the module docstring).
    model : {"fd", "modal"}
        Family: FD Jacobian or truncated modal model.
    params : Params, optional
        Parameters (the paper's by default).
    intervals : int, optional
        FD only: N (default ``params.numerics.intervals``).
    modes : int, optional
        Modal only: n (default :data:`DEFAULT_MODES`).
    lambdas : sequence of 3 floats, optional
        Proposed only: lambda_i of the linearised Pi terms (default lambda_i_inf).

    Returns
    -------
    SecondOrderModel
        The model :func:`state_space` turns into a ``control.StateSpace``.

    Raises
    ------
    ValueError
        On an unknown case or model, a size outside its range or given to
        the other family, or ``params`` not a :class:`Params`.
    """
    _check_case(case)
    params = paper() if params is None else params
    if not isinstance(params, Params):
        raise ValueError(f"params must be a Params, got {type(params).__name__}")
    size = _resolve_size(model, params, intervals, modes)
    ops = fd_operators(params.plant, size) if model == "fd" else modal_operators(params.plant, size)
    return assemble(case, ops, params, lambdas=lambdas)


def state_space(case: str, model: str = "fd", params: Params | None = None, *,
                intervals: int | None = None, modes: int | None = None, lambdas=None):
    """Linear model of one configuration about (theta_d, r_d, w = 0).

    Parameters
    ----------
    case : {"clamped", "plant", "pid", "proposed"}
        Configuration (see the module docstring).
    model : {"fd", "modal"}
        Family: FD Jacobian or truncated modal model.
    params : Params, optional
        Parameters (the paper's by default).
    intervals : int, optional
        FD only: N (default ``params.numerics.intervals``).
    modes : int, optional
        Modal only: n (default :data:`DEFAULT_MODES`).
    lambdas : sequence of 3 floats, optional
        Proposed only: lambda_i of the linearised Pi terms (default lambda_i_inf).

    Returns
    -------
    control.StateSpace
        States ``theta, r, w[1]..`` (or ``q[1]..``), their rates ``theta_t,
        r_t, w_t[1]..`` and, for ``pid``, ``z1, z2, z3``; named inputs and
        outputs (see the module docstring); named ``<case>_<model>_<size>``.

    Notes
    -----
    ``control.frequency_response`` of an FD model solves a dense system per
    frequency, 20-200 times slower than the banded solve of
    :meth:`SecondOrderModel.frequency_response` (``second_order(...)``),
    which :func:`vfm_analysis.linear.analysis.bode_data` uses; prefer those
    for fine grids. Take one channel with :func:`subsystem` (clean name for
    ``bode_plot`` titles) rather than ``sys[i, j]``.

    Examples
    --------
    >>> sys = state_space("clamped", "modal", modes=3)
    >>> from vfm_analysis.model.physics import clamped_frequencies
    >>> from vfm_analysis import paper
    >>> w = np.sort(np.abs(np.linalg.eigvals(sys.A)))[::2]
    >>> bool(np.allclose(w, clamped_frequencies(paper().plant, 3), rtol=1e-10))
    True
    """
    return second_order(case, model, params, intervals=intervals, modes=modes, lambdas=lambdas).state_space()
