"""``--force`` replaces only what the package wrote; one overwrite rule for every command that writes.

The reference is the manifest of each command (what it writes,
:data:`vfm_analysis.results.manifest.WRITTEN`): a folder that holds a
marker file but also anything else (a user's ``thesis.tex``, a ``data/``
folder, a hidden file) must survive ``--force`` byte for byte, and the
message must name the foreign entry. ``--out .`` must never be replaced.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from helpers_faults import run_cli, snapshot

from vfm_analysis import paper, simulate
from vfm_analysis.results import files
from vfm_analysis.studies import sweep

SWEEP_SPEC = ('[sweep]\ncase = "proposed"\nmetrics = ["funnel_held"]\n[fixed.numerics]\nt_end = 0.01\n'
              '[grid]\n"proposed.kp1" = [30, 40]\n')


def _spec(folder: Path) -> Path:
    path = folder / "spec.toml"
    path.write_text(SWEEP_SPEC)
    return path


# Every command that writes a folder, with its marker file and a command line that writes it.
COMMANDS = {
    "simulate": ("summary.json", lambda d, out: ["simulate", "--case", "open", "--t-end", "0.01", "--out", out]),
    "figures": ("figures.json", lambda d, out: ["figures", "--out", out]),
    "convergence": ("convergence.json", lambda d, out: ["convergence", "--cases", "clamped", "--fd-sizes", "8,16",
                                                        "--modal-sizes", "2,4", "--distance-modes", "1,2",
                                                        "--out", out]),
    "spillover": ("spillover.json", lambda d, out: ["spillover", "--no-simulate", "--out", out]),
    "sweep": ("sweep.json", lambda d, out: ["sweep", _spec(d), "--serial", "--no-progress", "--out", out]),
}

# What a user may keep next to a marker file (a marker may even be an empty "{}").
FOREIGN = {
    "a thesis beside it": {"thesis.tex": b"\\documentclass{article}"},
    "a data folder": {"data/raw.csv": b"t,x\n0,1\n"},
    "a hidden file": {".notes": b"keep me"},
    "a foreign file in a known folder": {"runs/notes.txt": b"mine"},
}


def _folder(base: Path, marker: str, extra: dict) -> Path:
    folder = base / "out"
    folder.mkdir()
    (folder / marker).write_text("{}")
    for name, data in extra.items():
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        (folder / name).write_bytes(data)
    return folder


@pytest.fixture
def nothing_runs(monkeypatch):
    """The refusal must come before any computation."""
    def forbidden(*args, **kwargs):
        raise AssertionError("nothing should be computed for a refused destination")

    from vfm_analysis.cli import linear as cli_linear
    from vfm_analysis.cli import sim as cli_sim
    from vfm_analysis.spillover import study

    monkeypatch.setattr(cli_sim, "simulate", forbidden)
    monkeypatch.setattr(study, "run", forbidden)
    monkeypatch.setattr("vfm_analysis.linear.analysis.convergence_study", forbidden)
    monkeypatch.setattr(sweep.point, "run_one", forbidden)
    return cli_linear


@pytest.mark.parametrize("what", list(FOREIGN))
@pytest.mark.parametrize("command", list(COMMANDS))
def test_force_never_deletes_a_file_the_package_did_not_write(tmp_path, capsys, nothing_runs, command, what):
    marker, argv = COMMANDS[command]
    extra = FOREIGN[what]
    if command != "sweep" and what == "a foreign file in a known folder":
        extra = {"figures/notes.txt": b"mine"}
    folder = _folder(tmp_path, marker, extra)
    before = snapshot(tmp_path)
    code, _, err = run_cli(capsys, *argv(tmp_path, folder), "--force")
    assert code == 2 and len(err.splitlines()) == 1, err
    foreign = next(iter(extra)).split("/")[0]
    assert foreign in err and "refusing" in err, err
    after = snapshot(tmp_path)
    after.pop("spec.toml", None)
    before.pop("spec.toml", None)
    assert after == before


@pytest.mark.parametrize("command", list(COMMANDS))
def test_out_dot_with_force_is_refused_and_leaves_nothing(tmp_path, capsys, nothing_runs, monkeypatch, command):
    marker, argv = COMMANDS[command]
    work = tmp_path / "work"
    work.mkdir()
    (work / marker).write_text("{}")  # even a folder that looks like ours
    monkeypatch.chdir(work)
    before = snapshot(tmp_path)
    code, _, err = run_cli(capsys, *argv(tmp_path, Path(".")), "--force")
    assert code == 2 and len(err.splitlines()) == 1, err
    after = snapshot(tmp_path)
    after.pop("spec.toml", None)
    before.pop("spec.toml", None)
    assert after == before
    assert not [p for p in tmp_path.rglob("*") if p.name.endswith((".old", ".tmp"))]


def test_force_replaces_a_result_the_package_wrote(tmp_path, capsys):
    out = tmp_path / "run"
    assert run_cli(capsys, "simulate", "--case", "open", "--t-end", "0.01", "--out", out)[0] == 0
    first = (out / "summary.json").read_bytes()
    code, _, err = run_cli(capsys, "simulate", "--case", "open", "--t-end", "0.02", "--out", out, "--force")
    assert code == 0, err
    summary = (out / "summary.json").read_bytes()
    assert json.loads(summary)["t_end"] == 0.02 and first != summary
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # no .old or .tmp sibling left


def test_a_file_appearing_during_the_run_is_kept(tmp_path, capsys, monkeypatch):
    out = tmp_path / "run"
    files.save_result(simulate("open", paper(), t_end=0.01), out)
    from vfm_analysis.cli import sim as cli_sim

    real = cli_sim.simulate

    def slow(*args, **kwargs):
        (out / "thesis.tex").write_text("written while the run was computing")
        return real(*args, **kwargs)

    monkeypatch.setattr(cli_sim, "simulate", slow)
    code, _, err = run_cli(capsys, "simulate", "--case", "open", "--t-end", "0.01", "--out", out, "--force")
    assert code == 2 and "thesis.tex" in err
    assert (out / "thesis.tex").read_text() == "written while the run was computing"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_every_marker_has_a_manifest_covering_what_its_command_writes(tmp_path, capsys):
    # The manifest is checked against real outputs: a folder written by the command holds no foreign entry.
    from vfm_analysis.results.manifest import WRITTEN, foreign_entries

    out = tmp_path / "run"
    assert run_cli(capsys, "simulate", "--case", "proposed", "--t-end", "0.01", "--out", out, "--plot")[0] == 0
    assert foreign_entries(out, "summary.json") == []
    spec = _spec(tmp_path)
    assert run_cli(capsys, "sweep", spec, "--serial", "--no-progress", "--save-runs", "--out", tmp_path / "s")[0] == 0
    assert run_cli(capsys, "sweep", "--plot", tmp_path / "s")[0] == 0
    assert foreign_entries(tmp_path / "s", "sweep.json") == []
    assert set(WRITTEN) == {"summary.json", "figures.json", "convergence.json", "spillover.json", "sweep.json",
                            "hardware.json"}  # vfm hardware writes hardware.json alone (cli/hardware.py)


# ------------------------------------------------------------------ bode: files, not a folder


BODE = ["bode", "--case", "plant", "--input", "tau", "--output", "w_L", "--intervals", "6", "--modes", "3",
        "--points", "20"]


def test_bode_refuses_to_overwrite_without_force_and_names_n_and_N(tmp_path, capsys):
    out = tmp_path / "b"
    code, stdout, err = run_cli(capsys, *BODE, "--out", out)
    assert code == 0, err
    names = sorted(p.name for p in out.iterdir())
    assert names == ["bode_plant_tau_w_L_N6_n3.png", "bode_plant_tau_w_L_fd_N6.csv", "bode_plant_tau_w_L_modal_n3.csv"]
    (out / "mine.txt").write_text("a user's file in the same folder")
    before = snapshot(out)
    code, _, err = run_cli(capsys, *BODE, "--out", out)
    assert code == 2 and "--force" in err and len(err.splitlines()) == 1
    assert snapshot(out) == before
    assert run_cli(capsys, *BODE, "--out", out, "--force")[0] == 0
    assert (out / "mine.txt").read_text() == "a user's file in the same folder"
    # Another grid is another file, not an overwrite; the same modal file again is refused.
    assert run_cli(capsys, *[a if a != "6" else "8" for a in BODE], "--out", out)[0] == 2
    fd_only = ["bode", "--case", "plant", "--input", "tau", "--output", "w_L", "--model", "fd", "--intervals", "8",
               "--points", "20", "--out", out]
    assert run_cli(capsys, *fd_only)[0] == 0
    assert {"bode_plant_tau_w_L_N8.png", "bode_plant_tau_w_L_fd_N8.csv"} <= {p.name for p in out.iterdir()}


def test_sweep_force_replaces_a_stored_sweep(tmp_path, capsys):
    spec = _spec(tmp_path)
    out = tmp_path / "s"
    assert run_cli(capsys, "sweep", spec, "--serial", "--no-progress", "--out", out)[0] == 0
    code, _, err = run_cli(capsys, "sweep", spec, "--serial", "--no-progress", "--out", out)
    assert code == 2 and "--force" in err
    table = (out / "runs.csv").read_bytes()
    assert run_cli(capsys, "sweep", spec, "--serial", "--no-progress", "--out", out, "--force")[0] == 0
    assert (out / "runs.csv").read_bytes() == table
    code, _, err = run_cli(capsys, "sweep", spec, "--serial", "--no-progress", "--out", out, "--force", "--resume")
    assert code == 2 and "choose one" in err


# ------------------------------------------------------------------ paths through ".." (resolved once)


@pytest.mark.parametrize("command", list(COMMANDS))
def test_out_through_a_missing_folder_and_dotdot_is_the_existing_folder(tmp_path, capsys, nothing_runs,
                                                                       monkeypatch, command):
    # "nothere/../keep" is "keep": it exists, so without --force it is refused, and nothing is moved aside.
    marker, argv = COMMANDS[command]
    monkeypatch.chdir(tmp_path)
    keep = _folder(tmp_path, marker, {})
    (keep / "mine.txt").write_text("the user's file")
    before = snapshot(tmp_path)
    code, _, err = run_cli(capsys, *argv(tmp_path, "nothere/../out"))
    assert code == 2 and len(err.splitlines()) == 1 and ("already exists" in err or "already holds" in err), err
    after = snapshot(tmp_path)
    after.pop("spec.toml", None)
    before.pop("spec.toml", None)
    assert after == before
    assert not (tmp_path / "nothere").exists()


@pytest.mark.parametrize("command", list(COMMANDS))
def test_out_dotdot_of_a_missing_folder_is_the_working_directory_and_is_refused(tmp_path, capsys, nothing_runs,
                                                                              monkeypatch, command):
    marker, argv = COMMANDS[command]
    work = tmp_path / "work"
    work.mkdir()
    (work / marker).write_text("{}")
    monkeypatch.chdir(work)
    before = snapshot(tmp_path)
    code, _, err = run_cli(capsys, *argv(tmp_path, "nothere/.."), "--force")
    assert code == 2 and len(err.splitlines()) == 1 and "working directory" in err, err
    after = snapshot(tmp_path)
    after.pop("spec.toml", None)
    before.pop("spec.toml", None)
    assert after == before


def test_files_through_dotdot_are_refused_without_force(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    Path("keep.toml").write_text("# the user's parameters\n")
    code, _, err = run_cli(capsys, "params", "--out", "nothere/../keep.toml")
    assert code == 2 and "already exists" in err and len(err.splitlines()) == 1, err
    assert Path("keep.toml").read_text() == "# the user's parameters\n"
    assert run_cli(capsys, *BODE, "--out", "b")[0] == 0
    before = snapshot(tmp_path)
    code, _, err = run_cli(capsys, *BODE, "--out", "nothere/../b")
    assert code == 2 and "already exists" in err, err
    assert snapshot(tmp_path) == before


def test_the_path_checked_is_the_path_written(tmp_path):
    # A folder that is created only by a symlink's target: "link/../keep" is where the kernel puts it.
    elsewhere = tmp_path / "elsewhere"
    (elsewhere / "deep").mkdir(parents=True)
    (tmp_path / "link").symlink_to(elsewhere / "deep")
    assert files.resolve_output(tmp_path / "link" / ".." / "keep") == elsewhere.resolve() / "keep"
    files.save_result(simulate("open", paper(), t_end=0.01), tmp_path / "link" / ".." / "keep")
    assert (elsewhere / "keep" / "summary.json").is_file() and not (tmp_path / "keep").exists()
    with pytest.raises(ValueError, match="already exists"):
        files.save_result(simulate("open", paper(), t_end=0.01), elsewhere / "keep")


# ------------------------------------------------------------------ manifests that cannot cross "/"; markers validated


def test_manifest_patterns_never_cross_a_folder():
    from vfm_analysis.results.manifest import WRITTEN, matches

    sweep_patterns = WRITTEN["sweep.json"]
    assert matches("runs/000001/summary.json", sweep_patterns)
    assert not matches("runs/000001/notes.txt", sweep_patterns)
    assert not matches("runs/000001/sub/summary.json", sweep_patterns)
    assert not matches("runs/1x", sweep_patterns)
    assert matches("figures/heatmap_settling_e1.png", sweep_patterns)
    assert not matches("figures/my_plot.png", sweep_patterns)
    assert not matches("figures/sub/heatmap_x.png", sweep_patterns)
    assert not matches("my_annotated.png", WRITTEN["figures.json"])
    assert matches("fig03.png", WRITTEN["figures.json"]) and matches("result.nc", WRITTEN["summary.json"])


@pytest.fixture(scope="module")
def stored(tmp_path_factory):
    """A sweep with its runs and figures, and the paper's figures, as the package writes them."""
    import contextlib
    import io as stdio

    from vfm_analysis.cli import main

    base = tmp_path_factory.mktemp("stored")
    (base / "f").mkdir()  # as vfm figures writes it (its simulations are too long for a test)
    (base / "f" / "figures.json").write_text('{"version": "0", "figures": {"fig03.png": "Fig. 3"}}')
    (base / "f" / "fig03.png").write_bytes(b"PNG")
    spec = _spec(base)
    with contextlib.redirect_stdout(stdio.StringIO()), contextlib.redirect_stderr(stdio.StringIO()):
        assert main(["sweep", str(spec), "--serial", "--no-progress", "--save-runs", "--out", str(base / "s")]) == 0
        assert main(["sweep", "--plot", str(base / "s")]) == 0
        assert main(["simulate", "--case", "open", "--t-end", "0.01", "--plot", "--out", str(base / "r")]) == 0
    return base


