"""Tests that kill planted bugs and mutants no earlier test saw, each against an independent reference.

Written for ``reports/quality.md``: each test names the derived quantity it
pins and the reference it uses (a planted threshold known exactly, an energy
computed from the stiffness matrix instead of the frequencies, a count made by
hand from planted data).
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers_loops import StandInTruth

from vfm_analysis.spillover import critical as cr

# ---------------------------------------------------------------- the critical damping's bisection


class _Threshold:
    """A loop stable exactly from ``eta_c`` on: growth rate eta_c - eta (a pair) and a stable real mode."""

    def __init__(self, eta_c):
        self.eta_c = eta_c

    def eigenvalues(self, truth):
        rate = (self.eta_c - truth.eta) * 1e6
        return np.array([rate + 50j, rate - 50j, -3.0])


@pytest.mark.parametrize("eta_c", [3.7e-9, 2.2e-6, 4.1e-4])
@pytest.mark.parametrize("guess", [None, "near", "far"])
def test_critical_damping_returns_the_stable_end_of_a_bracket_around_a_planted_threshold(eta_c, guess):
    """The answer is stable (>= eta_c) and within BISECTION_RTOL of it, with or without a guess."""
    g = {None: None, "near": eta_c * 1.3, "far": eta_c * 250.0}[guess]
    if g is not None and not cr.ETA_MIN < g < cr.ETA_MAX:
        g = None
    c = cr.critical_damping(_Threshold(eta_c), StandInTruth(), "eta", guess=g)
    assert c.value is not None
    assert eta_c <= c.value <= eta_c * (1.0 + cr.BISECTION_RTOL) * (1 + 1e-12)
    assert not c.marginal and not c.regains_instability
    assert c.abscissa_undamped == pytest.approx(eta_c * 1e6)
    assert (c.lower, c.upper) == (cr.ETA_MIN, cr.ETA_MAX)


def test_critical_damping_ends_of_the_range():
    """Stable undamped -> 0; stable at the smallest value -> that value; unstable at the largest -> None."""
    stable = cr.critical_damping(_Threshold(-1.0), StandInTruth(), "eta")
    assert stable.value == 0.0 and stable.evaluations == 1
    assert cr.critical_damping(_Threshold(cr.ETA_MIN / 2), StandInTruth(), "eta").value == cr.ETA_MIN
    never = cr.critical_damping(_Threshold(2 * cr.ETA_MAX), StandInTruth(), "eta")
    assert never.value is None and never.as_dict()["value"] is None
    # Exactly at the threshold the loop is marginal (abscissa 0 <= tolerance): stable.
    at = cr.critical_damping(_Threshold(1e-5), StandInTruth(), "eta", lower=1e-5 / 8, upper=1e-5)
    assert 1e-5 / (1 + cr.BISECTION_RTOL) <= at.value <= 1e-5


# ---------------------------------------------------------------- the control spillover


def test_control_spillover_is_the_static_modal_energy_of_the_reference_inputs():
    """Control spillover of residual mode k: sqrt(E_k / E_ref), E_k the static strain energy of the mode
    under each reference input in turn, summed over the inputs: E = (phi^T f)^2 / (2 phi^T K phi) for the
    mode's coordinate alone, with K the truth's stiffness matrix (not its frequencies)."""
    from vfm_analysis.spillover.models import REFERENCE_ENERGY, evaluate, lqr_observer, modal_pd, plant_model

    design = plant_model("modal", 2)
    truth = plant_model("fd", 16)
    for controller in (modal_pd(design), lqr_observer(design, strain=False)):
        ev = evaluate(controller, truth)
        B = controller.actuation(truth)
        u_ref = np.ones(B.shape[1]) if controller.input_scale is None else controller.input_scale
        K = np.asarray(truth.second_order.stiffness)
        M = np.asarray(truth.second_order.mass)
        residual = np.arange(2 + controller.design_modes, truth.nq)
        assert len(ev.control_spillover) == len(residual)
        for k, measured in zip(residual, ev.control_spillover):
            phi = truth.shapes[:, k]
            assert phi @ M @ phi == pytest.approx(1.0, rel=1e-9)
            energy = sum((phi @ (B[:, j] * u_ref[j])) ** 2 / (2.0 * (phi @ K @ phi)) for j in range(B.shape[1]))
            assert measured == pytest.approx(np.sqrt(energy / REFERENCE_ENERGY), rel=1e-8)
        assert np.max(ev.control_spillover) > 0
