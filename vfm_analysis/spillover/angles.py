"""Principal angles between the balanced and the modal design subspaces.

A balanced and a modal truncation of the same plant are two Petrov-Galerkin
projections x = V z of its state. If the spans of their V coincide, the
designs built on them see the same states, and comparing them tests
nothing about "the choice of modal states". This module gives the
principal angles between the two spans (:func:`scipy.linalg.subspace_angles`),
order by order.

The angle depends on the inner product of the state space. The default,
``metric="energy"``, measures it in the plant's mass-normalised modal
coordinates (omega_k eta_k, eta_k_t), in which half the squared norm of a
flexible state is its energy (the coordinates the balancing itself works
in); ``metric="state"`` uses the raw coordinates x = (q, q_t) of the source
(an FD grid's nodal values and theta, r), which mix lengths, angles and
rates and so depend on units and on the grid.

Examples
--------
>>> import numpy as np
>>> largest_principal_angle(np.eye(4)[:, :2], np.eye(4)[:, 2:])
90.0
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from vfm_analysis.spillover.models import PlantModel
from vfm_analysis.spillover.reduction import balanced_models, modal_truncation
from vfm_analysis.spillover.settings import DEFAULTS

__all__ = ["largest_principal_angle", "SubspaceAngle", "design_subspace_angles", "METRICS"]

#: Inner products in which the angles may be measured.
METRICS = ("energy", "state")


def largest_principal_angle(a: np.ndarray, b: np.ndarray) -> float:
    """The largest principal angle [degrees] between the column spans of ``a`` and ``b``.

    Parameters
    ----------
    a, b : ndarray (m, p), (m, q)
        Bases (any full-rank columns) of the two subspaces of R^m.

    Returns
    -------
    float
        In [0, 90]; 90 when one subspace has a direction orthogonal to the
        other (always when their dimensions differ).

    Examples
    --------
    >>> import numpy as np
    >>> a = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]])
    >>> largest_principal_angle(a, a @ np.array([[2.0, 1.0], [0.0, 3.0]]))
    0.0
    """
    a, b = np.atleast_2d(np.asarray(a, dtype=float)), np.atleast_2d(np.asarray(b, dtype=float))
    if a.ndim != 2 or b.ndim != 2 or a.shape[0] != b.shape[0]:
        raise ValueError(f"a and b must be matrices with the same number of rows, got shapes {a.shape}, {b.shape}")
    if a.shape[1] != b.shape[1]:
        return 90.0
    return float(np.degrees(np.max(scipy.linalg.subspace_angles(a, b))))


@dataclass(frozen=True)
class SubspaceAngle:
    """The principal angles between the balanced and the modal design subspaces of one order.

    Parameters
    ----------
    order : int
        n: both keep the rigid part and n flexible mode pairs / 2 n balanced states.
    strain : bool
        Whether the balancing includes the strain gauges among its outputs.
    metric : str
        ``"energy"`` or ``"state"`` (module text).
    angles_deg : tuple of float
        All principal angles [degrees], descending.
    """

    order: int
    strain: bool
    metric: str
    angles_deg: tuple

    @property
    def largest_deg(self) -> float:
        """The largest principal angle [degrees]."""
        return self.angles_deg[0]

    def as_dict(self) -> dict:
        """JSON-ready: order, strain, metric, largest_angle_deg.

        Returns
        -------
        dict
            The fields by name (the angle in degrees).
        """
        return {"order": self.order, "strain": self.strain, "metric": self.metric,
                "largest_angle_deg": self.largest_deg}


def design_subspace_angles(source: PlantModel, orders=DEFAULTS["modes"], *, strain: bool = True,
                           metric: str = "energy", balanced=None) -> tuple[SubspaceAngle, ...]:
    """Principal angles between the balanced and modal truncations of ``source``, order by order.

    Parameters
    ----------
    source : PlantModel
        The plant both reduce (the study's FD truth, ``plant_model("fd", N, params)``).
    orders : sequence of int
        Design orders n (the study's by default).
    strain : bool
        Balance towards the strain gauges too (as the study's designs with strain gauges).
    metric : {"energy", "state"}
        The inner product of the angles (module text).
    balanced : sequence of BalancedModel, optional
        The balanced models, if already computed (one per order, in order);
        else :func:`~vfm_analysis.spillover.reduction.balanced_models`.

    Returns
    -------
    tuple of SubspaceAngle
    """
    if metric not in METRICS:
        raise ValueError(f"metric = {metric!r} is not allowed; allowed: {', '.join(METRICS)}")
    orders = [int(n) for n in np.atleast_1d(orders)]
    if balanced is None:
        balanced = balanced_models(source, orders, strain=strain)
    if [bm.size for bm in balanced] != orders:
        raise ValueError(f"balanced models of orders {[bm.size for bm in balanced]} do not match orders {orders}")
    # Rows of the mass-normalised modal coordinates (omega eta, eta_t): the full modal truncation's left basis.
    to_energy = modal_truncation(source, source.size).left.T if metric == "energy" else None
    out = []
    for n, bm in zip(orders, balanced):
        vb, vm = bm.right, modal_truncation(source, n).right
        if to_energy is not None:
            vb, vm = to_energy @ vb, to_energy @ vm
        angles = np.sort(np.degrees(scipy.linalg.subspace_angles(vb, vm)))[::-1]
        out.append(SubspaceAngle(order=n, strain=bool(strain), metric=metric,
                                 angles_deg=tuple(float(a) for a in angles)))
    return tuple(out)