USER_FILES = {
    "a note in a run folder": ("s", "runs/000001/notes.txt"),
    "a plot of the user's beside the sweep's figures": ("s", "figures/my_plot.png"),
    "an annotated figure beside a run's figures": ("r", "my_annotated.png"),
    "an annotated figure beside the paper's figures": ("f", "my_annotated.png"),
}


@pytest.mark.parametrize("what", list(USER_FILES))
def test_force_keeps_user_files_that_a_wildcard_would_have_matched(stored, tmp_path, capsys, nothing_runs, what):
    import shutil

    folder, name = USER_FILES[what]
    out = tmp_path / folder
    shutil.copytree(stored / folder, out)
    (out / name).write_bytes(b"the user's")
    before = snapshot(tmp_path)
    if folder == "s":
        argv = ["sweep", _spec(tmp_path), "--serial", "--no-progress", "--save-runs", "--out", out, "--force"]
    elif folder == "f":
        argv = ["figures", "--out", out, "--force"]
    else:
        argv = ["simulate", "--case", "open", "--t-end", "0.01", "--plot", "--out", out, "--force"]
    code, _, err = run_cli(capsys, *argv)
    assert code == 2 and len(err.splitlines()) == 1 and name in err and "refusing" in err, err
    after = snapshot(tmp_path)
    for snap in (before, after):
        snap.pop("spec.toml", None)
    assert after == before


