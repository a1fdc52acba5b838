"""The hardware study's numbers and sentences (studies.hardware): model-error ranges, margins in N, and every
sentence of reports/hardware.md flipping with planted data."""

import copy

import numpy as np
import pytest

from vfm_analysis import paper, simulate
from vfm_analysis.linear import margins as mg
from vfm_analysis.spillover.critical import single_threaded_blas
from vfm_analysis.studies import hardware as hw


@pytest.fixture(autouse=True)
def _one_blas_thread():
    with single_threaded_blas():
        yield


def _margin(tau_dm=0.0322, v_dm=1e-5, disk=1.72):
    point = {"gain_margin": None, "phase_margin_deg": 85.6, "disk_margin": disk, "delay_margin_s": tau_dm}
    return {"inputs": {"tau": dict(point), "u_m": dict(point), "u_L": dict(point), "v": {"delay_margin_s": v_dm}},
            "multiloop_disk_margin": disk}


def _planted():
    """A study's data as hardware_study returns it, values chosen by hand."""
    curve = {"case": "proposed", "delays_s": [1e-5, 1e-4, 1e-2], "intervals": [10, 20], "chebyshev_order": 8,
             "critical_eta": {"10": [0.0, 5e-5, None], "20": [1e-6, 5.2e-5, None]},
             "critical_zeta": {"10": [0.0, 0.1, None], "20": [0.0, 0.3, None]},
             "converged": {"eta": [False, True, True], "zeta": [False, False, True]}}
    err = {"case": "proposed", "error": "c2_tip_ratio", "linear": [0.01, 100.0], "funnels": [0.5, 6.3],
           "funnels_2N": [0.5, 5.8], "linear_intervals": 20, "funnel_intervals": 10}
    return {"settings": {"factor_span": [0.01, 100.0]}, "intervals": 10, "check_intervals": 20,
            "least_authority": {"proposed": {"tau": 3.0, "u_m": 20.0, "u_L": 0.5, "v": 10.0, "all_scaled": 0.6},
                                "pid": dict.fromkeys(hw.TARGETS)},
            "least_authority_check": {"proposed": {"tau": 3.05, "u_m": 20.2, "u_L": 0.5, "v": 10.0,
                                                   "all_scaled": 0.61},
                                      "pid": dict.fromkeys(hw.TARGETS)},
            "damping_delay": {"proposed": curve, "pid": copy.deepcopy(curve)},
            "margins": {c: {"20": _margin(v_dm=1.28e-5), "40": _margin(v_dm=8e-7)} for c in ("proposed", "pid")},
            "model_error": {c: {"c2_tip_ratio": dict(err)} for c in ("proposed", "pid")}}


def test_authority_sentences_follow_the_numbers():
    data = _planted()
    s = hw.authority_sentences(data)
    assert "60 % of their peak demands" in s[0] and "N = 20 confirms every value within 5 %" in s[0]
    assert "no actuator limit keeps every funnel" in s[1]
    data["least_authority_check"]["proposed"]["u_m"] = 30.0  # the finer grid disagrees
    assert "not converged in N" in hw.authority_sentences(data)[0]
    data["least_authority_check"]["proposed"]["u_m"] = None
    assert "not converged in N" in hw.authority_sentences(data)[0]


def test_delay_sentences_follow_the_numbers():
    data = _planted()
    s = hw.delay_sentences(data)
    assert "falls with N, from 1.28e-05 s on N = 20 to 8e-07 s on N = 40 (about N^-4.0)" in s[0]
    assert "Datko" in s[0]
    assert "converged in N (the two finest grids within 10 %) at 2 of 3 delays (0.0001 s to 0.01 s)" in s[1]
    assert "at 1e-05 s it still changes with N" in s[1]
    assert "at 0.01 s no damping" in s[1]
    data["margins"]["proposed"]["40"]["inputs"]["v"]["delay_margin_s"] = 2e-5
    assert "does not fall with N" in hw.delay_sentences(data)[0]
    assert "Datko" not in hw.delay_sentences(data)[0]
    data["damping_delay"]["proposed"]["converged"]["eta"] = [False, False, False]
    assert "converged in N at none of the delays" in hw.delay_sentences(data)[1]


