"""The critical structural damping against the voltage's delay (studies.hardware.damping_delay_curve)."""

import numpy as np
import pytest

from vfm_analysis import paper
from vfm_analysis.linear import margins as mg
from vfm_analysis.spillover import critical as cr
from vfm_analysis.spillover import models as sp
from vfm_analysis.spillover.critical import single_threaded_blas
from vfm_analysis.studies import hardware as hw


@pytest.fixture(autouse=True)
def _one_blas_thread():
    with single_threaded_blas():
        yield


def test_without_delay_the_loop_is_the_spillover_studys_paper_loop():
    """Delay 0: the same eigenvalues as the spillover study's paper loop, hence its critical damping (0)."""
    truth = sp.plant_model("fd", 12, paper())
    ours = np.sort_complex(hw.DelayedVoltageLoop(case="proposed").eigenvalues(truth))
    theirs = np.sort_complex(cr.LoopSpec.paper_law().eigenvalues(truth))
    np.testing.assert_allclose(ours, theirs, rtol=1e-8, atol=1e-8)
    assert cr.critical_damping(hw.DelayedVoltageLoop(case="proposed"), truth, "eta").value == 0.0


def test_the_sampled_data_loop_and_the_collocation_have_the_same_rightmost_root():
    """Two separate methods for the delayed voltage: the Chebyshev collocation of the delay line and the exact
    sampled-data loop with the delay as whole steps; the sampled loop's rightmost root tends to the collocation's
    as the steps shrink, and the collocation's is settled in its order."""
    params = paper().replace(plant={"eta": 5e-5})
    truth = sp.plant_model("fd", 10, params)
    loop = mg.loop_parts("proposed", params, 10)
    tau = 3e-4

    def rightmost(s):
        s = s[np.isfinite(s)]
        return s[np.argmax(s.real)]

    cheb = {M: rightmost(hw.DelayedVoltageLoop(case="proposed", delay=tau, order=M).eigenvalues(truth))
            for M in (8, 16)}
    assert abs(cheb[8] - cheb[16]) < 1e-6 * abs(cheb[16])
    errors = [abs(rightmost(hw.sampled_delay_eigenvalues(loop, tau, k)) - cheb[16]) for k in (4, 8, 16)]
    assert errors[2] < errors[1] < errors[0] < 0.05 * abs(cheb[16])
    assert errors[2] < 1e-3 * abs(cheb[16])
    # The root is the one that crosses: the loop is unstable at this delay and damping, stable with more damping.
    assert cheb[16].real > 0


def test_the_collocated_delay_line_has_a_root_on_the_axis_at_the_delay_margin():
    """The delay margin of the voltage (frequency-domain crossings) is where the collocated loop's rightmost root
    reaches the imaginary axis: just below stable, just above unstable."""
    truth = sp.plant_model("fd", 10, paper())
    margin = mg.delay_margin(mg.loop_parts("proposed", paper(), 10), "v", points=800)
    below = hw.DelayedVoltageLoop(case="proposed", delay=0.99 * margin).eigenvalues(truth)
    above = hw.DelayedVoltageLoop(case="proposed", delay=1.01 * margin).eigenvalues(truth)
    assert np.max(below.real) < 0 < np.max(above.real)


def test_the_critical_damping_makes_the_delayed_loop_marginal():
    """At the returned critical eta the delayed loop is stable, 5 % below it unstable (the bisection's width)."""
    curve = hw.damping_delay_curve("proposed", intervals=(10,), delays=(1e-3,))
    eta = curve.values("eta", 10)[0]
    assert eta > 0
    loop = hw.DelayedVoltageLoop(case="proposed", delay=1e-3)
    at = loop.eigenvalues(sp.plant_model("fd", 10, paper().replace(plant={"eta": eta})))
    below = loop.eigenvalues(sp.plant_model("fd", 10, paper().replace(plant={"eta": eta / 1.06})))
    assert np.max(at.real) <= 0 < np.max(below.real)


def _planted(values_a, values_b):
    c = [cr.CriticalDamping("eta", v, 1e-12, 1e-3, False, 0.0, False, 1) for v in values_a]
    d = [cr.CriticalDamping("eta", v, 1e-12, 1e-3, False, 0.0, False, 1) for v in values_b]
    return hw.DampingDelayCurve("proposed", (1e-6, 1e-4, 1e-3, 1e-2), (20, 40), 8, {20: tuple(c), 40: tuple(d)},
                                {20: tuple(c), 40: tuple(d)})


def test_converged_needs_two_positive_values_that_agree():
    curve = _planted([0.0, 1.0e-5, 1.0e-4, None], [1e-7, 1.05e-5, 2.0e-4, None])
    assert curve.converged("eta") == (False, True, False, True)
    assert _planted([0.0] * 4, [0.0] * 4).converged("zeta") == (False,) * 4  # 0 on both: the grids' own margin
