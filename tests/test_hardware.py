"""The least actuator authority (studies.hardware) and ``vfm hardware``."""

import json

import pytest

from vfm_analysis import paper, simulate
from vfm_analysis.cli import main
from vfm_analysis.studies.hardware import least_authority, peak_demands


def _held(res):
    return res.status == "completed" and all(h is True for h in res.funnel_held)


@pytest.mark.parametrize("target", ["u_m", "v"])
def test_the_least_authority_holds_and_a_little_less_does_not(target):
    t_end, rtol = 0.6, 0.01
    a = least_authority("proposed", target, intervals=10, t_end=t_end, rtol=rtol)
    assert a.bracket and 0 < a.limit < a.peak_demand
    at = simulate("proposed", paper().replace(actuators={f"{target}_max": a.limit}), t_end=t_end)
    below = simulate("proposed", paper().replace(actuators={f"{target}_max": a.limit * (1 - 2 * rtol)}), t_end=t_end)
    assert _held(at) and not _held(below)
    assert at.actuation.saturated_time[target] > 0  # the limit binds at the least authority


def test_no_limit_helps_a_law_that_loses_its_funnels_unlimited():
    """PID does not keep the proposed law's funnels (the paper's Figs. 12-14): no authority suffices."""
    peaks = peak_demands("pid", intervals=10, t_end=4.0)
    assert peaks["held"] is False and peaks["peaks"]["u_m"] > 0
    assert least_authority("pid", "tau", intervals=10, peaks=peaks).limit is None


@pytest.fixture
def _small_study(monkeypatch):
    """The hardware study on small grids (its cost, not its logic, shrinks)."""
    from vfm_analysis.studies import hardware as hw

    monkeypatch.setattr(hw, "STUDY_SETTINGS", dict(hw.STUDY_SETTINGS, curve_grids=(6, 8), delays_s=(1e-3,),
                                                   margin_grids=(6, 8), margin_points=200,
                                                   margin_voltage_points=400, error_linear_intervals=6,
                                                   error_funnel_intervals=6, t_end=0.5, factor_rtol=0.05,
                                                   noise=dict(hw.NOISE_SETTINGS, levels=(1.0,), seeds=(1,),
                                                              sensors=("theta_std",), differenced=("theta_std",),
                                                              intervals=6, t_end=0.5)))
    monkeypatch.setattr(hw, "MARGIN_GRIDS", (6, 8))
    monkeypatch.setattr(hw, "MARGIN_VOLTAGE_GRIDS", (6,))
    monkeypatch.setattr(hw, "MARGIN_POINTS", 200)
    monkeypatch.setattr(hw, "MARGIN_VOLTAGE_POINTS", 400)


def test_vfm_hardware_json(tmp_path, capsys, _small_study):
    out = tmp_path / "hw"
    assert main(["hardware", "--out", str(out), "--intervals", "6", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert json.loads((out / "hardware.json").read_text()) == data
    for case in ("proposed", "pid"):
        assert set(data["least_authority"][case]) == {"u_m", "tau", "u_L", "v", "all_scaled"}
    assert all(v is None for v in data["least_authority"]["pid"].values())
    assert all(v > 0 for v in data["least_authority"]["proposed"].values())
    assert set(data) >= {"damping_delay", "margins", "model_error", "settings", "voltage_margin_check"}
    assert data["settings"]["intervals"] == 6
    assert main(["hardware", "--out", str(out), "--intervals", "6"]) == 2  # an existing output, no --force


def test_vfm_hardware_output_follows_the_one_overwrite_rule(tmp_path, monkeypatch):
    """vfm hardware's folder: refused without --force, replaced with it only when it holds what it wrote, and
    its path resolved once ('nothere/../out' is out itself)."""
    import json

    import pytest

    from vfm_analysis.results import files

    out = tmp_path / "out"
    out.mkdir()
    (out / "hardware.json").write_text(json.dumps({"least_authority": {}, "intervals": 10}))
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ValueError, match="exists"):
        files.check_destination("nothere/../out", marker="hardware.json")
    assert files.check_destination("nothere/../out", force=True, marker="hardware.json") == out.resolve()
    (out / "my_notes.txt").write_text("mine")
    with pytest.raises(ValueError, match="my_notes.txt"):
        files.check_destination(out, force=True, marker="hardware.json")


@pytest.mark.slow
def test_the_hardware_report_is_written_and_rewritten_by_vfm_report(tmp_path, capsys, _small_study):
    assert main(["report", "--only", "hardware", "--out", str(tmp_path)]) == 0
    text = (tmp_path / "hardware.md").read_text()
    assert text.startswith("# What the paper's law asks of real hardware")
    figures = {p.name for p in (tmp_path / "figures" / "hardware").iterdir()}
    assert {"critical_funnels.png", "damping_delay_proposed_eta.png", "damping_delay_pid_zeta.png",
            "noise_proposed.png", "noise_pid.png"} <= figures
    assert "## Sensor noise" in text and (tmp_path / "data" / "hardware_noise.json").is_file()
    for name in figures:
        assert f"figures/hardware/{name}" in text
    stored = json.loads((tmp_path / "data" / "hardware_margins.json").read_text())
    assert set(stored["margins"]["pid"]) == {"6", "8"} and stored["margins"]["pid"]["8"]["inputs"]["v"] == {
        "delay_margin_s": None}
    assert main(["report", "--only", "hardware", "--out", str(tmp_path)]) == 0  # its own file: replaced
    assert (tmp_path / "hardware.md").read_text() == text  # the same numbers on every run (the margins reused)
