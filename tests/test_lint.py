"""Lint and docstring checks, part of the test suite so that the README's test command is what CI runs.

``ruff check .`` with the rules of ``[tool.ruff]`` in pyproject.toml, and the numpydoc
validation (``[tool.numpydoc_validation]``: GL08 every public object has a docstring, SS01 it
has a summary line, SS03 the summary ends with a period) of every module of the package but the
command line (documented by ``--help``). Both tools come with the ``lint`` extra; without them
the checks are skipped, except in CI (``CI`` set), where a missing tool is a failure.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _require(module: str) -> None:
    if importlib.util.find_spec(module) is None:
        if os.environ.get("CI"):
            pytest.fail(f"{module} is missing: pip install -e '.[lint]'")
        pytest.skip(f"{module} is not installed (pip install -e '.[lint]')")


def test_ruff_finds_nothing():
    _require("ruff")
    proc = subprocess.run([sys.executable, "-m", "ruff", "check", "--no-cache", "."], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]


def test_public_docstrings_pass_numpydoc_validation():
    _require("numpydoc")
    files = sorted(str(p.relative_to(ROOT)) for p in (ROOT / "vfm_analysis").rglob("*.py")
                   if "cli" not in p.relative_to(ROOT / "vfm_analysis").parts[:1] and p.name != "__main__.py")
    assert len(files) > 30  # the whole package, not an empty glob
    proc = subprocess.run([sys.executable, "-m", "numpydoc", "lint", *files], cwd=ROOT, capture_output=True,
                          text=True, timeout=600)
    problems = (proc.stdout + proc.stderr).strip()
    assert proc.returncode == 0 and not problems, problems[-4000:]