FAKE_MARKERS = {
    "an empty object": "{}",
    "not JSON": "hello",
    "a list": "[1, 2]",
}


@pytest.mark.parametrize("text", list(FAKE_MARKERS))
@pytest.mark.parametrize("command", list(COMMANDS))
def test_force_refuses_a_marker_the_package_did_not_write(tmp_path, capsys, nothing_runs, command, text):
    marker, argv = COMMANDS[command]
    folder = tmp_path / "out"
    folder.mkdir()
    (folder / marker).write_text(FAKE_MARKERS[text])
    victim = {"summary.json": "result.npz", "figures.json": "fig03.png", "convergence.json": "distance.csv",
              "spillover.json": "spillover.csv", "sweep.json": "runs.csv"}[marker]
    (folder / victim).write_bytes(b"the user's file of that name")
    before = snapshot(tmp_path)
    code, _, err = run_cli(capsys, *argv(tmp_path, folder), "--force")
    assert code == 2 and len(err.splitlines()) == 1 and marker in err and "refusing" in err, err
    after = snapshot(tmp_path)
    for snap in (before, after):
        snap.pop("spec.toml", None)
    assert after == before


def test_sweep_force_keeps_a_users_table_in_a_folder_without_a_sweep(tmp_path, capsys, nothing_runs):
    out = tmp_path / "s"
    out.mkdir()
    (out / "runs.csv").write_text("my,own,table\n1,2,3\n")
    code, _, err = run_cli(capsys, "sweep", _spec(tmp_path), "--serial", "--no-progress", "--out", out, "--force")
    assert code == 2 and len(err.splitlines()) == 1 and "sweep.json" in err, err
    assert (out / "runs.csv").read_text() == "my,own,table\n1,2,3\n"
    assert sorted(p.name for p in out.iterdir()) == ["runs.csv"]


