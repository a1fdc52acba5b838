"""Finite-difference semi-discretisation of the PDE model (9)-(15).

The link is cut into N equal intervals, grid points x_i = i L / N,
i = 0..N. The clamp fixes w_0 = 0 and its mirror ghost w_{-1} = w_1
(w_x(0) = 0); the free end has w_xx(L) = 0 (ghost w_{N+1} = 2 w_N - w_{N-1}).
The unknowns are q = (theta, r, w_1, ..., w_N).

The scheme is built from a discrete Lagrangian, so that it is symmetric and
conserves energy by construction:

* one set of trapezoidal weights ``nu`` (dx inside, dx/2 at the ends) for the
  link's mass, for every integral of (9), (10) and for the energies; the tip
  node carries the payload M plus its half cell rho dx/2 (model.md section 10);
* the elastic energy is EI/2 sum_i nuc_i kappa_i^2 with the nodal curvatures
  kappa_i = (w_{i+1} - 2 w_i + w_{i-1}) / dx^2 and the ghosts above, i.e.
  EI/2 w^T Khat w with ``Khat = D^T diag(nuc) D``. Its rows are the usual
  5-point stencil for w_xxxx (times dx), and the tip row is the shear
  EI (kappa_N - kappa_{N-1}) / dx with kappa_N = 0, second order with the
  half cell included.

Node masses mu_j = rho nu_j (+ M at the tip). The mass matrix in q is

    [[I_h + sum mu x^2 + sum mu w^2,  -(S1 s + c B),  (mu x)^T ],
     [-(S1 s + c B),                   m_tot,          -s mu^T  ],
     [mu x,                            -s mu,          diag(mu) ]]

with S1 = sum_{nodes} mu x = rho L^2/2 + M L (the trapezoid is exact for x),
B = sum mu w, and m_tot = m + M + rho L. Eliminating the diagonal link block
leaves a 2 x 2 solve for (theta_tt, r_tt) every step: O(N) work.

Examples
--------
>>> from vfm_analysis.model.params import Plant
>>> g = Grid.make(Plant(), 10)
>>> round(g.dx, 12), g.nodes.size
(0.06, 10)
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

__all__ = [
    "Grid",
    "stiffness_matrix",
    "mass_matrix",
    "curvature",
    "curvatures",
    "curvature_matrix",
    "apply_stiffness",
    "tip_shear",
    "accelerations",
    "kinetic_energy",
    "potential_energy",
    "static_tip_shape",
    "bending_form",
    "DENSE_BELOW",
]

#: Below this many intervals the sampled forms (curvatures, bending energy, the voltage's double
#: integral) use the dense matrices, bit for bit the numbers of earlier versions on the grids the
#: stored references and reports use (N <= 40); from it on, the O(N) stencils, equal to rounding
#: (1e-14 relative, ``tests/test_implicit.py``). The dense products cost O(S N^2) for S samples:
#: 0.1 s of a 4 s run at N = 200, seconds at N = 1000.
DENSE_BELOW = 64


@dataclass(frozen=True)
class Grid:
    """Grid and quadrature of the link (build it with :meth:`make`).

    Parameters
    ----------
    intervals : int
        N, the number of equal intervals.
    length : float
        L [m].
    dx : float
        L / N [m].
    x : ndarray, shape (N+1,)
        All grid points x_0 = 0 .. x_N = L [m].
    nodes : ndarray, shape (N,)
        The free nodes x_1 .. x_N [m].
    weights : ndarray, shape (N,)
        Trapezoidal weights of the free nodes [m] (dx, ..., dx, dx/2).
    masses : ndarray, shape (N,)
        Node masses mu_j = rho nu_j, plus M at the tip [kg].
    """

    intervals: int
    length: float
    dx: float
    x: np.ndarray
    nodes: np.ndarray
    weights: np.ndarray
    masses: np.ndarray

    @classmethod
    def make(cls, plant, intervals: int) -> Grid:
        """Grid of ``intervals`` equal cells on a link of ``plant.L``.

        Parameters
        ----------
        plant : Plant
            The plant: its length L [m], mass per length rho [kg/m] and tip
            mass M [kg] give the grid and the node masses.
        intervals : int
            N, the number of equal intervals (at least 4).

        Returns
        -------
        Grid
            The grid, its arrays read-only.

        Raises
        ------
        ValueError
            When ``intervals`` is not an integer or is below 4.
        """
        if isinstance(intervals, bool) or not isinstance(intervals, (int, np.integer)):
            raise ValueError(f"intervals must be an integer, got {intervals!r}")
        if intervals < 4:
            raise ValueError(f"intervals must be at least 4, got {intervals}")
        n = int(intervals)
        dx = plant.L / n
        x = np.linspace(0.0, plant.L, n + 1)
        weights = np.full(n, dx)
        weights[-1] = dx / 2
        masses = plant.rho * weights
        masses[-1] += plant.M
        for a in (x, weights, masses):
            a.setflags(write=False)
        return cls(n, plant.L, dx, x, x[1:], weights, masses)

    @property
    def first_moment(self) -> float:
        """S1 = sum mu_j x_j = rho L^2 / 2 + M L [kg m]."""
        return float(self.masses @ self.nodes)

    def integrate(self, f: np.ndarray) -> np.ndarray:
        """Trapezoidal integral over [0, L] of nodal values f(x_1..x_N) (f(0) = 0).

        Parameters
        ----------
        f : ndarray, shape (..., N)
            Values at the free nodes x_1 .. x_N, in any unit [u]; f(0) is taken
            as 0 (true of w and w_t at the clamp).

        Returns
        -------
        ndarray or float
            The integral [u m] of each sample (leading axes kept).
        """
        return np.asarray(f) @ self.weights


@numba.njit(cache=True)
def curvature(w, dx, out):
    """Nodal curvatures kappa_0..kappa_N [1/m] of w_1..w_N, written to ``out``.

    Parameters
    ----------
    w : ndarray, shape (N,)
        Deflections of the free nodes [m].
    dx : float
        Grid step [m].
    out : ndarray, shape (N+1,)
        Receives the curvatures.

    Returns
    -------
    ndarray, shape (N+1,)
        ``out``: kappa_0 from the clamp's mirror ghost, kappa_N = 0 at the
        free end [1/m].
    """
    n = w.size
    inv = 1.0 / (dx * dx)
    out[0] = 2.0 * w[0] * inv
    if n > 1:
        out[1] = (w[1] - 2.0 * w[0]) * inv
    for i in range(2, n):
        out[i] = (w[i] - 2.0 * w[i - 1] + w[i - 2]) * inv
    out[n] = 0.0
    return out


@numba.njit(cache=True)
def apply_stiffness(w, dx, kappa, out):
    """out = Khat w = D^T diag(nuc) D w [1/m^2]; ``kappa`` is scratch of size N+1.

    Interior rows equal dx times the 5-point w_xxxx; the tip row is minus the
    shear stencil (kappa_N - kappa_{N-1}) / dx.

    Parameters
    ----------
    w : ndarray, shape (N,)
        Deflections of the free nodes [m].
    dx : float
        Grid step [m].
    kappa : ndarray, shape (N+1,)
        Scratch space, overwritten.
    out : ndarray, shape (N,)
        Receives Khat w.

    Returns
    -------
    ndarray, shape (N,)
        ``out``, Khat w [1/m^2]: EI times it are the elastic nodal forces [N].
    """
    n = w.size
    curvature(w, dx, kappa)
    inv = 1.0 / (dx * dx)
    # Weighted curvatures y_i = nuc_i kappa_i / dx^2 (nuc_0 = dx/2; kappa_N = 0).
    for i in range(n + 1):
        kappa[i] *= dx * inv
    kappa[0] *= 0.5
    for k in range(1, n + 1):  # grid index of node k is column k-1 of D
        acc = -2.0 * kappa[k]
        if k == 1:
            acc += 2.0 * kappa[0]
        else:
            acc += kappa[k - 1]
        if k + 1 <= n - 1:
            acc += kappa[k + 1]
        out[k - 1] = acc
    return out


@numba.njit(cache=True)
def tip_shear(w, dx):
    """w_xxx(L) [1/m^2] as the scheme sees it: (kappa_N - kappa_{N-1}) / dx, kappa_N = 0.

    Parameters
    ----------
    w : ndarray, shape (N,)
        Deflections of the free nodes [m].
    dx : float
        Grid step [m].

    Returns
    -------
    float
        The tip's third derivative w_xxx(L) [1/m^2]; EI times it is the
        shear force at the tip [N].
    """
    n = w.size
    k_nm1 = (w[n - 1] - 2.0 * w[n - 2] + (w[n - 3] if n >= 3 else 0.0)) / (dx * dx)
    return -k_nm1 / dx


@numba.njit(cache=True)
def accelerations(s, c, theta_t, w, w_t, tau, u_m, f_w, masses, nodes, I_h, m_tot, S1, g, out_w):
    """Solve M(q) q_tt = F for (theta_tt, r_tt, w_tt) in O(N).

    Parameters
    ----------
    s, c : float
        sin(theta), cos(theta).
    theta_t : float
        Joint rate [rad/s].
    w, w_t : ndarray (N,)
        Nodal deflections [m] and rates [m/s].
    tau, u_m : float
        Joint torque [N m] and cart force [N].
    f_w : ndarray (N,)
        Generalised forces on the link nodes [N] from stiffness, piezo and
        the tip force (gravity and inertia are added here).
    masses, nodes : ndarray (N,)
        Node masses mu_j [kg] and positions x_j [m].
    I_h, m_tot, S1, g : float
        Hub inertia, m + M + rho L, sum mu x, gravity.
    out_w : ndarray (N,)
        Receives w_tt [m/s^2].

    Returns
    -------
    theta_tt : float
        Joint acceleration [rad/s^2].
    r_tt : float
        Cart acceleration [m/s^2].
    """
    n = w.size
    A = 0.0  # sum mu w^2
    B = 0.0  # sum mu w
    C = 0.0  # sum mu w w_t
    D = 0.0  # sum mu w_t
    mass_free = 0.0
    sum_xf = 0.0
    sum_f = 0.0
    th2 = theta_t * theta_t
    for j in range(n):
        mu = masses[j]
        A += mu * w[j] * w[j]
        B += mu * w[j]
        C += mu * w[j] * w_t[j]
        D += mu * w_t[j]
        mass_free += mu
        # Link force without the rigid-body coupling: centrifugal and gravity added.
        f = f_w[j] + mu * (th2 * w[j] - g * c)
        out_w[j] = f
        sum_xf += nodes[j] * f
        sum_f += f
    F_theta = tau - 2.0 * theta_t * C - g * (S1 * c - s * B)
    F_r = u_m + S1 * c * th2 - s * th2 * B + 2.0 * c * theta_t * D
    # Schur complement of the diagonal link block (S1 = sum mu x cancels).
    a11 = I_h + A
    a12 = -c * B
    a22 = m_tot - s * s * mass_free
    b1 = F_theta - sum_xf
    b2 = F_r + s * sum_f
    det = a11 * a22 - a12 * a12
    theta_tt = (a22 * b1 - a12 * b2) / det
    r_tt = (a11 * b2 - a12 * b1) / det
    for j in range(n):
        out_w[j] = out_w[j] / masses[j] - nodes[j] * theta_tt + s * r_tt
    return theta_tt, r_tt


# ------------------------------------------------------------------ dense forms


def curvature_matrix(intervals: int, dx: float) -> np.ndarray:
    """D, (N+1) x N [1/m^2]: the nodal curvatures kappa_0..kappa_N = D w of w_1..w_N.

    Row 0 is the clamp (mirror ghost w_-1 = w_1: kappa_0 = 2 w_1 / dx^2), row N
    the free end (kappa_N = 0).

    Parameters
    ----------
    intervals : int
        N, the number of intervals.
    dx : float
        Grid step [m].

    Returns
    -------
    ndarray, shape (N+1, N)
        D [1/m^2].
    """
    n = intervals
    # Rows index kappa_i; column j is w_{j+1}: kappa_i uses w_{i-1}, w_i, w_{i+1}.
    D = np.zeros((n + 1, n))
    D[0, 0] = 2.0
    for i in range(1, n):
        for offset, coef in ((-1, 1.0), (0, -2.0), (1, 1.0)):
            node = i + offset  # grid index of w
            if 1 <= node <= n:
                D[i, node - 1] = coef
    return D / (dx * dx)


def stiffness_matrix(grid: Grid) -> np.ndarray:
    """Khat (N x N, symmetric positive definite) [1/m^3 * m]: EI Khat w are the elastic nodal forces.

    Parameters
    ----------
    grid : Grid
        The grid.

    Returns
    -------
    ndarray, shape (N, N)
        Khat = D^T diag(nuc) D, with D of :func:`curvature_matrix` and nuc
        the trapezoidal weights of kappa_0 .. kappa_N (dx/2 at the ends)
        [1/m^3].
    """
    n = grid.intervals
    dx = grid.dx
    D = curvature_matrix(n, dx)
    nuc = np.full(n + 1, dx)
    nuc[0] = nuc[-1] = dx / 2
    return D.T @ (nuc[:, None] * D)


def mass_matrix(grid: Grid, plant, theta: float, w: np.ndarray) -> np.ndarray:
    """The symmetric mass matrix M(q) in q = (theta, r, w_1..w_N) [SI].

    Parameters
    ----------
    grid : Grid
        The grid (node masses and positions).
    plant : Plant
        The plant (hub inertia I_h [kg m^2], cart mass m, tip mass M [kg],
        rho [kg/m], L [m]).
    theta : float
        Joint angle [rad].
    w : ndarray, shape (N,)
        Nodal deflections [m].

    Returns
    -------
    ndarray, shape (N+2, N+2)
        M(q), in kg m^2, kg m and kg by block (the module's docstring shows
        its blocks).
    """
    n = grid.intervals
    mu = grid.masses
    s, c = np.sin(theta), np.cos(theta)
    M = np.zeros((n + 2, n + 2))
    M[0, 0] = plant.I_h + mu @ grid.nodes**2 + mu @ w**2
    M[0, 1] = M[1, 0] = -(grid.first_moment * s + c * (mu @ w))
    M[1, 1] = plant.m + plant.M + plant.rho * plant.L
    M[0, 2:] = M[2:, 0] = mu * grid.nodes
    M[1, 2:] = M[2:, 1] = -s * mu
    M[2:, 2:] = np.diag(mu)
    return M


def kinetic_energy(grid: Grid, plant, theta, w, theta_t, r_t, w_t) -> np.ndarray:
    """E_k = 1/2 q_t^T M(q) q_t [J]; vectorised over leading axes of w, w_t.

    Parameters
    ----------
    grid : Grid
        The grid.
    plant : Plant
        The plant.
    theta : float or ndarray
        Joint angle [rad] (one per sample).
    w : ndarray, shape (..., N)
        Nodal deflections [m].
    theta_t : float or ndarray
        Joint rate [rad/s].
    r_t : float or ndarray
        Cart speed [m/s].
    w_t : ndarray, shape (..., N)
        Nodal deflection rates [m/s].

    Returns
    -------
    ndarray or float
        The kinetic energy [J] of each sample.
    """
    mu = grid.masses
    x = grid.nodes
    s, c = np.sin(theta), np.cos(theta)
    m_tot = plant.m + plant.M + plant.rho * plant.L
    B = w @ mu
    return (
        0.5 * (plant.I_h + mu @ x**2 + (w**2) @ mu) * theta_t**2
        + 0.5 * m_tot * r_t**2
        + 0.5 * (w_t**2) @ mu
        - (grid.first_moment * s + c * B) * theta_t * r_t
        + theta_t * (w_t @ (mu * x))
        - s * r_t * (w_t @ mu)
    )


def potential_energy(grid: Grid, plant, theta, w, EI: float | None = None) -> np.ndarray:
    """E_p = EI/2 w^T Khat w + g (S1 sin(theta) + cos(theta) sum mu w) [J].

    ``EI`` defaults to EI_eff (the short-circuit stiffness of the plant, v = 0).

    Parameters
    ----------
    grid : Grid
        The grid.
    plant : Plant
        The plant (g [m/s^2] and, by default, EI_eff).
    theta : float or ndarray
        Joint angle [rad] (one per sample).
    w : ndarray, shape (..., N)
        Nodal deflections [m].
    EI : float, optional
        Flexural rigidity of the elastic energy [N m^2] (default
        ``plant.EI_eff``).

    Returns
    -------
    ndarray or float
        The potential energy, elastic plus gravity [J], of each sample.
    """
    EI = plant.EI_eff if EI is None else EI
    w = np.asarray(w)
    elastic = 0.5 * EI * bending_form(grid, w)
    return elastic + plant.g * (grid.first_moment * np.sin(theta) + np.cos(theta) * (w @ grid.masses))


def curvatures(w: np.ndarray, dx: float) -> np.ndarray:
    """Nodal curvatures kappa_0..kappa_N [1/m] of w_1..w_N, vectorised over leading axes.

    The same stencil as :func:`curvature` (mirror ghost at the clamp,
    kappa_N = 0 at the free end), for whole sampled trajectories at once.

    Parameters
    ----------
    w : ndarray, shape (..., N)
        Deflections of the free nodes [m].
    dx : float
        Grid step [m].

    Returns
    -------
    ndarray, shape (..., N+1)
        The curvatures kappa_0 .. kappa_N [1/m] of each sample.

    Examples
    --------
    >>> curvatures(np.array([[1.0, 4.0, 9.0, 16.0]]), 1.0)  # w = x^2: kappa = 2 inside
    array([[2., 2., 2., 2., 0.]])
    """
    w = np.asarray(w, dtype=float)
    n = w.shape[-1]
    if n < DENSE_BELOW:
        return w @ curvature_matrix(n, dx).T  # one matrix product for all samples
    rows = np.ascontiguousarray(w.reshape(-1, n))
    kappa = np.empty((rows.shape[0], n + 1))
    _curvature_rows(rows, dx, kappa)
    return kappa.reshape(w.shape[:-1] + (n + 1,))


@numba.njit(cache=True)
def _curvature_rows(w, dx, kappa):
    """:func:`curvature` of each row of w into the rows of kappa (compiled: no temporaries)."""
    for s in range(w.shape[0]):
        curvature(w[s], dx, kappa[s])


@numba.njit(cache=True)
def _bending_rows(w, dx, out):
    """sum_i nuc_i kappa_i^2 of each row of w (:func:`curvature`; nuc_0 = nuc_N = dx/2, kappa_N = 0)."""
    n = w.shape[1]
    kappa = np.empty(n + 1)
    for s in range(w.shape[0]):
        curvature(w[s], dx, kappa)
        acc = 0.5 * dx * kappa[0] * kappa[0]
        for i in range(1, n):
            acc += dx * kappa[i] * kappa[i]
        out[s] = acc


def bending_form(grid: Grid, w: np.ndarray) -> np.ndarray:
    """w^T Khat w = sum_i nuc_i kappa_i^2 [1/m^3 m^2] for each sample of w (leading axes).

    Parameters
    ----------
    grid : Grid
        The grid.
    w : ndarray, shape (..., N)
        Deflections of the free nodes [m].

    Returns
    -------
    ndarray or float
        w^T Khat w of each sample [1/m]; EI/2 times it is the elastic
        energy [J].

    Examples
    --------
    >>> from vfm_analysis.model.params import Plant
    >>> g = Grid.make(Plant(), 10)
    >>> w = static_tip_shape(g.nodes, g.length)
    >>> bool(np.isclose(bending_form(g, w), w @ stiffness_matrix(g) @ w))
    True
    """
    w = np.asarray(w, dtype=float)
    if grid.intervals < DENSE_BELOW:
        K = stiffness_matrix(grid)
        return np.sum((w @ K) * w, axis=-1)  # a matrix product: BLAS, not einsum's loops
    rows = np.ascontiguousarray(w.reshape(-1, w.shape[-1]))
    out = np.empty(rows.shape[0])
    _bending_rows(rows, grid.dx, out)
    return out.reshape(w.shape[:-1]) if w.ndim > 1 else out[0]


def static_tip_shape(x: np.ndarray, length: float) -> np.ndarray:
    """Static cantilever shape under a tip load, scaled to 1 at the tip.

    Parameters
    ----------
    x : ndarray
        Positions along the link [m].
    length : float
        Link length L [m].

    Returns
    -------
    ndarray
        (3 L x^2 - x^3) / (2 L^3) [-] at ``x``: 0 with zero slope at the
        clamp, 1 at the tip, zero curvature there.
    """
    x = np.asarray(x, dtype=float)
    return (3.0 * length * x**2 - x**3) / (2.0 * length**3)
