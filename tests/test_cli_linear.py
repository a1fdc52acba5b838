"""``vfm eig``, ``vfm bode``, ``vfm convergence``: output against the frequency equation and
python-control, files written whole or not at all, bad input exits 2 in one line."""

import csv
import json

import control as ct
import numpy as np
import pytest

from vfm_analysis import paper, save
from vfm_analysis.linear import models
from vfm_analysis.model.physics import clamped_frequencies

PAPER = paper()



def test_eig_json_gives_the_frequency_equation_for_the_clamped_modal_model(cli):
    code, out, err = cli("eig", "--case", "clamped", "--model", "modal", "--modes", "4", "--json")
    assert code == 0 and err == ""
    data = json.loads(out)
    assert set(data) == {"case", "model", "intervals", "modes", "eigenvalues", "spectral_abscissa", "frequencies_rad_s",
                         "damping_ratios", "natural_frequencies_rad_s"}
    assert (data["case"], data["model"], data["intervals"], data["modes"]) == ("clamped", "modal", None, 4)
    assert data["frequencies_rad_s"] == pytest.approx(clamped_frequencies(PAPER.plant, 4), rel=1e-11)
    ev = np.array(data["eigenvalues"])
    assert ev.shape == (8, 2)
    # The undamped clamped link: zeta = 0 and wn = the frequencies, each twice (+/- i omega).
    assert data["damping_ratios"] == pytest.approx([0.0] * 8, abs=1e-9)
    assert sorted(data["natural_frequencies_rad_s"])[::2] == pytest.approx(data["frequencies_rad_s"], rel=1e-11)
    assert np.all(np.diff(np.hypot(ev[:, 0], ev[:, 1])) >= -1e-9)  # sorted by modulus


def test_eig_text_lists_every_eigenvalue_sorted_with_the_abscissa(cli):
    n = 12
    code, out, _ = cli("eig", "--case", "proposed", "--intervals", str(n))
    assert code == 0
    rows = [line.split() for line in out.splitlines() if not line.startswith("#")]
    values = np.array([complex(row[0] + row[1]) for row in rows])
    # Damping ratio and natural frequency columns, as python-control's damp() defines them.
    zeta = np.array([float(row[2]) for row in rows])
    wn = np.array([float(row[3]) for row in rows])
    np.testing.assert_allclose(wn, np.abs(values), rtol=1e-9)
    np.testing.assert_allclose(zeta, -values.real / np.abs(values), atol=1e-6)
    assert values.size == 2 * (n + 2)
    assert np.all(np.diff(np.abs(values)) >= -1e-9 * np.abs(values[1:]))
    reference = np.linalg.eigvals(models.state_space("proposed", "fd", PAPER, intervals=n).A)
    abscissa = float(out.split("spectral abscissa:")[1].split()[0])
    assert abscissa == pytest.approx(np.max(reference.real), rel=1e-8) and abscissa < 0


def test_eig_reads_a_config(cli, tmp_path):
    # A heavier payload lowers the clamped frequencies exactly as the frequency equation says.
    heavy = PAPER.replace(plant={"M": 0.08})
    path = tmp_path / "heavy.toml"
    save(heavy, path)
    code, out, _ = cli("eig", "--case", "clamped", "--model", "modal", "--modes", "3",
                       "--config", str(path), "--json")
    assert code == 0
    assert json.loads(out)["frequencies_rad_s"] == pytest.approx(clamped_frequencies(heavy.plant, 3), rel=1e-11)


@pytest.mark.parametrize("argv, message", [
    (["eig", "--case", "plant", "--model", "fd", "--modes", "3"], "--modes applies to the modal model only"),
    (["eig", "--case", "plant", "--model", "modal", "--intervals", "8"], "--intervals applies to the fd model only"),
    (["eig", "--case", "plant", "--intervals", "2"], "intervals must be an integer of at least 4"),
    (["eig", "--case", "plant", "--model", "modal", "--modes", "0"], "modes must be an integer from 1"),
    (["eig", "--case", "plant", "--config", "/nonexistent/p.toml"], "does not exist"),
])
def test_eig_bad_input_is_one_line_and_exit_2(cli, argv, message):
    code, out, err = cli(*argv)
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith("vfm: error:") and message in err
    assert "Traceback" not in err


def test_eig_unknown_case_is_refused_by_the_parser(cli):
    code, _, err = cli("eig", "--case", "open")
    assert code == 2 and "invalid choice" in err and err.count("\n") == 1


def _read_csv(path):
    rows = [r for r in csv.reader(path.read_text().splitlines()) if r and not r[0].startswith("#")]
    assert rows[0] == ["omega_rad_s", "magnitude", "phase_deg"]
    return np.array(rows[1:], dtype=float)


