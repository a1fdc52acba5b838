"""The physical branch of a sampled loop's eigenvalue, and the eigenvalue that decides a critical damping.

References are independent of the code under test: the continuous free-end loop (models.realisation_eigenvalues,
the weak form of (26), assembled apart from the sampled map), which with kp4 = kd4 = 0 and c2 w_xx passive is
the sampled loop exactly (z = exp(s T)); the critical-damping search run directly, without the study's wrapper.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from vfm_analysis.model.params import paper
from vfm_analysis.spillover import aliasing
from vfm_analysis.spillover import critical as cr
from vfm_analysis.spillover import resolution as rs
from vfm_analysis.spillover.models import plant_model, realisation_eigenvalues
from vfm_analysis.spillover.passive import SampledLoopSpec, sampled_loop


def _held_nothing(intervals):
    params = paper().replace(proposed={"kp4": 0.0, "kd4": 0.0})
    return params, plant_model("fd", intervals, params)


@pytest.mark.parametrize("intervals,rate", [(20, 200.0), (12, 100.0)])
def test_the_eigenvector_gives_back_the_continuous_frequency_above_nyquist(intervals, rate):
    params, truth = _held_nothing(intervals)
    T = 1.0 / rate
    loop = sampled_loop(truth, rate, passive_piezo=True)
    continuous = realisation_eigenvalues(truth, "free_end")
    continuous = continuous[continuous.imag >= 0]
    principal = np.log(np.exp(continuous * T)) / T          # what the sampled loop's spectrum holds
    above = np.abs(continuous.imag) > np.pi / T
    assert above.sum() >= intervals // 2                    # most of them are aliased
    out = aliasing.unwrap(loop.matrix, T, principal, truth, passive_piezo=True)
    assert all(u.placed for u in out)
    got = np.array([u.physical for u in out])
    got = got.real + 1j * np.abs(got.imag)                  # a branch keeps the sign of its principal value
    assert np.max(np.abs(got - continuous) / np.maximum(np.abs(continuous), 1.0)) < 1e-6
    # the principal values alone are far from it: the test can fail
    assert np.max(np.abs(principal - continuous)[above]) > np.pi / T


def test_branch_picks_the_nearest_and_says_when_it_cannot_tell():
    T = 1e-3
    s_true = -2.0 + 9000j
    z = np.exp(s_true * T)
    s, clear = aliasing.branch(z, T, 8800.0)
    assert clear and s == pytest.approx(s_true, rel=1e-9)
    s_alias = np.log(z) / T
    lo = abs(s_alias.imag)
    hi = 2 * np.pi / T - lo            # the two branches nearest below pi / T
    _, clear = aliasing.branch(z, T, 0.5 * (lo + hi))   # halfway between two branches: no pick
    assert not clear
    with pytest.raises(ValueError, match="period"):
        aliasing.branch(z, 0.0, 1.0)


def test_the_study_spectra_carry_the_physical_branch_of_the_rightmost_unstable_eigenvalues():
    # A sampled loop whose unstable eigenvalue is above Nyquist: c2 w_xx held at 1 kHz (N = 16, 24).
    loop = SampledLoopSpec.make(1e3)
    params = paper()
    spectra = {n: loop.eigenvalues(plant_model("fd", n, params)) for n in (16, 24)}
    out, placed = aliasing.physical_spectra(loop, params, spectra, count=2)
    assert placed
    for s in placed:   # each placed one is in the finest spectrum, with its rate (branch-independent)
        assert np.min(np.abs(out[24] - s)) == 0
        assert np.min(np.abs(spectra[24].real - s.real)) == 0
    # the principal values are kept for the eigenvalues not placed, and for every stable one
    stable = spectra[24][spectra[24].real < -1.0]
    assert np.all(np.isin(stable, out[24]))


def test_a_sampled_loop_with_its_own_piezo_form_is_searched_on_its_own_map():
    """The study's recording wrapper once let the search decide on the inherited all-held map."""
    from vfm_analysis.spillover.study import _Recording

    params = paper()
    loop = SampledLoopSpec.make(1e3, passive_piezo=True)
    truth = plant_model("fd", 16, params)
    direct = cr.critical_damping(loop, truth, "eta", tracking=False)
    wrapped = cr.critical_damping(_Recording(loop, 0, (0.0, 0.0)), truth, "eta")
    assert direct.value is not None and direct.value > 0
    assert wrapped.value == pytest.approx(direct.value, rel=1e-12)
    A, period = loop.matrix(truth)
    assert np.array_equal(A, sampled_loop(truth, 1e3, passive_piezo=True).matrix) and period == 1e-3


