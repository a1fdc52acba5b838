"""``vfm eig``, ``vfm bode`` and ``vfm convergence``: the linear models on the command line.

Argument parsing, printing and file writing only; the numbers come from
:mod:`vfm_analysis.linear.analysis`, the figures from :mod:`vfm_analysis.plotting`.
Bad input exits with 2 and one line on stderr, before anything is written;
files are written through temporary siblings, so none is ever half-written.
"""

from __future__ import annotations

import sys
from pathlib import Path

__all__ = ["register", "parse_int_list", "parse_models"]

CASE_CHOICES = ("clamped", "plant", "pid", "proposed")
#: Largest FD grid of the dense linear analyses (a dense eigenproblem of 2N+4 states: ~0.3 GB at N = 2000).
MAX_INTERVALS = 2000
#: Most frequencies of a Bode computation.
MAX_POINTS = 100_000


def register(subparsers) -> None:
    """Add ``eig``, ``bode`` and ``convergence`` to the ``vfm`` parser."""
    p = subparsers.add_parser(
        "eig", help="eigenvalues of a linear model (FD Jacobian or truncated modal)",
        description="Eigenvalues of the linear model of one configuration about (theta_d, r_d, w = 0), "
                    "sorted by modulus then imaginary part, with the spectral abscissa and, for "
                    "'clamped', the natural frequencies next to the frequency equation's.",
    )
    p.add_argument("--case", required=True, choices=CASE_CHOICES,
                   help="clamped (link alone), plant (open, gravity fed forward), pid (Case 2), proposed (Case 3)")
    p.add_argument("--model", default="fd", choices=("fd", "modal"), help="model family (default fd)")
    p.add_argument("--intervals", type=int, metavar="N", help="FD intervals (default: [numerics] of the config, 10)")
    p.add_argument("--modes", type=int, metavar="n", help="modal model: number of modes (default 10)")
    p.add_argument("--config", type=Path, metavar="FILE", help="parameter file (TOML; see `vfm params`)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    p.add_argument("--slowest", type=int, metavar="K",
                   help="only the K slowest eigenvalues: those of largest real part, by decreasing real part; "
                        "FD by sparse shift and invert at both ends of the spectrum, for large N")
    p.set_defaults(func=run_eig)

    p = subparsers.add_parser(
        "bode", help="Bode overlay of FD and modal frequency responses (PNG + CSV)",
        description="Frequency response from one input to one output for each model family asked, "
                    "overlaid in one Bode figure (PNG), and one CSV per model (omega in rad/s, "
                    "magnitude, phase in degrees). Files are named bode_<case>_<input>_<output>_N<N>_n<n>.png "
                    "and bode_<case>_<input>_<output>_<model>_<N or n>.csv (only the models asked); existing "
                    "files are replaced only with --force.",
    )
    p.add_argument("--case", required=True, choices=CASE_CHOICES, help="configuration")
    p.add_argument("--input", required=True, metavar="NAME", help="input signal, e.g. tau, u_m, u_L, theta_d")
    p.add_argument("--output", required=True, metavar="NAME", help="output signal: theta, r or w_L")
    p.add_argument("--model", default="fd,modal", metavar="LIST", help="fd, modal or fd,modal (default)")
    p.add_argument("--intervals", type=int, metavar="N", help="FD intervals (default: [numerics], 10)")
    p.add_argument("--modes", type=int, metavar="n", help="modal modes (default 10)")
    p.add_argument("--omega-min", type=float, default=0.1, metavar="W", help="lowest frequency [rad/s] (0.1)")
    p.add_argument("--omega-max", type=float, default=1e4, metavar="W", help="highest frequency [rad/s] (1e4)")
    p.add_argument("--points", type=int, default=1000, metavar="K", help="log-spaced frequencies (1000)")
    p.add_argument("--config", type=Path, metavar="FILE", help="parameter file (TOML)")
    p.add_argument("--out", required=True, type=Path, metavar="DIR", help="directory for the PNG and CSV files")
    p.add_argument("--force", action="store_true", help="replace existing files of the same names")
    p.set_defaults(func=run_bode)

    p = subparsers.add_parser(
        "convergence", help="eigenvalue convergence in N and n, modal-vs-FD response distance",
        description="For every configuration: the slowest eigenvalues against N (FD) and n (modal) with "
                    "the observed order of convergence, and the distance between the modal and FD "
                    "frequency responses as n grows. Writes CSV tables, PNG plots and convergence.json "
                    "into a new directory DIR (atomically).",
    )
    p.add_argument("--fd-sizes", default="10,20,40,80,160,320", metavar="LIST", help="N levels (default: %(default)s)")
    p.add_argument("--modal-sizes", default="2,4,8,16,32,64", metavar="LIST", help="n levels (default: %(default)s)")
    p.add_argument("--distance-modes", default="1,2,3,4,6,8,12,16,24,32", metavar="LIST",
                   help="n of the response distances; the FD reference is the largest N (default: %(default)s)")
    p.add_argument("--cases", default=",".join(CASE_CHOICES), metavar="LIST",
                   help="configurations to study (default: %(default)s)")
    p.add_argument("--count", type=int, default=4, metavar="K",
                   help="eigenvalues followed per configuration (default: %(default)s)")
    p.add_argument("--config", type=Path, metavar="FILE", help="parameter file (TOML; default: the paper's)")
    p.add_argument("--out", required=True, type=Path, metavar="DIR", help="directory to create")
    p.add_argument("--force", action="store_true", help="replace an existing DIR written by this command")
    bar = p.add_mutually_exclusive_group()
    bar.add_argument("--progress", dest="progress", action="store_const", const=True, default=None,
                     help="show a progress bar on stderr (default: when stderr is a terminal)")
    bar.add_argument("--no-progress", dest="progress", action="store_const", const=False,
                     help="no progress bar")
    p.set_defaults(func=run_convergence)


