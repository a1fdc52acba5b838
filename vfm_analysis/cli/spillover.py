"""``vfm spillover``: truncation designs against the paper's control, with numbers."""

from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["register", "run_spillover", "check_computable"]


def _int_list(text: str) -> tuple[int, ...]:
    try:
        values = tuple(int(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise ValueError(f"expected a comma-separated list of integers, got {text!r}") from None
    if not values or any(v < 1 for v in values):
        raise ValueError(f"expected positive integers, got {text!r}")
    return values


def _float_list(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise ValueError(f"expected a comma-separated list of numbers, got {text!r}") from None
    if not values or any(not v > 0 for v in values):
        raise ValueError(f"expected positive numbers, got {text!r}")
    return values


def check_computable(p, paper_intervals, sample_rates) -> None:
    """Refuse, before the study, parameters for which its sampled loops cannot be computed.

    The sampled closed loops (the one-period map of the held voltage) overflow for an absurd gain
    or constant; the study found that only after minutes of the other evaluations. Each requested
    sample rate is tried once on the smallest requested grid (milliseconds).
    """
    from vfm_analysis.spillover.models import paper_sampled

    n = min(paper_intervals)
    for rate in sample_rates:
        try:
            paper_sampled(intervals=n, sample_rate=rate, params=p)
        except (ArithmeticError, ValueError) as exc:  # LinAlgError is a ValueError
            raise ValueError(f"the paper's control sampled at {rate:g} Hz cannot be computed for these parameters "
                             f"(N = {n}: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}); check the "
                             f"[proposed] gains and the [plant] constants of the config; nothing was computed"
                             ) from None


def register(subparsers) -> None:
    """Add ``spillover`` to the ``vfm`` parser."""
    from vfm_analysis.spillover.settings import DEFAULTS

    p = subparsers.add_parser(
        "spillover", help="control/observation spillover: truncation designs vs the paper's control",
        description="Designs on n-mode truncations (LQR+Kalman, modal PD) and the paper's control (as modelled; "
                    "(26) as printed and from the free end, distributed and on P patches; a collocated patch law; "
                    "sampled) evaluated on a large FD truth, each with its critical structural damping (eta, zeta) "
                    "and its convergence in N; the truth's own damping is [plant] eta, zeta of --config. Writes "
                    "spillover.json, spillover.csv and figures to DIR.")
    p.add_argument("--intervals", type=int, default=DEFAULTS["intervals"], metavar="N",
                   help=f"FD truth intervals (default {DEFAULTS['intervals']})")
    p.add_argument("--modes", default=",".join(map(str, DEFAULTS["modes"])), metavar="LIST",
                   help="design orders n (default 1,2,3,4,6)")
    p.add_argument("--patches", default=",".join(map(str, DEFAULTS["patches"])), metavar="LIST",
                   help="piezo patch counts P, each dividing N (default 1,2,4,8)")
    p.add_argument("--paper-intervals", default=",".join(map(str, DEFAULTS["paper_intervals"])), metavar="LIST",
                   help="N for the paper's control on the FD truth (default 10,20,40,80,160)")
    p.add_argument("--convergence-intervals", default=",".join(map(str, DEFAULTS["convergence_intervals"])),
                   metavar="LIST", help="FD grids on which every rate and critical damping is recomputed "
                                        "(default 80,160,320; 'none' skips the convergence study)")
    p.add_argument("--sample-rates", default=",".join(f"{r:g}" for r in DEFAULTS["sample_rates"]),
                   metavar="LIST", help="sampling rates [Hz] of the backward-difference implementation "
                                       "(default %(default)s)")
    p.add_argument("--comparator-modes", default=",".join(map(str, DEFAULTS["comparator_modes"])), metavar="LIST",
                   help="orders of the comparators (LQG with roll-off, collocated tip rate feedback), each below "
                        "--modal-truth (default %(default)s; 'none' for none)")
    p.add_argument("--modal-truth", type=int, default=DEFAULTS["modal_truth_modes"], metavar="n",
                   help="modes of the modal truth (default 20)")
    p.add_argument("--sim-intervals", type=int, default=DEFAULTS["sim_intervals"], metavar="N",
                   help="N of the nonlinear simulations (default 20)")
    p.add_argument("--no-simulate", action="store_true", help="skip the nonlinear simulations")
    p.add_argument("--config", type=Path, metavar="FILE", help="parameter file (TOML)")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output directory")
    p.add_argument("--force", action="store_true", help="replace an existing output directory")
    p.add_argument("--json", action="store_true", help="print the JSON summary on stdout")
    p.add_argument("--workers", type=int, default=None, metavar="K",
                   help="processes sharing the loops (default: this machine's cores; the results do not depend "
                        "on it)")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="progress on stderr (default: a bar on a terminal, a line every few seconds otherwise)")
    p.set_defaults(func=run_spillover)


def run_spillover(args) -> int:
    from vfm_analysis.model import params
    from vfm_analysis.reporting.spillover import write_outputs
    from vfm_analysis.results import files
    from vfm_analysis.spillover.settings import check_sampled_scale
    from vfm_analysis.spillover.study import run

    p = params.load(args.config) if args.config else params.paper()
    if args.intervals < 4:
        raise ValueError(f"--intervals must be at least 4, got {args.intervals}")
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers must be at least 1, got {args.workers}")
    out = files.check_destination(args.out, force=args.force, marker="spillover.json")  # resolved: checked = written
    paper_intervals, sample_rates = _int_list(args.paper_intervals), _float_list(args.sample_rates)
    convergence_intervals = (() if args.convergence_intervals.strip().lower() == "none"
                             else _int_list(args.convergence_intervals))
    # The finest grid of the sampled loops (the main one and the convergence grids) first, by a closed form
    # (no matrix), then one sampled loop on the smallest grid.
    check_sampled_scale(p.plant, (args.intervals, *convergence_intervals), sample_rates)
    check_computable(p, paper_intervals, sample_rates)
    study = run(p, intervals=args.intervals, modes=_int_list(args.modes), patches=_int_list(args.patches),
                paper_intervals=paper_intervals, sample_rates=sample_rates,
                convergence_intervals=convergence_intervals,
                comparator_modes=(() if args.comparator_modes.strip().lower() == "none"
                                  else _int_list(args.comparator_modes)),
                modal_truth_modes=args.modal_truth, sim_intervals=args.sim_intervals,
                simulate=not args.no_simulate, progress=True if args.progress is None else args.progress,
                workers=args.workers)
    with files.atomic_directory(out, force=args.force, marker="spillover.json") as tmp:
        write_outputs(study, tmp)
    if args.json:
        from vfm_analysis.results.strict import dumps

        print(dumps(study.as_dict()))  # strict JSON: a non-finite number is null
    else:
        print(f"spillover: {len(study.designs) + len(study.paper)} evaluations written to {args.out}")
    return 0
