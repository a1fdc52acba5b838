"""The slowest eigenvalues of the FD linear models for large N, by sparse shift and invert.

The FD model's second-order matrices are a 5-diagonal link block bordered by
the two rigid coordinates (theta, r), so its first-order pencil

    A x = lambda E x,   A = [[0, I, 0], [-K, -D, -Kz], [Ez, 0, 0]],   E = diag(I, M, I),

is sparse with O(N) entries. :func:`sparse_second_order` assembles M, D, K
(and Case 2's Kz, Ez) as scipy sparse matrices, term by term as
:func:`vfm_analysis.linear.models.assemble` does densely (``tests/test_sparse_eig.py``
checks that they are the same matrices), and :func:`slowest_eigenvalues` runs
ARPACK on (A - sigma E)^-1 E with one sparse LU: the eigenvalues nearest the
shift sigma (:data:`vfm_analysis.linear.analysis.EIGEN_SHIFT`, just right of
the origin) converge first, in O(N) memory and about O(N) time per iteration.

What "slowest" means here: the eigenvalues of smallest modulus (the longest
time scales), listed by decreasing real part. For these models this is the
slow end of the spectrum that carries the spectral abscissa, while the
largest real parts of the whole spectrum are not well defined: the link
modes all share one real part, 0 undamped, about -kd4/(2 rho) in Case 3 and
-pg k11/(2 rho) in Case 2 (where it lies above the slow modes' real parts),
up to rounding. Ranking the whole spectrum by real part would list
grid-scale modes in an order set by rounding.

Examples
--------
>>> s = slowest_eigenvalues("proposed", intervals=40, count=3)
>>> [round(float(z.real), 4) for z in s.eigenvalues]
[-2.1316, -2.4728, -4.4253]
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

from vfm_analysis.linear import models as linear
from vfm_analysis.linear.analysis import EIGEN_SHIFT, _params, sort_eigenvalues
from vfm_analysis.model import fd
from vfm_analysis.model.params import Params

__all__ = ["SparseModel", "sparse_second_order", "slowest_eigenvalues", "slowest_from_dense",
           "SlowestEigenvalues", "by_real_part"]


@dataclass(frozen=True)
class SparseModel:
    """M qdd + D qd + K q + Kz z = 0, zd = Ez q of an FD model, as scipy sparse CSR matrices (SI units)."""

    case: str
    intervals: int
    mass: object
    damping: object
    stiffness: object
    integral_force: object | None = None
    integral_rate: object | None = None


def _sparse_stiffness(grid):
    """Khat = D^T diag(nuc) D as a sparse matrix (the same form as fd.stiffness_matrix)."""
    import scipy.sparse as sp

    n = grid.intervals
    dx = grid.dx
    rows = [0]
    cols = [0]
    vals = [2.0]
    for i in range(1, n):
        for offset, coef in ((-1, 1.0), (0, -2.0), (1, 1.0)):
            node = i + offset
            if 1 <= node <= n:
                rows.append(i)
                cols.append(node - 1)
                vals.append(coef)
    D = sp.csr_array((np.array(vals) / (dx * dx), (rows, cols)), shape=(n + 1, n))
    nuc = np.full(n + 1, dx)
    nuc[0] = nuc[-1] = dx / 2
    return (D.T @ sp.diags_array(nuc) @ D).tocsr()


def sparse_second_order(case: str, params: Params | None = None, *, intervals: int | None = None) -> SparseModel:
    """The FD model of one configuration as sparse matrices; see :func:`linear.models.assemble`.

    Examples
    --------
    >>> m = sparse_second_order("proposed", intervals=2000)
    >>> m.stiffness.shape, m.stiffness.nnz < 10 * 2002
    ((2002, 2002), True)
    """
    import scipy.sparse as sp

    linear._check_case(case)
    params = _params(params)
    n = linear._resolve_size("fd", params, intervals, None)
    pl = params.plant
    grid = fd.Grid.make(pl, n)
    khat = _sparse_stiffness(grid)
    mu = grid.masses
    nodes = grid.nodes
    tip = np.zeros(n)
    tip[-1] = 1.0
    tip_outer = sp.csr_array(([1.0], ([n - 1], [n - 1])), shape=(n, n))
    overlap = sp.diags_array(grid.weights)
    if case == "clamped":
        zero = sp.csr_array((n, n))
        return SparseModel(case, n, sp.diags_array(mu).tocsr(), zero, (pl.EI_eff * khat).tocsr())
    if case == "pid" and params.choices.pid_gravity_sign != "compensating":
        raise ValueError(
            "the pid linear model needs choices.pid_gravity_sign = 'compensating' "
            f"(with {params.choices.pid_gravity_sign!r} w = 0 is not an equilibrium)"
        )
    s0 = np.sin(params.setpoint.theta_d)
    rigid_m = np.array([[pl.I_h + float(mu @ nodes**2), -grid.first_moment * s0],
                        [-grid.first_moment * s0, pl.m + pl.M + pl.rho * pl.L]])
    border = np.vstack([mu * nodes, -s0 * mu])  # rows theta, r; columns the link
    M = sp.block_array([[sp.csr_array(rigid_m), sp.csr_array(border)],
                        [sp.csr_array(border.T), sp.diags_array(mu)]]).tocsr()
    rigid_k = np.zeros((2, 2))
    rigid_d = np.zeros((2, 2))
    Kz = Ez = None
    if case == "plant":
        link_k = pl.EI_eff * khat
        link_d = sp.csr_array((n, n))
    elif case == "proposed":
        g = params.proposed
        perf = params.performance
        lam = (perf.lambda1_inf, perf.lambda2_inf, perf.lambda3_inf)
        k1, k2, k3 = g.kp1 + 2 * lam[0], g.kp2 + 2 * lam[1], g.kp3 + 2 * lam[2]
        rigid_k[0, 0], rigid_d[0, 0] = k1, g.kd1
        rigid_k[1, 1], rigid_d[1, 1] = k2, g.kd2
        link_k = pl.EI * khat + g.kp4 * overlap + k3 * tip_outer
        link_d = g.kd4 * overlap + g.kd3 * tip_outer
    else:
        k = params.pid
        pg = pl.piezo_gain
        rigid_k[0, 0], rigid_d[0, 0] = k.k1, k.k2
        rigid_k[1, 1], rigid_d[1, 1] = k.k4, k.k5
        link_k = pl.EI_eff * khat + pg * (k.k10 + k.k12) * overlap + k.k7 * tip_outer
        if params.choices.pid_boundary_voltage == "law38":
            tip_shear = -khat[[n - 1], :].toarray().ravel()  # w_xxx(L), as fd_operators
            cols = np.nonzero(tip_shear)[0]
            tip_row = sp.csr_array((tip_shear[cols], (np.full(cols.size, n - 1), cols)), shape=(n, n))
            link_k = link_k - (pl.h_L**2 / pl.beta_L) * tip_row
        link_d = pg * k.k11 * overlap + k.k8 * tip_outer
        Kz = sp.csr_array(([k.k3, k.k6, k.k9], ([0, 1, n + 1], [0, 1, 2])), shape=(n + 2, 3))
        Ez = sp.csr_array(([1.0, 1.0, 1.0], ([0, 1, 2], [0, 1, n + 1])), shape=(3, n + 2))
    K = sp.block_array([[sp.csr_array(rigid_k), None], [None, link_k]]).tocsr()
    D = sp.block_array([[sp.csr_array(rigid_d), None], [None, link_d]]).tocsr()
    return SparseModel(case, n, M, D, K, Kz, Ez)


def _pencil(model: SparseModel):
    """(A, E) of the first-order form in (q, q_t, z)."""
    import scipy.sparse as sp

    nq = model.mass.shape[0]
    eye = sp.eye_array(nq, format="csr")
    if model.integral_force is None:
        A = sp.block_array([[None, eye], [-model.stiffness, -model.damping]], format="csc")
        E = sp.block_array([[eye, None], [None, model.mass]], format="csc")
        return A, E
    nz = model.integral_force.shape[1]
    A = sp.block_array([[sp.csr_array((nq, nq)), eye, None],
                        [-model.stiffness, -model.damping, -model.integral_force],
                        [model.integral_rate, None, sp.csr_array((nz, nz))]], format="csc")
    E = sp.block_array([[eye, None, None], [None, model.mass, None], [None, None, sp.eye_array(nz)]],
                       format="csc")
    return A, E


@dataclass(frozen=True)
class SlowestEigenvalues:
    """The ``count`` slowest eigenvalues of one FD model (see the module docstring).

    Attributes
    ----------
    case : str
    intervals : int or None
        N (FD).
    eigenvalues : ndarray, complex
        The ``count`` eigenvalues of smallest modulus [1/s], by decreasing real part.
    spectral_abscissa : float
        Their largest real part [1/s].
    residual : float
        Largest relative residual |(A - lambda E) x| / (|A| |x|) of the eigenpairs.
    """

    case: str
    intervals: int
    eigenvalues: np.ndarray
    spectral_abscissa: float
    residual: float
    model: str = "fd"
    modes: int | None = None

    def to_dict(self) -> dict:
        """The JSON object of ``vfm eig --slowest K --json``."""
        out = {
            "case": self.case,
            "model": self.model,
            "intervals": self.intervals,
            "modes": self.modes,
            "count": int(self.eigenvalues.size),
            "order": "smallest modulus, listed by decreasing real part",
            "eigenvalues": [[float(z.real), float(z.imag)] for z in self.eigenvalues],
            "spectral_abscissa": self.spectral_abscissa,
        }
        json.dumps(out)
        return out


def by_real_part(values) -> np.ndarray:
    """Eigenvalues by decreasing real part, then increasing modulus, then imaginary part."""
    v = np.asarray(values, dtype=complex)
    return v[np.lexsort((v.imag, np.abs(v), -np.round(v.real, 9)))]


def slowest_eigenvalues(case: str, params: Params | None = None, *, intervals: int | None = None,
                        count: int = 20) -> SlowestEigenvalues:
    """The ``count`` eigenvalues of smallest modulus of an FD model, by sparse shift and invert.

    Parameters
    ----------
    case : {"clamped", "plant", "pid", "proposed"}
    params : Params, optional
    intervals : int, optional
        N (default ``params.numerics.intervals``).
    count : int
        How many, at least 1 and fewer than the model's order minus 3.
    """
    import scipy.sparse.linalg as spla

    params = _params(params)
    model = sparse_second_order(case, params, intervals=intervals)
    A, E = _pencil(model)
    size = A.shape[0]
    count = _check_count(count, size)
    lu = spla.splu((A - EIGEN_SHIFT * E).tocsc())
    op = spla.LinearOperator((size, size), matvec=lambda x: lu.solve(E @ x), dtype=float)
    ask = min(count + 2, size - 2)  # two more: a conjugate pair is not cut at the end
    start = np.ones(size) / np.sqrt(size)  # a fixed start: the same numbers in every run
    nu, vectors = spla.eigs(op, k=ask, which="LM", v0=start, ncv=min(size - 1, max(2 * ask + 1, 40)), tol=0)
    values = EIGEN_SHIFT + 1.0 / nu
    scale = spla.norm(A, 1) + abs(values) * spla.norm(E, 1)
    res = np.linalg.norm(A @ vectors - (E @ vectors) * values, axis=0, ord=1)
    res = res / (scale * np.linalg.norm(vectors, axis=0, ord=1))
    chosen = sort_eigenvalues(values)[:count]
    chosen = by_real_part(chosen)
    return SlowestEigenvalues(case, model.intervals, chosen, float(np.max(chosen.real)), float(np.max(res)))


def _check_count(count, size: int) -> int:
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or not 1 <= count < size - 3:
        raise ValueError(f"count (--slowest) must be an integer from 1 to {size - 4} for this model, got {count!r}")
    return int(count)


def slowest_from_dense(case: str, model: str = "modal", params: Params | None = None, *,
                       intervals: int | None = None, modes: int | None = None,
                       count: int = 20) -> SlowestEigenvalues:
    """The same selection as :func:`slowest_eigenvalues` from the dense eigenvalues (small models, modal)."""
    from vfm_analysis.linear.analysis import eigen_summary

    s = eigen_summary(case, model, _params(params), intervals=intervals, modes=modes)
    count = _check_count(count, s.eigenvalues.size + 2)
    chosen = by_real_part(s.eigenvalues[:count])  # eigen_summary sorts by modulus
    return SlowestEigenvalues(case, s.intervals, chosen, float(np.max(chosen.real)), 0.0, model, s.modes)
