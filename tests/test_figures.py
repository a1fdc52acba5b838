"""The paper's figures: what is drawn is the simulated data, with the paper's layouts and legends."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from vfm_analysis import paper, simulate
from vfm_analysis.plotting.paper import FIGURE_CASES, FIGURE_NUMBERS, draw, draw_figures, numbers_for  # noqa: E402
from vfm_analysis.reporting.figures import save_figures  # noqa: E402
from vfm_analysis.plotting import funnel, surface, tracking  # noqa: E402
from vfm_analysis.simulation.settling import settling_time  # noqa: E402
from vfm_analysis.studies.paper import settling_thresholds  # noqa: E402


@pytest.fixture(scope="module")
def results():
    return {case: simulate(case, paper(), t_end=0.4) for case in ("open", "pid", "proposed")}


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def test_funnel_panel_draws_the_performance_function_of_16(results):
    # Fig. 12(b): the bounds drawn are lambda1(t) = (lambda_0 - lambda_inf) exp(-l t) + lambda_inf,
    # evaluated here from Table 2, and the error is theta - theta_d.
    fig = draw(12, {"proposed": results["proposed"]}).figure
    ax = fig.axes[0]
    res = results["proposed"]
    lines = {line.get_label(): line for line in ax.get_lines()}
    perf = paper().performance
    expected = (perf.lambda1_0 - perf.lambda1_inf) * np.exp(-perf.l1 * res.t) + perf.lambda1_inf
    np.testing.assert_allclose(lines[r"$\pm\lambda_1(t)$"].get_ydata(), expected, rtol=1e-12)
    np.testing.assert_array_equal(lines["$e_1(t)$"].get_ydata(), res.theta - paper().setpoint.theta_d)
    # The paper's inset magnifies the end of the run in panel (b).
    assert any(child.get_xlim()[1] == pytest.approx(res.t[-1]) for child in ax.child_axes)


def test_tracking_panels_use_the_paper_legends_and_set_points(results):
    fig = draw(7, results).figure
    titles = [ax.get_title() for ax in fig.axes if ax.get_title()]
    assert titles == ["(a) Case 2: PID control", "(b) Case 3: proposed control"]
    legends = sorted({text.get_text() for ax in fig.axes for text in ax.get_legend().get_texts()})
    assert legends == ["Angle speed tracking", "Angle tracking", "Desired angle", "Desired angle speed"]
    desired = [line for ax in fig.axes for line in ax.get_lines() if line.get_label() == "Desired angle"]
    assert all(np.all(line.get_ydata() == paper().setpoint.theta_d) for line in desired)
    units = {ax.get_ylabel() for ax in fig.axes}
    assert "Angle tracking (rad)" in units and all(ax.get_xlabel() == "Time (s)" for ax in fig.axes)


def test_surfaces_are_3d_with_units(results):
    fig = draw(18, results).figure
    assert [ax.name for ax in fig.axes] == ["3d", "3d"]
    assert all(ax.get_zlabel() == "Distributed control voltage v(x,t) (V)" for ax in fig.axes)
    assert all(ax.get_xlabel() == "x (m)" and ax.get_ylabel() == "Time (s)" for ax in fig.axes)


def test_surface_covers_the_data_range():
    t = np.linspace(0.0, 1.0, 30)
    x = np.linspace(0.0, 0.6, 7)
    z = np.outer(np.cos(3 * t), x**2)
    ax = surface(t, x, z, zlabel="Deflection (m)").axes[0]
    lo, hi = ax.get_zlim()
    assert lo <= z.min() and hi >= z.max()
    with pytest.raises(ValueError, match="expected"):
        surface(t, x, z.T, zlabel="z")


def test_plot_helpers_return_what_they_drew():
    t = np.linspace(0.0, 1.0, 11)
    lines = tracking(t, t, 1.0, label="Position tracking", desired_label="Desired position", ylabel="r (m)")
    assert [lines[k].get_label() for k in ("signal", "desired")] == ["Position tracking", "Desired position"]
    drawn = funnel(t, 0.1 * t, 1.0 - 0.5 * t, name="e_2")
    np.testing.assert_array_equal(drawn["lower"].get_ydata(), -(1.0 - 0.5 * t))
    assert drawn["inset"] is None


def test_write_figures_one_file_per_figure(tmp_path, results):
    written = save_figures(draw_figures(results, numbers=(3, 9, 14)), tmp_path, dpi=100)
    assert [p.name for p in written] == ["fig03.png", "fig09.png", "fig14.png"]
    assert all(p.read_bytes()[:4] == b"\x89PNG" for p in written)
    assert plt.get_fignums() == []  # closed after saving


def test_case_selection_and_bad_numbers(results):
    assert numbers_for("open") == (3, 4, 5, 6)
    assert numbers_for("pid") == numbers_for("proposed") == tuple(range(7, 19))
    assert set(FIGURE_CASES) == set(FIGURE_NUMBERS)
    with pytest.raises(ValueError, match="Figs. 3-18"):
        draw(19, results)
    with pytest.raises(ValueError, match="shows case"):
        draw(3, {"pid": results["pid"]})
    with pytest.raises(ValueError, match="unknown case"):
        numbers_for("lqr")


def test_settling_time_of_an_exponential():
    # |e| = exp(-a t) stays below h from t = ln(1/h)/a on (analytic), to within one sample.
    t = np.linspace(0.0, 5.0, 5001)
    a, h = 1.7, 0.02
    assert settling_time(t, -np.exp(-a * t), h) == pytest.approx(np.log(1 / h) / a, abs=1e-3)
    # A decaying oscillation settles at the last excursion above the threshold, not the first.
    e = np.exp(-t) * np.cos(8 * t)
    s = settling_time(t, e, 0.1)
    assert np.all(np.abs(e[t >= s]) < 0.1) and np.abs(e[t < s][-1]) >= 0.1
    assert np.isnan(settling_time(t, np.ones_like(t), 0.5))
    with pytest.raises(ValueError, match="threshold"):
        settling_time(t, e, 0.0)


def test_settling_thresholds_follow_the_definition():
    p = paper()
    assert settling_thresholds(p, (-0.2, -1.0, 0.0)) == pytest.approx((0.004, 0.02, p.performance.lambda3_inf))
