"""The documentation: the API reference lists every public name, generated pages are current, Sphinx builds cleanly."""

import importlib
import importlib.util
import pkgutil
import re
import subprocess
import sys
from pathlib import Path

import pytest

import vfm_analysis

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"

#: Stages whose modules are documented in the API reference (reporting and cli are reached through `vfm`).
DOCUMENTED_STAGES = ("model", "controllers", "simulation", "linear", "spillover", "results", "studies", "plotting")


def _script(name):
    spec = importlib.util.spec_from_file_location(name, DOCS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _autosummary_names(text: str) -> dict[str, set[str]]:
    """``{module: names}`` listed in the autosummary tables after each ``currentmodule``."""
    listed: dict[str, set[str]] = {}
    current = None
    in_table = False
    for line in text.splitlines():
        if line.startswith(".. currentmodule::"):
            current = line.split("::", 1)[1].strip()
            in_table = False
        elif line.startswith(".. autosummary::"):
            in_table = True
        elif in_table and line.startswith("   ") and line.strip() and not line.strip().startswith(":"):
            listed.setdefault(current, set()).add(line.strip())
        elif in_table and line.strip() and not line.startswith(" "):
            in_table = False
    return listed


def _api_listing() -> dict[str, set[str]]:
    listed: dict[str, set[str]] = {}
    for page in sorted((DOCS / "api").glob("*.rst")):
        for module, names in _autosummary_names(page.read_text(encoding="utf-8")).items():
            listed.setdefault(module, set()).update(names)
    return listed


def _stage_modules():
    for info in pkgutil.walk_packages(vfm_analysis.__path__, "vfm_analysis."):
        parts = info.name.split(".")
        # A stage's modules, and those of its subpackages (studies.sweep.*), but no private one.
        if len(parts) >= 3 and parts[1] in DOCUMENTED_STAGES and not any(p.startswith("_") for p in parts[2:]):
            module = importlib.import_module(info.name)
            if getattr(module, "__all__", None):
                yield info.name


def test_every_public_name_appears_in_the_api_reference():
    pages = _script("api_pages")
    listed = _api_listing()
    missing = []
    for module in _stage_modules():
        for name in pages.public_names(module):
            if name not in listed.get(module, set()):
                missing.append(f"{module}.{name}")
    assert not missing, f"not in docs/api/*.rst (run python docs/api_pages.py): {missing}"


def test_every_name_of_the_package_face_appears_in_the_api_index():
    text = (DOCS / "api" / "index.rst").read_text(encoding="utf-8")
    missing = [name for name in vfm_analysis.__all__ if f"``vfm_analysis.{name}``" not in text]
    assert not missing


def test_api_pages_are_those_the_script_writes():
    pages = _script("api_pages")
    stale = [name for name in pages.PAGES
             if (DOCS / "api" / f"{name}.rst").read_text(encoding="utf-8") != pages.page(name)]
    assert not stale, f"docs/api pages out of date (run python docs/api_pages.py): {stale}"


def test_the_listing_parser_sees_a_missing_name():
    # The check above must be able to fail: a page without one name is reported.
    text = ".. currentmodule:: m\n\n.. autosummary::\n\n   a\n   b\n\nText\n"
    assert _autosummary_names(text) == {"m": {"a", "b"}}
    assert "c" not in _autosummary_names(text)["m"]


def test_architecture_page_is_current():
    graph = _script("architecture_graph")
    committed = (DOCS / "architecture.md").read_text(encoding="utf-8")
    assert committed == graph.render(), "docs/architecture.md is stale: run python docs/architecture_graph.py"
    # Every module of the package is in the graph.
    for path in (ROOT / "vfm_analysis").rglob("*.py"):
        assert re.search(rf"^{re.escape(graph.module_name(path))}( |$)", committed, re.M), path


def test_every_guide_page_and_notebook_is_in_a_toctree():
    index = (DOCS / "index.md").read_text(encoding="utf-8")
    for page in sorted((DOCS / "guide").glob("*.md")):
        assert f"guide/{page.stem}" in index, page
    for notebook in sorted((ROOT / "notebooks").glob("*.ipynb")):
        assert f"notebooks/{notebook.stem}" in index, notebook
    assert "\nmodel\n" in index and "\narchitecture\n" in index


def test_api_pages_open_with_the_entry_points():
    # The Simulation page starts with simulate and the result, not with the kernel's internals.
    text = (DOCS / "api" / "simulation.rst").read_text(encoding="utf-8")
    sections = re.findall(r"^\.\. automodule:: (\S+)", text, re.M)
    assert sections[:3] == ["vfm_analysis.simulation.simulate", "vfm_analysis.simulation.result",
                            "vfm_analysis.simulation.plant"]
    assert text.index("simulate.simulate`") < text.index("internals")
    pages = _script("api_pages")
    for page, lead in pages.LEADING_MODULES.items():
        modules = pages.stage_modules(page)
        assert modules[: len(lead)] == [f"vfm_analysis.{page}.{m}" for m in lead], page
        assert sorted(modules[len(lead):]) == modules[len(lead):], page


def test_no_doctest_holds_a_doubled_backslash():
    # A non-raw docstring that writes "\\\\x" shows the reader "\\x" where one backslash was meant.
    import doctest

    finder = doctest.DocTestFinder(exclude_empty=True)
    bad = []
    for info in pkgutil.walk_packages(vfm_analysis.__path__, "vfm_analysis."):
        if info.name.endswith("__main__"):
            continue
        for test in finder.find(importlib.import_module(info.name)):
            bad += [f"{test.name}: {ex.source.strip()}" for ex in test.examples if "\\\\" in ex.source]
    assert not bad, bad


def test_the_readme_counts_the_notebooks():
    words = {1: "one", 2: "two", 3: "three", 4: "four", 5: "five", 6: "six", 7: "seven", 8: "eight"}
    count = len(list((ROOT / "notebooks").glob("*.ipynb")))
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    m = re.search(r"The (\w+) notebooks in `notebooks/` \(([^)]*)\)", " ".join(readme.split()))
    assert m and m.group(1) == words[count], m and m.group(1)
    assert len(m.group(2).split(", ")) == count, m.group(2)


def _build(tmp_path):
    for module in ("sphinx", "numpydoc", "myst_nb", "sphinx_rtd_theme"):
        pytest.importorskip(module, reason=f"{module} missing: the docs extra is not installed")
    out = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-E", "-q", "-b", "html",
                          str(DOCS), str(tmp_path / "html"), "-d", str(tmp_path / "doctrees")],
                         capture_output=True, text=True, cwd=ROOT)
    return out


