"""``vfm simulate``, ``vfm params`` and ``vfm figures``.

Argument parsing and printing only: the numerics are in
:mod:`vfm_analysis.simulate`, the files in :mod:`vfm_analysis.io`, the
figures in :mod:`vfm_analysis.figures`.

Exit codes: 0 a completed run; 2 a bad input (one line on stderr, nothing
written); 3 a run that stopped early (funnel breach, divergence, Ctrl-C),
whose partial result is still saved.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from .. import io
from ..params import Params, load, paper, to_toml
from ..simulate import simulate

__all__ = ["register", "EXIT_STOPPED", "CASE_CHOICES"]

#: Exit code of a run that did not complete (its partial result is saved).
EXIT_STOPPED = 3

CASE_CHOICES = ("open", "pid", "proposed")

_NUMERICS_OPTIONS = (("intervals", "--intervals"), ("dt", "--dt"), ("t_end", "--t-end"),
                     ("sample_rate", "--sample-rate"))


def register(subparsers) -> None:
    """Add ``simulate``, ``params`` and ``figures`` to the ``vfm`` parser."""
    p = subparsers.add_parser(
        "simulate", help="simulate one case and save result.npz, summary.json, params.toml",
        description="Simulate the nonlinear FD model under one of the paper's cases and save the result "
                    "directory atomically. Exit 0 when the run completes, 3 when it stops early "
                    "(funnel breach, divergence, interrupt; the partial result is saved), 2 on bad input.",
    )
    p.add_argument("--case", required=True, choices=CASE_CHOICES,
                   help="open (Case 1), pid (Case 2) or proposed (Case 3)")
    p.add_argument("--config", type=Path, metavar="FILE", help="parameter file (TOML; see `vfm params`)")
    p.add_argument("--intervals", type=int, metavar="N", help="intervals on the link (overrides [numerics])")
    p.add_argument("--dt", type=float, metavar="S", help="time step [s] (overrides [numerics])")
    p.add_argument("--t-end", type=float, metavar="S", help="simulated time [s] (overrides [numerics])")
    p.add_argument("--sample-rate", type=float, metavar="HZ", help="output rate [Hz] (overrides [numerics])")
    p.add_argument("--out", required=True, type=Path, metavar="DIR", help="result directory to create")
    p.add_argument("--plot", action="store_true", help="also draw the paper's figures of this case into DIR")
    p.add_argument("--force", action="store_true", help="replace an existing result directory")
    p.set_defaults(func=run_simulate)

    p = subparsers.add_parser("params", help="print the paper's parameters as TOML",
                              description="Print (or write) the default parameter set, the paper's, as TOML.")
    p.add_argument("--out", type=Path, metavar="FILE", help="write to FILE instead of stdout")
    p.add_argument("--force", action="store_true", help="replace an existing FILE")
    p.set_defaults(func=run_params)

    p = subparsers.add_parser(
        "figures", help="run the three cases and draw the paper's Figs. 3-18",
        description="Simulate Cases 1-3 and draw fig03.png ... fig18.png (the paper's Figs. 3-18) into DIR, "
                    "written atomically, with figures.json listing them.",
    )
    p.add_argument("--out", required=True, type=Path, metavar="DIR", help="directory to create")
    p.add_argument("--config", type=Path, metavar="FILE", help="parameter file (default: the paper's)")
    p.add_argument("--force", action="store_true", help="replace an existing figure directory")
    p.set_defaults(func=run_figures)


def _command_line(args, name: str, options) -> list[str]:
    """The canonical command line equivalent to the parsed arguments."""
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
    return params.replace(numerics=overrides) if overrides else params


def run_simulate(args) -> int:
    """``vfm simulate``: returns 0, or 3 for a run that stopped early."""
    params = run_params_from(args)
    out = io.check_destination(args.out, force=args.force)
    result = simulate(args.case, params)
    argv = _command_line(args, "simulate", [("case", "--case"), ("config", "--config"), *_NUMERICS_OPTIONS,
                                            ("out", "--out"), ("plot", "--plot"), ("force", "--force")])
    with io.atomic_directory(out, force=args.force) as tmp:
        io.write_result_files(result, tmp, argv=argv)
        if args.plot:
            from ..figures import write_figures

            write_figures({result.case: result}, tmp)
    if result.status != "completed":
        print(f"vfm: run stopped, status {result.status} at t = {result.stop_time:.6g} s: {result.message}; "
              f"result in {out}", file=sys.stderr)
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
    from ..figures import CAPTIONS, write_figures

    params = load(args.config) if args.config is not None else paper()
    out = io.check_destination(args.out, force=args.force, marker="figures.json")
    results = {case: simulate(case, params) for case in CASE_CHOICES}
    from .. import __version__

    with io.atomic_directory(out, force=args.force, marker="figures.json") as tmp:
        paths = write_figures(results, tmp)
        manifest = {
            "version": __version__,
            "argv": _command_line(args, "figures", [("out", "--out"), ("config", "--config"), ("force", "--force")]),
            "figures": {p.name: CAPTIONS[int(p.stem[3:])] for p in paths},
            "runs": {case: {"status": r.status, "message": r.message} for case, r in results.items()},
        }
        (tmp / "figures.json").write_text(json.dumps(manifest, indent=2) + "\n", encoding="utf-8")
    stopped = [r for r in results.values() if r.status != "completed"]
    if stopped:
        first = stopped[0]
        print(f"vfm: {first.case} run {first.status} at t = {first.stop_time:.6g} s; figures show the partial "
              f"result, in {out}", file=sys.stderr)
        return EXIT_STOPPED
    print(f"wrote {len(paths)} figures to {out}")
    return 0