def test_margin_sentences_follow_the_numbers():
    data = _planted()
    assert "agree within 0.1 % on N = 20 and N = 40" in hw.margin_sentences(data)[0]
    data["margins"]["proposed"]["40"]["inputs"]["u_L"]["phase_margin_deg"] = -83.7
    assert "phase_margin_deg at u_L" in hw.margin_sentences(data)[0]
    data["margins"]["proposed"]["40"]["multiloop_disk_margin"] = 1.5
    assert "the multiloop disk margin" in hw.margin_sentences(data)[0]


def test_model_error_sentences_follow_the_numbers():
    data = _planted()
    s = hw.model_error_sentences(data)[0]
    assert "stays stable for f in [0.01, 100] (searched no further: it may extend below 0.01 and above 100)" in s
    assert "the funnels hold for f in [0.5, 6.3] on N = 10 and in [0.5, 5.8] on N = 20" in s
    data["model_error"]["proposed"]["c2_tip_ratio"].update(linear=[0.2, 3.0], funnels=[None, None])
    s = hw.model_error_sentences(data)[0]
    assert "stays stable for f in [0.2, 3]." not in s and "for f in [0.2, 3];" in s
    assert "lost already without error" in s
    data["model_error"]["proposed"]["c2_tip_ratio"]["linear"] = None
    assert "no linear loop" in hw.model_error_sentences(data)[0]


def test_model_error_sentences_say_why_the_linear_range_ends_and_where_the_funnels_outlast_it():
    data = _planted()
    data["settings"]["t_end"] = 4.0
    r = data["model_error"]["proposed"]["c2_tip_ratio"]
    r.update(linear=[0.998071, 1.00521], linear_ends=["no equilibrium", "no equilibrium"],
             funnels=[0.9983, 1.0061], funnels_2N=[0.9983, 1.0058])
    s = hw.model_error_sentences(data)[0]
    assert "stays stable for f in [0.99807, 1.00521]" in s
    assert "below and above it the loop has no rest state on the branch through the set point" in s
    assert "on N = 20 the funnels hold over the 4 s run beyond the linear range (above 1.00521)" in s
    assert "lies within" not in s
    r["funnels_2N"] = [0.9983, 1.0051]  # the finer grid's funnels inside the linear range
    s = hw.model_error_sentences(data)[0]
    assert "beyond the linear range" not in s and "on N = 20 the funnels' range lies within the linear range" in s
    r["funnels_2N"] = [0.9978, 1.0051]
    s = hw.model_error_sentences(data)[0]
    assert "beyond the linear range (below 0.99807)" in s  # above it lies inside: only the lower end outlasts
    r["linear_ends"] = ["unstable", "no equilibrium"]
    s = hw.model_error_sentences(data)[0]
    assert "below it its rest state is unstable (an eigenvalue in the right half-plane); above it the loop has no" in s
    assert "beyond the linear range" not in s  # past an unstable end the funnels are not judged against a rest
    data["model_error"]["proposed"]["c2_tip_ratio"]["linear_intervals"] = 40  # no funnels on that grid
    s = hw.model_error_sentences(data)[0]
    assert "beyond the linear range" not in s and "lies within" not in s


def test_factor_text_keeps_the_distance_from_one():
    assert [hw.factor_text(x) for x in (0.01, 100.0, 6.32139, 1.0052146, 0.9980703, 1.0, None)] == \
        ["0.01", "100", "6.321", "1.00521", "0.99807", "1", "-"]


def test_factor_range_finds_both_ends():
    lo, hi = hw.factor_range(lambda f: 0.3 < f < 7.0, rtol=1e-4)
    assert lo == pytest.approx(0.3, rel=2e-4) and hi == pytest.approx(7.0, rel=2e-4)
    assert hw.factor_range(lambda f: f < 1e6) == (0.01, 100.0)  # holds over the whole span: its ends
    assert hw.factor_range(lambda f: f != 1.0) == (None, None)


def test_power_law_and_relative_change():
    n = [20, 40, 80]
    assert hw.power_law(n, [3.0 * x**-2.5 for x in n]) == pytest.approx(-2.5)
    assert hw.power_law(n, [None, 0.0, 1.0]) is None
    assert hw.relative_change([1.0, 2.0, 2.2]) == pytest.approx(0.2 / 2.2)
    assert hw.relative_change([None, 1.0]) is None