def _params(args):
    from vfm_analysis.model.params import load, paper

    return paper() if args.config is None else load(args.config)


def parse_int_list(text: str, option: str) -> tuple[int, ...]:
    """``"10,20,40"`` -> (10, 20, 40); a ValueError names the option.

    Examples
    --------
    >>> parse_int_list("10, 20,40", "--fd-sizes")
    (10, 20, 40)
    """
    try:
        values = tuple(int(v) for v in text.split(","))
    except ValueError:
        raise ValueError(f"{option} must be comma-separated integers, got {text!r}") from None
    if len(values) < 2 or any(b <= a for a, b in zip(values, values[1:])):
        raise ValueError(f"{option} must list at least two increasing integers, got {text!r}")
    return values


def parse_models(text: str) -> tuple[str, ...]:
    """``"fd,modal"`` -> ("fd", "modal"), refusing unknown or repeated names.

    Examples
    --------
    >>> parse_models("modal")
    ('modal',)
    """
    models = tuple(m.strip() for m in text.split(","))
    for m in models:
        if m not in ("fd", "modal"):
            raise ValueError(f"--model {text!r}: unknown model {m!r}; allowed: fd, modal, fd,modal")
    if len(set(models)) != len(models):
        raise ValueError(f"--model {text!r} repeats a model")
    return models


def _check_sizes(args, models) -> None:
    intervals = getattr(args, "intervals", None)
    if intervals is not None and intervals > MAX_INTERVALS and not getattr(args, "slowest", None):
        raise ValueError(f"--intervals must be at most {MAX_INTERVALS} for a dense analysis, got {intervals}")
    points = getattr(args, "points", None)
    if points is not None and points > MAX_POINTS:
        raise ValueError(f"--points must be at most {MAX_POINTS}, got {points}")
    if args.intervals is not None and "fd" not in models:
        raise ValueError(f"--intervals applies to the fd model only (got --model {','.join(models)})")
    if args.modes is not None and "modal" not in models:
        raise ValueError(f"--modes applies to the modal model only (got --model {','.join(models)})")


def _check_grid(args, params, models) -> None:
    """The FD grid actually analysed, ``--intervals`` or the config's ``[numerics] intervals``, within its bound.

    Checked after the config is read and before any matrix is built: a config
    must not bypass the bound that ``--intervals`` has (dense eigenvalues and
    responses at most :data:`MAX_INTERVALS`, the sparse ``--slowest`` at most
    :data:`vfm_analysis.linear.eigen.MAX_SPARSE_INTERVALS`).
    """
    from vfm_analysis.linear.eigen import MAX_SPARSE_INTERVALS

    if "fd" not in models:
        return
    sparse = getattr(args, "slowest", None) is not None
    bound = MAX_SPARSE_INTERVALS if sparse else MAX_INTERVALS
    kind = "for the sparse --slowest" if sparse else "for a dense analysis"
    if args.intervals is not None:
        if args.intervals > bound:
            raise ValueError(f"--intervals must be at most {bound} {kind}, got {args.intervals}")
        return
    n = params.numerics.intervals
    if n > bound:
        raise ValueError(f"[numerics] intervals = {n} of --config {args.config} must be at most {bound} {kind}; "
                         f"lower it, or pass --intervals N")


