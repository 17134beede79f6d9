"""Cost of a robustness map (issue 14's floor: a 20 x 20 push map of the controlled S-SLIP
through the master and the FMUs at most 1.5 s of wall time per case on the 2-core machine).

Prints the wall time per case of the push map on the process pool (all cores) and on a
Dask LocalCluster with as many workers, beside one case run alone in this process (the
baseline: what a case costs without a scheduler), and checks that both schedulers wrote the
same CSV. Warm caches: FMUs built and each worker's kernels compiled in a first small map
that is not timed.
Run: python benchmarks/bench_robustness.py [--quick]   (--quick: a 5 x 4 map)
"""
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("VSKWALK_FMU_NUMBA", "1")   # as the CLI runs the FMUs

import numpy as np  # noqa: E402

from _common import timed  # noqa: E402  (puts the project on sys.path)

from fmus.build import cached_fmus  # noqa: E402
from orchestration.robustness import cases, robustness_case, robustness_map  # noqa: E402
from orchestration.sweep import fmu_bundle  # noqa: E402

QUICK = "--quick" in sys.argv
N_MAGNITUDE, N_PHASE = (5, 4) if QUICK else (20, 20)
WORKERS = os.cpu_count() or 1


def main():
    fmu_dir = cached_fmus()
    grid = cases(["push"], np.linspace(-40.0, 40.0, N_MAGNITUDE),
                 np.arange(N_PHASE) / N_PHASE, [])
    local = {"fmu_dir": str(fmu_dir)}
    one = {"disturbance": "push", "magnitude": 10.0, "phase": 0.25}
    robustness_case(one, {**local, "gait": "slow"}, 60.0)          # warm: kernels, nominal
    alone, _ = timed(lambda: robustness_case(one, {**local, "gait": "slow"}, 60.0))
    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        shipped = {"fmus": fmu_bundle(fmu_dir)}
        for name, shared, scheduler in (("warm-p", local, "processes"),
                                        ("warm-d", shipped, "local")):
            robustness_map("slow", grid[:WORKERS], folder / f"{name}.csv", shared,
                           scheduler=scheduler, workers=WORKERS)
        t_pool, _ = timed(lambda: robustness_map("slow", grid, folder / "pool.csv", local,
                                                 workers=WORKERS))
        start = time.perf_counter()
        robustness_map("slow", grid, folder / "dask.csv", shipped, scheduler="local",
                       workers=WORKERS)
        t_dask = time.perf_counter() - start    # with the cluster's start (about 2 s)
        same = (folder / "pool.csv").read_bytes() == (folder / "dask.csv").read_bytes()
    n = len(grid)
    print(f"push map of the slow gait: {N_MAGNITUDE} x {N_PHASE} = {n} cases, "
          f"{WORKERS} workers, through the master and the FMUs")
    print(f"  one case alone in this process  {alone:6.2f} s")
    print(f"  process pool                     {t_pool / n:6.2f} s per case "
          f"({t_pool:.1f} s; {alone * n / t_pool:.2f}x the cases alone)")
    print(f"  Dask LocalCluster                {t_dask / n:6.2f} s per case "
          f"({t_dask:.1f} s with its start; {alone * n / t_dask:.2f}x the cases alone)")
    print(f"  floor: at most 1.5 s per case: {'met' if max(t_pool, t_dask) / n <= 1.5 else 'NOT met'}"
          f"; same CSV on both: {same}")


if __name__ == "__main__":
    main()
    sys.stdout.flush()
    os._exit(0)   # pythonfmu's library must not be finalised (docs/fmus.md)
