"""The performance report renders the integrator comparison and draws its plot (made-up numbers)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

from vfm_analysis.reporting import performance  # noqa: E402


def test_report_has_the_integrator_section_and_figure(tmp_path):
    results = performance.example_results()
    text = performance.render(results)
    assert "## The implicit integrator" in text
    assert "implicit ~ N^1.00, RK4 ~ N^3.00" in text
    assert "| proposed | 10 | 1.0e-05/1.0e-05/1.0e-05 |" in text
    assert "What was traded for what" in text
    path = performance.render_report(results, tmp_path)
    assert path.read_text() == text
    assert (tmp_path / performance.FIGURE_DIR / "integrators.png").is_file()


def test_report_without_the_integrator_results_still_renders():
    results = performance.example_results()
    del results["integrators"], results["accuracy"]
    assert "## The implicit integrator" not in performance.render(results)