def test_the_linear_range_of_the_tip_ratio_is_stable_at_its_ends():
    """The linear loop is stable at both ends of the c2_tip_ratio range found, and the funnels' range holds 1."""
    p = paper()
    r = hw.model_error_range("proposed", "c2_tip_ratio", p, linear_intervals=8, funnel_intervals=6, t_end=0.5)
    lo, hi = r.linear
    assert hw.linear_stable("proposed", p.replace(controller={"c2_tip_ratio": lo}), 8)
    assert hw.linear_stable("proposed", p.replace(controller={"c2_tip_ratio": hi}), 8)
    assert r.funnels[0] <= 1.0 <= r.funnels[1]


def test_the_funnels_hold_inside_the_range_and_not_just_outside():
    p = paper()
    r = hw.model_error_range("proposed", "rho_M", p, linear_intervals=8, funnel_intervals=6, t_end=0.5, rtol=1e-2)
    # about the loop's rest state, which the law's rho, M move: its static tip error reaches lambda3_inf at both ends
    assert r.linear[0] < 1.0 < r.linear[1] and r.linear_ends == ("no equilibrium", "no equilibrium")
    for f, verdict in ((r.linear[0], "stable"), (r.linear[1], "stable"), (r.linear[0] / 1.001, "no equilibrium"),
                       (r.linear[1] * 1.001, "no equilibrium")):
        assert hw.linear_verdict("proposed", p.replace(controller=hw.controller_values("rho_M", f, p)), 8) == verdict
    lo, hi = r.funnels
    for f, expected in ((lo, True), (hi, True), (lo / 1.03, lo <= 0.01), (hi * 1.03, hi >= 100.0)):
        q = p.replace(controller=hw.controller_values("rho_M", f, p))
        assert hw.funnels_held("proposed", q, 6, 0.5) is expected, f


def test_margins_convergence_leaves_the_voltage_out_where_asked():
    conv = hw.margins_convergence("pid", intervals=(4, 6), voltage_intervals=(4,), points=200, voltage_points=500)
    assert conv[4]["inputs"]["v"]["delay_margin_s"] > 0 and conv[6]["inputs"]["v"]["delay_margin_s"] is None
    assert conv[4]["inputs"]["v"]["delay_margin_s"] == mg.delay_margin(mg.loop_parts("pid", paper(), 4), "v",
                                                                        points=500)
    direct = mg.margins("pid", paper(), 6, points=200)
    assert conv[6]["inputs"]["tau"]["disk_margin"] == direct.inputs["tau"]["disk_margin"]


def test_the_critical_limit_run_uses_the_common_fraction_of_each_peak():
    table = {"least_authority": {"proposed": {"all_scaled": 0.5}}, "peak_demand": {
        "proposed": {"tau": 2.0, "u_m": 10.0, "u_L": 1.0, "v": 4.0}}}
    run = hw.critical_limit_run("proposed", table, intervals=6, t_end=0.2)
    lim = paper().replace(actuators={"tau_max": 1.0, "u_m_max": 5.0, "u_L_max": 0.5, "v_max": 2.0})
    same = simulate("proposed", lim, intervals=6, t_end=0.2)
    np.testing.assert_array_equal(run.e, same.e)
    assert hw.critical_limit_run("pid", {"least_authority": {"pid": {"all_scaled": None}}}) is None


def _report_data():
    data = _planted()
    data["settings"].update(t_end=4.0, authority_rtol=0.01, chebyshev_order=8, curve_grids=[10, 20], intervals=10,
                            margin_grids=[20, 40], margin_voltage_points=4000,
                            factor_rtol=1e-3, error_linear_intervals=20, margin_points=1000)
    data["peak_demand"] = {c: {"tau": 8.5, "u_m": 41.0, "u_L": 0.8, "v": 55.0} for c in ("proposed", "pid")}
    data["chebyshev_check"] = {c: {"order": [8, 16], "delays_s": [1e-4], "intervals": 20,
                                   "eta": [[5.6e-5], [5.6e-5]], "zeta": [[0.149], [0.149]]}
                               for c in ("proposed", "pid")}
    data["sampled_check"] = {"delays_s": [3e-4], "steps": [4, 8], "intervals": 10, "chebyshev": [6.9e-5],
                             "sampled": {"4": [6.9e-5], "8": [6.9e-5]}}
    return data


