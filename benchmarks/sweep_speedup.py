"""Serial against dask for one sweep, measured side by side in one run (not part of the tests).

    python benchmarks/sweep_speedup.py [SPEC.toml] [--workers K] [--repeats R]

Runs the sweep serially and on a LocalCluster of K workers (default 2), R
times each, alternating, and prints the wall times (cluster start-up
included: it is what a user waits for), the speed-up of the medians and
whether the tables are byte-for-byte identical. Default spec:
reports/configs/robustness_proposed.toml (200 runs).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from vfm_analysis.studies import sweep

HERE = Path(__file__).resolve().parent


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("spec", nargs="?", type=Path, default=HERE.parent / "reports/configs/robustness_proposed.toml")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args()
    spec = sweep.load_spec(args.spec)
    sweep.warm_up()  # the compiled kernel in this process, as the workers' warm-up does in theirs
    times = {"serial": [], "dask": []}
    tables = {}
    with tempfile.TemporaryDirectory() as scratch:
        for r in range(args.repeats):
            for kind in ("serial", "dask"):
                out = Path(scratch) / f"{kind}{r}"
                start = time.perf_counter()
                options = {"serial": True} if kind == "serial" else {"workers": args.workers}
                sweep.run(spec, out, progress=False, log=None, **options)
                times[kind].append(time.perf_counter() - start)
                tables.setdefault(kind, (out / sweep.TABLE_FILE).read_bytes())
                print(f"{kind:6s} run {r + 1}: {times[kind][-1]:.2f} s", flush=True)
    serial, dask = statistics.median(times["serial"]), statistics.median(times["dask"])
    print(f"{spec.runs} runs, estimated serial cost {sweep.estimated_seconds(spec):.1f} s")
    print(f"median serial {serial:.2f} s, dask LocalCluster of {args.workers} workers {dask:.2f} s, "
          f"speed-up {serial / dask:.2f}x; tables identical: {tables['serial'] == tables['dask']}")


if __name__ == "__main__":
    main()
