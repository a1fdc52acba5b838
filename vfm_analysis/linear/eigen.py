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

What "slowest" means here: the eigenvalues of largest real part, the modes
that decay slowest (the contract of ``vfm eig --slowest K``). For these
models they lie at the two ends of the spectrum. At the slow end (smallest
modulus) are the rigid-body and first link modes. At the top of the link
spectrum are the grid-scale modes, whose real parts tend from below to the
link damping's -c/2 (-kd4/(2 rho) = -125 1/s in Case 3, -pg k11/(2 rho) =
-0.5 1/s in Case 2), where they can lie above slow modes (Case 2). So two
shift-and-invert runs are made: one just right of the origin, and one at
i omega_top, the top frequency of the link (Gershgorin's bound, within a
fraction of a percent of it). The two candidate sets are merged and the
``count`` of largest real part kept. Real parts within 1e-9 of the largest
modulus count as equal (undamped models: every real part is zero to
rounding; the grid-scale modes of a fine grid share theirs), and those are
listed by increasing modulus, so that ties keep the slow end first. Small
models (fewer than four times ``count + 2`` states) use the dense spectrum
instead. ``tests/test_sparse_eig.py`` checks the selection against the
dense spectrum.

Examples
--------
>>> s = slowest_eigenvalues("proposed", intervals=40, count=3)
>>> [round(float(z.real), 4) for z in s.eigenvalues]
[-2.1316, -2.4728, -4.4253]
>>> s = slowest_eigenvalues("pid", intervals=40, count=3)  # Case 2: grid-scale link modes come second
>>> [round(float(z.real), 4) for z in s.eigenvalues]
[-0.1126, -0.5003, -0.5003]
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

import numpy as np

from vfm_analysis.linear import models
from vfm_analysis.linear.analysis import EIGEN_SHIFT, _params
from vfm_analysis.model import fd
from vfm_analysis.model.params import Params

__all__ = ["SparseModel", "sparse_second_order", "slowest_eigenvalues", "slowest_from_dense",
           "SlowestEigenvalues", "rightmost", "TIE_TOLERANCE", "MAX_SPARSE_INTERVALS"]

#: Most intervals of :func:`slowest_eigenvalues` (refused before anything is assembled).
MAX_SPARSE_INTERVALS = 10_000
#: Real parts closer than this times the largest modulus among the eigenvalues compared count as equal.
TIE_TOLERANCE = 1e-9


