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

from vfm_analysis.model.params import PRESETS, Params, load, paper, preset, to_toml
from vfm_analysis.results import files
from vfm_analysis.simulation.simulate import MAX_STEPS, simulate
from vfm_analysis.simulation.simulate import check_feasible as check_run

__all__ = ["register", "EXIT_STOPPED", "CASE_CHOICES", "MAX_STEPS", "check_run", "nonfinite_arrays",
           "PLOTTED_ARRAYS"]

#: Exit code of a run that did not complete (its partial result is saved).
EXIT_STOPPED = 3

CASE_CHOICES = ("open", "pid", "proposed")

#: Output formats of ``vfm simulate --format``.
FORMATS = ("npz", "netcdf")


#: The arrays the paper's figures draw (energy and V are not drawn; V is NaN outside a funnel by definition).
PLOTTED_ARRAYS = tuple(name for name in files.RESULT_ARRAYS if name not in ("energy", "lyapunov"))

_NUMERICS_OPTIONS = (("intervals", "--intervals"), ("dt", "--dt"), ("t_end", "--t-end"),
                     ("sample_rate", "--sample-rate"), ("integrator", "--integrator"))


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
                   help="rk4 (the default; step bounded ~dx^2), implicit (implicit midpoint, second order, no "
                        "step bound, default step 2e-4 s) or auto (the cheaper for the step and N); overrides "
                        "[numerics] integrator")
    p.add_argument("--out", required=True, type=Path, metavar="DIR", help="result directory to create")
    p.add_argument("--plot", action="store_true", help="also draw the paper's figures of this case into DIR")
    p.add_argument("--format", choices=FORMATS, default="npz",
                   help="npz: result.npz (always written, read by load_result); netcdf: also result.nc, "
                        "the xarray Dataset of SimulationResult.to_xarray (needs the formats extra: "
                        'pip install "vfm_analysis[formats]") (default: %(default)s)')
    p.add_argument("--force", action="store_true", help="replace an existing result directory")
    _progress_options(p, "always show progress bars on stderr (default: for runs expected to take > 2 s, "
                         "and for --plot when stderr is a terminal)")
    p.set_defaults(func=run_simulate)

    p = subparsers.add_parser("params", help="print a shipped parameter set (default: the paper's) as TOML",
                              description="Print (or write) a shipped parameter set as TOML, with the unit and "
                                          "meaning of every key as a comment: the paper's (the default) or "
                                          "'physical', an aluminium link with PZT-5A layers. The file is a valid "
                                          "--config for every command that takes one.")
    p.add_argument("--preset", choices=tuple(PRESETS), default="paper",
                   help="which parameter set (default: %(default)s)")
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
    _progress_options(p, "show progress bars on stderr (default: when stderr is a terminal)")
    p.set_defaults(func=run_figures)


def _progress_options(parser, help_on: str) -> None:
    bar = parser.add_mutually_exclusive_group()
    bar.add_argument("--progress", dest="progress", action="store_const", const=True, default=None, help=help_on)
    bar.add_argument("--no-progress", dest="progress", action="store_const", const=False,
                     help="never show a progress bar")


