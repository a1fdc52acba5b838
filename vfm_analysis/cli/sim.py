"""``vfm simulate``, ``vfm params`` and ``vfm figures``.

Argument parsing and printing only: the numerics are in
:mod:`vfm_analysis.simulation.simulate`, the files in :mod:`vfm_analysis.results.files`, the
figures in :mod:`vfm_analysis.plotting.paper`.

Exit codes: 0 a completed run; 2 a bad input (one line on stderr, nothing
written), including a run that could never finish or fit in memory
(:func:`check_run`, before it starts); 3 a run that stopped early (funnel
breach, divergence, Ctrl-C during the time loop), whose partial result is
still saved with its status and stop time. Ctrl-C at any other moment
(start-up, while the result is assembled or written) leaves nothing behind
and exits with 130.

``summary.json`` records the literal command line (``argv``) and the working
directory it ran in (``cwd``); ``params.toml`` reproduces the run bit for bit
with ``vfm simulate --case CASE --config DIR/params.toml``.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import numpy as np

from vfm_analysis.results import files as io
from vfm_analysis.model.params import Params, load, paper, to_toml
from vfm_analysis.simulation.simulate import MAX_STEPS, simulate
from vfm_analysis.simulation.simulate import check_feasible as check_run

__all__ = ["register", "EXIT_STOPPED", "CASE_CHOICES", "MAX_STEPS", "check_run", "nonfinite_arrays",
           "PLOTTED_ARRAYS"]

#: Exit code of a run that did not complete (its partial result is saved).
EXIT_STOPPED = 3

CASE_CHOICES = ("open", "pid", "proposed")


#: The arrays the paper's figures draw (energy and V are not drawn; V is NaN outside a funnel by definition).
PLOTTED_ARRAYS = tuple(name for name in io.RESULT_ARRAYS if name not in ("energy", "lyapunov"))

_NUMERICS_OPTIONS = (("intervals", "--intervals"), ("dt", "--dt"), ("t_end", "--t-end"),
                     ("sample_rate", "--sample-rate"))


def register(subparsers) -> None:
    """Add ``simulate``, ``params`` and ``figures`` to the ``vfm`` parser."""
    p = subparsers.add_parser(
        "simulate", help="simulate one case and save result.npz, summary.json, params.toml",
        description="Simulate the nonlinear FD model under one of the paper's cases and save the result "
                    "directory atomically. Exit 0 when the run completes, 3 when it stops early "
                    "(funnel breach, divergence, Ctrl-C; the partial result is saved with its status and "
                    "stop time), 2 on bad input, 130 for Ctrl-C before the time loop (nothing saved).",
    )
    p.add_argument("--case", required=True, choices=CASE_CHOICES,
                   help="open (Case 1), pid (Case 2) or proposed (Case 3)")
    p.add_argument("--config", type=Path, metavar="FILE", help="parameter file (TOML; see `vfm params`)")
    p.add_argument("--intervals", type=int, metavar="N", help="intervals on the link (overrides [numerics])")
    p.add_argument("--dt", type=float, metavar="S", help="time step [s] (overrides [numerics])")
    p.add_argument("--t-end", type=float, metavar="S", help="simulated time [s] (overrides [numerics])")
    p.add_argument("--sample-rate", type=float, metavar="HZ", help="output rate [Hz] (overrides [numerics])")
    p.add_argument("--integrator", choices=("rk4", "implicit", "auto"), default=None,
                   help="rk4 (default; step bounded ~dx^2), implicit (implicit midpoint, second order, no "
                        "step bound, default step 2e-4 s) or auto (the cheaper for the step and N)")
    p.add_argument("--out", required=True, type=Path, metavar="DIR", help="result directory to create")
    p.add_argument("--plot", action="store_true", help="also draw the paper's figures of this case into DIR")
    p.add_argument("--force", action="store_true", help="replace an existing result directory")
    bar = p.add_mutually_exclusive_group()
    bar.add_argument("--progress", dest="progress", action="store_const", const=True, default=None,
                     help="always show a progress bar on stderr (default: for runs expected to take > 2 s)")
    bar.add_argument("--no-progress", dest="progress", action="store_const", const=False,
                     help="never show a progress bar")
    p.set_defaults(func=run_simulate)

    p = subparsers.add_parser("params", help="print the paper's parameters as TOML",
                              description="Print (or write) the default parameter set, the paper's, as TOML.")
    p.add_argument("--out", type=Path, metavar="FILE", help="write to FILE instead of stdout")
    p.add_argument("--force", action="store_true", help="replace an existing FILE")
    p.set_defaults(func=run_params)

    p = subparsers.add_parser(
        "figures", help="run the three cases and draw the paper's Figs. 3-18",
        description="Simulate Cases 1-3 and draw fig03.png ... fig18.png (the paper's Figs. 3-18) into DIR, "
                    "written atomically, with figures.json listing them. Ctrl-C stops the simulations; "
                    "the figures of what was computed are still drawn (exit 3).",
    )
    p.add_argument("--out", required=True, type=Path, metavar="DIR", help="directory to create")
    p.add_argument("--config", type=Path, metavar="FILE", help="parameter file (default: the paper's)")
    p.add_argument("--force", action="store_true", help="replace an existing figure directory")
    p.set_defaults(func=run_figures)


def _command_line(args, name: str, options) -> list[str]:
    """The command line: the literal one the dispatcher passes, else one equivalent to the parsed arguments."""
    literal = getattr(args, "command_line", None)
    if literal is not None:
        return list(literal)
    argv = ["vfm", name]
    for dest, flag in options:
        value = getattr(args, dest, None)
        if value is None or value is False:
            continue
        argv.append(flag)
        if value is not True:
            argv.append(repr(value) if isinstance(value, float) else str(value))
    return argv


def run_params_from(args) -> Params:
    """The parameters of a run: the config (or the paper's) with command-line numerics applied."""
    params = load(args.config) if args.config is not None else paper()
    overrides = {key: getattr(args, key) for key, _ in _NUMERICS_OPTIONS if getattr(args, key, None) is not None}
    try:
        return params.replace(numerics=overrides) if overrides else params
    except ValueError as exc:  # name the option, not only the TOML key it sets
        given = [(key, flag) for key, flag in _NUMERICS_OPTIONS if key in overrides]
        named = [flag for key, flag in given if f"numerics.{key}" in str(exc)]
        raise ValueError(f"{exc} (from {', '.join(named or [flag for _, flag in given])})") from None


def nonfinite_arrays(result) -> list[str]:
    """Names of the plotted arrays of a result that hold NaN or infinity (figures would show gaps)."""
    arrays = result.arrays()
    return [name for name in PLOTTED_ARRAYS if not np.all(np.isfinite(arrays[name]))]


def run_simulate(args) -> int:
    """``vfm simulate``: returns 0, or 3 for a run that stopped early (or whose figures were not drawn)."""
    params = run_params_from(args)
    out = io.check_destination(args.out, force=args.force)
    integrator = getattr(args, "integrator", None) or "rk4"
    check_run(params, integrator=integrator)
    result = simulate(args.case, params, progress=getattr(args, "progress", None), integrator=integrator)
    argv = _command_line(args, "simulate", [("case", "--case"), ("config", "--config"), *_NUMERICS_OPTIONS,
                                            ("integrator", "--integrator"), ("out", "--out"), ("plot", "--plot"),
                                            ("force", "--force")])
    bad = nonfinite_arrays(result) if args.plot else []
    with io.atomic_directory(out, force=args.force) as tmp:
        io.write_result_files(result, tmp, argv=argv)
        if args.plot and not bad:
            from vfm_analysis.plotting.paper import write_figures

            write_figures({result.case: result}, tmp)
    note = f"; figures not drawn: non-finite values in {', '.join(bad)}" if bad else ""
    if result.status != "completed":
        print(f"vfm: run stopped, status {result.status} at t = {result.stop_time:.6g} s: {result.message}; "
              f"result in {out}{note}", file=sys.stderr)
        return EXIT_STOPPED
    if bad:
        print(f"vfm: {result.case}: {result.message}, saved to {out}{note}", file=sys.stderr)
        return EXIT_STOPPED
    print(f"{result.case}: {result.message}, {result.wall_s:.2f} s wall ({result.steps_per_second:.3g} steps/s); "
          f"saved to {out}")
    return 0


def run_params(args) -> int:
    """``vfm params``: the paper's parameters as TOML on stdout or in a file."""
    text = to_toml(paper())
    if args.out is None:
        sys.stdout.write(text)
    else:
        io.write_text_atomic(args.out, text, force=args.force)
        print(f"wrote {args.out}")
    return 0


def run_figures(args) -> int:
    """``vfm figures``: simulate the three cases and draw Figs. 3-18; 3 if a run stopped early."""
    from vfm_analysis.plotting.paper import CAPTIONS, write_figures

    params = load(args.config) if args.config is not None else paper()
    out = io.check_destination(args.out, force=args.force, marker="figures.json")
    check_run(params)
    results = {}
    for case in CASE_CHOICES:
        results[case] = simulate(case, params)
        if results[case].status == "interrupted":  # Ctrl-C stops everything; what was computed is drawn
            break
    not_run = [case for case in CASE_CHOICES if case not in results]
    for case, r in results.items():
        bad = nonfinite_arrays(r)
        if bad:
            raise ValueError(f"figures not drawn: the {case} run has non-finite values in {', '.join(bad)}")
    from vfm_analysis._version import __version__

    with io.atomic_directory(out, force=args.force, marker="figures.json") as tmp:
        paths = write_figures(results, tmp)
        manifest = {
            "version": __version__,
            "argv": _command_line(args, "figures", [("out", "--out"), ("config", "--config"), ("force", "--force")]),
            "cwd": os.getcwd(),
            "figures": {p.name: CAPTIONS[int(p.stem[3:])] for p in paths},
            "runs": {case: {"status": r.status, "message": r.message, "stop_time": r.stop_time}
                     for case, r in results.items()},
            "not_run": not_run,
        }
        (tmp / "figures.json").write_text(json.dumps(manifest, indent=2) + "\n", encoding="utf-8")
    stopped = [r for r in results.values() if r.status != "completed"]
    if stopped:
        first = stopped[0]
        skipped = f"; not run: {', '.join(not_run)}" if not_run else ""
        print(f"vfm: {first.case} run {first.status} at t = {first.stop_time:.6g} s; figures show the partial "
              f"result{skipped}, in {out}", file=sys.stderr)
        return EXIT_STOPPED
    print(f"wrote {len(paths)} figures to {out}")
    return 0
