"""``vfm hardware``: the hardware study of Cases 2 and 3 (vfm_analysis.studies.hardware.hardware_study)."""

from __future__ import annotations

from pathlib import Path

__all__ = ["register", "run_hardware"]


def register(subparsers) -> None:
    """Add ``hardware`` to the ``vfm`` parser."""
    p = subparsers.add_parser(
        "hardware", help="what the laws ask of hardware: least actuator authority, the damping a delayed voltage "
                         "needs, model-error ranges, margins (the study of reports/hardware.md)",
        description="For Case 2 (pid) and Case 3 (proposed): the smallest limit of each actuator (the others "
                    "unlimited) and the smallest factor of all four peak demands together for which the 4 s run "
                    "completes with every funnel held, by bisection, on N and on 2N as a check; the critical "
                    "structural damping against the voltage's delay; the ranges of the law's model errors that stay "
                    "stable and keep the funnels; the stability margins on two grids. The study of "
                    "reports/hardware.md (a few tens of seconds). Writes hardware.json to DIR.")
    p.add_argument("--out", required=True, type=Path, metavar="DIR", help="output folder")
    p.add_argument("--intervals", type=int, default=10, metavar="N", help="FD intervals (default 10; check on 2N)")
    p.add_argument("--config", type=Path, metavar="FILE", help="parameter file (TOML; see `vfm params`)")
    p.add_argument("--json", action="store_true", help="also print the JSON on stdout")
    p.add_argument("--force", action="store_true", help="replace an existing output folder")
    p.set_defaults(func=run_hardware)


def run_hardware(args) -> int:
    """Run the hardware study and write hardware.json."""
    from vfm_analysis.cli.margins import checked_intervals
    from vfm_analysis.model.params import load, paper
    from vfm_analysis.results import files, strict
    from vfm_analysis.spillover.critical import single_threaded_blas
    from vfm_analysis.studies.hardware import hardware_study

    n = checked_intervals(args.intervals)
    out = files.check_destination(args.out, force=args.force, marker="hardware.json")  # resolved: checked = written
    params = paper() if args.config is None else load(args.config)
    with single_threaded_blas():  # many small dense eigenproblems: threads only contend
        data = hardware_study(params, settings={"intervals": n})  # the report's study (reports/hardware.md)
    text = strict.json_text(data, digits=None)
    with files.atomic_directory(out, force=args.force, marker="hardware.json") as tmp:
        (tmp / "hardware.json").write_text(text, encoding="utf-8")
    if args.json:
        print(text, end="")
    else:
        print(f"wrote {args.out / 'hardware.json'}")
    return 0