def test_the_hardware_report_formats_the_studys_sentences_and_numbers():
    from vfm_analysis.reporting import hardware as report

    data = _report_data()
    text = report.render(data, {"funnels": "figures/hardware/critical_funnels.png"})
    assert text.startswith("# What the paper's law asks of real hardware")
    for sentence in (hw.authority_sentences(data) + hw.delay_sentences(data) + hw.margin_sentences(data)
                     + hw.model_error_sentences(data) + hw.check_sentences(data)):
        assert f"- {sentence}" in text
    assert "| Case 3 (proposed) | u_m [N] | 20 | 20.2 | 41 |" in text
    assert "![The funnels of Case 3" in text
    data["least_authority_check"]["proposed"]["u_m"] = 30.0
    assert "not converged in N" in report.render(data, {})


def test_the_hardware_report_is_a_writer_of_vfm_report():
    from vfm_analysis import reporting

    names = [name for name, _ in reporting.writers()]
    assert "hardware" in names and names.index("hardware") == reporting.ORDER.index("hardware")


def test_the_robustness_reports_title_says_whether_the_laws_are_nominal(tmp_path):
    from vfm_analysis.reporting import robustness
    from vfm_analysis.studies import sweep

    path = tmp_path / "spec.toml"
    path.write_text(robustness.SPEC_TEMPLATE.format(case="proposed", title="t"))
    nominal = sweep.load_spec(path)
    assert "nominal laws" in robustness._title(nominal)
    assert "controller-plant mismatch" in robustness._what_varies(nominal)
    assert "rho = 0.08, M = 0.03" in robustness._what_varies(nominal)
    text = path.read_text()
    path.write_text(text[:text.index("\n[fixed.controller]")] + "\n" + text[text.index("# Uniform"):])
    knowing = sweep.load_spec(path)
    assert "laws knowing the plant" in robustness._title(knowing)
    assert "not a controller-plant mismatch" in robustness._what_varies(knowing)


def test_the_critical_funnels_plot_draws_the_runs_errors_and_bounds():
    import matplotlib.pyplot as plt

    from vfm_analysis.plotting.hardware import critical_funnels_plot

    run = simulate("proposed", paper(), intervals=6, t_end=0.1)
    drawn = critical_funnels_plot(run, title="t")
    assert len(drawn.axes) == 3
    for i in range(3):
        np.testing.assert_array_equal(drawn[f"e{i + 1}"]["error"].get_ydata() / drawn[f"e{i + 1}"]["upper"].get_ydata(),
                                      run.e[i] / run.lam[i])
    plt.close(drawn.figure)


def test_the_voltage_margin_check_flips_with_the_margin_it_is_given():
    margin = mg.delay_margin(mg.loop_parts("proposed", paper(), 8), "v", points=800)
    assert hw.voltage_margin_check("proposed", margin, intervals=8) == (True, True)
    assert hw.voltage_margin_check("proposed", 1.2 * margin, intervals=8) == (False, True)
    assert hw.voltage_margin_check("proposed", 0.8 * margin, intervals=8) == (True, False)
    data = _planted()
    data["voltage_margin_check"] = {c: [{"intervals": n, "stable_below": True, "unstable_above": True}
                                        for n in (20, 40)] for c in ("proposed", "pid")}
    assert "on N = 20, 40 the collocation of the delay line confirms the voltage's delay margin" in \
        hw.delay_sentences(data)[1]
    data["voltage_margin_check"]["proposed"][1]["stable_below"] = False
    assert "does not confirm the voltage's delay margin (N = 40: unstable 1 % below it)" in hw.delay_sentences(data)[1]


