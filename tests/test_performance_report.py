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


def _sweep_rows(identical=(True, True), warm=2.5):
    details = {"runs": 200, "workers": 2, "repeats": 3, "serial_wall_s": [4.0, 4.1, 4.2],
               "serial_median_s": 4.1, "dask_median_s": 2.4, "dask_wall_s": [2.4] * 3}
    return [
        {"key": "sweep_local", "title": "local", "measured": 1.7, "unit": "x", "target": 1.5, "sense": "min",
         "ok": True, "note": "", "ratio_to_baseline": None, "details": {**details, "tables_identical": identical[0]}},
        {"key": "sweep_cli", "title": "cli", "measured": 1.6, "unit": "x", "target": 1.5, "sense": "min",
         "ok": True, "note": "", "ratio_to_baseline": None,
         "details": {**details, "tables_identical": identical[1], "worker_warm_up_s": warm}},
    ]


def test_sweep_paragraph_states_the_method_and_what_the_tables_showed():
    results = performance.example_results()
    results["rows"] = [r for r in results["rows"] if not r["key"].startswith("sweep")] + _sweep_rows()
    text = performance.render(results)
    assert "the 200-run robustness study" in text and "3 times each (medians)" in text
    assert "untimed (2.50 s, which the first sweep of a fresh cluster pays)" in text
    assert "Every table is the serial one byte for byte." in text
    # The sentence follows the data: one table that differs and it says so.
    results["rows"] = [r for r in results["rows"] if not r["key"].startswith("sweep")] + _sweep_rows((True, False))
    text = performance.render(results)
    assert "Every table is the serial one" not in text and "Not every table is the serial one" in text