def run_eig(args) -> int:
    """Print the eigenvalues of one model."""
    from vfm_analysis.linear.analysis import eigen_summary

    _check_sizes(args, (args.model,))
    params = _params(args)
    _check_grid(args, params, (args.model,))
    if getattr(args, "slowest", None) is not None:
        return _run_slowest(args, params)
    s = eigen_summary(args.case, args.model, params, intervals=args.intervals, modes=args.modes)
    if args.json:
        from vfm_analysis.results.strict import clean

        data, nulls = clean(s.as_dict())
        if nulls:  # JSON has no NaN or infinity: null, and say why
            data["status"] = ("non-finite values (null) in " + ", ".join(nulls[:3]) + (" ..." if len(nulls) > 3 else "")
                              + ": the parameters overflow double precision in the linear model")
        from vfm_analysis.results import strict

        print(strict.dumps(data))
        return 0
    size = f"N = {s.intervals}" if s.model == "fd" else f"n = {s.modes}"
    print(f"# {s.case}, {s.model} model, {size}: {s.eigenvalues.size} eigenvalues [1/s], "
          f"sorted by modulus then imaginary part")
    print("# eigenvalue [1/s], damping ratio zeta = -Re/|lambda| (nan at 0), natural frequency |lambda| [rad/s]")
    for z, zeta, wn in zip(s.eigenvalues, s.damping_ratios, s.natural_frequencies):
        print(f"{z.real: .10e} {z.imag:+.10e}j  {zeta: .6f}  {wn:.10e}")
    print(f"# spectral abscissa: {s.spectral_abscissa:.10e} 1/s")
    if s.frequencies is not None:
        print("# natural frequencies [rad/s]: model, frequency equation, relative difference")
        for k, (w, ref) in enumerate(zip(s.frequencies, s.exact_frequencies), start=1):
            print(f"# omega_{k}: {w:.10g} {ref:.10g} {w / ref - 1:+.3e}")
    return 0


def _run_slowest(args, params) -> int:
    """``vfm eig --slowest K``: the K slowest eigenvalues, sparse for FD."""
    from vfm_analysis.linear.eigen import slowest_eigenvalues, slowest_from_dense

    if args.model == "fd":
        s = slowest_eigenvalues(args.case, params, intervals=args.intervals, count=args.slowest)
    else:
        s = slowest_from_dense(args.case, args.model, params, modes=args.modes, count=args.slowest)
    out = s.as_dict()
    if args.json:
        from vfm_analysis.results import strict

        print(strict.dumps(out))
        return 0
    size = f"N = {out['intervals']}" if out["model"] == "fd" else f"n = {out['modes']}"
    print(f"# {out['case']}, {out['model']} model, {size}: the {out['count']} slowest eigenvalues [1/s] "
          f"({out['order']})")
    for z in s.eigenvalues:
        print(f"{z.real: .10e} {z.imag:+.10e}j")
    print(f"# largest real part: {s.spectral_abscissa:.10e} 1/s")
    return 0


def _write_atomic(path: Path, write) -> None:
    """Call ``write(tmp_path)`` and move the file into place."""
    from vfm_analysis.results.files import atomic_file

    with atomic_file(path) as tmp:
        write(tmp)


def _prepare_dir(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} exists and is not a directory")


def bode_names(args, models, params) -> dict:
    """The files of ``vfm bode``: ``{"png": path, "fd": path, "modal": path}`` for the models asked."""
    from vfm_analysis.linear.models import DEFAULT_MODES

    sizes = {"fd": f"N{args.intervals if args.intervals is not None else params.numerics.intervals}",
             "modal": f"n{args.modes if args.modes is not None else DEFAULT_MODES}"}
    stem = f"bode_{args.case}_{_safe(args.input)}_{_safe(args.output)}"
    names = {"png": args.out / f"{stem}_{'_'.join(sizes[m] for m in models)}.png"}
    for m in models:
        names[m] = args.out / f"{stem}_{m}_{sizes[m]}.csv"
    return names


def _safe(name: str) -> str:
    return name.replace("[", "").replace("]", "")