@dataclass(frozen=True)
class SparseModel:
    """M qdd + D qd + K q + Kz z = 0, zd = Ez q of an FD model, as scipy sparse CSR matrices (SI units).

    Parameters
    ----------
    case : str
        Configuration (:data:`vfm_analysis.linear.models.CASES`).
    intervals : int
        N, the FD intervals.
    mass, damping, stiffness : scipy.sparse.csr_array (nq, nq)
        M [kg, kg m, kg m^2], D [N s/m ...] and K [N/m ...] in q = (theta, r,
        w[1]..w[N]) (w[1]..w[N] alone for ``clamped``).
    integral_force, integral_rate : scipy.sparse.csr_array or None
        Case 2's Kz (nq, 3) and Ez (3, nq); None otherwise.
    """

    case: str
    intervals: int
    mass: Any  # scipy.sparse.csr_array (scipy has no type information)
    damping: Any
    stiffness: Any
    integral_force: Any = None
    integral_rate: Any = None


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

    Parameters
    ----------
    case : {"clamped", "plant", "pid", "proposed"}
        Configuration.
    params : Params, optional
        Parameters (the paper's by default).
    intervals : int, optional
        N (default ``params.numerics.intervals``).

    Returns
    -------
    SparseModel
        The same matrices as the dense assembly, in CSR form.

    Raises
    ------
    ValueError
        On an unknown case or a bad size, modal damping (``plant.zeta``, a
        dense matrix), or a PID gravity sign with no equilibrium at w = 0.

    Examples
    --------
    >>> m = sparse_second_order("proposed", intervals=2000)
    >>> m.stiffness.shape, m.stiffness.nnz < 10 * 2002
    ((2002, 2002), True)
    """
    import scipy.sparse as sp

    models._check_case(case)
    params = _params(params)
    n = models._resolve_size("fd", params, intervals, None)
    pl = params.plant
    grid = fd.Grid.make(pl, n)
    khat = _sparse_stiffness(grid)
    mu = grid.masses
    nodes = grid.nodes
    tip = np.zeros(n)
    tip[-1] = 1.0
    tip_outer = sp.csr_array(([1.0], ([n - 1], [n - 1])), shape=(n, n))
    overlap = sp.diags_array(grid.weights)
    if pl.zeta:
        raise ValueError("the sparse FD model does not hold modal damping (plant.zeta, a dense N x N matrix); "
                         "use the dense model (slowest_from_dense, linear.models.state_space; `vfm eig` without "
                         "--slowest), or Kelvin-Voigt damping (plant.eta)")
    # Kelvin-Voigt damping of the short-circuit link, under every law (linear.models.structural_damping).
    link_kv = (pl.eta * pl.EI_eff * khat).tocsr()
    if case == "clamped":
        return SparseModel(case, n, sp.diags_array(mu).tocsr(), link_kv, (pl.EI_eff * khat).tocsr())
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
    D = sp.block_array([[sp.csr_array(rigid_d), None], [None, link_d + link_kv]]).tocsr()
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

    Parameters
    ----------
    case : str
        Configuration (:data:`vfm_analysis.linear.models.CASES`).
    intervals : int or None
        N (FD; None for a modal model).
    eigenvalues : ndarray, complex
        The ``count`` eigenvalues of largest real part [1/s], by decreasing real part
        (ties, see :func:`rightmost`, by increasing modulus).
    spectral_abscissa : float
        Their largest real part [1/s].
    residual : float
        Largest relative residual |(A - lambda E) x| / (|A| |x|) of the eigenpairs
        (0 for the dense route).
    model : str, optional
        Family, ``"fd"`` (default) or ``"modal"``.
    modes : int or None, optional
        n of a modal model (None for FD).
    """

    case: str
    intervals: int | None
    eigenvalues: np.ndarray
    spectral_abscissa: float
    residual: float
    model: str = "fd"
    modes: int | None = None

    def as_dict(self) -> dict:
        """The JSON object of ``vfm eig --slowest K --json``.

        Returns
        -------
        dict
            Case, model, sizes, ``count``, the ordering rule in words, the
            eigenvalues as ``[real, imag]`` pairs [1/s] and the spectral
            abscissa [1/s]; JSON-serialisable.
        """
        out = {
            "case": self.case,
            "model": self.model,
            "intervals": self.intervals,
            "modes": self.modes,
            "count": int(self.eigenvalues.size),
            "order": "largest real part first (real parts within 1e-9 of the largest modulus count as "
                     "equal and are listed by increasing modulus)",
            "eigenvalues": [[float(z.real), float(z.imag)] for z in self.eigenvalues],
            "spectral_abscissa": self.spectral_abscissa,
        }
        json.dumps(out)
        return out


def rightmost(values, count: int | None = None) -> np.ndarray:
    """The ``count`` (default all) of ``values`` of largest real part, by decreasing real part.

    Real parts within :data:`TIE_TOLERANCE` times the largest modulus of
    ``values`` of the next larger one count as equal (rounding, or the shared
    real part of grid-scale modes); within such a group the order is by
    increasing modulus, then imaginary part.

    Parameters
    ----------
    values : array_like, complex
        Eigenvalues [1/s].
    count : int, optional
        How many to keep (default all).

    Returns
    -------
    ndarray, complex
        The chosen values, in that order.

    Examples
    --------
    >>> z = rightmost([-1.0, -3.0, 0.5j, -0.5j, 1e-14], 3)
    >>> z.imag.tolist()  # real parts 1e-14 and 0 tie (within 1e-9 of the largest modulus, 3): by modulus
    [0.0, -0.5, 0.5]
    """
    v = np.asarray(values, dtype=complex).ravel()
    if v.size == 0:
        return v
    tol = TIE_TOLERANCE * max(1.0, float(np.max(np.abs(v))))
    v = v[np.lexsort((v.imag, np.abs(v), -v.real))]
    groups = np.concatenate([[0], np.cumsum(-np.diff(v.real) > tol)])
    v = v[np.lexsort((v.imag, np.round(np.abs(v), 9), groups))]
    return v if count is None else v[:count]


def _merge(first, second) -> np.ndarray:
    """``first`` and those of ``second`` not in it (found from both shifts, to 1e-8 relative).

    Repeats within one set are kept: they are multiple eigenvalues (the plant's rigid-body zeros).
    """
    first = np.asarray(first, dtype=complex)
    extra = [z for z in np.asarray(second, dtype=complex)
             if first.size == 0 or np.min(np.abs(first - z)) > 1e-8 * max(1.0, abs(z))]
    return np.concatenate([first, np.array(extra, dtype=complex)])


def _nearest(A, E, sigma, count: int):
    """The ``count`` eigenvalues of A x = lambda E x nearest ``sigma`` and their relative residuals."""
    import scipy.sparse.linalg as spla

    size = A.shape[0]
    complex_shift = isinstance(sigma, complex) and sigma.imag != 0
    lu = spla.splu((A - sigma * E).tocsc())
    op = spla.LinearOperator((size, size), matvec=lambda x: lu.solve(E @ x),
                             dtype=complex if complex_shift else float)
    start = np.ones(size) / np.sqrt(size)  # a fixed start: the same numbers in every run
    nu, vectors = spla.eigs(op, k=count, which="LM", v0=start, ncv=min(size - 1, max(2 * count + 1, 40)), tol=0)
    values = sigma + 1.0 / nu
    scale = spla.norm(A, 1) + abs(values) * spla.norm(E, 1)
    res = np.linalg.norm(A @ vectors - (E @ vectors) * values, axis=0, ord=1)
    return values, res / (scale * np.linalg.norm(vectors, axis=0, ord=1))


def _top_frequency(model: SparseModel) -> float:
    """Gershgorin's bound [rad/s] of the link's top frequency: max_j sqrt(sum_i |K_ji| / mu_j), link block."""
    K = abs(model.stiffness[2:, 2:].tocsr())
    mu = model.mass.diagonal()[2:]
    return float(np.sqrt(np.max(np.asarray(K.sum(axis=1)).ravel() / mu)))


def slowest_eigenvalues(case: str, params: Params | None = None, *, intervals: int | None = None,
                        count: int = 20) -> SlowestEigenvalues:
    """The ``count`` eigenvalues of largest real part of an FD model, by sparse shift and invert.

    Parameters
    ----------
    case : {"clamped", "plant", "pid", "proposed"}
        Configuration.
    params : Params, optional
        Parameters (the paper's by default).
    intervals : int, optional
        N (default ``params.numerics.intervals``), at most
        :data:`MAX_SPARSE_INTERVALS`.
    count : int
        How many, at least 1 and fewer than the model's order minus 3.

    Returns
    -------
    SlowestEigenvalues
        The eigenvalues [1/s] with the largest residual of their eigenpairs.

    Raises
    ------
    ValueError
        On a bad case, size or count, or when the model cannot be factored
        or the eigensolver fails (the message suggests the dense route).
    """
    params = _params(params)
    n = params.numerics.intervals if intervals is None else intervals
    if isinstance(n, (int, np.integer)) and not isinstance(n, bool) and n > MAX_SPARSE_INTERVALS:
        # Checked before the pencil is assembled: its sparse LU fills in faster than O(N) (about 3.7 GB
        # and four minutes at N = 16000 on a 2-core machine), and N = 1e5 exhausted 24 GB.
        raise ValueError(f"intervals = {n}: the slowest eigenvalues are computed for at most "
                         f"{MAX_SPARSE_INTERVALS} intervals")
    model = sparse_second_order(case, params, intervals=intervals)
    A, E = _pencil(model)
    size = A.shape[0]
    count = _check_count(count, size)
    ask = count + 2  # two more at each end: a conjugate pair is not cut at the end
    if size < 4 * ask:  # a small model: its whole spectrum, densely
        import scipy.linalg

        values = scipy.linalg.eigvals(A.toarray(), E.toarray())
        chosen = rightmost(values[np.isfinite(values)], count)
        return SlowestEigenvalues(case, model.intervals, chosen, float(np.max(chosen.real)), 0.0)
    where = f"the {case} FD model at N = {model.intervals}"
    if not (np.all(np.isfinite(A.data)) and np.all(np.isfinite(E.data))):
        raise ValueError(f"{where} overflows double precision (non-finite matrix entries): the parameters are "
                         f"too extreme for the eigensolver")
    import scipy.sparse.linalg as spla

    try:
        slow, slow_res = _nearest(A, E, EIGEN_SHIFT, ask)
        top, top_res = _nearest(A, E, complex(0.0, _top_frequency(model)), ask)
    except (spla.ArpackError, spla.ArpackNoConvergence) as exc:  # before RuntimeError: ArpackError is one
        raise ValueError(f"{where}: the sparse eigensolver failed ({_first_line(exc)}); the parameters are "
                         f"probably too extreme, or use `vfm eig` without --slowest (dense)") from None
    except RuntimeError as exc:  # SuperLU: "Factor is exactly singular"
        raise ValueError(f"{where} cannot be factored at its shifts ({_first_line(exc)}): the model is singular "
                         f"or its parameters are too extreme; use `vfm eig` without --slowest (dense)") from None
    chosen = rightmost(_merge(slow, np.concatenate([top, np.conj(top)])), count)
    return SlowestEigenvalues(case, model.intervals, chosen, float(np.max(chosen.real)),
                              float(max(np.max(slow_res), np.max(top_res))))


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0][:120] if text else type(exc).__name__


