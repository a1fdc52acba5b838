"""Property-based tests (hypothesis) of what the other test files do not already cover.

``tests/test_laws.py`` has the transformation, its inverse and the bounds
and rate of the performance functions; ``tests/test_params.py`` the TOML round
trip of a few fields. Here:

* the performance functions (16) are non-increasing in time and tend to
  lambda_inf; the kernel's Pi term (a log1p form) equals the paper's
  (arctanh form) for every |e| < lambda;
* every parameter set (all fields drawn) survives the TOML round trip;
* every valid parameter set within +/- 50 % of the paper's gives a linearised
  Case 3 closed loop that is finite and asymptotically stable, with a
  margin predicted independently of the eigenvalue solver by the energy
  argument for a damped mechanical system (M, D, K symmetric positive
  definite);
* every malformed configuration gives exit code 2 and one line naming what
  is wrong, and writes nothing.
"""

from __future__ import annotations

import contextlib
import io as textio
import math
import re
import tempfile
import tomllib
from dataclasses import fields, replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from vfm_analysis import paper
from vfm_analysis.cli import main
from vfm_analysis.controllers import laws
from vfm_analysis.linear import models
from vfm_analysis.model.params import CHOICE_VALUES, Params, from_toml, to_toml
from vfm_analysis.simulation.kernel import _pi as kernel_pi
from vfm_analysis.simulation.simulate import stable_dt

FAST = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


# ------------------------------------------------ performance functions, Pi


@FAST
@given(lam0=st.floats(1e-4, 10.0), ratio=st.floats(1e-4, 0.999), rate=st.floats(1e-3, 20.0),
       t1=st.floats(0.0, 100.0), dt=st.floats(0.0, 100.0))
def test_performance_functions_never_rise_and_tend_to_lambda_inf(lam0, ratio, rate, t1, dt):
    laminf = ratio * lam0
    a, _ = laws.performance(t1, lam0, laminf, rate)
    b, _ = laws.performance(t1 + dt, lam0, laminf, rate)
    assert b <= a  # (16) is non-increasing in t
    assert b > 0
    # After 40 time constants the distance to lambda_inf is (lambda_0 - lambda_inf) e^-40.
    far, _ = laws.performance(40.0 / rate, lam0, laminf, rate)
    assert abs(far - laminf) <= (lam0 - laminf) * math.exp(-40.0) * (1 + 1e-9) + 4 * np.spacing(laminf)


@settings(max_examples=200, deadline=None)
@given(lam=st.floats(1e-6, 10.0), frac=st.floats(-0.999999, 0.999999))
def test_kernel_pi_term_equals_the_papers_for_every_error_inside_the_funnel(lam, frac):
    e = frac * lam
    paper_form = laws.pi_term(e, lam)  # 3/2 e^2 eps - 3/2 lambda e - 1/2 lambda^2 eps, eps = arctanh(e/lambda)
    # arctanh(e/lambda) rounds e/lambda first: an error of an ulp in x costs ulp / (1 - |x|) in eps
    # (the log1p form subtracts lambda - e exactly), and |dPi/d eps| = |3/2 e^2 - 1/2 lambda^2| <= lambda^2.
    conditioning = 4 * np.finfo(float).eps * lam * lam / (1 - abs(frac))
    scale = lam * lam * abs(laws.transform(e, lam)) + lam * abs(e)
    assert kernel_pi(e, lam) == pytest.approx(paper_form, rel=1e-12, abs=conditioning + 1e-14 * scale)


# ------------------------------------------------------------- TOML round trip

finite = st.floats(allow_nan=False, allow_infinity=False, allow_subnormal=True)