def _show_progress(args) -> bool:
    """``--progress``/``--no-progress``, else whether stderr is a terminal."""
    chosen = getattr(args, "progress", None)
    return sys.stderr.isatty() if chosen is None else bool(chosen)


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
    out = files.check_destination(args.out, force=args.force)
    check_run(params, integrator=params.numerics.integrator)
    if getattr(args, "format", "npz") == "netcdf":
        _check_netcdf()
    result = simulate(args.case, params, progress=getattr(args, "progress", None))
    argv = _command_line(args, "simulate", [("case", "--case"), ("config", "--config"), *_NUMERICS_OPTIONS,
                                            ("out", "--out"), ("plot", "--plot"),
                                            ("format", "--format"),
                                            ("force", "--force")])
    bad = nonfinite_arrays(result) if args.plot else []
    with files.atomic_directory(out, force=args.force) as tmp:
        files.write_result_files(result, tmp, argv=argv)
        if getattr(args, "format", "npz") == "netcdf":
            files.write_netcdf(result, tmp / "result.nc")
        if args.plot and not bad:
            from vfm_analysis.plotting.paper import draw_figures
            from vfm_analysis.reporting.figures import save_figures

            save_figures(draw_figures({result.case: result}, progress=_show_progress(args)), tmp, dpi=100)
    note = f"; figures not drawn: non-finite values in {', '.join(bad)}" if bad else ""
    requested = params.numerics.sample_rate
    if result.sample_rate is not None and abs(result.sample_rate - requested) > 1e-9 * requested:
        print(f"vfm: sample_rate = {requested:g} Hz does not divide t_end = {params.numerics.t_end:g} s; "
              f"sampled at {result.sample_rate:.10g} Hz instead (the nearest rate that does; see summary.json)",
              file=sys.stderr)
    if result.status != "completed":
        # The message says when (a stop inside the first step is not "at t = 0 s"): no time prefixed here.
        print(f"vfm: run stopped (status {result.status}): {result.message}; result in {out}{note}", file=sys.stderr)
        return EXIT_STOPPED
    if bad:
        print(f"vfm: {result.case}: {result.message}, saved to {out}{note}", file=sys.stderr)
        return EXIT_STOPPED
    print(f"{result.case}: {result.message}, {result.wall_s:.2f} s wall ({result.steps_per_second:.3g} steps/s); "
          f"saved to {out}")
    return 0


def _check_netcdf() -> None:
    """Refuse ``--format netcdf`` before the run when xarray or a NetCDF engine is missing."""
    import importlib.util

    if importlib.util.find_spec("xarray") is None:
        raise ValueError('--format netcdf needs xarray: pip install "vfm_analysis[formats]"')
    def has(module):
        return importlib.util.find_spec(module) is not None

    if not (has("netCDF4") or (has("h5netcdf") and has("h5py"))):
        raise ValueError('--format netcdf needs a NetCDF engine (h5netcdf with h5py, or netCDF4): '
                         'pip install "vfm_analysis[formats]"')


