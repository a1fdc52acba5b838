"""The frequency equation against classical values and its own boundary conditions."""

import numpy as np
import pytest

from vfm_analysis.model import physics
from vfm_analysis.model.params import Plant


def test_plain_cantilever_roots_match_the_textbook():
    # Textbook roots of 1 + cos(bL) cosh(bL) = 0 (e.g. Meirovitch, Table 8.1).
    reference = [1.87510407, 4.69409113, 7.85475744, 10.99554073]
    assert physics.frequency_roots(0.0, 4) == pytest.approx(reference, abs=1e-8)


def test_roots_of_large_order_approach_the_asymptote():
    # For a cantilever, beta_k L -> (2k - 1) pi / 2 as k grows.
    roots = physics.frequency_roots(0.0, 8)
    assert roots[-1] == pytest.approx(15 * np.pi / 2, abs=1e-6)


def test_tip_mass_lowers_every_frequency():
    plain = physics.frequency_roots(0.0, 3)
    loaded = physics.frequency_roots(0.625, 3)
    assert all(b < a for a, b in zip(plain, loaded))


@pytest.mark.parametrize("k", [1, 2, 3])
def test_mode_shapes_satisfy_the_boundary_conditions(k):
    plant = Plant()
    L = plant.L
    beta = physics.frequency_roots(plant.M / (plant.rho * L), k)[-1] / L
    x = np.array([0.0, L])
    phi = physics.mode_shape(plant, k, x)
    d1 = physics.mode_shape(plant, k, x, 1)
    d2 = physics.mode_shape(plant, k, x, 2)
    d3 = physics.mode_shape(plant, k, x, 3)
    scale = np.max(np.abs(physics.mode_shape(plant, k, np.linspace(0, L, 50))))
    assert abs(phi[0]) < 1e-12 * scale and abs(d1[0]) < 1e-10 * scale * beta
    assert abs(d2[1]) < 1e-9 * scale * beta**2
    # Shear balances the tip inertia: EI phi''' = -M omega^2 phi = -M (EI/rho) beta^4 phi.
    assert d3[1] == pytest.approx(-(plant.M / plant.rho) * beta**4 * phi[1], rel=1e-8)
