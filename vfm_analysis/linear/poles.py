"""Which states a closed-loop pole belongs to, and how each kind of pole converges in N.

A linear loop of the link has poles set by the rigid-body loops (theta, r
and, under PID, the integrators z1..z3), poles set by the link's bending,
and poles that share both. The share of a pole in a group of states is
measured by the participation factors of Perez-Arriaga, Verghese and
Schweppe (IEEE Trans. PAS 101, 1982): with y_k and x_k the left and right
eigenvectors of the pole lambda_k, the participation of state i is
p_ik = |y_ik x_ik| / sum_j |y_jk x_jk|. They sum to 1 over the states and
do not depend on the states' units or scaling (a diagonal change of
variables multiplies x_ik and divides y_ik by the same factor), which
eigenvector amplitudes alone do not.

:func:`pole_groups` tracks the slowest poles of each kind (link, mixed,
rigid) over refinement levels, with the error bound of every eigenvalue
(:mod:`vfm_analysis.linear.accuracy`), and fits an order only to the
changes the computation resolves.

Examples
--------
>>> A = np.array([[0.0, 1.0, 0.0, 0.0], [-4.0, -0.1, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0], [0.0, 0.0, -100.0, -1.0]])
>>> values, shares = link_shares(A, ["theta", "theta_t", "w[1]", "w_t[1]"])
>>> sorted(zip(np.abs(values).round(1), shares.round(3)))[::2]   # one per conjugate pair
[(np.float64(2.0), np.float64(0.0)), (np.float64(10.0), np.float64(1.0))]
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vfm_analysis.linear import accuracy, analysis
from vfm_analysis.linear import models as linear_models
from vfm_analysis.model.params import Params, paper

__all__ = ["LINK_STATES", "LINK_DOMINATED", "RIGID_DOMINATED", "KINDS", "PoleGroup", "link_shares", "kind_of",
           "resolved_changes", "fitted_order", "pole_groups"]

#: Prefixes of the state labels of the link's coordinates (FD nodes w[i], modal amplitudes q[i], and their rates).
LINK_STATES = ("w[", "w_t[", "q[", "q_t[")

#: A pole whose link share is at least this is link-dominated.
LINK_DOMINATED = 0.9

#: A pole whose link share is at most this is dominated by the rigid-body (and integrator) states.
RIGID_DOMINATED = 0.1

#: The kinds of pole, by their link share.
KINDS = ("link", "mixed", "rigid")

#: Largest spread of the local orders (successive levels) over which an order is fitted.
ORDER_SPREAD = 0.5

#: A change between levels counts as resolved when it exceeds this many times the bound of the
#: eigenvalues it is the difference of.
RESOLVED_FACTOR = 10.0


def link_shares(A, labels) -> tuple[np.ndarray, np.ndarray]:
    """Every eigenvalue of ``A`` [1/s] and its participation share in the link's states.

    Parameters
    ----------
    A : array (n, n)
        State matrix.
    labels : sequence of str
        The n state labels (a python-control model's ``state_labels``); the
        link's are those starting with one of :data:`LINK_STATES`.

    Returns
    -------
    (array (n,) complex, array (n,))
        The eigenvalues and the sum of their participation factors over the
        link's states (0: the pole does not involve the link; 1: only the link).
    """
    import scipy.linalg

    A = np.asarray(A, dtype=float)
    labels = list(labels)
    if A.ndim != 2 or A.shape[0] != A.shape[1] or len(labels) != A.shape[0]:
        raise ValueError(f"A must be square with one label per state, got shape {A.shape} and {len(labels)} labels")
    values, left, right = scipy.linalg.eig(A, left=True, right=True)
    weights = np.abs(left.conj() * right)
    weights /= weights.sum(axis=0)
    link = np.array([label.startswith(LINK_STATES) for label in labels])
    return values, weights[link].sum(axis=0)


def kind_of(share: float) -> str:
    """The kind of a pole from its link share (:data:`LINK_DOMINATED`, :data:`RIGID_DOMINATED`).

    Parameters
    ----------
    share : float
        The pole's participation share in the link's states (:func:`link_shares`), 0 to 1.

    Returns
    -------
    str
        ``"link"``, ``"mixed"`` or ``"rigid"``.

    Examples
    --------
    >>> kind_of(0.995), kind_of(0.501), kind_of(0.002)
    ('link', 'mixed', 'rigid')
    """
    if share >= LINK_DOMINATED:
        return "link"
    if share <= RIGID_DOMINATED:
        return "rigid"
    return "mixed"


def resolved_changes(values, bounds) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Relative change of a tracked eigenvalue to the next finer level, and whether it is resolved.

    Parameters
    ----------
    values : array (L,) complex
        The eigenvalue on each level (coarse to fine; NaN where missing).
    bounds : array (L,)
        The absolute error bound of each [1/s].

    Returns
    -------
    (array (L,), array (L,) of bool, array (L,))
        ``|v_l - v_{l+1}| / |v_{l+1}|`` (last NaN), whether it exceeds
        :data:`RESOLVED_FACTOR` times its bound, and the bound
        ``(b_l + b_{l+1}) / |v_{l+1}|``.

    Examples
    --------
    >>> change, ok, _ = resolved_changes(np.array([1.01, 1.0025, 1.0000001]), np.array([1e-9, 1e-9, 1e-7]))
    >>> change.round(7).tolist()[:2], ok.tolist()
    ([0.0074813, 0.0024999], [True, True, False])
    """
    values = np.asarray(values, dtype=complex)
    bounds = np.asarray(bounds, dtype=float)
    change = np.full(values.size, np.nan)
    noise = np.full(values.size, np.nan)
    ok = np.zeros(values.size, dtype=bool)
    with np.errstate(invalid="ignore"):
        change[:-1] = np.abs(values[:-1] - values[1:]) / np.abs(values[1:])
        noise[:-1] = (bounds[:-1] + bounds[1:]) / np.abs(values[1:])
        ok[:-1] = np.isfinite(change[:-1]) & (change[:-1] > RESOLVED_FACTOR * noise[:-1])
    return change, ok, noise


def fitted_order(sizes, changes, resolved) -> tuple[float, list[int]]:
    """The order of one pole's resolved changes over its asymptotic range, and the levels it used.

    Changes at or below :data:`~vfm_analysis.linear.accuracy.ROUNDING_FLOOR`
    count as unresolved. The range is the longest run of consecutive resolved levels that ends at
    the finest resolved one and whose local orders (between successive
    levels) spread by at most :data:`ORDER_SPREAD`; it needs at least three
    levels (two local orders that agree). The order is the least-squares
    slope of log(change) on log(size) over it; NaN without such a range.

    Parameters
    ----------
    sizes : array_like (L,)
        The refinement levels (N or n), increasing.
    changes : array_like (L,)
        Relative change of the pole from each level to the next (:func:`resolved_changes`).
    resolved : array_like (L,) of bool
        Whether each change is resolved.

    Returns
    -------
    (float, list of int)
        The order (NaN without an asymptotic range) and the levels fitted.

    Examples
    --------
    >>> round(fitted_order([10, 20, 40], [4e-2, 1e-2, 2.5e-3], [True, True, True])[0], 6)
    2.0
    >>> fitted_order([10, 20, 40, 80], [4.1e-6, 6.6e-7, 2.2e-8, 9.8e-8], [True] * 4)[0]  # ratios 6, 30, 0.2
    nan
    >>> fitted_order([2, 4, 8, 16], [1.0, 2.6e-4, 1.3e-4, 6.5e-5], [True] * 4)  # n = 2 is not asymptotic yet
    (1.0, [1, 2, 3])
    """
    sizes = np.log(np.asarray(sizes, dtype=float))
    changes = np.asarray(changes, dtype=float)
    ok = np.asarray(resolved, dtype=bool) & np.isfinite(changes) & (changes > accuracy.ROUNDING_FLOOR)
    where = np.flatnonzero(ok)
    if where.size == 0:
        return float("nan"), []
    levels = [int(where[-1])]
    logs = np.log(np.where(ok, changes, 1.0))
    while levels[0] > 0 and ok[levels[0] - 1]:
        trial = [levels[0] - 1] + levels
        local = -np.diff(logs[trial]) / np.diff(sizes[trial])
        if local.max() - local.min() > ORDER_SPREAD:
            break
        levels = trial
    if len(levels) < 3:
        return float("nan"), levels
    slope = np.polyfit(sizes[levels], logs[levels], 1)[0]
    return round(float(-slope), 12), levels


@dataclass(frozen=True)
class PoleGroup:
    """The slowest poles of one kind of one loop, followed over refinement levels.

    Parameters
    ----------
    case : str
        The linear configuration (``"pid"``, ``"proposed"``, ...).
    model : {"fd", "modal"}
        The model family.
    kind : {"link", "mixed", "rigid"}
        The kind of the poles (:func:`kind_of`).
    sizes : ndarray (L,)
        N (fd) or n (modal).
    poles : ndarray (k,) complex
        The finest level's poles [1/s] (upper half plane).
    shares : ndarray (k,)
        Their link shares on the finest level (:func:`link_shares`).
    changes : ndarray (L, k)
        Relative change to the next finer level (last row NaN).
    resolved : ndarray (L, k) of bool
        Whether each change lies above the eigenvalues' error bounds (:func:`resolved_changes`).
    change_bounds : ndarray (L, k)
        The bound of each change (relative: the two eigenvalues' bounds over the finer one's modulus).
    orders : ndarray (k,)
        Least-squares order over the resolved changes of each pole
        (:func:`~vfm_analysis.linear.analysis.observed_order`); NaN with fewer
        than two, or where the local orders of the fitted levels differ by more
        than :data:`ORDER_SPREAD` (the pole is not yet in its asymptotic range).
    """

    case: str
    model: str
    kind: str
    sizes: np.ndarray
    poles: np.ndarray
    shares: np.ndarray
    changes: np.ndarray
    resolved: np.ndarray
    change_bounds: np.ndarray
    orders: np.ndarray

    @property
    def largest_resolved_change(self) -> float:
        """The largest resolved change of any of the poles (NaN if none is resolved)."""
        values = self.changes[self.resolved]
        return float(values.max()) if values.size else float("nan")


def pole_groups(case: str, model: str = "fd", sizes=(10, 20, 40, 80, 160), params: Params | None = None, *,
                count: int = 3) -> dict[str, PoleGroup]:
    """The ``count`` slowest poles of each kind (:data:`KINDS`) of a linear loop, followed over ``sizes``.

    The kinds are decided on the finest level (:func:`link_shares`, :func:`kind_of`);
    each pole is followed to the coarser levels by one-to-one nearest matching
    of the eigenvalues of :func:`~vfm_analysis.linear.accuracy.spectrum_bounds`,
    with their error bounds.
    Rigid-body zeros (``|lambda| < RIGID_TOLERANCE``) are left out.

    Parameters
    ----------
    case : str
        A linear configuration (``"pid"``, ``"proposed"``, ...).
    model : {"fd", "modal"}
    sizes : sequence of int
        Increasing N or n.
    params : Params, optional
        The paper's by default.
    count : int
        Poles followed per kind (fewer where the finest level has fewer).

    Returns
    -------
    dict
        ``{kind: PoleGroup}`` for the kinds that occur.
    """
    params = paper() if params is None else params
    sizes = np.asarray(sizes, dtype=int)
    if sizes.ndim != 1 or sizes.size < 2 or np.any(np.diff(sizes) <= 0):
        raise ValueError(f"sizes must be at least two increasing integers, got {sizes.tolist()!r}")
    levels = []
    for size in sizes:
        kw = {"intervals": int(size)} if model == "fd" else {"modes": int(size)}
        system = linear_models.state_space(case, model, params, **kw)
        levels.append((system, *accuracy.spectrum_bounds(system.A)))
    system, finest, _ = levels[-1]
    all_values, shares = link_shares(system.A, system.state_labels)
    upper = finest[(finest.imag >= 0) & (np.abs(finest) >= analysis.RIGID_TOLERANCE)]
    upper = analysis.sort_eigenvalues(upper)
    upper_shares = shares[np.argmin(np.abs(upper[:, None] - all_values[None, :]), axis=1)]
    groups = {}
    for kind in KINDS:
        pick = [i for i, s in enumerate(upper_shares) if kind_of(s) == kind][:count]
        if not pick:
            continue
        targets = upper[pick]
        table = np.array([analysis.match_eigenvalues(targets, values) for _, values, _ in levels])
        bound = np.array([accuracy.match_bounds(row, values, b) for row, (_, values, b) in zip(table, levels)])
        changes, resolved, noise = (np.array(x).T for x in zip(*(resolved_changes(table[:, j], bound[:, j])
                                                                   for j in range(targets.size))))
        orders = np.array([fitted_order(sizes, changes[:, j], resolved[:, j])[0] for j in range(targets.size)])
        groups[kind] = PoleGroup(case, model, kind, sizes.copy(), targets, upper_shares[pick], changes, resolved,
                                 noise, orders)
    return groups
