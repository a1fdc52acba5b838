"""The JSON written by the report writers and the benchmark results is strict (no NaN, no Infinity)."""

from __future__ import annotations

import json
import math

from vfm_analysis.results import benchmarks


def _strict_load(text: str):
    def refuse(token):
        raise ValueError(f"not JSON: {token}")

    return json.loads(text, parse_constant=refuse)


def test_benchmark_results_write_non_finite_values_as_null(tmp_path):
    results = {"rows": [{"key": "x", "measured": math.nan, "details": {"cpu": math.inf}}]}
    path = benchmarks.write_results(results, tmp_path / "r.json")
    data = _strict_load(path.read_text())
    assert data["rows"][0]["measured"] is None and data["rows"][0]["details"]["cpu"] is None
