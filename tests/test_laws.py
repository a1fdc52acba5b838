"""Prescribed-performance tools: (16), (18)-(22) and the Pi term."""

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from vfm_analysis import laws


@settings(max_examples=200, deadline=None)
@given(lam=st.floats(1e-6, 10.0), frac=st.floats(-0.999999, 0.999999))
def test_transformation_inverts(lam, frac):
    e = frac * lam
    eps = laws.transform(e, lam)
    assert np.isfinite(eps)
    assert laws.untransform(eps, lam) == pytest.approx(e, rel=1e-9, abs=1e-15 * lam)


@settings(max_examples=100, deadline=None)
@given(lam=st.floats(1e-3, 10.0), a=st.floats(-0.99, 0.99), b=st.floats(-0.99, 0.99))
def test_transformation_is_odd_and_increasing(lam, a, b):
    assume(a < b)
    assert laws.transform(-a * lam, lam) == pytest.approx(-laws.transform(a * lam, lam))
    assert laws.transform(a * lam, lam) < laws.transform(b * lam, lam)


@settings(max_examples=100, deadline=None)
@given(lam0=st.floats(0.01, 5.0), ratio=st.floats(0.001, 0.99), rate=st.floats(0.01, 10.0),
       t=st.floats(0.0, 50.0))
def test_performance_function_properties(lam0, ratio, rate, t):
    laminf = ratio * lam0
    lam, lam_t = laws.performance(t, lam0, laminf, rate)
    # Between lambda_inf and lambda_0 (up to rounding of the sum).
    assert laminf * (1 - 1e-12) <= lam <= lam0 * (1 + 1e-12)
    assert lam_t <= 0.0
    assert laws.performance(0.0, lam0, laminf, rate)[0] == pytest.approx(lam0)
    # lambda_t is the derivative of lambda (central difference, independent of the formula).
    h = 1e-6
    numeric = (laws.performance(t + h, lam0, laminf, rate)[0] - laws.performance(max(t - h, 0.0), lam0, laminf, rate)[0]) / (
        t + h - max(t - h, 0.0))
    assert lam_t == pytest.approx(numeric, rel=1e-4, abs=1e-9)


def test_transform_rate_is_the_time_derivative():
    lam = lambda t: 0.3 * np.exp(-2 * t) + 0.1  # noqa: E731
    e = lambda t: 0.2 * np.sin(t)  # noqa: E731
    t, h = 0.4, 1e-6
    numeric = (laws.transform(e(t + h), lam(t + h)) - laws.transform(e(t - h), lam(t - h))) / (2 * h)
    analytic = laws.transform_rate(e(t), 0.2 * np.cos(t), lam(t), -0.6 * np.exp(-2 * t))
    assert analytic == pytest.approx(numeric, rel=1e-7)


@settings(max_examples=50, deadline=None)
@given(lam=st.floats(1e-4, 1.0))
def test_pi_term_linearises_to_minus_two_lambda(lam):
    e = 1e-5 * lam
    assert laws.pi_term(e, lam) / e == pytest.approx(-2.0 * lam, rel=1e-6)
    assert laws.pi_term(0.0, lam) == 0.0
