"""Nothing false: a stopped run never claims its funnels held, and every JSON written is JSON.

References: a run that diverges (the state becomes non-finite) cannot have
been observed inside its funnels to the end, so its verdict is ``None``
(undecided) unless a funnel was crossed first (``False``); RFC 8259 has no
NaN or Infinity, so :func:`helpers_faults.strict_json` must parse every
JSON output.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from helpers_faults import run_cli, strict_json

from vfm_analysis import paper, simulate
from vfm_analysis.studies import sweep

# Configurations that validation accepts and that diverge at once (each value is finite and positive).
DIVERGING = {
    "pid.k1 = 1e300": ("pid", {"pid": {"k1": 1e300}}),
    "proposed.kp1 = 1e300": ("proposed", {"proposed": {"kp1": 1e300}}),
    "plant.M and g = 1e200": ("proposed", {"plant": {"M": 1e200, "g": 1e200}}),
    "plant.g = 1e300 (pid)": ("pid", {"plant": {"g": 1e300}}),
    "plant.g = 1e300 (proposed)": ("proposed", {"plant": {"g": 1e300}}),
    "open loop, plant.g = 1e300": ("open", {"plant": {"g": 1e300}}),
}


def _toml(tables: dict) -> str:
    return "".join(f"[{t}]\n" + "".join(f"{k} = {v!r}\n" for k, v in kv.items()) for t, kv in tables.items())


@pytest.mark.parametrize("name", list(DIVERGING))
def test_a_diverged_run_never_claims_its_funnels_held(name):
    case, tables = DIVERGING[name]
    result = simulate(case, paper().replace(**tables), t_end=0.05)
    if result.status == "completed":
        pytest.skip(f"{name} did not diverge within 0.05 s")
    assert result.status in ("diverged", "funnel_breach")
    assert True not in result.funnel_held
    assert all(h is None or h is False for h in result.funnel_held)
    for i, held in enumerate(result.funnel_held):
        assert (held is False) == (result.first_crossing[i] is not None)  # False only where it was crossed


@pytest.mark.parametrize("name", list(DIVERGING))
def test_summary_json_of_a_diverged_run_is_strict_and_says_why(tmp_path, capsys, name):
    case, tables = DIVERGING[name]
    config = tmp_path / "c.toml"
    config.write_text(_toml(tables))
    out = tmp_path / "run"
    code, _, err = run_cli(capsys, "simulate", "--case", case, "--config", config, "--t-end", "0.05", "--out", out)
    text = (out / "summary.json").read_text()
    summary = strict_json(text)
    assert "NaN" not in text and "Infinity" not in text
    if summary["status"] == "completed":
        pytest.skip(f"{name} did not diverge")
    assert code == 3
    assert True not in summary["funnel_held"].values()
    for path in summary.get("null_values", {}):  # every null is explained
        assert "non-finite" in summary["null_values"][path]


def test_a_stop_in_the_first_step_is_not_reported_at_t_0():
    result = simulate("pid", paper().replace(pid={"k1": 1e300}), t_end=0.05)
    assert result.status == "diverged"
    assert "within the first step (t < dt" in result.message and "t = 0 s" not in result.message


def test_a_completed_run_holds_its_funnels_and_a_crossing_is_false():
    proposed = simulate("proposed", paper(), t_end=0.2)
    assert proposed.status == "completed" and proposed.funnel_held == (True, True, True)
    opened = simulate("open", paper(), t_end=2.0)  # Case 1 leaves its funnels (Fig. 3) but completes
    assert opened.status == "completed" and False in opened.funnel_held and None not in opened.funnel_held


def test_sweep_rows_of_diverged_runs_are_undecided_and_never_count_as_held(tmp_path):
    spec = sweep.parse_spec({
        "sweep": {"case": "pid", "metrics": ["funnel_held", "final_errors"]},
        "fixed": {"numerics": {"t_end": 0.05}},
        "grid": {"pid.k1": [1e300, 1e299, 1e298, 1e297]},
    })
    out = sweep.run(spec, tmp_path / "s", serial=True, progress=False, log=None)
    table = sweep.read_table(out.table)
    assert set(table["status"]) == {"diverged"}
    assert not table["funnel_held"].any() and table.undecided["funnel_held"].all()
    assert table.funnel_share()["all"] == 0.0  # four diverged rows once gave 1.0
    rows = out.table.read_text().splitlines()[1:]
    assert all(row.endswith(",,,,,,,") or ",True" not in row for row in rows)
    meta = strict_json((tmp_path / "s" / "sweep.json").read_text())
    assert meta["statistics"]["undecided"]["funnel_held"] == 4
    assert meta["statistics"]["metrics"]["final_e1"]["n"] == 0  # no completed run


def test_table_cells_round_trip_true_false_and_undecided(tmp_path):
    spec = sweep.parse_spec({
        "sweep": {"case": "pid", "metrics": ["funnel_held"]},
        "fixed": {"numerics": {"t_end": 0.05}},
        "grid": {"pid.k1": [40.0, 1e300]},
    })
    out = sweep.run(spec, tmp_path / "s", serial=True, progress=False, log=None)
    table = sweep.read_table(out.table)
    assert table["funnel_held"].tolist() == [True, False]
    assert table.undecided["funnel_held"].tolist() == [False, True]


@pytest.mark.parametrize("config", ["[proposed]\nkp1 = 1e300\n", "[pid]\nk1 = 1e300\n", "[plant]\nEI = 1e300\n"])
@pytest.mark.parametrize("case", ["plant", "pid", "proposed"])
def test_eig_json_is_strict_json(tmp_path, capsys, config, case):
    path = tmp_path / "c.toml"
    path.write_text(config)
    code, out, err = run_cli(capsys, "eig", "--case", case, "--config", path, "--json")
    assert code == 0, err
    data = strict_json(out)
    values = [v for pair in data["eigenvalues"] for v in pair]
    if None in values or data["spectral_abscissa"] is None:
        assert "non-finite" in data["status"]
    assert all(v is None or math.isfinite(v) for v in values)


def test_every_json_of_the_package_is_written_strict(tmp_path):
    from vfm_analysis.results.strict import dumps

    assert json.loads(dumps({"a": [np.nan, np.inf, -np.inf, 1.5]})) == {"a": [None, None, None, 1.5]}
    with pytest.raises(ValueError):
        json.dumps({"a": float("nan")}, allow_nan=False)  # the guard dumps relies on
