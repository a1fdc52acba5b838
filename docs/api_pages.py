"""Write the API reference pages ``docs/api/*.rst`` from the modules' ``__all__``.

Run ``python docs/api_pages.py`` after adding a public name; ``tests/test_docs.py``
fails while a public name is missing from the pages. Each page documents the
modules of one stage with autodoc (``automodule`` with ``:members:``, which
follows ``__all__``) and lists every public name in an autosummary table.
"""

from __future__ import annotations

import ast
import importlib
import importlib.util
from pathlib import Path

#: ``{page: (title, intro)}``: the stages of the package, bottom to top. Each page documents every
#: module of its stage that has an ``__all__`` (found by :func:`stage_modules`), so a new module
#: cannot be left out.
STAGE_PAGES = {
    "model": ("Model: parameters, physics, finite differences",
              "Parameters and TOML files, the clamped link's frequency equation and the FD scheme."),
    "controllers": ("Controllers", "The controller interface, the paper's three laws as objects, "
                    "python-control systems and plain functions as controllers, and the packed constants "
                    "of the compiled kernel."),
    "simulation": ("Simulation", "One run of the nonlinear FD model (:func:`~vfm_analysis.simulation.simulate."
                   "simulate`, returning a :class:`~vfm_analysis.simulation.result.SimulationResult`), the plant "
                   "as a python-control system (:func:`~vfm_analysis.simulation.plant.plant_system`), then the "
                   "internals: the stability bound, the implicit integrator, the generic path of user "
                   "controllers, observables and settling times."),
    "linear": ("Linear models", "Linearised FD and truncated-modal models as python-control systems, "
               "eigenvalues, frequency responses, convergence."),
    "spillover": ("Spillover", "Truth models, truncation designs (modal and balanced), the paper's "
                  "realisations, critical damping, convergence and the study's verdicts."),
    "results": ("Result files", "``result.npz``, ``summary.json``, ``params.toml``, manifests and atomic, "
                "strict-JSON writes."),
    "studies": ("Sweeps and Monte Carlo studies",
                "Sweep specs, execution (serial or Dask) and tables."),
    "plotting": ("Plotting", "Every figure of the package: ``*_plot``-style functions take ``ax=None`` "
                 "(or ``fig=None``) and return what they drew."),
}


#: ``{page: modules}``: the modules a reader of the page wants first (the stage's entry points), in
#: this order; the page's other modules (helpers, compiled internals) follow alphabetically.
LEADING_MODULES = {
    "model": ("params",),
    "controllers": ("base", "paper", "statespace", "callable"),
    "simulation": ("simulate", "result", "plant"),
    "linear": ("models", "analysis"),
    "spillover": ("study", "verdicts"),
    "results": ("files",),
    "studies": ("sweep", "sweep.execution", "sweep.parsing", "sweep.spec", "sweep.table", "sweep.stored"),
}


def stage_modules(stage: str) -> list[str]:
    """The modules of ``vfm_analysis.<stage>`` that declare a public API (``__all__``).

    A subpackage of the stage (``studies.sweep``) is listed with its modules: the package for the
    API it exports, its modules for the rest. Private modules (``_name``) are left out. Those of
    :data:`LEADING_MODULES` first, in its order, then the others sorted by name.
    """
    import pkgutil

    package = importlib.import_module(f"vfm_analysis.{stage}")
    found = []
    for info in sorted(pkgutil.walk_packages(package.__path__, f"{package.__name__}."), key=lambda i: i.name):
        if any(part.startswith("_") for part in info.name.split(".")):
            continue
        if getattr(importlib.import_module(info.name), "__all__", None):
            found.append(info.name)
    lead = [f"{package.__name__}.{m}" for m in LEADING_MODULES.get(stage, ())]
    return [m for m in lead if m in found] + [m for m in found if m not in lead]


class _Pages(dict):
    """``{page: (title, intro, modules)}``, the modules looked up when asked for."""

    def __getitem__(self, name):
        title, intro = STAGE_PAGES[name]
        return title, intro, stage_modules(name)

    def __iter__(self):
        return iter(STAGE_PAGES)

    def __len__(self):
        return len(STAGE_PAGES)

    def __contains__(self, name):
        return name in STAGE_PAGES

    def items(self):
        return [(name, self[name]) for name in self]


PAGES = _Pages()


def _defined(module: str) -> set[str]:
    """Names bound at the top level of a module's source by a def, class or assignment (not an import)."""
    spec = importlib.util.find_spec(module)
    tree = ast.parse(Path(spec.origin).read_text(encoding="utf-8"))
    names = set()
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            for target in node.targets if isinstance(node, ast.Assign) else [node.target]:
                names |= {n.id for n in ast.walk(target) if isinstance(n, ast.Name)}
    return names


def _is_subpackage(module: str) -> bool:
    """A package below a stage (``vfm_analysis.studies.sweep``), which documents the API it exports."""
    return module.count(".") >= 2 and hasattr(importlib.import_module(module), "__path__")


def public_names(module: str) -> list[str]:
    """The names documented under ``module``.

    A module's ``__all__`` minus what it imports from elsewhere and minus what the subpackage it
    belongs to exports (documented there, under the name users import, as scipy's subpackages do); a
    subpackage's whole ``__all__``.
    """
    mod = importlib.import_module(module)
    names = list(getattr(mod, "__all__", ()))
    if _is_subpackage(module):
        return names
    defined = _defined(module)
    parent = module.rpartition(".")[0]
    exported = set(getattr(importlib.import_module(parent), "__all__", ())) if _is_subpackage(parent) else set()
    return [name for name in names if name in defined and name not in exported]


def reexported(module: str) -> list[str]:
    """Names of ``__all__`` imported from another module (documented there)."""
    mod = importlib.import_module(module)
    return [n for n in getattr(mod, "__all__", ()) if n not in public_names(module)]


def page(name: str) -> str:
    title, intro, modules = PAGES[name]
    lines = [title, "=" * len(title), "", intro, ""]
    for module in modules:
        lines += [f"``{module}``", "-" * (len(module) + 4), "", f".. automodule:: {module}",
                  "   :members:"]
        skip = reexported(module)
        if skip:
            lines.append(f"   :exclude-members: {', '.join(skip)}")
        names = public_names(module)
        if names:
            lines += ["", f".. currentmodule:: {module}", "", ".. autosummary::", ""]
            lines += [f"   {n}" for n in names]
        lines.append("")
    return "\n".join(lines)


def main() -> None:
    here = Path(__file__).resolve().parent / "api"
    here.mkdir(exist_ok=True)
    for name in PAGES:
        (here / f"{name}.rst").write_text(page(name), encoding="utf-8")


if __name__ == "__main__":
    main()