def test_docs_build_without_warnings(tmp_path):
    # The README's documented command, warnings as errors. The notebooks are shown from their stored
    # outputs (conf.py: nb_execution_mode = "off"); tests/test_notebooks.py executes them.
    out = _build(tmp_path)
    assert out.returncode == 0, out.stderr[-4000:]
    html = (tmp_path / "html" / "api" / "simulation.html").read_text(encoding="utf-8")
    assert 'id="vfm_analysis.simulation.simulate.simulate"' in html
    assert (tmp_path / "html" / "notebooks" / "01_model_and_simulation.html").is_file()
    for page in ("controllers", "plant_system"):
        assert (tmp_path / "html" / "guide" / f"{page}.html").is_file(), page
    # autosummary's one-line summaries are not cut at the paper's "Fig." (docs/conf.py).
    plotting = (tmp_path / "html" / "api" / "plotting.html").read_text(encoding="utf-8")
    summaries = [re.sub(r"<[^>]+>", "", s) for s in re.findall(r"<td><p>(.*?)</p></td>", plotting, re.S)]
    cut = [s for s in summaries if re.search(r"\bFigs?\.$", s.strip())]
    assert not cut, cut
    assert any(s.startswith("Draw the paper") and "number" in s for s in summaries), summaries[:5]
