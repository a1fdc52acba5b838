"""Write ``docs/architecture.md``: the package's stages and its import graph, read from the source.

Run ``python docs/architecture_graph.py`` after changing imports; ``tests/test_docs.py``
fails while the committed page differs from what this script writes. Imports
are read with :mod:`ast` (also those inside functions), as
``tests/test_architecture.py`` does.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "vfm_analysis"
PAGE = Path(__file__).resolve().parent / "architecture.md"

#: Stages bottom to top, with what each holds; a module imports only its own stage and those below.
STAGES = {
    "model": "parameters and TOML, the frequency equation, the FD scheme",
    "controllers": "the control laws of the three cases",
    "simulation": "compiled kernel, stability bound, the result, the driver, observables",
    "linear": "linear FD and modal models, eigenvalues, frequency responses, convergence",
    "spillover": "truth models, truncation designs, the paper's realisations, the study",
    "results": "files on disk: atomic writes, result directories",
    "studies": "sweeps and Monte Carlo studies",
    "plotting": "every matplotlib call",
    "reporting": "report data rendered to Markdown",
    "cli": "the `vfm` command: argument parsing and printing",
}


#: Imports that go up a stage on purpose, each inside a function (never at module level, so importing the
#: lower module does not import the upper one): ``{(module, module it imports): why}``.
#: ``tests/test_architecture.py`` accepts exactly these edges, and only as imports inside a function.
LAZY_UPWARD = {
    ("vfm_analysis.simulation.result", "vfm_analysis.results.files"):
        "`SimulationResult.save` and `SimulationResult.load` hand the run to the file stage's writer and "
        "reader, so that a run read back from disk is the type that was simulated; the atomic writes and "
        "the checks of a result directory stay with the other files on disk",
    ("vfm_analysis.simulation.result", "vfm_analysis.plotting.simulation"):
        "`SimulationResult.plot` hands the run to the plotting stage, as python-control's "
        "`TimeResponseData.plot` does; the simulation itself draws nothing",
}

#: Where the code departs from the design (the architecture and style guide the project follows), and why.
#: Each line says whether it is on purpose or work still to do (and where it is tracked).
DEPARTURES = (
    ("Tests are one flat folder, `tests/test_<concept>.py`, not one folder per stage",
     "on purpose: many tests cross stages (a report test runs a study, a simulation and a writer), so a test "
     "file is named by the concept it proves; `tests/test_architecture.py` keeps the stages apart in the code."),
    ("The realisations of the voltage (26) that the spillover study compares (weak form, patches, sampled, "
     "passive piezo) live in `spillover`, not in `controllers`",
     "on purpose: they exist to be compared against truths and designs, and need the study's truth models; "
     "the controller of the simulator keeps the one voltage the paper's law applies."),
    ("The balanced reductor is in `spillover.reduction`, not beside a `SecondOrderModel` in `linear`",
     "work to do: one second-order assembly with reductors that take and return it is not built yet."),
    ("The law (23)-(26) is still written out in more than one place, and the three integrators are chosen by "
     "`if` chains",
     "work to do: one compiled force function per law and the steppers behind one interface."),
    ("`spillover/models.py` holds several concerns, and some functions exceed 80 lines",
     "work to do, measured: `tests/data/quality_budget.json` lists every function and module over the limits "
     "(`tests/test_quality_budget.py` lets the list only shrink)."),
) + tuple((f"`{source}` imports `{target}` inside a function (up a stage)", f"on purpose: {why}.")
          for (source, target), why in LAZY_UPWARD.items())


def module_name(path: Path) -> str:
    parts = ("vfm_analysis",) + path.relative_to(PACKAGE).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _is_module(dotted: str) -> bool:
    path = ROOT / dotted.replace(".", "/")
    return path.with_suffix(".py").exists() or (path / "__init__.py").exists()


def imports(path: Path) -> set[str]:
    """Modules of the package imported anywhere in the file at ``path``."""
    name = module_name(path)
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.startswith("vfm_analysis")}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.startswith("vfm_analysis"):
                for alias in node.names:
                    full = f"{target}.{alias.name}"
                    found.add(full if _is_module(full) else target)
    found.discard(name)
    return found


def stage_of(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in STAGES else "(face)"


def render() -> str:
    """The text of ``docs/architecture.md``."""
    edges = {module_name(p): imports(p) for p in sorted(PACKAGE.rglob("*.py"))}
    lines = [
        "# Architecture",
        "",
        "<!-- Generated by docs/architecture_graph.py from the package's imports; do not edit. -->",
        "",
        "Data flows one way: the model and controllers feed the simulation and the linear",
        "models, studies run them, results go to files, figures and reports are drawn",
        "from them, and the `vfm` command parses arguments and prints. Each stage is a",
        "subpackage; a module imports only its own stage and the stages below",
        "(`tests/test_architecture.py` refuses an upward import or a cycle, but for the",
        "imports inside a function listed below as departures on purpose).",
        "`vfm_analysis/__init__.py` is the public face.",
        "",
        "## Stages, bottom to top",
        "",
        "| stage | holds | imports stages |",
        "|---|---|---|",
    ]
    order = list(STAGES)
    for stage, what in STAGES.items():
        below = sorted({stage_of(t) for s, ts in edges.items() if stage_of(s) == stage for t in ts
                        if (s, t) not in LAZY_UPWARD} - {stage, "(face)"}, key=order.index)
        lines.append(f"| `{stage}` | {what} | {', '.join(f'`{b}`' for b in below) or '-'} |")
    lines += ["", f"The order, bottom to top: {' -> '.join(STAGES)} (the order `tests/test_architecture.py` "
              "checks, read from this table).", ""]
    lines += ["## Where the code departs from the design", ""]
    lines += [f"- **{what}**: {why}" for what, why in DEPARTURES]
    lines += ["", "## Import graph (module: the package modules it imports)", "", "```text"]
    for module, targets in edges.items():
        shown = sorted(t for t in targets if t != "vfm_analysis._version")
        lines.append(f"{module}" + (f" -> {', '.join(shown)}" if shown else ""))
    lines += ["```", ""]
    return "\n".join(lines)


def main() -> None:
    PAGE.write_text(render(), encoding="utf-8")


if __name__ == "__main__":
    main()