def run_bode(args) -> int:
    """Compute the responses, then write the PNG and the CSV files."""
    from vfm_analysis.linear.analysis import bode_data, default_omega
    from vfm_analysis.results.files import check_files, write_files_atomic

    models = parse_models(args.model)
    _check_sizes(args, models)
    _prepare_dir(args.out)
    params = _params(args)
    _check_grid(args, params, models)
    omega = default_omega(args.points, args.omega_min, args.omega_max)
    names = bode_names(args, models, params)
    check_files(names.values(), force=getattr(args, "force", False))  # before computing
    responses = bode_data(args.case, models, input=args.input, output=args.output, params=params,
                          intervals=args.intervals, modes=args.modes, omega=omega)
    import matplotlib.pyplot as plt

    from vfm_analysis.plotting import bode

    drawn = bode(responses)
    fig = drawn.figure
    writers = {names["png"]: lambda p: fig.savefig(p, dpi=120, bbox_inches="tight", format="png",
                                                  metadata={"Software": None})}
    for data in responses:
        writers[names[data.model]] = lambda p, d=data: p.write_text(d.csv_text(), encoding="utf-8")
    try:
        written = write_files_atomic(writers, force=getattr(args, "force", False))  # the PNG and CSVs as one unit
    finally:
        plt.close(fig)
    for path in written:
        print(path)
    return 0


def run_convergence(args) -> int:
    """Run the convergence study and write its tables and plots into a new directory."""
    from vfm_analysis.linear.analysis import convergence_study
    from vfm_analysis.results import files

    fd_sizes = parse_int_list(args.fd_sizes, "--fd-sizes")
    modal_sizes = parse_int_list(args.modal_sizes, "--modal-sizes")
    distance_modes = parse_int_list(args.distance_modes, "--distance-modes")
    if fd_sizes[0] < 4:
        raise ValueError(f"--fd-sizes must start at 4 or more, got {args.fd_sizes!r}")
    if fd_sizes[-1] > MAX_INTERVALS:
        raise ValueError(f"--fd-sizes must stay at or below {MAX_INTERVALS}, got {args.fd_sizes!r}")
    if modal_sizes[0] < 1 or distance_modes[0] < 1:
        raise ValueError("--modal-sizes and --distance-modes must be positive")
    from vfm_analysis.linear.modal import MAX_MODES

    largest = max(max(modal_sizes), max(distance_modes))
    if largest > MAX_MODES:
        raise ValueError(f"--modal-sizes/--distance-modes: {largest} modes is more than the {MAX_MODES} allowed")
    if args.count < 1:
        raise ValueError(f"--count must be positive, got {args.count}")
    cases = tuple(c.strip() for c in args.cases.split(","))
    for case in cases:
        if case not in CASE_CHOICES:
            raise ValueError(f"--cases: unknown case {case!r}; allowed: {', '.join(CASE_CHOICES)}")
    if len(set(cases)) != len(cases):
        raise ValueError(f"--cases {args.cases!r} repeats a case")
    params = _params(args)
    out = files.check_destination(args.out, force=args.force, marker="convergence.json")  # resolved: checked = written
    from vfm_analysis.linear.analysis import BODE_PAIRS

    # One step per eigenvalue study (fd, modal) and per response distance of each configuration.
    total = sum(2 + (1 if case == "clamped" else len(BODE_PAIRS)) for case in cases)
    show = args.progress if getattr(args, "progress", None) is not None else sys.stderr.isatty()
    from tqdm import tqdm

    with tqdm(total=total, desc="vfm convergence", unit="step", disable=not show, leave=False) as bar:
        started = []

        def step(text):
            if started:  # the previous step is done
                bar.update(1)
            started.append(text)
            bar.set_postfix_str(text)

        study = convergence_study(params, fd_sizes=fd_sizes, modal_sizes=modal_sizes, count=args.count,
                                  distance_modes=distance_modes, cases=cases, progress=step)
        bar.update(1)
    from vfm_analysis.reporting.linear import write_convergence_files

    with files.atomic_directory(out, force=args.force, marker="convergence.json") as tmp:
        summary = write_convergence_files(study, tmp)
    import numpy as np

    unexplained = False
    for key, entry in summary["eigen"].items():
        orders = ", ".join("nan" if o is None else f"{o:.2f}" for o in entry["orders"])
        note = ""
        if any(o is None for o in entry["orders"]):
            case, model = key.split("/")
            errors = study.eigen[(case, model)].errors
            finite = errors[np.isfinite(errors)]
            if finite.size and np.all(finite <= 1e-12):
                note = " (nan: exact to rounding at every level, nothing to fit)"
            else:
                unexplained = True
                note = " (nan: see below)"
        print(f"{key}: observed orders {orders}{note}")
    if unexplained:
        print("# nan: no order could be fitted: fewer than two successive levels whose error is above 1e-12 "
              "and still decreasing (the error stagnates at rounding or grows from the coarsest level)")
    print(args.out)
    return 0