def test_bode_writes_the_overlay_and_one_csv_per_model(cli, tmp_path):
    out_dir = tmp_path / "bode"
    code, out, err = cli("bode", "--case", "plant", "--input", "tau", "--output", "w_L",
                         "--model", "fd,modal", "--intervals", "8", "--modes", "4", "--points", "40",
                         "--omega-min", "0.5", "--omega-max", "500", "--out", str(out_dir))
    assert code == 0, err
    names = sorted(p.name for p in out_dir.iterdir())
    assert names == ["bode_plant_tau_w_L_N8_n4.png", "bode_plant_tau_w_L_fd_N8.csv", "bode_plant_tau_w_L_modal_n4.csv"]
    assert (out_dir / "bode_plant_tau_w_L_N8_n4.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    data = _read_csv(out_dir / "bode_plant_tau_w_L_fd_N8.csv")
    assert data.shape == (40, 3)
    assert data[0, 0] == pytest.approx(0.5) and data[-1, 0] == pytest.approx(500.0)
    sys = models.state_space("plant", "fd", PAPER, intervals=8)
    ref = ct.frequency_response(sys[sys.find_output("w_L"), sys.find_input("tau")], data[:, 0])
    assert data[:, 1] == pytest.approx(np.abs(ref.complex.ravel()), rel=1e-8)
    wrapped = np.angle(np.exp(1j * np.radians(data[:, 2])))
    assert np.allclose(np.exp(1j * wrapped), np.exp(1j * np.angle(ref.complex.ravel())), atol=1e-6)


def test_bode_of_one_model(cli, tmp_path):
    code, _, _ = cli("bode", "--case", "proposed", "--input", "u_m", "--output", "r", "--model", "modal",
                     "--modes", "3", "--points", "10", "--out", str(tmp_path))
    assert code == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bode_proposed_u_m_r_modal_n3.csv",
                                                          "bode_proposed_u_m_r_n3.png"]


@pytest.mark.parametrize("extra, message", [
    (["--input", "torque", "--output", "theta"], "unknown input 'torque'"),
    (["--input", "tau", "--output", "phi"], "unknown output 'phi'"),
    (["--input", "tau", "--output", "theta", "--model", "fd,fem"], "unknown model 'fem'"),
    (["--input", "tau", "--output", "theta", "--model", "fd", "--modes", "3"], "--modes applies to the modal"),
    (["--input", "tau", "--output", "theta", "--points", "1"], "points must be an integer of at least 2"),
    (["--input", "tau", "--output", "theta", "--omega-min", "0"], "0 < low < high"),
])
def test_bode_bad_input_writes_nothing(cli, tmp_path, extra, message):
    out_dir = tmp_path / "never"
    code, _, err = cli("bode", "--case", "plant", "--intervals", "6", "--out", str(out_dir), *extra)
    assert code == 2 and message in err and err.count("\n") == 1
    assert not out_dir.exists()


def test_convergence_writes_tables_plots_and_orders(cli, tmp_path):
    out_dir = tmp_path / "conv"
    argv = ["convergence", "--cases", "clamped,proposed", "--fd-sizes", "10,20,40", "--modal-sizes", "2,4",
            "--distance-modes", "1,3", "--count", "2", "--out", str(out_dir)]
    code, out, err = cli(*argv)
    assert code == 0, err
    names = {p.name for p in out_dir.iterdir()}
    assert {"convergence.json", "distance.csv", "distance.png", "convergence_clamped.png",
            "convergence_proposed.png", "eigen_clamped_fd.csv", "eigen_proposed_modal.csv"} <= names
    summary = json.loads((out_dir / "convergence.json").read_text())
    orders = summary["eigen"]["clamped/fd"]["orders"]
    assert all(1.9 < o < 2.1 for o in orders)
    assert summary["eigen"]["clamped/modal"]["orders"] == [None, None]  # exact to rounding
    assert "clamped/fd: observed orders" in out
    # A nan order says why: the modal clamped link is exact to rounding at every n.
    assert "clamped/modal: observed orders nan, nan (nan: exact to rounding at every level" in out
    table = np.loadtxt(out_dir / "eigen_clamped_fd.csv", delimiter=",", skiprows=1)
    assert table[:, 0].tolist() == [10, 20, 40]
    assert table[-1, 2] == pytest.approx(clamped_frequencies(PAPER.plant, 1)[0], rel=1e-3)
    # An existing directory is kept unless --force.
    code, _, err = cli(*argv)
    assert code == 2 and "already exists" in err
    code, _, _ = cli(*argv, "--force")
    assert code == 0


@pytest.mark.parametrize("extra, message", [
    (["--fd-sizes", "20,10"], "--fd-sizes must list at least two increasing integers"),
    (["--fd-sizes", "2,4"], "--fd-sizes must start at 4"),
    (["--modal-sizes", "a,b"], "--modal-sizes must be comma-separated integers"),
    (["--cases", "clamped,open"], "unknown case 'open'"),
    (["--count", "0"], "--count must be positive"),
])
def test_convergence_bad_input_writes_nothing(cli, tmp_path, extra, message):
    out_dir = tmp_path / "never"
    code, _, err = cli("convergence", "--out", str(out_dir), *extra)
    assert code == 2 and message in err and err.count("\n") == 1
    assert not out_dir.exists()


@pytest.mark.slow
def test_report_writer_produces_the_markdown_and_its_figures(tmp_path):
    from vfm_analysis.reporting import linear as report

    path = report.write(tmp_path, progress=False, fd_sizes=(10, 20, 40), modal_sizes=(2, 4, 8),
                        cross_intervals=(10,))
    text = path.read_text()
    assert path.name == "linear_analysis.md" and "vfm report" in text
    figures = tmp_path / "figures" / "linear"
    for line in text.splitlines():
        if line.startswith("!["):
            assert (tmp_path / line.split("(")[1].rstrip(")")).is_file()
    assert {"bode_plant.png", "bode_proposed.png", "cross_validation_N10.png", "figures.json"} <= {
        p.name for p in figures.iterdir()}
