"""Lint and docstring checks, part of the test suite so that the README's test command is what CI runs.

``ruff check .`` with the rules of ``[tool.ruff]`` in pyproject.toml, and the numpydoc
validation (``[tool.numpydoc_validation]``: GL08 every public object has a docstring, SS01 it
has a summary line, SS03 the summary ends with a period) of every module of the package but the
command line (documented by ``--help``). Both tools come with the ``lint`` extra; without them
the checks are skipped, except in CI (``CI`` set), where a missing tool is a failure.

numpydoc's PR01 (every parameter documented) and RT01 (a function that returns has a Returns
section) are checked, with ``numpydoc.validate.validate``, on every public function (compiled ones
through their Python function), class and public method or property of the same modules, but the
modules of :data:`PR01_RT01_PENDING`, whose docstrings are not done yet.
"""

from __future__ import annotations

import functools
import importlib
import importlib.util
import inspect
import os
import pkgutil
import re
import subprocess
import sys
import tomllib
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


#: Modules whose public docstrings do not pass PR01 and RT01 yet. This list only shrinks: a module
#: is removed when its docstrings are done (the test below fails while a listed module is clean),
#: and no module is ever added to it (a new module documents its parameters and returns).
PR01_RT01_PENDING = (
    "vfm_analysis.controllers.paper",
    "vfm_analysis.linear.report",
    "vfm_analysis.spillover.models",
    "vfm_analysis.studies.hardware",
    "vfm_analysis.studies.robustness",
)


def _public_objects(module):
    """``(name, target)`` of the public functions, classes and methods defined in ``module``.

    ``target`` is what ``numpydoc.validate.validate`` is given: the dotted name, or for a compiled
    (numba) function the doc object of its Python function, which the dotted name would not check.
    """
    def target(obj, name):
        py_func = getattr(obj, "py_func", None)
        if py_func is not None:
            from numpydoc.validate import get_doc_object

            return get_doc_object(py_func)
        return name

    for attr, obj in vars(module).items():
        if attr.startswith("_") or getattr(obj, "__module__", None) != module.__name__:
            continue
        if not (inspect.isfunction(obj) or inspect.isclass(obj) or hasattr(obj, "py_func")):
            continue
        name = f"{module.__name__}.{attr}"
        yield name, target(obj, name)
        if inspect.isclass(obj):
            for member, value in vars(obj).items():
                if not member.startswith("_") and (inspect.isfunction(value) or isinstance(
                        value, (property, classmethod, staticmethod, functools.cached_property))):
                    yield f"{name}.{member}", f"{name}.{member}"


@functools.cache
def _pr01_rt01_problems() -> dict[str, tuple[str, ...]]:
    """``{module: problems}`` for every module of the package but the command line."""
    from numpydoc.validate import validate

    config = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    excluded = re.compile("|".join(config["tool"]["numpydoc_validation"]["exclude"]))
    import vfm_analysis

    problems = {}
    for info in pkgutil.walk_packages(vfm_analysis.__path__, "vfm_analysis."):
        parts = info.name.split(".")
        if parts[1] == "cli" or parts[-1] == "__main__":
            continue
        found = []
        for name, target in _public_objects(importlib.import_module(info.name)):
            if excluded.search(name):
                continue
            found += [f"{name}: {code} {message}" for code, message in validate(target)["errors"]
                      if code in ("PR01", "RT01")]
        problems[info.name] = tuple(found)
    return problems


def test_public_parameters_and_returns_are_documented():
    _require("numpydoc")
    problems = _pr01_rt01_problems()
    assert len(problems) > 30  # the whole package, not an empty walk
    found = [p for module, listed in problems.items() if module not in PR01_RT01_PENDING for p in listed]
    assert not found, "\n".join(found)


def test_modules_pending_parameter_and_return_docs_are_still_pending():
    _require("numpydoc")
    problems = _pr01_rt01_problems()
    done = [module for module in PR01_RT01_PENDING if not problems.get(module)]
    assert not done, f"remove from PR01_RT01_PENDING (done, or no longer a module): {done}"
