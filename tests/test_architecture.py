"""The import graph of the package: no cycles, and no import that goes up a stage.

The stages, bottom to top, are listed in :data:`STAGES` (``docs/architecture.md``
draws the graph). Every import is read from the source with :mod:`ast`,
including those inside functions, so a lazy import cannot hide an upward edge.
"""

from __future__ import annotations

import ast
import importlib.util
from pathlib import Path

import vfm_analysis

PACKAGE = Path(vfm_analysis.__file__).parent


def _documented_lazy_edges() -> dict:
    """``LAZY_UPWARD`` of ``docs/architecture_graph.py``: the upward imports inside functions the page documents."""
    page_script = PACKAGE.parent / "docs" / "architecture_graph.py"
    spec = importlib.util.spec_from_file_location("architecture_graph", page_script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.LAZY_UPWARD


#: Upward edges accepted because the architecture page documents them, each only as an import inside a function.
LAZY_UPWARD = _documented_lazy_edges()

#: Stages from the bottom up; a module may import its own stage and those below.
STAGES = ("model", "controllers", "simulation", "linear", "spillover", "results", "studies",
          "plotting", "reporting", "cli")
#: Modules outside the stages: the package's face (may import anything) and the version (imported by all).
FACES = {"vfm_analysis", "vfm_analysis.__main__"}
BASE = {"vfm_analysis._version"}


def module_name(path: Path) -> str:
    parts = ("vfm_analysis",) + path.relative_to(PACKAGE).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _is_module(dotted: str) -> bool:
    path = PACKAGE.parent / dotted.replace(".", "/")
    return path.with_suffix(".py").exists() or (path / "__init__.py").exists()


def imports_in(source: str, name: str, is_package: bool = False) -> set[str]:
    """Modules of the package imported by the code ``source`` of module ``name``, as full dotted names."""
    package = name if is_package else name.rsplit(".", 1)[0]
    found = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.startswith("vfm_analysis")}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if not target.startswith("vfm_analysis"):
                continue
            for alias in node.names:  # 'from package import module' imports the module
                found.add(f"{target}.{alias.name}" if _is_module(f"{target}.{alias.name}") else target)
    found.discard(name)
    return found


def module_level_imports(source: str, name: str, is_package: bool = False) -> set[str]:
    """The imports of ``source`` executed when module ``name`` is imported (not those inside a function or class)."""
    tree = ast.parse(source)

    def top(nodes):
        for node in nodes:
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                continue
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                yield node
            for child in ("body", "orelse", "finalbody", "handlers"):
                yield from top(getattr(node, child, ()))

    return imports_in(ast.unparse(ast.Module(body=list(top(tree.body)), type_ignores=[])), name, is_package)


def documented_lazy(edges: dict[str, set[str]], top_level: dict[str, set[str]]) -> dict[str, set[str]]:
    """``edges`` without the documented upward edges (:data:`LAZY_UPWARD`) that are imports inside a function."""
    return {source: {t for t in targets if (source, t) not in LAZY_UPWARD or t in top_level.get(source, set())}
            for source, targets in edges.items()}


def top_level_graph() -> dict[str, set[str]]:
    return {module_name(p): module_level_imports(p.read_text(encoding="utf-8"), module_name(p),
                                                 p.name == "__init__.py")
            for p in sorted(PACKAGE.rglob("*.py"))}


def graph() -> dict[str, set[str]]:
    return {module_name(p): imports_in(p.read_text(encoding="utf-8"), module_name(p), p.name == "__init__.py")
            for p in sorted(PACKAGE.rglob("*.py"))}


def stage(module: str) -> int | None:
    parts = module.split(".")
    return STAGES.index(parts[1]) if len(parts) > 1 and parts[1] in STAGES else None


def upward_edges(edges: dict[str, set[str]]) -> list[str]:
    """Edges that leave the stages or go up one, as 'source -> target'."""
    upward = []
    for source, targets in edges.items():
        if source in FACES:
            continue
        for target in targets - BASE:
            if target in FACES or stage(source) is None or stage(target) is None or stage(target) > stage(source):
                upward.append(f"{source} -> {target}")
    return sorted(upward)


def cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """Cycles of the import graph found by depth-first search (each as a closed path)."""
    state: dict[str, int] = {}
    stack: list[str] = []
    found = []

    def visit(node):
        state[node] = 1
        stack.append(node)
        for nxt in sorted(edges.get(node, ())):
            if nxt in FACES:
                continue
            if state.get(nxt) == 1:
                found.append(stack[stack.index(nxt):] + [nxt])
            elif nxt not in state:
                visit(nxt)
        stack.pop()
        state[node] = 2

    for node in sorted(edges):
        if node not in state and node not in FACES:
            visit(node)
    return found


def test_every_module_belongs_to_a_stage():
    loose = [m for m in graph() if stage(m) is None and m not in FACES | BASE]
    assert loose == [], f"modules outside the stages {STAGES}: {loose}"


def test_no_import_goes_up_a_stage():
    upward = upward_edges(documented_lazy(graph(), top_level_graph()))
    assert upward == [], "imports that go up a stage:\n" + "\n".join(upward)


def test_the_documented_upward_imports_exist_and_are_inside_functions():
    edges, top_level = graph(), top_level_graph()
    for source, target in LAZY_UPWARD:
        assert target in edges[source], f"{source} -> {target} is documented but not imported: drop it from the page"
        assert target not in top_level[source], f"{source} imports {target} at module level"


def test_no_import_cycle():
    found = cycles(documented_lazy(graph(), top_level_graph()))
    assert found == [], "import cycles: " + "; ".join(" -> ".join(c) for c in found)


def documented_order(text: str) -> list[str]:
    """The stages in the order of the stage table of ``docs/architecture.md`` (its rows: | `stage` | ... |)."""
    rows = [line for line in text.splitlines() if line.startswith("| `")]
    return [row.split("`")[1] for row in rows]


def test_the_stage_order_checked_is_the_one_the_architecture_page_states():
    page = (PACKAGE.parent / "docs" / "architecture.md").read_text(encoding="utf-8")
    assert documented_order(page) == list(STAGES)
    assert f"The order, bottom to top: {' -> '.join(STAGES)}" in page
    # the reader sees a swapped page
    swapped = page.replace("| `results` |", "| `tmp` |").replace("| `studies` |", "| `results` |")
    assert documented_order(swapped) != list(STAGES)


def test_the_checks_see_a_planted_upward_import_and_cycle():
    # The two tests above must not pass vacuously.
    lazy = "def f():\n    from vfm_analysis.reporting import paper\n"
    found = imports_in(lazy, "vfm_analysis.model.fd")
    assert found == {"vfm_analysis.reporting.paper"}
    assert upward_edges({"vfm_analysis.model.fd": found}) == ["vfm_analysis.model.fd -> vfm_analysis.reporting.paper"]
    relative = "from ..model import params\nfrom . import kernel\n"
    assert imports_in(relative, "vfm_analysis.simulation.simulate") == {
        "vfm_analysis.model.params", "vfm_analysis.simulation.kernel"}
    loop = {"vfm_analysis.model.a": {"vfm_analysis.model.b"}, "vfm_analysis.model.b": {"vfm_analysis.model.a"}}
    assert cycles(loop) == [["vfm_analysis.model.a", "vfm_analysis.model.b", "vfm_analysis.model.a"]]
    # A documented lazy edge is accepted inside a function only: at module level it is upward again.
    (source, target), = list(LAZY_UPWARD)[:1]
    inside = f"def f():\n    import {target}\n"
    at_top = f"import {target}\n"
    for text, accepted in ((inside, True), (at_top, False)):
        found = {source: imports_in(text, source)}
        upward = upward_edges(documented_lazy(found, {source: module_level_imports(text, source)}))
        assert (upward == []) is accepted, text
