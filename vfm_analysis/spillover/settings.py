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

#: Largest omega_top^2 T [rad^2/s] of a sampled loop the study computes: its one-period map is the matrix
#: exponential of a first-order matrix whose largest entries are omega_top^2 (the stiffness over the node
#: masses), times the sample period T. Measured with the paper's law at 1 kHz on N = 10, 40, 80 (EI raised
#: from 1e8 to 1e40): the map came out non-finite from omega_top^2 T = 1.5e40 on (erratically: 4e40 and
#: 1.5e41 passed), never at 6.3e39 or below; the paper's link has 3.2e9 and the physical one 2.1e10 at
#: N = 320 and 1 kHz.
MAX_SAMPLED_SCALE = 1e35


def check_sampled_scale(plant, intervals, sample_rates) -> None:
    """Refuse, before a study, plant constants whose sampled loops overflow on its finest grid.

    The finest grid decides (the scale grows as N^4: a constant that passes on the coarsest grid can
    overflow after minutes on the finest). ``omega_top`` is bounded by 4 sqrt(EI / rho) / dx^2, the top
    of the FD stencil (within 2 % of the grid's own, :func:`~vfm_analysis.spillover.resolution.top_frequency`);
    no matrix is built.

    Parameters
    ----------
    plant : Plant
        Physical constants (``EI``, ``rho``, ``L``).
    intervals : iterable of int
        Every grid N of the study.
    sample_rates : iterable of float
        The sampled loops' rates [Hz].

    Raises
    ------
    ValueError
        One line naming the grid, the rate, the scale and the constants to check.

    Examples
    --------
    >>> from vfm_analysis.model.params import paper
    >>> check_sampled_scale(paper().plant, (10, 80, 320), (1e3, 1e4))
    >>> try:
    ...     check_sampled_scale(paper().replace(plant={"EI": 1e37}).plant, (10, 320), (1e3,))
    ... except ValueError as exc:
    ...     print(str(exc).split(" (")[1].split(";")[0])
    omega_top^2 T = 1.6e+47, at most 1e+35 is computed)
    """
    n = max(int(v) for v in intervals)
    rate = min(float(r) for r in sample_rates)
    dx = plant.L / n
    scale = 16.0 * plant.EI / (plant.rho * dx**4) / rate
    if not scale <= MAX_SAMPLED_SCALE:  # NaN refused too
        raise ValueError(f"plant.EI = {plant.EI:g}, plant.rho = {plant.rho:g}: the sampled loops at {rate:g} Hz cannot "
                         f"be computed on the N = {n} grid (omega_top^2 T = {scale:.2g}, at most "
                         f"{MAX_SAMPLED_SCALE:g} is computed); lower plant.EI, raise plant.rho, or use fewer intervals")
