"""Balanced-truncation designs inside the spillover study: JSON contract and the family verdict."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from vfm_analysis.spillover import study as spillover_study
from vfm_analysis.spillover.verdicts import family_pairs, verdicts


@pytest.fixture(scope="module")
def small_study():
    # A small study (N = 20, n = 1, 2): the contract and the verdict logic, not the report's numbers.
    return spillover_study.run(intervals=20, modes=(1, 2), patches=(1,), paper_intervals=(10,),
                               observer_scales=(1.0,), sample_rates=(1e4,), sampling_filters=(None,),
                               convergence_intervals=(), modal_truth_modes=8, sim_intervals=10, simulate=False,
                               progress=False)


def test_json_entries_carry_their_reduction_order_and_bound(small_study):
    designs = small_study.as_dict()["designs"]
    balanced = [d for d in designs if d.get("reduction") == "balanced"]
    modal = [d for d in designs if d.get("reduction") == "modal"]
    papers = [d for d in designs if d.get("realisation") is not None]
    assert len(balanced) == 4 and len(modal) >= 4 and papers
    for d in balanced:
        assert d["design_modes"] in (1, 2)
        assert d["hankel_bound"] > 0 and np.isfinite(d["hankel_bound"])
        assert set(d["critical_damping"]) >= {"eta", "zeta", "eta_max", "zeta_max"}
    assert all("hankel_bound" not in d for d in modal)
    assert all(d["reduction"] is None for d in papers)
    # A lower order discards more: its bound is larger (the tail of Hankel singular values is longer).
    for strain in (True, False):
        bounds = {d["design_modes"]: d["hankel_bound"] for d in balanced if d["settings"]["strain"] == strain}
        assert bounds[1] > bounds[2]


def test_pairs_are_formed_by_order_and_sensors(small_study):
    pairs = family_pairs(small_study)
    assert sorted((p.design_modes, p.strain) for p in pairs) == [(1, False), (1, True), (2, False), (2, True)]
    for p in pairs:
        assert p.modal.design_modes == p.balanced.design_modes
        assert p.modal.truth_size == p.balanced.truth_size == 20


def test_family_verdict_flips_when_one_balanced_design_is_made_stable(small_study):
    # The two families design on the same subspaces here (angles of hundredths of a degree): no conclusion.
    assert verdicts(small_study)["reduction_family"].status == "indistinguishable"
    # With subspaces planted apart, the comparison of the verdicts decides.
    from vfm_analysis.spillover.angles import SubspaceAngle

    apart = tuple(dataclasses.replace(a, angles_deg=(30.0,) + tuple(a.angles_deg[1:]))
                  for a in small_study.subspace_angles)
    assert isinstance(apart[0], SubspaceAngle)
    small_study = dataclasses.replace(small_study, subspace_angles=apart)
    base = verdicts(small_study)["reduction_family"]
    assert base.status == "same"  # on this small study every pair agrees (both unstable undamped)
    # Plant: the first balanced design stable on the truth where its modal twin is unstable (or vice versa).
    pairs = family_pairs(small_study)
    target = pairs[0]
    flip = -1.0 if target.modal.spectral_abscissa_truth > 0 else 10.0
    eig = target.balanced.eigenvalues_truth.copy()
    eig = eig - eig.real.max() + flip  # move the whole spectrum so its abscissa is `flip`
    planted = dataclasses.replace(target.balanced, spectral_abscissa_truth=float(flip), eigenvalues_truth=eig)
    balanced = tuple(planted if ev is target.balanced else ev for ev in small_study.balanced)
    changed = verdicts(dataclasses.replace(small_study, balanced=balanced))["reduction_family"]
    assert changed.status == "differs"
    assert f"n = {target.design_modes}" in changed.text


def test_no_balanced_designs_no_family_verdict(small_study):
    empty = dataclasses.replace(small_study, balanced=(), balanced_stability=())
    assert "reduction_family" not in verdicts(empty).keys


def test_every_file_of_the_spillover_writer_is_in_its_manifest(small_study, tmp_path):
    # vfm report replaces reports/figures/spillover only if every entry is one the writer writes.
    from vfm_analysis.reporting.spillover import write_outputs
    from vfm_analysis.results.manifest import foreign_entries

    out = tmp_path / "spillover"
    out.mkdir()
    write_outputs(small_study, out)
    assert foreign_entries(out, "spillover.json") == []