def _check_count(count, size: int) -> int:
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or not 1 <= count < size - 3:
        raise ValueError(f"count (--slowest) must be an integer from 1 to {size - 4} for this model, got {count!r}")
    return int(count)


def slowest_from_dense(case: str, model: str = "modal", params: Params | None = None, *,
                       intervals: int | None = None, modes: int | None = None,
                       count: int = 20) -> SlowestEigenvalues:
    """The same selection as :func:`slowest_eigenvalues` from the dense eigenvalues (small models, modal).

    Parameters
    ----------
    case : {"clamped", "plant", "pid", "proposed"}
        Configuration.
    model : {"fd", "modal"}
        Family (default ``"modal"``).
    params : Params, optional
        Parameters (the paper's by default).
    intervals : int, optional
        FD only: N.
    modes : int, optional
        Modal only: n.
    count : int
        How many, at least 1 and fewer than the model's order minus 3.

    Returns
    -------
    SlowestEigenvalues
        The eigenvalues [1/s] (residual 0: the dense route).
    """
    from vfm_analysis.linear.analysis import eigen_summary

    s = eigen_summary(case, model, _params(params), intervals=intervals, modes=modes)
    count = _check_count(count, s.eigenvalues.size + 2)
    chosen = rightmost(s.eigenvalues, count)
    return SlowestEigenvalues(case, s.intervals, chosen, float(np.max(chosen.real)), 0.0, model, s.modes)
