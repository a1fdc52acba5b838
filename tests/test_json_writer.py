"""One JSON writer (``vfm_analysis.results.strict.json_text``): the committed JSON files are its output.

Each committed JSON file, read and written again through the writer with the settings of the
module that writes it, gives the same bytes: switching a module to the writer changes no
committed file. The spillover files alone end without a newline today (written by
``strict.dumps`` without one); the writer's text is theirs plus the final newline.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from vfm_analysis.results.strict import dumps, json_text

ROOT = Path(__file__).resolve().parents[1]

#: Committed JSON file: (the writer's settings, whether the committed file ends in a newline).
COMMITTED = {
    "reports/figures/linear/convergence.json": ({}, True),  # reporting.linear
    "reports/figures/linear/figures.json": ({}, True),  # reporting.linear
    "reports/figures/paper/figures.json": ({}, True),  # reporting.paper
    "reports/data/hardware_margins.json": ({"indent": 1, "sort_keys": True}, True),  # reporting.hardware
    "reports/data/hardware_noise.json": ({"indent": 1, "sort_keys": True, "digits": None}, True),  # reporting.hardware
    "reports/figures/spillover/spillover.json": ({"indent": 1}, False),  # reporting.spillover
    "reports/figures/spillover/spillover_physical.json": ({"indent": 1}, False),  # reporting.spillover
    "benchmarks/results.json": ({"digits": None}, True),  # results.benchmarks: timings with every digit
    "tests/data/quality_budget.json": ({"indent": 1, "sort_keys": True}, True),  # tests/test_quality_budget.py
}


@pytest.mark.parametrize("name", sorted(COMMITTED))
def test_a_committed_json_file_is_what_the_writer_writes(name):
    settings, newline = COMMITTED[name]
    text = (ROOT / name).read_text(encoding="utf-8")
    assert text.endswith("\n") == newline
    assert json_text(json.loads(text), **settings) == (text if newline else text + "\n")


def test_every_committed_json_file_is_listed():
    import subprocess

    listed = subprocess.run(["git", "ls-files", "*.json"], cwd=ROOT, capture_output=True, text=True)
    if listed.returncode != 0:
        pytest.skip("not a git checkout")
    # Result directories of older versions (tests/data/result_before_*) are records, not the writer's output.
    names = {n for n in listed.stdout.split() if not n.startswith("tests/data/result_before_")}
    assert names == set(COMMITTED)


def test_the_writer_rounds_nulls_and_refuses():
    noisy = {"x": 0.1 + 0.2, "nan": float("nan"), "a": np.array([1.0, np.inf]), "n": np.int64(3), "t": (1, 2)}
    assert json_text(noisy, indent=None) == '{"x": 0.3, "nan": null, "a": [1.0, null], "n": 3, "t": [1, 2]}\n'
    assert json_text({"a": [1]}) == '{\n  "a": [\n    1\n  ]\n}\n'  # indent 2 by default
    assert dumps({"b": 1, "a": 0.1 + 0.2}, sort_keys=True, digits=12) == '{"a": 0.3, "b": 1}'
    assert dumps({"x": 0.1 + 0.2}) == '{"x": 0.30000000000000004}'  # a line: every digit unless asked
    assert json_text({"x": 0.1 + 0.2}, digits=None) == '{\n  "x": 0.30000000000000004\n}\n'  # a file that must
    assert json.loads(json_text({"dt": 1 / 3}, digits=None))["dt"] == 1 / 3  # read back exactly
    assert dumps({"x": 2.4290000000000003}, digits=3) == '{"x": 2.43}'
    with pytest.raises(ValueError, match="digits must be an integer from 1 to 17, got 0"):
        dumps({}, digits=0)
    with pytest.raises(TypeError):
        dumps({"s": {1, 2}})
