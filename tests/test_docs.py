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
        if len(parts) == 3 and parts[1] in DOCUMENTED_STAGES and not parts[2].startswith("_"):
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


@pytest.mark.slow
def test_docs_build_without_warnings(tmp_path):
    for module in ("sphinx", "numpydoc", "myst_nb", "sphinx_rtd_theme"):
        pytest.importorskip(module, reason=f"{module} missing: the docs extra is not installed")
    out = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-E", "-q", "-b", "html",
                          str(DOCS), str(tmp_path / "html"), "-d", str(tmp_path / "doctrees")],
                         capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-4000:]
    html = (tmp_path / "html" / "api" / "simulation.html").read_text(encoding="utf-8")
    assert 'id="vfm_analysis.simulation.simulate.simulate"' in html
    assert (tmp_path / "html" / "notebooks" / "01_model_and_simulation.html").is_file()
