"""``vfm margins``: gain, phase, disk and delay margins of the linearised Case 2 or Case 3 loop."""

from __future__ import annotations

from pathlib import Path

__all__ = ["register", "run_margins", "checked_intervals"]


def checked_intervals(n) -> int:
    """``--intervals`` as given, or a ValueError naming it (an integer of at least 4; vfm margins, vfm hardware)."""
    if isinstance(n, bool) or not isinstance(n, int) or n < 4:
        raise ValueError(f"--intervals must be an integer of at least 4, got {n!r}")
    return n


def register(subparsers) -> None:
    """Add ``margins`` to the ``vfm`` parser."""
    p = subparsers.add_parser(
        "margins", help="stability margins (gain, phase, disk, delay) of the linearised pid or proposed loop",
        description="Loop-at-a-time gain, phase and disk margins at tau, u_m and u_L, the multiloop disk margin "
                    "of the three, and the delay margin (the smallest destabilising delay) of each point actuator "
                    "and of the piezo voltage, for the linearised loop on the FD model (vfm_analysis.linear.margins).")
    p.add_argument("--case", required=True, choices=("pid", "proposed"), help="Case 2 (pid) or Case 3 (proposed)")
    p.add_argument("--intervals", type=int, default=20, metavar="N", help="FD intervals (default 20)")
    p.add_argument("--config", type=Path, metavar="FILE", help="parameter file (TOML; see `vfm params`)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    p.set_defaults(func=run_margins)


def run_margins(args) -> int:
    """Print the margins of one loop."""
    from vfm_analysis.linear.margins import margins
    from vfm_analysis.model.params import load, paper
    from vfm_analysis.results import strict
    from vfm_analysis.spillover.critical import single_threaded_blas

    n = checked_intervals(args.intervals)
    params = paper() if args.config is None else load(args.config)
    with single_threaded_blas():  # many small dense eigenproblems: threads only contend (see there)
        m = margins(args.case, params, n)
    data = m.as_dict()
    if args.json:
        print(strict.dumps(data))
        return 0

    def show(x, unit=""):
        return "none (unbounded)" if x is None else f"{x:.6g}{unit}"

    print(f"# {args.case}, linearised on the FD model, N = {n}")
    for name, d in data["inputs"].items():
        parts = [f"{key} = {show(value)}" for key, value in d.items()]
        print(f"{name}: " + ", ".join(parts))
    print(f"multiloop disk margin (tau, u_m, u_L) = {show(data['multiloop_disk_margin'])}")
    return 0