#: Unit and meaning of every key of the parameter file, written as TOML comments by ``vfm params``.
PARAM_NOTES = {
    "plant": {
        "L": "[m] link length", "rho": "[kg/m] mass per unit length of the smart link",
        "M": "[kg] tip payload mass", "EI": "[N m^2] flexural rigidity of the smart link",
        "I_h": "[kg m^2] hub inertia", "m": "[kg] cart (vehicle) mass",
        "a": "[m] link thickness (not used by the equations)", "b": "[m] width of link and piezo layers",
        "c1p": "[m] piezo layer thickness (not used by the equations)",
        "c2p": "[m] piezo layer thickness (not used by the equations)",
        "h_L": "[V m^2, as printed] piezo coupling per unit length",
        "beta_L": "[m^3/F, as printed] impermittivity per unit length", "g": "[m/s^2] gravity",
        "eta": "[s] Kelvin-Voigt damping time constant of the link (0: undamped, the paper's)",
        "zeta": "[-] modal damping ratio of every clamped-link mode (0: undamped)",
    },
    "performance": {
        **{f"lambda{i}_0": f"[{u}] bound lambda{i} at t = 0 on |e{i}|, {what}"
           for i, u, what in ((1, "rad", "e1 = theta - theta_d"), (2, "m", "e2 = r - r_d"), (3, "m", "e3 = w(L)"))},
        **{f"lambda{i}_inf": f"[{u}] bound lambda{i} as t -> infinity" for i, u in ((1, "rad"), (2, "m"), (3, "m"))},
        **{f"l{i}": f"[1/s] decay rate of lambda{i}(t)" for i in (1, 2, 3)},
    },
    "setpoint": {"theta_d": "[rad] desired joint angle", "r_d": "[m] desired cart position"},
    "initial": {"theta": "[rad] initial joint angle", "theta_t": "[rad/s] initial joint rate",
                "r": "[m] initial cart position", "r_t": "[m/s] initial cart speed",
                "w_L": "[m] initial tip deflection (static cantilever shape)"},
    "proposed": {
        "kp1": "[N m/rad] tau: gain on e1 (23)", "kd1": "[N m s/rad] tau: gain on e1_t (23)",
        "kp2": "[N/m] u_m: gain on e2 (24)", "kd2": "[N s/m] u_m: gain on e2_t (24)",
        "kp3": "[N/m] u_L: gain on e3 (25)", "kd3": "[N s/m] u_L: gain on e3_t (25)",
        "kp4": "[N/m^2] piezo voltage (26): distributed spring on w",
        "kd4": "[N s/m^2] piezo voltage (26): distributed damper on w_t",
    },
    "pid": {
        "k1": "[N m/rad] tau: proportional on e1 (62)", "k2": "[N m s/rad] tau: derivative on e1 (62)",
        "k3": "[N m/(rad s)] tau: integral of e1 (62)", "k4": "[N/m] u_m: proportional on e2 (63)",
        "k5": "[N s/m] u_m: derivative on e2 (63)", "k6": "[N/(m s)] u_m: integral of e2 (63)",
        "k7": "[N/m] u_L: proportional on e3 (64)", "k8": "[N s/m] u_L: derivative on e3 (64)",
        "k9": "[N/(m s)] u_L: integral of e3 (64)", "k10": "[N/m^2] piezo (65): on w",
        "k11": "[N s/m^2] piezo (65): on w_t", "k12": "[N/(m^2 s)] piezo (65): on the integral of w_t",
    },
    "numerics": {
        "intervals": "[-] N, equal intervals on the link (dx = L/N)",
        "dt": "[s] time step; absent: the paper's 2e-4 s where stable, else 80 % of the stability bound",
        "t_end": "[s] simulated time",
        "sample_rate": "[Hz] output rate (the nearest rate that divides t_end is used)",
        "integrator": "rk4 | implicit | auto: time integrator (rk4: step bounded ~dx^2; implicit midpoint: none)",
    },
    "choices": {
        "pid_gravity_sign": "compensating | as_printed: sign of the gravity term of (65)",
        "pid_boundary_voltage": "law38 | zero: v_x(L, t) under PID",
    },
    "actuators": {
        "tau_max": "[N m] limit on |tau| (absent: none)", "u_m_max": "[N] limit on |u_m| (absent: none)",
        "u_L_max": "[N] limit on |u_L| (absent: none)", "v_max": "[V] limit on |v(x, t)| (absent: none)",
        "tau_delay": "[s] transport delay of tau (0: none)", "u_m_delay": "[s] transport delay of u_m (0: none)",
        "u_L_delay": "[s] transport delay of u_L (0: none)", "v_delay": "[s] transport delay of v (0: none)",
    },
    "controller": {
        "rho": "[kg/m] link mass per length the laws assume (absent: the plant's)",
        "M": "[kg] tip mass the laws assume (absent: the plant's)",
        "g": "[m/s^2] gravity the laws assume (absent: the plant's)",
        "h_L": "[V m^2] piezo coupling the laws assume (absent: the plant's)",
        "beta_L": "[m^3/F] impermittivity the laws assume (absent: the plant's)",
        "c2_tip_ratio": "[-] factor on c2 in the tip term (38) only (1: the paper's)",
    },
    "sensors": {
        "theta_std": "[rad] noise std on the measured theta (0: none)",
        "r_std": "[m] noise std on the measured r (0: none)",
        "w_L_std": "[m] noise std on the measured tip deflection w_L (0: none)",
        "w_std": "[m] noise std on the measured w at the interior nodes (0: none)",
        "theta_t_std": "[rad/s] noise std on the measured theta_t (0: none)",
        "r_t_std": "[m/s] noise std on the measured r_t (0: none)",
        "w_L_t_std": "[m/s] noise std on the measured w_L_t (0: none)",
        "w_t_std": "[m/s] noise std on the measured w_t at the interior nodes (0: none)",
        "seed": "seed of the noise (the same seed: the same run)",
        "rates": "measured | differences: rates measured, or backward differences of the noisy positions",
        "sample_period": "[s] sensor sample period the noise is held over (absent: the time step)",
    },
}


