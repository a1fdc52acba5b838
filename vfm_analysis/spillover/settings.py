"""Default settings of the spillover study (kept free of heavy imports for the CLI)."""

#: Modal damping ratios [-] of real light metal links in their first modes (reports/spillover.md cites them).
ZETA_BAND = (0.001, 0.02)

#: Defaults of :func:`vfm_analysis.spillover.study.run` and of ``vfm spillover``.
DEFAULTS = dict(
    intervals=80,
    modes=(1, 2, 3, 4, 6),
    patches=(1, 2, 4, 8),
    paper_intervals=(10, 20, 40, 80, 160, 320),
    observer_scales=(1e-2, 1.0, 1e2),
    sample_rates=(1e3, 1e4, 1e5),
    sampling_filters=(None, "modal_lowpass"),
    # The sampled law in both forms: the whole voltage held (False), c2 w_xx the layer's own (True).
    piezo_forms=(False, True),
    # The sample rate x cutoff map of the filtered sampled law (on the main grid, critical zeta where unstable).
    cutoff_map=True,
    # Orders of the comparators (LQG with roll-off, collocated tip rate feedback); () for none.
    comparator_modes=(2, 4),
    convergence_intervals=(80, 160, 320),
    modal_truth_modes=20,
    sim_intervals=20,
)

#: The reduced configuration of the study on the physical link (``vfm report`` runs it beside the paper's):
#: one design order, the patch layouts 2 and 4, the sampled law at 10 kHz in both piezo forms with and
#: without the filter, two grids, no nonlinear runs, no balanced designs, no map, one comparator order.
PHYSICAL_REDUCED = dict(
    intervals=40,
    modes=(2,),
    patches=(2, 4),
    paper_intervals=(40, 80),
    observer_scales=(1.0,),
    sample_rates=(1e4,),
    sampling_filters=(None, "modal_lowpass"),
    piezo_forms=(False, True),
    convergence_intervals=(40, 80),
    modal_truth_modes=12,
    simulate=False,
    balanced=False,
    cutoff_map=False,
    comparator_modes=(2,),
)
