"""Size and complexity rules with a budget that only shrinks.

The rules (``[tool.ruff.lint.mccabe]`` and ``[tool.ruff.lint.pylint]`` in pyproject.toml, the limits below):

* ruff's C901 (cyclomatic complexity above 10), PLR0912 (more than 12 branches) and
  PLR0915 (more than 50 statements) for every function of the package;
* no function longer than :data:`FUNCTION_LINES` lines and no module longer than
  :data:`MODULE_LINES` lines.

What breaks them today is listed in ``tests/data/quality_budget.json``: each entry is a
documented exception that is measured here. A new violation fails; an entry that no
longer violates (a function made simpler or split) fails too, so that the budget is
lowered with the code; a listed function or module may not grow beyond its recorded
length. After a change that lowers the budget, rewrite the file with
``python tests/test_quality_budget.py --write`` and commit it (it never admits a new
violation: it refuses to add entries).
"""

from __future__ import annotations

import ast
import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BUDGET = ROOT / "tests" / "data" / "quality_budget.json"
RULES = ("C901", "PLR0912", "PLR0915")
#: Longest function (lines of code from ``def`` to its last statement, its docstring left out) outside the budget.
FUNCTION_LINES = 80
#: Longest module (lines) outside the budget.
MODULE_LINES = 600


def _files():
    return sorted(p for p in (ROOT / "vfm_analysis").rglob("*.py"))


def _functions(tree):
    """(qualified name, node) of every function and method, nested ones with their parents' names."""
    out = []

    def visit(node, prefix):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                name = f"{prefix}{child.name}"
                out.append((name, child))
                visit(child, name + ".")
            elif isinstance(child, ast.ClassDef):
                visit(child, f"{prefix}{child.name}.")
            else:
                visit(child, prefix)

    visit(tree, "")
    return out


def function_lines(node) -> int:
    """Lines of a function from its ``def`` to its last statement, without its docstring."""
    length = node.end_lineno - node.lineno + 1
    first = node.body[0]
    if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant) and isinstance(first.value.value, str):
        length -= first.end_lineno - first.lineno + 1
    return length


def _rule_violations() -> dict:
    """``{"path::function": sorted codes}`` of the ruff rules :data:`RULES`."""
    proc = subprocess.run([sys.executable, "-m", "ruff", "check", "--no-cache", "--select", ",".join(RULES),
                           "--output-format", "json", "--exit-zero", "vfm_analysis"], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    trees = {}
    found: dict = {}
    for item in json.loads(proc.stdout):
        path = Path(item["filename"]).resolve().relative_to(ROOT).as_posix()
        if path not in trees:
            trees[path] = _functions(ast.parse((ROOT / path).read_text(encoding="utf-8")))
        row = item["location"]["row"]
        names = [name for name, node in trees[path] if node.lineno == row]
        key = f"{path}::{names[-1] if names else row}"
        found.setdefault(key, set()).add(item["code"])
    return {k: sorted(v) for k, v in sorted(found.items())}


def _lengths() -> tuple[dict, dict]:
    """Functions over :data:`FUNCTION_LINES` and modules over :data:`MODULE_LINES` lines, with their lengths."""
    functions, modules = {}, {}
    for path in _files():
        rel = path.relative_to(ROOT).as_posix()
        text = path.read_text(encoding="utf-8")
        lines = text.count("\n") + (not text.endswith("\n"))
        if lines > MODULE_LINES:
            modules[rel] = lines
        for name, node in _functions(ast.parse(text)):
            length = function_lines(node)
            if length > FUNCTION_LINES:
                functions[f"{rel}::{name}"] = length
    return dict(sorted(functions.items())), dict(sorted(modules.items()))


def measure() -> dict:
    """Today's violations in the budget file's layout."""
    functions, modules = _lengths()
    return {"rules": _rule_violations(), "long_functions": functions, "long_modules": modules}


def _budget() -> dict:
    return json.loads(BUDGET.read_text(encoding="utf-8"))


def _require_ruff():
    if importlib.util.find_spec("ruff") is None:
        if os.environ.get("CI"):
            pytest.fail("ruff is missing: pip install -e '.[lint]'")
        pytest.skip("ruff is not installed (pip install -e '.[lint]')")


def test_no_complexity_violation_outside_the_budget():
    _require_ruff()
    now, budget = _rule_violations(), _budget()["rules"]
    new = {k: [c for c in v if c not in budget.get(k, [])] for k, v in now.items()}
    new = {k: v for k, v in new.items() if v}
    assert not new, f"functions above the complexity limits (simplify or split them): {new}"
    stale = {k: [c for c in v if c not in now.get(k, [])] for k, v in budget.items()}
    stale = {k: v for k, v in stale.items() if v}
    assert not stale, (f"budget entries that no longer violate (lower the budget: python "
                       f"tests/test_quality_budget.py --write): {stale}")


def test_no_long_function_or_module_outside_the_budget():
    functions, modules = _lengths()
    budget = _budget()
    for kind, now, allowed, limit in (("function", functions, budget["long_functions"], FUNCTION_LINES),
                                      ("module", modules, budget["long_modules"], MODULE_LINES)):
        grown = {k: (n, allowed.get(k)) for k, n in now.items() if n > allowed.get(k, limit)}
        assert not grown, f"{kind}s longer than {limit} lines or than their budget (now, budget): {grown}"
        stale = sorted(set(allowed) - set(now))
        assert not stale, (f"{kind} budget entries now within {limit} lines "
                           f"(python tests/test_quality_budget.py --write): {stale}")


def test_the_length_measure_counts_what_it_says():
    tree = ast.parse("def f():\n    x = 1\n    def g():\n        return 2\n    return x\n\n"
                     "class C:\n    def m(self):\n        \"\"\"Two\n        lines.\"\"\"\n        pass\n")
    found = {name: function_lines(node) for name, node in _functions(tree)}
    assert found == {"f": 5, "f.g": 2, "C.m": 2}


def _write() -> None:
    """Rewrite the budget from today's code, refusing any entry the committed budget does not hold."""
    now = measure()
    old = _budget() if BUDGET.exists() else None
    if old is not None:
        added = [k for k, v in now["rules"].items() if not set(v) <= set(old["rules"].get(k, []))]
        added += [k for k in now["long_functions"] if k not in old["long_functions"]]
        added += [k for k in now["long_modules"] if k not in old["long_modules"]]
        grown = [k for key in ("long_functions", "long_modules") for k, n in now[key].items()
                 if k in old[key] and n > old[key][k]]
        if (added or grown) and "--admit" not in sys.argv:
            sys.exit(f"new or grown violations are not admitted to the budget: {sorted(added + grown)}")
    BUDGET.write_text(json.dumps(now, indent=1, sort_keys=True) + "\n", encoding="utf-8")
    print(f"wrote {BUDGET.relative_to(ROOT)}: {len(now['rules'])} complex functions, "
          f"{len(now['long_functions'])} long functions, {len(now['long_modules'])} long modules")


if __name__ == "__main__":
    if "--write" in sys.argv:
        _write()
    else:
        print(json.dumps(measure(), indent=1))
