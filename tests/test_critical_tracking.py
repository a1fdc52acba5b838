"""Tracked decisions of the critical-damping search: the same result as the dense bisection, cheaper.

The reference is the same search with every decision by the dense eigensolve (``tracking=False``): a
different route to each decision (LAPACK's whole spectrum instead of one eigenvalue followed by
shift-invert), so a wrong proof of instability would change the answer.
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers_loops import StandInTruth

from vfm_analysis import paper
from vfm_analysis.spillover import critical as cr
from vfm_analysis.spillover import models as sp


def _loops():
    p = paper()
    design = sp.plant_model("modal", 2, p)
    return {
        "lqr_observer": cr.LoopSpec.design(sp.lqr_observer(design, p, observer_scale=1.0, strain=True)),
        "as_printed": cr.LoopSpec.weak_form("as_printed"),
        "free_end_4": cr.LoopSpec.weak_form("free_end", 4),
        "sampled": cr.LoopSpec.sampled(1e4),
        "sampled_filtered": cr.LoopSpec.sampled(1e3, "modal_lowpass"),
    }


LOOPS = _loops()


@pytest.mark.parametrize("which", ["eta", "zeta"])
@pytest.mark.parametrize("name", sorted(LOOPS))
def test_tracked_search_is_the_dense_search(name, which):
    loop = LOOPS[name]
    truth = sp.plant_model("fd", 20, paper())
    s = loop.eigenvalues(truth)
    undamped = cr.abscissa_of(s)
    dense = cr.critical_damping(loop, truth, which, undamped=undamped, tracking=False)
    tracked = cr.critical_damping(loop, truth, which, undamped=undamped, spectrum=s)
    assert dense.proved == 0
    assert (tracked.value, tracked.regains_instability, tracked.evaluations) == \
        (dense.value, dense.regains_instability, dense.evaluations)
    if loop.sample_rate is not None:  # decided on the cheaper one-period map, no eigenvalue followed
        assert tracked.proved == 0
    elif dense.value is not None and dense.value > dense.lower:  # a bisection ran: unstable steps were proved
        assert tracked.proved > 0
    warm_dense = cr.critical_damping(loop, truth, which, undamped=undamped, tracking=False,
                                     guess=dense.value and 1.3 * dense.value or None)
    warm = cr.critical_damping(loop, truth, which, undamped=undamped, spectrum=s,
                               guess=dense.value and 1.3 * dense.value or None)
    assert (warm.value, warm.regains_instability) == (warm_dense.value, warm_dense.regains_instability)


def test_the_convergence_study_is_the_dense_one(monkeypatch):
    loop = LOOPS["free_end_4"]
    tracked = cr.convergence(loop, paper(), (20, 40))
    original = cr.critical_damping
    monkeypatch.setattr(cr, "critical_damping", lambda *a, **k: original(*a, **dict(k, tracking=False)))
    dense = cr.convergence(loop, paper(), (20, 40))
    assert tracked.as_dict() == dense.as_dict()
    assert any(c.proved for c in tracked.eta + tracked.zeta)


class _ThreeModes:
    """Block-diagonal loop of three oscillating modes with planted growth rates in log10(eta).

    Modes a and b are the most unstable undamped (the ones followed first) and are damped out by
    eta = 1e-9; mode c, the least unstable undamped, stays unstable up to eta = 1e-6 and decides the
    answer: a search that trusted the followed eigenvalues for "stable" would stop near 1e-9.
    """

    @staticmethod
    def rates(eta):
        x = np.log10(max(eta, 1e-15)) + 15.0  # 0 undamped
        return (6.0 - x, 5.0 - 5.0 * x / 6.0, 1.0 - x / 9.0)  # a, b cross 0 at eta = 1e-9, c at 1e-6

    def matrix(self, truth):
        blocks = [np.array([[r, w], [-w, r]]) for r, w in zip(self.rates(truth.eta), (30.0, 20.0, 10.0))]
        A = np.zeros((8, 8))
        for i, b in enumerate(blocks):
            A[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] = b
        A[6:, 6:] = [[-1.0, 2.0], [-2.0, -1.0]]
        return A, None

    def eigenvalues(self, truth):
        return np.linalg.eigvals(self.matrix(truth)[0])


def test_a_followed_eigenvalue_that_stops_deciding_hands_the_decision_back_to_the_dense_spectrum():
    planted = _ThreeModes()
    s = planted.eigenvalues(StandInTruth())
    followed = cr._Tracker(planted)
    followed.seed_from_spectrum(s)
    assert sorted(round(abs(sigma.imag)) for sigma, _ in followed.seeds) == [20, 30]  # modes a and b, not c
    dense = cr.critical_damping(_ThreeModes(), StandInTruth(), "eta", tracking=False)
    tracked = cr.critical_damping(planted, StandInTruth(), "eta", spectrum=s)
    assert dense.value == pytest.approx(1e-6, rel=cr.BISECTION_RTOL)  # mode c's crossing
    assert (tracked.value, tracked.regains_instability) == (dense.value, dense.regains_instability)
    assert 0 < tracked.proved < tracked.evaluations - 1


def test_a_loop_without_a_matrix_is_searched_densely():
    class OnlyEigenvalues:
        def eigenvalues(self, truth):
            return np.array([1e-6 / max(truth.eta, 1e-15) - 1.0 + 5j, -1.0])

    found = cr.critical_damping(OnlyEigenvalues(), StandInTruth(), "eta")
    assert found.proved == 0 and found.value == pytest.approx(1e-6, rel=cr.BISECTION_RTOL)


@pytest.mark.parametrize("rate", [1e3, 1e5])
@pytest.mark.parametrize("eta", [0.0, 1e-4])
def test_the_cheaper_one_period_map_is_van_loans_to_rounding(rate, eta):
    truth = sp.plant_model("fd", 20, paper().replace(plant={"eta": eta}))
    exact, _ = sp.sampled_closed_loop(truth, 1.0 / rate)
    cheaper, _ = sp.sampled_closed_loop(truth, 1.0 / rate, discretisation="inverse")
    assert np.linalg.norm(cheaper - exact, 1) <= 1e-10 * np.linalg.norm(exact, 1)
    with pytest.raises(ValueError, match="discretisation must be 'van_loan' or 'inverse', got 'euler'"):
        sp.sampled_closed_loop(truth, 1.0 / rate, discretisation="euler")


def test_a_loop_with_its_own_eigenvalues_is_decided_by_them():
    # A LoopSpec subclass that overrides eigenvalues alone (as the hardware study's delayed-voltage loop does)
    # must be decided by those eigenvalues, not by the base class's matrix: its growth rate 1 - 1000 eta
    # crosses zero at eta = 1e-3 s exactly.
    from dataclasses import dataclass

    from vfm_analysis import paper
    from vfm_analysis.spillover import critical as cr
    from vfm_analysis.spillover.models import plant_model

    @dataclass(frozen=True)
    class OwnSpectrum(cr.LoopSpec):
        def eigenvalues(self, truth):
            rate = 1.0 - 1000.0 * truth.params.plant.eta
            return np.array([rate + 5j, rate - 5j, -2.0])

    truth = plant_model("fd", 10, paper())
    found = cr.critical_damping(OwnSpectrum("own"), truth, "eta")
    assert found.value == pytest.approx(1e-3, rel=2 * cr.BISECTION_RTOL)
