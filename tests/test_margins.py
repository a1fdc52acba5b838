"""Stability and delay margins of the linearised loops (linear.margins) and ``vfm margins``."""

import json

import numpy as np
import pytest

from vfm_analysis import paper
from vfm_analysis.cli import main
from vfm_analysis.linear import margins as mg
from vfm_analysis.spillover.critical import single_threaded_blas


@pytest.fixture(autouse=True)
def _one_blas_thread():
    """Thousands of small dense eigenproblems: one BLAS thread (on a loaded machine, 30 times faster)."""
    with single_threaded_blas():
        yield


def _one_mode(w0, zeta, k):
    """x'' + 2 zeta w0 x' + w0^2 x = -k x'(t - tau): A_o, B, C of the loop broken at the rate feedback."""
    return np.array([[0.0, 1.0], [-w0**2, -2 * zeta * w0]]), np.array([[0.0], [1.0]]), np.array([[0.0, k]])


def _closed_form(w0, zeta, k):
    """The delay margin of the one-mode loop: crossings |L(i w)| = 1 of L = k s / (s^2 + 2 zeta w0 s + w0^2),
    the roots of w^4 - (2 w0^2 - 4 zeta^2 w0^2 + k^2) w^2 + w0^4 = 0, and tau = arg(-L(i w)) / w."""
    b = 2 * w0**2 - 4 * zeta**2 * w0**2 + k**2
    disc = np.sqrt(b * b - 4 * w0**4)
    taus = []
    for w2 in ((b + disc) / 2, (b - disc) / 2):
        w = np.sqrt(w2)
        L = 1j * k * w / (w0**2 - w**2 + 2j * zeta * w0 * w)
        taus.append(np.mod(np.angle(-L), 2 * np.pi) / w)
    return min(taus)


@pytest.mark.parametrize("w0, zeta, k", [(3.0, 0.05, 2.0), (10.0, 0.0, 1.0), (1.0, 0.3, 5.0)])
def test_delay_margin_of_a_one_mode_loop_against_its_closed_form(w0, zeta, k):
    A_o, B, C = _one_mode(w0, zeta, k)
    loop = mg.LoopParts("one_mode", 1, A_o - B @ C, {"tau": B}, {"tau": C}, ("x", "x_t"))
    exact = _closed_form(w0, zeta, k)
    assert mg.delay_margin(loop, "tau") == pytest.approx(exact, rel=1e-10)
    assert mg.delay_margin_spectral(A_o, B, C, M=24, tau_max=100.0) == pytest.approx(exact, rel=1e-8)


@pytest.mark.parametrize("case", ["pid", "proposed"])
def test_delay_margins_of_the_paper_loops_agree_by_two_methods(case):
    """Frequency-domain crossings against the Chebyshev collocation of the delay line, every channel, N = 6."""
    loop = mg.loop_parts(case, paper(), 6)
    for ch in mg.CHANNELS:
        freq = mg.delay_margin(loop, ch, points=800)
        spectral = mg.delay_margin_spectral(loop.open_at(ch), loop.B[ch], loop.C[ch], M=16, tau_max=1.0)
        assert 0 < freq < np.inf
        assert freq == pytest.approx(spectral, rel=1e-7), ch


def test_the_loop_closes_back_to_the_linear_model():
    """Closing each broken channel gives the closed loop's eigenvalues; opening all four removes the law."""
    loop = mg.loop_parts("pid", paper(), 8)
    closed = np.sort_complex(np.linalg.eigvals(loop.A))
    for ch in mg.CHANNELS:
        A_o = loop.open_at(ch)
        again = np.sort_complex(np.linalg.eigvals(A_o - loop.B[ch] @ loop.C[ch]))
        np.testing.assert_allclose(again, closed, rtol=1e-9, atol=1e-9)
    # The tau channel alone holds the joint: without it theta, theta_t and z1 make a triple zero (a Jordan block,
    # whose computed eigenvalues scatter by eps^(1/3) ~ 1e-5).
    assert np.sum(np.abs(np.linalg.eigvals(loop.open_at("tau"))) < 1e-4) == 3


def test_margins_against_their_definitions():
    m = mg.margins("pid", paper(), 6, points=800)
    loop = mg.loop_parts("pid", paper(), 6)
    for ch in mg.POINT_CHANNELS:
        d = m.inputs[ch]
        resp = mg._Response(loop, ch)
        omega = np.logspace(-2, 5, 5000)
        L = np.array([resp.eigenvalues(w) for w in omega]).ravel()
        # Balanced disk margin: 1 / max |S - 1/2| = 1 / max |(1 - L) / (2 (1 + L))|.
        assert d["disk_margin"] == pytest.approx(1.0 / np.max(np.abs((1 - L) / (2 * (1 + L)))), rel=1e-3)
        # The gain margin upwards: the loop with its gain times gm has a root on the imaginary axis.
        if np.isfinite(d["gain_margin"]):
            A = loop.open_at(ch) - d["gain_margin"] * loop.B[ch] @ loop.C[ch]
            assert abs(np.max(np.linalg.eigvals(A).real)) < 1e-6
        # The delay margin: a root on the imaginary axis at that delay (by the collocation of the delay line).
        G = mg.delay_generator(loop.open_at(ch), loop.B[ch], loop.C[ch], d["delay_margin_s"], 24)
        assert abs(np.max(np.linalg.eigvals(G).real)) < 1e-6
        # The phase margin: 180 + arg L at a gain crossover |L| = 1, and the least in magnitude of them.
        mag = np.abs(L)
        cross = np.nonzero(np.diff(np.sign(mag - 1.0)))[0]
        pms = [(np.degrees(np.angle(L[i])) + 180.0 + 180.0) % 360.0 - 180.0 for i in cross]
        assert min(abs(pm - d["phase_margin_deg"]) for pm in pms) < 0.5
        assert abs(d["phase_margin_deg"]) <= min(abs(pm) for pm in pms) + 0.5
    assert 0 < m.multiloop_disk_margin <= min(m.inputs[ch]["disk_margin"] for ch in mg.POINT_CHANNELS) + 1e-9


