"""The type checker in basic mode on the core stages: ``mypy`` with ``[tool.mypy]`` of pyproject.toml.

The core stages (model, controllers, simulation, linear: ``[tool.mypy] files``) must type-check
with no error, in mypy's default (basic) strictness, libraries without type information
(numba, python-control, scipy, slycot) left unchecked. mypy comes with the ``lint`` extra;
without it the check is skipped, except in CI (``CI`` set), where it is a failure, as the ruff
check of ``tests/test_lint.py``.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CACHE = ROOT / ".pytest_cache" / "mypy"  # ignored by git, kept between runs (a fresh check takes a minute)


def _require_mypy() -> None:
    if importlib.util.find_spec("mypy") is None:
        if os.environ.get("CI"):
            pytest.fail("mypy is missing: pip install -e '.[lint]'")
        pytest.skip("mypy is not installed (pip install -e '.[lint]')")


def _mypy(*args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "mypy", "--cache-dir", str(CACHE), *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=900)


def test_the_checked_stages_and_the_mode():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["mypy"]
    assert config["files"] == [f"vfm_analysis/{stage}" for stage in ("model", "controllers", "simulation", "linear")]
    assert not config.get("strict")  # basic mode
    assert "mypy" in " ".join(tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
                              ["optional-dependencies"]["lint"])


def test_the_core_stages_type_check():
    _require_mypy()
    proc = _mypy()
    assert proc.returncode == 0, (proc.stdout + proc.stderr)[-4000:]
    assert "Success: no issues found" in proc.stdout


def test_the_check_sees_a_planted_type_error(tmp_path):
    # The test above must not pass vacuously: the same configuration reports a wrong type.
    _require_mypy()
    planted = tmp_path / "planted.py"
    planted.write_text("from vfm_analysis.model.physics import frequency_roots\n\n"
                       "roots: str = frequency_roots(0.0, 2)\n")
    proc = _mypy(str(planted))
    assert proc.returncode == 1 and "[assignment]" in proc.stdout, proc.stdout + proc.stderr