def test_a_netcdf_result_can_be_replaced_with_force(tmp_path, capsys):
    pytest.importorskip("xarray")
    out = tmp_path / "run"
    base = ["simulate", "--case", "open", "--t-end", "0.01", "--format", "netcdf", "--out", out]
    assert run_cli(capsys, *base)[0] == 0
    assert (out / "result.nc").is_file()
    code, _, err = run_cli(capsys, *base, "--force")
    assert code == 0, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


# ------------------------------------------------------------------ one overwrite rule: report, bench, plot, params


@pytest.fixture
def fake_paper_writer(monkeypatch):
    """``vfm report`` with one writer, ``paper``, that records its calls instead of simulating."""
    from vfm_analysis import reporting

    calls = []

    def write(out, progress=True):
        calls.append(out)
        return Path(out) / "paper_reproduction.md"

    monkeypatch.setattr(reporting, "writers", lambda: [("paper", write)])
    return calls


def test_report_refuses_a_users_file_of_a_report_name_without_force(tmp_path, capsys, fake_paper_writer):
    reports = tmp_path / "r"
    reports.mkdir()
    (reports / "paper_reproduction.md").write_text("# my own notes\n")
    code, _, err = run_cli(capsys, "report", "--out", reports, "--no-progress")
    assert code == 2 and len(err.splitlines()) == 1 and "paper_reproduction.md" in err and "--force" in err, err
    assert fake_paper_writer == [] and (reports / "paper_reproduction.md").read_text() == "# my own notes\n"
    assert run_cli(capsys, "report", "--out", reports, "--no-progress", "--force")[0] == 0
    assert fake_paper_writer == [reports]


