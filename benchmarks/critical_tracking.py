"""The critical-damping searches with and without tracked decisions, side by side (not part of the tests).

    python benchmarks/critical_tracking.py [--full]

Runs the spillover study (by default a reduced one: design orders 2 and 4,
observer scale 1, 4 patches, 1e4 Hz, no nonlinear runs, no balanced designs;
``--full``: the default study without the nonlinear runs) serially, once with
every decision of :func:`vfm_analysis.spillover.critical.critical_damping` by
the dense eigensolve (``tracking=False``) and once with the tracked decisions,
and prints the CPU and wall time of each and whether the two JSON summaries
are byte for byte identical. The two runs alternate in one process, dense
first; CPU time is the figure to compare on a shared machine.
"""

from __future__ import annotations

import argparse
import json
import time

from vfm_analysis.spillover import critical as cr
from vfm_analysis.spillover.study import run

REDUCED = dict(modes=(2, 4), observer_scales=(1.0,), sample_rates=(1e4,), patches=(4,), paper_intervals=(10,))


def measure(full: bool = False) -> dict:
    """{"dense": (cpu s, wall s), "tracked": (cpu s, wall s), "identical": bool}."""
    options = dict({} if full else REDUCED, simulate=False, balanced=False, progress=False, workers=1)
    original = cr.critical_damping
    out, texts = {}, {}
    for label, tracking in (("dense", False), ("tracked", True)):
        cr.critical_damping = lambda *a, _t=tracking, **k: original(*a, **dict(k, tracking=_t))
        try:
            wall, cpu = time.perf_counter(), time.process_time()
            texts[label] = json.dumps(run(**options).as_dict(), sort_keys=True)
            out[label] = (time.process_time() - cpu, time.perf_counter() - wall)
        finally:
            cr.critical_damping = original
    out["identical"] = texts["dense"] == texts["tracked"]
    return out


def main() -> None:
    """Print the measurement."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--full", action="store_true", help="the default study (without the nonlinear runs)")
    result = measure(parser.parse_args().full)
    for label in ("dense", "tracked"):
        cpu, wall = result[label]
        print(f"{label}: {cpu:.1f} s CPU, {wall:.1f} s wall")
    print(f"CPU ratio {result['dense'][0] / result['tracked'][0]:.2f}; identical JSON: {result['identical']}")


if __name__ == "__main__":
    main()