def annotated_toml(text: str) -> str:
    """``text`` (a parameter file) with each known key's unit and meaning as a trailing comment.

    Comments do not change what the file loads as.

    Examples
    --------
    >>> print(annotated_toml("[plant]\\nL = 0.6\\n"), end="")
    [plant]
    L = 0.6  # [m] link length
    """
    table, out = None, []
    for line in text.splitlines():
        stripped = line.strip()
        if stripped.startswith("[") and stripped.endswith("]"):
            table = stripped.strip("[]").strip()
        elif "=" in stripped and not stripped.startswith("#") and "#" not in stripped:
            key = stripped.split("=", 1)[0].strip()
            note = PARAM_NOTES.get(table, {}).get(key)
            if note:
                line = f"{line}  # {note}"
        out.append(line)
    return "\n".join(out) + ("\n" if text.endswith("\n") else "")


def run_params(args) -> int:
    """``vfm params``: a shipped parameter set as TOML (each key's unit and meaning as a comment)."""
    text = annotated_toml(to_toml(preset(getattr(args, "preset", "paper"))))
    if args.out is None:
        sys.stdout.write(text)
    else:
        files.write_text_atomic(args.out, text, force=args.force)
        print(f"wrote {args.out}")
    return 0


def run_figures(args) -> int:
    """``vfm figures``: simulate the three cases and draw Figs. 3-18; 3 if a run stopped early."""
    from vfm_analysis.plotting.paper import CAPTIONS, draw_figures
    from vfm_analysis.reporting.figures import save_figures

    params = load(args.config) if args.config is not None else paper()
    out = files.check_destination(args.out, force=args.force, marker="figures.json")
    check_run(params)
    results = {}
    show = _show_progress(args)
    from tqdm import tqdm

    try:
        for case in tqdm(CASE_CHOICES, desc="simulations", unit="run", disable=not show, leave=False,
                         mininterval=0):
            results[case] = simulate(case, params, progress=False if not show else None)
            if results[case].status == "interrupted":  # Ctrl-C stops everything; what was computed is drawn
                break
    except KeyboardInterrupt:  # between two runs (or before the time loop): keep the finished runs
        if not results:
            raise
    not_run = [case for case in CASE_CHOICES if case not in results]
    # A run with non-finite values (a divergence) is not drawn; the others are, as simulate --plot does.
    not_drawn = {case: f"non-finite values in {', '.join(bad)}"
                 for case, r in results.items() if (bad := nonfinite_arrays(r))}
    drawn = {case: r for case, r in results.items() if case not in not_drawn}
    if not drawn:
        first = next(iter(not_drawn))
        raise ValueError(f"figures not drawn: the {first} run has {not_drawn[first]}")
    from vfm_analysis._version import __version__

    with files.atomic_directory(out, force=args.force, marker="figures.json") as tmp:
        paths = save_figures(draw_figures(drawn, progress=show), tmp, dpi=100)
        manifest = {
            "version": __version__,
            "argv": _command_line(args, "figures", [("out", "--out"), ("config", "--config"), ("force", "--force")]),
            "cwd": os.getcwd(),
            "figures": {p.name: CAPTIONS[int(p.stem[3:])] for p in paths},
            "runs": {case: {"status": r.status, "message": r.message, "stop_time": r.stop_time}
                     for case, r in results.items()},
            "not_run": not_run,
            "not_drawn": not_drawn,
        }
        (tmp / "figures.json").write_text(json.dumps(manifest, indent=2, allow_nan=False) + "\n",
                                          encoding="utf-8")
    stopped = [r for r in results.values() if r.status != "completed"]
    if stopped or not_run or not_drawn:
        skipped = f"; not run: {', '.join(not_run)}" if not_run else ""
        undrawn = "".join(f"; {case} not drawn ({why})" for case, why in not_drawn.items())
        if stopped:
            first = stopped[0]
            head = f"{first.case} run stopped ({first.message}); figures show the partial result"
        else:
            head = "interrupted between runs; figures show the finished runs"
        print(f"vfm: {head}{skipped}{undrawn}, in {out}", file=sys.stderr)
        return EXIT_STOPPED  # a partial set of figures was saved
    print(f"wrote {len(paths)} figures to {out}")
    return 0