def test_report_replaces_its_own_report_without_force(tmp_path, capsys, fake_paper_writer):
    reports = tmp_path / "r"
    reports.mkdir()
    committed = Path(__file__).parents[1] / "reports" / "paper_reproduction.md"
    (reports / "paper_reproduction.md").write_bytes(committed.read_bytes())
    assert run_cli(capsys, "report", "--out", reports, "--no-progress")[0] == 0
    assert fake_paper_writer == [reports]


def test_report_and_params_never_replace_a_fifo_or_a_link_even_with_force(tmp_path, capsys, fake_paper_writer):
    import os

    reports = tmp_path / "r"
    reports.mkdir()
    os.mkfifo(reports / "paper_reproduction.md")
    code, _, err = run_cli(capsys, "report", "--out", reports, "--no-progress", "--force")
    assert code == 2 and "not a regular file" in err and fake_paper_writer == [], err
    os.mkfifo(tmp_path / "p.toml")
    code, _, err = run_cli(capsys, "params", "--out", tmp_path / "p.toml", "--force")
    assert code == 2 and "not a regular file" in err, err
    assert (reports / "paper_reproduction.md").is_fifo() and (tmp_path / "p.toml").is_fifo()
    (tmp_path / "dangling.toml").symlink_to(tmp_path / "outside.toml")
    for force in ([], ["--force"]):
        code, _, err = run_cli(capsys, "params", "--out", tmp_path / "dangling.toml", *force)
        assert code == 2 and "symbolic link" in err, err
    assert not (tmp_path / "outside.toml").exists()
    code, _, err = run_cli(capsys, *BODE, "--out", tmp_path / "bode")
    assert code == 0, err
    fifo = tmp_path / "bode" / "bode_plant_tau_w_L_fd_N6.csv"
    fifo.unlink()
    os.mkfifo(fifo)
    code, _, err = run_cli(capsys, *BODE, "--out", tmp_path / "bode", "--force")
    assert code == 2 and "not a regular file" in err and fifo.is_fifo(), err