@st.composite
def parameter_sets(draw):
    """Any valid parameter set: every field drawn (positive where the physics needs it)."""
    base = paper()
    groups = {}
    for group in ("plant", "performance", "setpoint", "initial", "proposed", "pid"):
        current = getattr(base, group)
        values = {}
        for f in fields(current):
            default = getattr(current, f.name)
            values[f.name] = draw(st.one_of(st.just(default), st.floats(default * 0.5, default * 1.5) if default
                                            else st.floats(-0.01, 0.01)))
        groups[group] = replace(current, **values)
    groups["numerics"] = replace(base.numerics, intervals=draw(st.integers(4, 10**6)),
                                 dt=draw(st.none() | st.floats(1e-9, 1.0)), t_end=draw(st.floats(1e-6, 1e6)),
                                 sample_rate=draw(st.floats(1e-3, 1e9)))
    groups["choices"] = replace(base.choices, **{k: draw(st.sampled_from(v)) for k, v in CHOICE_VALUES.items()})
    try:
        return Params(**groups)
    except ValueError:  # e.g. EI - h_L^2/beta_L <= 0 or an initial error outside its funnel
        assume(False)


@FAST
@given(p=parameter_sets())
def test_every_parameter_set_survives_the_toml_round_trip(p):
    text = to_toml(p)
    assert from_toml(text) == p
    assert to_toml(from_toml(text)) == text  # and the text is a fixed point


@FAST
@given(value=finite.filter(lambda v: v > 0))
def test_any_positive_float_is_written_exactly(value):
    p = paper().replace(numerics={"t_end": value})
    assert from_toml(to_toml(p)).numerics.t_end == value


# --------------------------------------------- Case 3 stability, +/- 50 %

SCALED = {
    "plant": ("L", "rho", "M", "EI", "I_h", "m", "b", "h_L", "beta_L", "g"),
    "performance": tuple(f.name for f in fields(paper().performance)),
    "setpoint": ("theta_d", "r_d"),
    "proposed": tuple(f.name for f in fields(paper().proposed)),
}


@st.composite
def nearby_parameter_sets(draw):
    """The paper's set with every value scaled by a factor in [0.5, 1.5]; invalid draws are rejected."""
    base = paper()
    changes = {group: {key: getattr(getattr(base, group), key) * draw(st.floats(0.5, 1.5)) for key in keys}
               for group, keys in SCALED.items()}
    try:
        return base.replace(**changes)
    except ValueError:
        assume(False)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(p=nearby_parameter_sets(), intervals=st.integers(4, 16))
def test_linearised_case3_is_stable_within_fifty_percent_of_the_papers_parameters(p, intervals):
    model = models.second_order("proposed", "fd", p, intervals=intervals)
    M, D, K = model.mass, model.damping, model.stiffness
    for matrix in (M, D, K):
        assert np.all(np.isfinite(matrix))
        assert np.array_equal(matrix, matrix.T)
    m, d, k = (np.linalg.eigvalsh(a) for a in (M, D, K))
    assert m[0] > 0 and d[0] > 0 and k[0] > 0
    # For an eigenpair, lambda^2 x'Mx + lambda x'Dx + x'Kx = 0, so Re(lambda) <= -min(d/2m, k/d) over
    # Rayleigh quotients: an upper bound on the spectral abscissa from the energy argument alone.
    bound = -min(d[0] / (2 * m[-1]), k[0] / d[-1])
    sys = models.state_space("proposed", "fd", p, intervals=intervals)
    assert sys.nstates == 2 * M.shape[0] and sys.state_labels[:2] == ["theta", "r"]
    poles = np.linalg.eigvals(sys.A)
    assert np.all(np.isfinite(poles))
    assert poles.real.max() <= bound * (1 - 1e-9) < 0


# ------------------------------------------------ malformed configurations

GROUP_KEYS = {group: [f.name for f in fields(getattr(paper(), group))] for group in
              ("plant", "performance", "setpoint", "initial", "proposed", "pid", "numerics", "choices")}
POSITIVE_PLANT = ("L", "rho", "M", "EI", "I_h", "m", "a", "b", "c1p", "c2p", "h_L", "beta_L")
BAD_TYPES = ('"text"', "true", "[1, 2]", "{ a = 1 }", "1979-05-27", "12:30:00")
identifiers = st.from_regex(r"[A-Za-z][A-Za-z0-9_]{0,10}", fullmatch=True)