def test_check_sentences_follow_the_numbers():
    data = _report_data()
    s = hw.check_sentences(data)
    assert "order 16 gives the critical eta and zeta of order 8 within 10 % on N = 20 at 0.0001 s" in s[0]
    assert "with 8 whole steps gives the collocation's critical eta within 10 %" in s[2]
    data["chebyshev_check"]["pid"]["zeta"][1] = [0.2]
    data["sampled_check"]["sampled"]["8"] = [9e-5]
    s = hw.check_sentences(data)
    assert "differs from order 8 by more than 10 % on N = 20 at 0.0001 s: zeta at 0.0001 s (0.149 against 0.2)" in s[1]
    assert "does not give" in s[2]
    data["chebyshev_check"]["pid"]["zeta"][1] = [None]
    assert "(0.149 against none)" in hw.check_sentences(data)[1]


def test_the_robustness_summary_of_final_errors_leaves_out_runs_that_stopped_early():
    """A run stopped by a funnel breach has no error at 4 s: |final_e| is summarised over completed runs only."""
    from vfm_analysis.studies import robustness as rb

    class Table(dict):
        columns = ("status", "final_e1", "final_e2", "peak_v", "plant.M", "settling_e1", "settling_e2",
                   "settling_e3")
        parameters = ("plant.M",)

        def __len__(self):
            return 4

        def status_counts(self):
            return {}

        def funnel_share(self):
            return dict.fromkeys(("e1", "e2", "e3", "all"), 0.5)

    def table(status):
        return Table({"status": np.array(status), "final_e1": np.array([1.0, -2.0, 3.0, 100.0]),
                      "final_e2": np.array([1.0, 1.0, 1.0, 1.0]), "peak_v": np.ones(4), "plant.M": np.arange(4.0),
                      "settling_e1": np.ones(4), "settling_e2": np.ones(4), "settling_e3": np.ones(4)})

    done = ["completed"] * 4
    stopped = ["completed", "completed", "completed", "funnel_breach"]
    rep = rb.robustness_report({"pid": table(done), "proposed": table(stopped)})
    s = rep.summaries[("final_e1", "proposed")]
    assert (s.median, s.high, s.finite, s.total) == (2.0, 3.0, 3, 4)
    assert rep.summaries[("final_e1", "pid")].high == 100.0
    assert rep.final_ratios["final_e1"] == pytest.approx(2.5 / 2.0)


def test_a_stored_margins_table_is_read_in_increasing_n(monkeypatch):
    """JSON sorts the grids as strings ("160" before "20"); the study puts them back in increasing N."""
    table = {"settings": {"intervals": [20, 160], "voltage_intervals": [20], "points": 10},
             "margins": {c: {"160": _margin(v_dm=None), "20": _margin(v_dm=1e-5)} for c in ("proposed", "pid")}}
    for name in ("least_authority_table", "damping_delay_curve", "chebyshev_check", "sampled_check",
                 "voltage_margin_check", "model_error_range", "noise_study"):
        monkeypatch.setattr(hw, name, _stub(name))
    data = hw.hardware_study(margins=table)
    assert list(data["margins"]["pid"]) == ["20", "160"]
    assert data["settings"]["margin_grids"] == [20, 160]
    assert [c["intervals"] for c in data["voltage_margin_check"]["pid"]] == [20]


def _stub(name):
    """Cheap stand-ins for the study's pieces (only the margins' handling is under test)."""
    def least_authority_table(*a, **k):
        return {key: {c: dict.fromkeys(hw.TARGETS) for c in ("proposed", "pid")}
                for key in ("least_authority", "least_authority_check", "peak_demand", "bracketed")} | {
            "intervals": 10, "check_intervals": 20}

    class Curve:
        def as_dict(self):
            return {}

    stubs = {"least_authority_table": least_authority_table,
             "damping_delay_curve": lambda *a, **k: Curve(),
             "chebyshev_check": lambda *a, **k: {"order": (8, 16), "delays_s": (), "eta": ((), ()),
                                                 "zeta": ((), ())},
             "sampled_check": lambda *a, **k: {"delays_s": (), "steps": (), "chebyshev": (), "sampled": {}},
             "voltage_margin_check": lambda *a, **k: (True, True),
             "model_error_range": lambda case, e, *a, **k: hw.ModelErrorRange(case, e, None, (1, 1), (1, 1), 20, 10),
             "noise_study": lambda *a, **k: {}}
    return stubs[name]
