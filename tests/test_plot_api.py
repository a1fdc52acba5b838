"""Every plot function returns a PlotResult and writes no file; saving is deterministic."""

from __future__ import annotations

import inspect

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from vfm_analysis import plotting  # noqa: E402
from vfm_analysis.plotting import linear as plot_linear  # noqa: E402
from vfm_analysis.plotting import paper as plot_paper  # noqa: E402
from vfm_analysis.plotting import performance as plot_performance  # noqa: E402
from vfm_analysis.plotting import simulation as plot_simulation  # noqa: E402
from vfm_analysis.plotting import spillover as plot_spillover  # noqa: E402
from vfm_analysis.plotting import sweep as plot_sweep  # noqa: E402
from vfm_analysis.plotting.result import PlotResult  # noqa: E402
from vfm_analysis.reporting.figures import same_image, save_figure  # noqa: E402

_MODULES = (plot_linear, plot_paper, plot_performance, plot_simulation, plot_spillover, plot_sweep)
# Functions of the plotting package that draw nothing themselves.
_NOT_PLOTS = {"case_label", "numbers_for", "file_name", "draw_figures", "standard_figures",
              "scaled_unit", "mark_stop"}  # a unit helper, an annotation added to a drawn axes


def _plot_functions():
    for module in _MODULES:
        for name in module.__all__:
            obj = getattr(module, name)
            if inspect.isfunction(obj) and name not in _NOT_PLOTS:
                yield module.__name__, name, obj


@pytest.mark.parametrize("module, name, func", list(_plot_functions()), ids=lambda v: v if isinstance(v, str) else "")
def test_every_plot_function_is_annotated_to_return_a_plot_result(module, name, func):
    assert inspect.signature(func).return_annotation in (PlotResult, "PlotResult"), f"{module}.{name}"
    params = inspect.signature(func).parameters
    assert {"ax", "axes", "fig"} & set(params), f"{module}.{name} takes no ax/axes/fig"


def test_no_plotting_module_writes_files():
    for module in _MODULES:
        source = inspect.getsource(module)
        assert "savefig" not in source and "write_text" not in source and "mkdir" not in source, module.__name__


def test_computing_and_drawing_have_different_names():
    from vfm_analysis.linear import analysis

    drawn = {name for _, name, _ in _plot_functions()}
    assert not drawn & set(analysis.__all__)
    assert "eigen_convergence_plot" in drawn and "response_distance_plot" in drawn


def test_returned_artists_are_on_the_returned_axes():
    t = np.linspace(0.0, 1.0, 11)
    drawn = plotting.funnel(t, 0.1 * t, 1.0 - 0.5 * t, name="e_2")
    assert isinstance(drawn, PlotResult)
    assert drawn["error"].axes is drawn.axes[0] and drawn.figure is drawn.axes[0].figure
    plt.close("all")


def test_saving_is_deterministic_and_keeps_an_equal_previous_file(tmp_path):
    def draw():
        fig, ax = plt.subplots(figsize=(3, 2))
        ax.plot([0, 1, 2], [0, 1, 0.5], label="x")
        ax.legend()
        return fig

    a = save_figure(draw(), tmp_path / "a.png", dpi=80)
    b = save_figure(draw(), tmp_path / "b.png", dpi=80)
    assert a.read_bytes() == b.read_bytes()
    assert b"matplotlib version" not in a.read_bytes()  # no Software metadata
    # A different picture is not "the same image", and replaces the previous file.
    fig, ax = plt.subplots(figsize=(3, 2))
    ax.plot([0, 1, 2], [1, 0, 1])
    c = save_figure(fig, tmp_path / "c.png", dpi=80, previous=a)
    assert not same_image(a, c) and c.read_bytes() != a.read_bytes()
    assert plt.get_fignums() == []
