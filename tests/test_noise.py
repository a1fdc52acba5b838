"""The sensor-noise study (studies.noise): shares from sweeps, reproducible; its sentences follow the numbers."""

import matplotlib.pyplot as plt
import pytest

from vfm_analysis import paper
from vfm_analysis.plotting.hardware import noise_share_plot
from vfm_analysis.studies import noise

LEVELS = [1e-3, 1e-2, 1e-1, 1.0]


def _planted():
    return {"settings": {"levels": LEVELS, "seeds": [1, 2, 3]},
            "reference_std": {"theta_std": 0.002, "w_L_std": 2e-5},
            "without_noise": {"proposed": True, "pid": False},
            "share": {"proposed": {"measured": {"theta_std": [1.0, 1.0, 1 / 3, 0.0], "w_L_std": [1.0] * 4},
                                   "differences": {"theta_std": [1.0, 0.0, 0.0, 0.0]}},
                      "pid": {"measured": {"theta_std": [0.0] * 4}, "differences": {"theta_std": [0.0] * 4}}}}


def test_share_text_follows_the_shares():
    assert noise.share_text([1.0, 1.0, 1 / 3, 0.0], LEVELS) == \
        "every run keeps its funnels up to 0.01, some from 0.1, none from 1"
    assert noise.share_text([1.0] * 4, LEVELS) == "every run keeps its funnels at every level up to 1"
    assert noise.share_text([0.0] * 4, LEVELS) == "no run keeps its funnels, even at 0.001"
    assert noise.share_text([1.0, 0.0, 0.0, 0.0], LEVELS) == "every run keeps its funnels up to 0.001, none from 0.01"
    assert noise.share_text([0.5, 1.0, 0.0, 0.0], LEVELS) == "some from 0.001, none from 0.1, all again at 0.01"
    assert noise.share_text([1.0, 0.0, 1.0, 0.0], LEVELS) == \
        "every run keeps its funnels up to 0.001, none at 0.01, 1, all again at 0.1"


def test_noise_sentences_follow_the_numbers():
    data = _planted()
    s = noise.noise_sentences(data)
    assert s[0].startswith("Case 3 (proposed), rates measured (3 seeds a level")
    assert "the run without noise keeps them; theta_std: every run keeps its funnels up to 0.01, some from 0.1, " \
           "none from 1; w_L_std: every run keeps its funnels at every level up to 1." in s[0]
    assert "rates by differences" in s[1]
    assert "theta_std: every run keeps its funnels up to 0.001, none from 0.01" in s[1]
    assert "the run without noise already loses them; theta_std: no run keeps its funnels, even at 0.001" in s[2]
    data["share"]["proposed"]["measured"]["w_L_std"] = [1.0, 1.0, 1.0, 0.0]
    assert "w_L_std: every run keeps its funnels up to 0.1, none from 1." in noise.noise_sentences(data)[0]


def test_reference_stds_are_the_funnels_final_widths():
    p = paper()
    assert noise.reference_std("theta_std", p) == p.performance.lambda1_inf
    assert noise.reference_std("r_std", p) == p.performance.lambda2_inf
    assert noise.reference_std("w_std", p) == noise.reference_std("w_L_std", p) == p.performance.lambda3_inf
    assert noise.reference_std("w_L_t_std", p) == pytest.approx(p.performance.lambda3_inf / 0.1)


def test_the_study_is_reproducible_and_the_noise_costs_the_funnels():
    settings = {"levels": (1e-3, 100.0), "seeds": (1, 2), "sensors": ("w_L_std",), "differenced": ("w_L_std",),
                "intervals": 6, "t_end": 0.5}
    a = noise.noise_study(settings=settings)
    assert a == noise.noise_study(settings=settings)  # the seeds fix every run
    share = a["share"]["proposed"]["measured"]["w_L_std"]
    assert share[0] == 1.0 and share[1] == 0.0  # tip noise of 100 lambda3_inf (above lambda3(t) over the run) costs it
    assert a["without_noise"]["proposed"] is True


def test_the_noise_figure_draws_one_line_per_sensor_and_way_of_forming_the_rates():
    drawn = noise_share_plot(_planted(), "proposed")
    assert sorted(drawn.artists) == ["differences/theta_std", "measured/theta_std", "measured/w_L_std"]
    x, y = drawn.artists["measured/theta_std"].get_data()
    assert list(x) == LEVELS and list(y) == [1.0, 1.0, 1 / 3, 0.0]
    plt.close(drawn.figure)