# ------------------------------------------------------------ the eigenvalue that decides a critical damping


def test_crossing_compares_the_eigenvalues_not_their_near_zero_rates():
    # rates of opposite sign, both small against |s|: the same eigenvalue crossing on both grids
    assert rs.crossing(0.02 + 400j, -0.03 + 402j, (160, 320), 1e5).resolved
    assert not rs.crossing(0.02 + 400j, -0.03 + 480j, (160, 320), 1e5).resolved   # frequency moved 20 %
    assert not rs.crossing(0.02 + 4e4j, 0.02 + 4e4j, (160, 320), 1e5).resolved    # high in the grid


def _crossing(resolved):
    return rs.TrackedEigenvalue(rates=(0.1, 0.1), frequencies_rad_s=(300.0, 300.0), agrees=resolved,
                                below_fraction=True, within_validity=False, intervals=(20, 40))


def _undamped(resolved):
    e = rs.TrackedEigenvalue(rates=(5.0, 5.0), frequencies_rad_s=(30.0, 30.0), agrees=resolved,
                             below_fraction=True, within_validity=True, intervals=(20, 40))
    return rs.Resolution((20, 40), (1e5, 4e5), rs.RESOLUTION_FRACTION, rs.AGREEMENT_RTOL, (e,))


@pytest.fixture(scope="module")
def unstable_loop_stability():
    """A real unstable loop's Stability (the free-end law on 2 patches, N = 8, 16)."""
    from vfm_analysis.spillover import study

    params = paper()
    loop = cr.LoopSpec.weak_form("free_end", 2)
    truth = plant_model("fd", 8, params)
    ev = loop.evaluate(truth)
    grids = study._grids(params, (truth, plant_model("modal", 6, params)), (8, 16))
    return loop, params, grids, study._stability(loop, truth, params, (8, 16), ev, grids)


def test_the_veto_follows_the_deciding_eigenvalue_not_the_undamped_rightmost(unstable_loop_stability):
    from vfm_analysis.spillover.study import _convergence_dict

    _, _, _, st = unstable_loop_stability
    real = st.convergence   # planted: the same values on both grids, so that only the veto can say no
    c = cr.Convergence(real.intervals, (real.abscissa[-1],) * 2, (real.eta[-1],) * 2, (real.zeta[-1],) * 2,
                       (real.tolerance[-1],) * 2)
    assert c.eta_converged and c.zeta_converged and c.abscissa_converged

    def flags(undamped, eta, zeta):
        planted = dataclasses.replace(st, resolution=_undamped(undamped),
                                      crossing={"eta": _crossing(eta), "zeta": _crossing(zeta)})
        return _convergence_dict(c, planted)["converged"]

    # undamped rightmost resolved, the eigenvalue crossing last at eta_crit not: only eta is vetoed
    assert flags(True, False, True) == {"spectral_abscissa": True, "eta": False, "zeta": True}
    # the converse: an unresolved undamped rightmost leaves the critical dampings converged
    assert flags(False, True, True) == {"spectral_abscissa": False, "eta": True, "zeta": True}
    # without a crossing computed the undamped rightmost decides everything (as before)
    planted = dataclasses.replace(st, resolution=_undamped(False), crossing={})
    assert _convergence_dict(c, planted)["converged"] == {"spectral_abscissa": False, "eta": False, "zeta": False}


def test_the_deciding_eigenvalue_is_the_rightmost_just_below_the_critical_damping(unstable_loop_stability):
    loop, params, grids, st = unstable_loop_stability
    for which in ("eta", "zeta"):
        c = getattr(st.convergence, which)[-1]
        assert c.value != 0
        at = c.upper if c.value is None else c.value / 1.05      # not stabilised: the top of the range decides
        e = st.crossing[which]
        below = loop.eigenvalues(plant_model("fd", 16, params).damped(**{which: at}))
        top = below[np.argmax(below.real)]
        assert top.real > 0                                   # unstable there: it is the one still crossing
        assert e.rate == pytest.approx(top.real, rel=1e-8) and e.frequency_rad_s == pytest.approx(abs(top.imag))
        coarse = loop.eigenvalues(plant_model("fd", 8, params).damped(**{which: at}))
        nearest = coarse[np.argmin(np.abs(coarse - complex(e.rate, e.frequency_rad_s)))]
        # by inverse iteration to a residual of 1e-10 ||A||: to 1e-4 of |s| (the decision needs 5 %)
        assert abs(complex(e.rates[0], e.frequencies_rad_s[0]) - complex(nearest.real, abs(nearest.imag))) \
            <= 1e-4 * abs(nearest)