def _table(group, **values):
    return f"[{group}]\n" + "".join(f"{k} = {v}\n" for k, v in values.items())


def _num(x: float) -> str:
    return {math.inf: "inf", -math.inf: "-inf"}.get(x, "nan" if math.isnan(x) else repr(float(x)))


@st.composite
def malformed_configs(draw):
    """(config text or bytes, fragment the one-line message must contain, refused by loading alone?)."""
    kind = draw(st.sampled_from(["syntax", "table", "key", "type", "plant", "gain", "funnel", "assumption2",
                                 "numerics", "run", "bytes"]))
    if kind == "syntax":
        lines = to_toml(paper()).splitlines()
        at = draw(st.integers(0, len(lines)))
        broken = draw(st.sampled_from(["[plant", "L = ", 'x = "open', "= 1", "L = 0.6 0.7", "[plant]", "[[numerics]]",
                                       "rho = 0.08", "]"]))
        text = "\n".join(lines[:at] + [broken] + lines[at:]) + "\n"
        try:
            tomllib.loads(text)
            assume(False)  # still valid TOML where it landed
        except tomllib.TOMLDecodeError:
            pass
        return text, "malformed TOML", True
    if kind == "table":
        name = draw(identifiers.filter(lambda n: n not in GROUP_KEYS))
        return _table(name, x=1), f"unknown table '{name}'", True
    if kind == "key":
        group = draw(st.sampled_from(sorted(GROUP_KEYS)))
        real = draw(st.sampled_from(GROUP_KEYS[group]))
        key = draw(st.one_of(identifiers, st.just(real + "x"), st.just("x" + real), st.just(real.upper() + "_")))
        assume(key not in GROUP_KEYS[group])
        return _table(group, **{key: 1}), f"unknown key in [{group}] '{key}'", True
    if kind == "type":
        group = draw(st.sampled_from(sorted(GROUP_KEYS)))
        key = draw(st.sampled_from(GROUP_KEYS[group]))
        if group == "choices" or (group, key) == ("numerics", "integrator"):  # keys whose values are names
            value = draw(st.sampled_from(['"plus"', "1", "true", "[1]"]))
            return _table(group, **{key: value}), f"{group}.{key} = ", True
        value = draw(st.sampled_from(BAD_TYPES + (("10.5",) if key == "intervals" else ())))
        return _table(group, **{key: value}), f"{group}.{key} must be ", True
    if kind == "plant":
        key = draw(st.sampled_from(POSITIVE_PLANT + ("g",)))
        if key == "g":
            value = draw(st.sampled_from([math.nan, math.inf, -math.inf]) | st.floats(-1e6, -1e-300))
        else:
            value = draw(st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -0.0]) | st.floats(-1e6, -1e-300))
        return _table("plant", **{key: _num(value)}), f"plant.{key} must be", True
    if kind == "gain":
        group = draw(st.sampled_from(["proposed", "pid"]))
        key = draw(st.sampled_from(GROUP_KEYS[group]))
        return _table(group, **{key: _num(draw(st.floats(-1e6, -1e-300)))}), f"{group}.{key} must be non-negative", True
    if kind == "funnel":
        i = draw(st.integers(1, 3))
        laminf = getattr(paper().performance, f"lambda{i}_inf")
        which = draw(st.sampled_from(["lambda_0 <= lambda_inf", "l <= 0", "lambda_inf <= 0"]))
        if which == "lambda_0 <= lambda_inf":
            return (_table("performance", **{f"lambda{i}_0": _num(laminf * draw(st.floats(1e-3, 1.0)))}),
                    f"performance.lambda{i}_0 = ", True)
        if which == "l <= 0":
            return _table("performance", **{f"l{i}": _num(draw(st.floats(-10.0, 0.0)))}), f"performance.l{i} must", True
        return (_table("performance", **{f"lambda{i}_inf": _num(draw(st.floats(-1.0, 0.0)))}),
                f"performance.lambda{i}_inf must be positive", True)
    if kind == "assumption2":
        # |e_i(0)| >= lambda_i(0): the initial state outside its funnel. Loading accepts it (PID and
        # linear studies may start there); the proposed law refuses it when it runs (simulate).
        perf = paper().performance
        which = draw(st.sampled_from(["theta_d", "r_d", "w_L", "theta", "r"]))
        factor = draw(st.floats(1.0, 100.0)) * draw(st.sampled_from([-1.0, 1.0]))
        if which == "theta_d":
            return _table("setpoint", theta_d=_num(factor * perf.lambda1_0)), "lambda1_0", False
        if which == "theta":
            return _table("initial", theta=_num(0.2 + factor * perf.lambda1_0)), "lambda1_0", False
        if which == "r_d":
            return _table("setpoint", r_d=_num(factor * perf.lambda2_0)), "lambda2_0", False
        if which == "r":
            return _table("initial", r=_num(1.0 + factor * perf.lambda2_0)), "lambda2_0", False
        return _table("initial", w_L=_num(factor * perf.lambda3_0)), "lambda3_0", False
    if kind == "numerics":
        key = draw(st.sampled_from(["intervals", "t_end", "sample_rate", "dt"]))
        if key == "intervals":
            return _table("numerics", intervals=draw(st.integers(-10**6, 3))), "numerics.intervals must be at least 4", True
        value = draw(st.sampled_from([0.0, -0.0]) | st.floats(-1e6, -1e-300))
        return _table("numerics", **{key: _num(value)}), f"numerics.{key} must be positive", True
    if kind == "run":
        # Each value valid alone; the run is impossible. Refused by vfm simulate, not by loading.
        which = draw(st.sampled_from(["dt above the bound", "sample rate above 1/dt", "sample rate below 1/t_end"]))
        if which == "dt above the bound":
            dt = stable_dt(paper()) * draw(st.floats(1.001, 1e3))
            return _table("numerics", dt=_num(dt)), "stability bound", False
        if which == "sample rate above 1/dt":
            return _table("numerics", dt="2e-4", sample_rate=_num(5000.0 * draw(st.floats(1.001, 1e3)))), "above 1/dt", False
        return (_table("numerics", t_end="0.5", sample_rate=_num(2.0 * draw(st.floats(1e-6, 0.999)))),
                "at least 1/t_end", False)
    data = draw(st.binary(min_size=1, max_size=64))
    try:
        data.decode("utf-8")
        assume(False)
    except UnicodeDecodeError:
        pass
    return data, "cannot read config", True


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(config=malformed_configs(), command=st.sampled_from(["simulate", "eig", "figures"]))
def test_every_malformed_config_gives_exit_2_and_one_line(config, command):
    text, fragment, refused_on_load = config
    if not refused_on_load:
        command = "simulate"  # eig and figures accept these numerics; only a simulation cannot run them
    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        path = folder / "bad.toml"
        (path.write_bytes if isinstance(text, bytes) else path.write_text)(text)
        argv = {"simulate": ["simulate", "--case", "proposed", "--out", str(folder / "out")],
                "eig": ["eig", "--case", "proposed"],
                "figures": ["figures", "--out", str(folder / "out")]}[command] + ["--config", str(path)]
        err, out = textio.StringIO(), textio.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
            try:
                code = main(argv)
            except SystemExit as exc:
                code = exc.code
        lines = err.getvalue().splitlines()
        assert code == 2, err.getvalue()
        assert len(lines) == 1 and lines[0].startswith("vfm: error: "), err.getvalue()
        assert fragment in lines[0], (fragment, lines[0])
        assert out.getvalue() == ""
        assert sorted(p.name for p in folder.iterdir()) == ["bad.toml"]
        hint = re.search(r"did you mean '([^']+)'", lines[0])
        if hint:  # a suggestion is always a real name
            assert hint.group(1) in GROUP_KEYS or any(hint.group(1) in keys for keys in GROUP_KEYS.values())
