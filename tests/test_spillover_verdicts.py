"""The verdicts of issue 20 read resolved instabilities only, inside and beyond the validity band.

Planted data (resolutions, critical dampings, subspace angles) on a small study: each sentence flips with
the data it is computed from.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from vfm_analysis.spillover import resolution as rs
from vfm_analysis.spillover.angles import SubspaceAngle
from vfm_analysis.spillover.verdicts import entry_records, verdicts

REALISABLE = ("patches", "collocated patches", "sampled, all held", "sampled, c2 w_xx passive")


@pytest.fixture(scope="module")
def study():
    from vfm_analysis.spillover.study import run

    return run(intervals=20, modes=(1,), patches=(2,), paper_intervals=(10, 20), observer_scales=(1.0,),
               sample_rates=(1e4,), modal_truth_modes=8, convergence_intervals=(20, 40), simulate=False,
               progress=False)


def _mode(resolved=True, within=True, rate=5.0, frequency=30.0):
    e = rs.TrackedEigenvalue(rates=(rate, rate), frequencies_rad_s=(frequency, frequency), agrees=resolved,
                             below_fraction=True, within_validity=within, intervals=(20, 40))
    return rs.Resolution((20, 40), (1e5, 4e5), rs.RESOLUTION_FRACTION, rs.AGREEMENT_RTOL, (e,))


def _calm(ev):
    s = -1.0 - np.abs(ev.eigenvalues.real) + 1j * ev.eigenvalues.imag
    return dataclasses.replace(ev, eigenvalues=s, spectral_abscissa=float(np.max(s.real)))


def _plant(study, resolution, zeta=None, *, calm=False):
    """Every realisable loop given ``resolution`` and critical zeta ``zeta`` (no convergence: the values are
    the truth's); with ``calm`` its eigenvalues made stable as well."""
    groups = {id(r.evaluation): r.group for r in entry_records(study)}
    papers, stab = [], []
    for ev, st in zip(study.paper, study.paper_stability):
        if groups[id(ev)] in REALISABLE:
            ev = _calm(ev) if calm else ev
            st = dataclasses.replace(st, resolution=resolution, convergence=None,
                                     zeta=dataclasses.replace(st.zeta, value=zeta))
        papers.append(ev)
        stab.append(st)
    return dataclasses.replace(study, paper=tuple(papers), paper_stability=tuple(stab))


def test_the_answer_follows_where_the_instabilities_lie(study):
    # Resolved, inside the band, needing a ratio of 0.5 at the mode (far above any band): the realisable laws fail.
    hard = verdicts(_plant(study, _mode(), zeta=0.5))
    assert hard["answer"].status == "holds_ideal_only"
    assert "more damping at the unstable mode than the band" in hard["answer"].text
    # The same instabilities beyond the validity band decide nothing.
    beyond = verdicts(_plant(study, _mode(within=False), zeta=0.5))
    assert beyond["answer"].status == "undecided"
    assert "beyond the validity band" in beyond["answer"].text
    assert "more damping at the unstable mode" not in beyond["answer"].text
    # Unresolved ones neither.
    assert verdicts(_plant(study, _mode(resolved=False), zeta=0.5))["answer"].status == "undecided"
    # Inside the band with a ratio within the band: some damping is needed, as real links have.
    mild = verdicts(_plant(study, _mode(), zeta=0.005))
    assert mild["answer"].status == "holds_with_damping"
    # No unstable mode anywhere.
    calm = verdicts(_plant(study, _mode().__class__((20, 40), (1e5, 4e5), 0.1, 0.05, ()), calm=True))
    assert calm["answer"].status == "holds"
    headings = {v["answer"].heading for v in (hard, beyond, mild, calm)}
    assert len(headings) == 4


def test_the_counts_are_resolved_only_and_split_by_the_band(study):
    n_real = sum(r.group in REALISABLE for r in entry_records(study))
    inside = verdicts(_plant(study, _mode(), zeta=0.5))["counts"]
    beyond = verdicts(_plant(study, _mode(within=False), zeta=0.5))["counts"]
    unresolved = verdicts(_plant(study, _mode(resolved=False), zeta=0.5))["counts"]
    w_in, b_in, u_in = map(int, inside.status.split("/"))
    w_out, b_out, u_out = map(int, beyond.status.split("/"))
    w_un, b_un, u_un = map(int, unresolved.status.split("/"))
    assert w_in - w_out == n_real and b_out - b_in == n_real
    assert u_un - u_in == n_real and w_un == w_in - n_real
    assert inside.heading.startswith("Resolved instabilities inside the validity band")
    assert "patches: 1 loop: 1 unstable with a resolved instability inside the validity band" in inside.text
    assert "patches: 1 loop: 1 decided by an unresolved eigenvalue" in unresolved.text
    assert "Resolved inside the band:" in inside.text and "5 1/s at 30 rad/s (inside the band)" in inside.text
    assert "Resolved inside the band" not in beyond.text
    assert "at 30 rad/s" not in unresolved.text


def test_the_sampled_verdict_names_both_forms_and_the_damping_at_the_mode(study):
    v = verdicts(_plant(study, _mode(), zeta=0.5))["sampled"]
    assert "c2 w_xx passive" in v.text and "all held" in v.text
    assert "inside the validity band, ratio" in v.text and "above the band" in v.text


def test_coinciding_design_subspaces_draw_no_conclusion(study):
    def angled(deg):
        angles = tuple(SubspaceAngle(order=1, strain=s, metric="energy", angles_deg=(deg, 0.0)) for s in (True, False))
        return verdicts(dataclasses.replace(study, subspace_angles=angles))["reduction_family"]

    same = angled(0.04)
    assert same.status == "indistinguishable" and "cannot separate" in same.heading
    assert "no conclusion" in same.text and "not the choice of modal states" not in same.heading
    apart = angled(20.0)
    assert apart.status in ("same", "differs") and "cannot separate" not in apart.heading
    assert "20 degrees" in apart.text


def test_an_unresolved_veto_reaches_the_convergence_verdict(study):
    i = next(i for i, p in enumerate(study.paper)
             if p.variant == "patches" and p.realisation == "free_end" and p.patches is None)
    before = verdicts(study)["convergence"]
    stab = list(study.paper_stability)
    stab[i] = dataclasses.replace(stab[i], resolution=_mode(resolved=False))
    after = verdicts(dataclasses.replace(study, paper_stability=tuple(stab)))["convergence"]
    assert "from the free end, distributed (rate, unresolved)" in after.text
    assert "from the free end, distributed (rate" not in before.text


@pytest.fixture(scope="module")
def mapped():
    from vfm_analysis.spillover.study import run

    return run(intervals=16, modes=(1,), patches=(1,), paper_intervals=(8,), observer_scales=(1.0,),
               sample_rates=(1e3,), sampling_filters=(None,), modal_truth_modes=6, convergence_intervals=(),
               simulate=False, balanced=False, comparator_modes=(1,), progress=False)


def test_the_map_has_the_fixed_cutoffs_the_rule_and_nyquist_and_its_zeta_brackets_stability(mapped):
    from vfm_analysis.spillover import critical as cr
    from vfm_analysis.spillover.models import plant_model
    from vfm_analysis.spillover.passive import SampledLoopSpec, hold_lag_cutoff_hz

    points = mapped.cutoff_map
    assert {p.passive_piezo for p in points} == {False, True}
    for form in (False, True):
        row = sorted((p for p in points if p.passive_piezo == form), key=lambda p: p.cutoff_hz)
        assert [p.origin for p in row].count("rule") == 1 and row[-1].origin == "nyquist"
        assert row[-1].cutoff_hz == 500.0 and {100.0, 300.0} <= {p.cutoff_hz for p in row}
        rule = next(p for p in row if p.origin == "rule")
        assert rule.cutoff_hz == pytest.approx(hold_lag_cutoff_hz(mapped.params, 1e3, passive_piezo=form))
    truth = plant_model("fd", 16, mapped.params)
    for p in points:
        if p.stable or p.critical_zeta is None:
            continue
        loop = SampledLoopSpec.make(p.sample_rate, "modal_lowpass", passive_piezo=p.passive_piezo,
                                    cutoff_hz=p.cutoff_hz)
        above, tol_a = cr.abscissa_of(loop.eigenvalues(truth.damped(zeta=p.critical_zeta * 1.001)))
        below, tol_b = cr.abscissa_of(loop.eigenvalues(truth.damped(zeta=p.critical_zeta / 1.1)))
        assert above <= tol_a and below > tol_b
    summary = mapped.as_dict()
    assert len(summary["cutoff_map"]) == len(points)
    assert summary["settings"]["map_rule"] == "hold_lag_cutoff_hz"


def test_the_map_verdict_flips_when_the_rule_cutoff_is_unstable(mapped):
    planted = tuple(dataclasses.replace(p, stable=False, spectral_abscissa=3.0, critical_zeta=0.2)
                    if p.origin == "rule" else p for p in mapped.cutoff_map)
    w = verdicts(dataclasses.replace(mapped, cutoff_map=planted))["cutoff_map"]
    calm = tuple(dataclasses.replace(p, stable=True, spectral_abscissa=-1.0, critical_zeta=0.0)
                 for p in mapped.cutoff_map)
    x = verdicts(dataclasses.replace(mapped, cutoff_map=calm))["cutoff_map"]
    assert w.status == "rule_fails:2/2" and "unstable at 2 of 2 rates" in w.heading
    assert x.status == "rule_stable" and "stable undamped up to 500 Hz" in x.text


def test_the_comparators_are_in_the_study_and_their_verdict_follows_the_data(mapped):
    kinds = {d.kind for d in mapped.designs}
    assert {"lqg_rolloff", "collocated_rate"} <= kinds
    v = verdicts(mapped)["comparators"]
    rate = [d for d in mapped.designs if d.kind == "collocated_rate" and d.truth_model == "fd"]
    assert all(d.stable_truth for d in rate)   # passive by duality (test_comparators proves it)
    assert "Collocated tip rate feedback (n = 1): 1 of 1 stable" in v.text

    def calm(d):
        s = -1.0 - np.abs(d.eigenvalues_truth.real) + 1j * d.eigenvalues_truth.imag
        return dataclasses.replace(d, eigenvalues_truth=s, spectral_abscissa_truth=float(np.max(s.real)))

    quiet = verdicts(dataclasses.replace(mapped, designs=tuple(calm(d) for d in mapped.designs)))["comparators"]
    assert quiet.status == "stable" and quiet.heading == "The comparators are stable on the undamped truth"
    loud = tuple(dataclasses.replace(d, spectral_abscissa_truth=5.0,
                                     eigenvalues_truth=np.append(d.eigenvalues_truth, [5 + 40j, 5 - 40j]))
                 if d.kind == "collocated_rate" else d for d in mapped.designs)
    assert verdicts(dataclasses.replace(mapped, designs=loud))["comparators"].status.endswith("unstable")


def test_the_physical_link_is_rendered_beside_the_paper_s(study):
    """Section 7 formats both studies' verdicts side by side; a planted change in the physical one shows."""
    from vfm_analysis.model.params import physical
    from vfm_analysis.reporting.spillover import render
    from vfm_analysis.spillover.settings import PHYSICAL_REDUCED
    from vfm_analysis.spillover.study import run

    options = dict(PHYSICAL_REDUCED, intervals=16, paper_intervals=(8, 16), convergence_intervals=(16, 32),
                   patches=(2,), modal_truth_modes=8)
    phys = run(physical(), progress=False, **options)
    assert phys.as_dict()["settings"]["parameter_set"] == "physical"
    text = render(study, "figs", physical=phys)
    section = text[text.index("## 7. A physical link beside the paper's"):]
    mine, theirs = verdicts(study), verdicts(phys)
    for key in mine.keys:
        row = next(line for line in section.splitlines() if line.startswith(f"| {key} |"))
        assert mine[key].heading in row
        if key in theirs.keys:
            assert theirs[key].heading in row
    lo, hi = phys.as_dict()["settings"]["damping_band_at_mode"]
    assert f"{lo:.2%} to {hi:.2%}" in section
    assert "## 7." not in render(study, "figs")


def test_a_sampled_eigenvalue_is_never_placed_inside_the_band_on_its_principal_value():
    """s = log(z) / T folds the frequency into |Im s| <= pi / T: inside the band is not certain, beyond it is."""
    from vfm_analysis.spillover.study import _aliased

    inside = _aliased(_mode(within=True))
    assert inside.unstable[0].within_validity is None and not inside.converged
    assert inside.unstable_mode()["resolved"] is False
    # beyond the band on the principal value is certain; low in the grid is not: unplaced is unresolved
    beyond = _aliased(_mode(within=False))
    assert beyond.unstable[0].within_validity is False and not beyond.converged
    # placed on its physical branch by its eigenvector (spillover.aliasing): it stands as it is
    placed = _aliased(_mode(within=True), {complex(5.0, 30.0)})
    assert placed == _mode(within=True) and placed.converged


# ------------------------------------------------------------ sentences quote converged values only


def _with_convergence(study, coarse, fine, *, crossing_resolved=True):
    """Every loop of ``study`` given a planted convergence: rate and both critical dampings ``coarse`` on
    N = 20 and ``fine`` on N = 40, decided by resolved eigenvalues (the crossing as ``crossing_resolved``)."""
    from vfm_analysis.spillover import critical as cr

    cross = rs.TrackedEigenvalue(rates=(0.1, 0.1), frequencies_rad_s=(300.0, 300.0), agrees=crossing_resolved,
                                 below_fraction=True, within_validity=False, intervals=(20, 40))

    def plant(st):
        if st is None or st.convergence is None:
            return st
        conv = cr.Convergence((20, 40), (coarse, fine),
                              tuple(dataclasses.replace(st.eta, value=v) for v in (coarse, fine)),
                              tuple(dataclasses.replace(st.zeta, value=v) for v in (coarse, fine)), (1e-9, 1e-9))
        return dataclasses.replace(st, convergence=conv, resolution=_mode(), crossing={"eta": cross, "zeta": cross})

    return dataclasses.replace(study, design_stability=tuple(plant(s) for s in study.design_stability),
                               paper_stability=tuple(plant(s) for s in study.paper_stability))


@pytest.mark.parametrize("key", ["truncation", "patches", "sampled"])
def test_a_value_known_on_a_coarse_grid_only_is_not_quoted(study, key):
    # grids disagree (0.0777 on N = 20, 0.0333 on N = 40): neither value is quoted, "not converged" is said
    text = verdicts(_with_convergence(study, 0.0777, 0.0333))[key].text
    assert "0.0777" not in text and "0.0333" not in text and "not converged" in text
    # grids agree: the finest grid's value is quoted, the coarse one is not
    text = verdicts(_with_convergence(study, 0.0336, 0.0333))[key].text
    assert "0.0333" in text and "0.0336" not in text
    # grids agree but the eigenvalue crossing last at the critical damping is unresolved: the dampings are not
    # quoted (the rate, decided by the resolved undamped rightmost, still is)
    text = verdicts(_with_convergence(study, 0.0336, 0.0333, crossing_resolved=False))[key].text
    assert "not converged" in text
    if key != "patches":
        assert "0.0333" in text
    assert "eta 0.0333" not in text and "zeta 0.0333" not in text