def test_vfm_margins_json_is_the_contract(capsys):
    assert main(["margins", "--case", "proposed", "--intervals", "6", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert set(data) == {"inputs", "multiloop_disk_margin"}
    assert set(data["inputs"]) == {"tau", "u_m", "u_L", "v"}
    for ch in ("tau", "u_m", "u_L"):
        assert set(data["inputs"][ch]) == {"gain_margin", "phase_margin_deg", "disk_margin", "delay_margin_s"}
    assert set(data["inputs"]["v"]) == {"delay_margin_s"}
    assert data["inputs"]["v"]["delay_margin_s"] > 0


def test_vfm_margins_refuses_a_bad_grid(capsys):
    assert main(["margins", "--case", "pid", "--intervals", "2"]) == 2
    assert "--intervals must be an integer of at least 4, got 2" in capsys.readouterr().err


def _band_pass(a, b, excess):
    """L = K s / ((s + a)(s + b)) with real poles (no eigenfrequency cluster) and its peak |L| = 1 + excess at
    sqrt(a b): |L| > 1 on a band of relative width about 2 sqrt(2 excess) only."""
    K = (1.0 + excess) * (a + b)
    A_o = np.array([[0.0, 1.0], [-a * b, -(a + b)]])
    return A_o, np.array([[0.0], [1.0]]), np.array([[0.0, K]]), K


def _band_pass_margin(a, b, K):
    """Closed form: |L(i w)|^2 = K^2 w^2 / ((a^2 + w^2)(b^2 + w^2)) = 1 at the roots of
    w^4 + (a^2 + b^2 - K^2) w^2 + a^2 b^2 = 0, and tau = arg(-L(i w)) / w with
    arg L = pi/2 - atan(w/a) - atan(w/b)."""
    p = a * a + b * b - K * K
    disc = np.sqrt(p * p - 4 * a * a * b * b)
    taus = []
    for w2 in ((-p + disc) / 2, (-p - disc) / 2):
        w = np.sqrt(w2)
        arg = np.pi / 2 - np.arctan(w / a) - np.arctan(w / b)
        taus.append(np.mod(arg + np.pi, 2 * np.pi) / w)
    return min(taus), (np.sqrt((-p - disc) / 2), np.sqrt((-p + disc) / 2))


@pytest.mark.parametrize("excess", [1e-4, 1e-8])
def test_two_close_crossings_that_a_grid_steps_over_are_found(excess):
    A_o, B, C, K = _band_pass(10.0, 10.5, excess)
    exact, (w1, w2) = _band_pass_margin(10.0, 10.5, K)
    assert w2 / w1 - 1 < 0.06  # the two crossings lie within 6 % (excess 1e-4) or 0.06 % of each other
    loop = mg.LoopParts("band_pass", 1, A_o - B @ C, {"tau": B}, {"tau": C}, ("x", "x_t"))
    # A grid of the scan's kind has no point with |L| > 1: a scan counting |L| > 1 would report no crossing.
    resp = mg._Response(loop, "tau")
    grid = mg._frequency_grid(resp.lam, 50)
    assert not np.any(np.abs([complex(resp.matrix(w)[0, 0]) for w in grid]) > 1.0)
    assert mg.delay_margin(loop, "tau", points=50) == pytest.approx(exact, rel=1e-9)


@pytest.mark.parametrize("missed", ["hamiltonian", "scan"])
def test_a_crossing_either_method_misses_is_found_by_the_other(monkeypatch, missed):
    """On fine grids rounding can move a Hamiltonian eigenvalue off the axis (Case 2 at tau, N = 320): the
    one-signal margin is the least over the crossings of both methods, so one method blind to every
    crossing still gives the closed form."""
    A_o, B, C = _one_mode(3.0, 0.05, 2.0)
    loop = mg.LoopParts("one_mode", 1, A_o - B @ C, {"tau": B}, {"tau": C}, ("x", "x_t"))
    name = "_hamiltonian_delay_margin" if missed == "hamiltonian" else "_scanned_delay_margin"
    monkeypatch.setattr(mg, name, lambda *args, **kwargs: np.inf)
    assert mg.delay_margin(loop, "tau") == pytest.approx(_closed_form(3.0, 0.05, 2.0), rel=1e-8)