def test_bench_results_replace_only_a_benchmark_file_without_force(tmp_path, capsys, monkeypatch):
    import types

    from vfm_analysis.cli import bench

    ran = []
    monkeypatch.setattr(bench, "load_benchmarks", lambda: types.SimpleNamespace(run=lambda args: ran.append(1) or 0))
    mine = tmp_path / "mine.json"
    mine.write_text('{"my": "data"}\n')
    code, _, err = run_cli(capsys, "bench", "--results", mine)
    assert code == 2 and "--force" in err and len(err.splitlines()) == 1 and not ran, err
    assert mine.read_text() == '{"my": "data"}\n'
    ours = tmp_path / "ours.json"
    ours.write_bytes((Path(__file__).parents[1] / "benchmarks" / "results.json").read_bytes())
    assert run_cli(capsys, "bench", "--results", ours)[0] == 0 and ran == [1]
    assert run_cli(capsys, "bench", "--results", mine, "--force")[0] == 0 and ran == [1, 1]


def test_bench_never_runs_a_vfm_analysis_package_of_the_working_directory(tmp_path, capsys, monkeypatch):
    # The suite runs `python -m vfm_analysis ...` in children; a package in the working directory must not run.
    import subprocess
    import sys
    import types

    from vfm_analysis.cli import bench

    fake = tmp_path / "vfm_analysis"
    fake.mkdir()
    (fake / "__init__.py").write_text("")
    (fake / "__main__.py").write_text("open('HIJACKED', 'w').write('ran the fake package')\n")
    monkeypatch.chdir(tmp_path)

    def run(args):
        proc = subprocess.run([sys.executable, "-m", "vfm_analysis", "--version"], capture_output=True, text=True)
        assert proc.returncode == 0, proc.stderr
        return 0

    monkeypatch.setattr(bench, "load_benchmarks", lambda: types.SimpleNamespace(run=run))
    monkeypatch.delenv("PYTHONSAFEPATH", raising=False)
    assert run_cli(capsys, "bench", "--results", tmp_path / "r.json")[0] == 0
    assert not (tmp_path / "HIJACKED").exists()


def test_sweep_plot_refuses_to_overwrite_without_force(tmp_path, capsys):
    spec = _spec(tmp_path)
    out = tmp_path / "s"
    assert run_cli(capsys, "sweep", spec, "--serial", "--no-progress", "--out", out)[0] == 0
    assert run_cli(capsys, "sweep", "--plot", out)[0] == 0
    before = snapshot(out)
    code, _, err = run_cli(capsys, "sweep", "--plot", out)
    assert code == 2 and "--force" in err and len(err.splitlines()) == 1, err
    assert snapshot(out) == before
    user = tmp_path / "mine"
    user.mkdir()
    name = next((out / "figures").iterdir()).name
    (user / name).write_bytes(b"the user's figure")
    code, _, err = run_cli(capsys, "sweep", "--plot", out, "--figures", user)
    assert code == 2 and name in err, err
    assert (user / name).read_bytes() == b"the user's figure" and sorted(p.name for p in user.iterdir()) == [name]
    assert run_cli(capsys, "sweep", "--plot", out, "--force")[0] == 0


# ------------------------------------------------------------------ leftovers of a killed sweep


def _killed_sweep_leftover(tmp_path, capsys, extra=None):
    """A stored sweep with runs/ and the temporary sibling a SIGKILL during --save-runs leaves."""
    import shutil

    spec = _spec(tmp_path)
    out = tmp_path / "s"
    assert run_cli(capsys, "sweep", spec, "--serial", "--no-progress", "--save-runs", "--out", out)[0] == 0
    leftover = out / "runs" / ".000001.0badf00d.tmp"
    shutil.copytree(out / "runs" / "000001", leftover)
    (leftover / "summary.json").unlink()  # killed before its last file
    for name, data in (extra or {}).items():
        (leftover / name).write_bytes(data)
    return spec, out, leftover


def test_resume_and_force_remove_the_leftovers_of_a_killed_sweep(tmp_path, capsys):
    spec, out, leftover = _killed_sweep_leftover(tmp_path, capsys)
    assert run_cli(capsys, "sweep", spec, "--serial", "--no-progress", "--save-runs", "--resume", "--out", out)[0] == 0
    assert not leftover.exists()
    (tmp_path / "again").mkdir()
    spec, out, leftover = _killed_sweep_leftover(tmp_path / "again", capsys)
    code, _, err = run_cli(capsys, "sweep", spec, "--serial", "--no-progress", "--save-runs", "--force", "--out", out)
    assert code == 0, err
    assert not leftover.exists() and sorted(p.name for p in (out / "runs").iterdir()) == ["000000", "000001"]


def test_a_leftover_holding_a_users_file_is_kept(tmp_path, capsys):
    spec, out, leftover = _killed_sweep_leftover(tmp_path, capsys, {"notes.txt": b"mine"})
    assert run_cli(capsys, "sweep", spec, "--serial", "--no-progress", "--save-runs", "--resume", "--out", out)[0] == 0
    assert (leftover / "notes.txt").read_bytes() == b"mine"
    code, _, err = run_cli(capsys, "sweep", spec, "--serial", "--no-progress", "--force", "--out", out)
    assert code == 2 and "notes.txt" in err, err
    assert (leftover / "notes.txt").read_bytes() == b"mine"


def test_a_failed_force_leaves_the_stored_sweep_whole(tmp_path, capsys, monkeypatch):
    # The second step that removes (or moves aside) an entry of the stored sweep fails, as an I/O error
    # would: the folder must hold the whole previous sweep afterwards, never a part of it.
    import errno
    import os

    spec = _spec(tmp_path)
    out = tmp_path / "s"
    code, _, err = run_cli(capsys, "sweep", spec, "--serial", "--no-progress", "--save-runs", "--out", out)
    assert code == 0, err
    before = {k: v for k, v in snapshot(out).items() if k != ".sweep.lock"}
    calls = []

    def failing_once(real):
        def step(*args, **kwargs):
            calls.append(args[0])
            if len(calls) == 2:
                raise OSError(errno.EIO, "Input/output error", os.fspath(args[0]))
            return real(*args, **kwargs)
        return step

    monkeypatch.setattr(os, "rename", failing_once(os.rename))
    monkeypatch.setattr(os, "unlink", failing_once(os.unlink))
    monkeypatch.setattr(Path, "unlink", lambda self, missing_ok=False: os.unlink(self))
    code, _, err = run_cli(capsys, "sweep", spec, "--serial", "--no-progress", "--save-runs", "--force", "--out", out)
    monkeypatch.undo()
    assert code == 2 and "Input/output error" in err, err
    assert len(err.strip().splitlines()) == 1
    assert {k: v for k, v in snapshot(out).items() if k != ".sweep.lock"} == before
