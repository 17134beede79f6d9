"""The biped walk (Sec. VII): what co-simulation costs against the monolithic mirror. Printed.

For the stiffness-controlled walk (STOP_TIME s simulated, default 10 s; 1 ms, touch-downs and lift-offs
located), with ideal and with vsaUT-II knee actuators: wall time of the three FMUs under
the master (FMU kernels compiled with numba, as the CLI runs them) and of the monolithic
mirror (orchestration.monolithic.BipedLoop) in the same process, their ratio, the real-time
factors, and whether the two agree (they should to the last bit). The reference is fitted
to a monolithic passive run first (not timed).
Run: python benchmarks/bench_biped_walk.py [STOP_TIME]
"""
import os
import sys

os.environ.setdefault("VSKWALK_FMU_NUMBA", "1")   # as `vskwalk biped-walk` runs the FMUs

import numpy as np

from _common import ROOT, timed  # noqa: E402  (puts the project on sys.path)

from fmus.build import build_fmus  # noqa: E402
from orchestration import biped_walk as bw  # noqa: E402


def main(stop_time: float = 10.0):
    fmu_dir = ROOT / "build" / "bench_fmus"
    build_fmus(fmu_dir)
    reference, _ = bw.passive_reference(bw.run_passive())
    bw.run_cosim(fmu_dir, bw.WALK_CONTROL, reference, stop_time=0.01)   # load, compile
    for name, vsa in bw.KNEE_ACTUATORS.items():
        t_mono, mono = timed(lambda: bw.run_walk(reference, stop_time, vsa=vsa))
        t_co, co = timed(lambda: bw.run_cosim(fmu_dir, bw.WALK_CONTROL, reference, stop_time,
                                              vsa=vsa))
        same = len(co.data) == len(mono.data) and all(
            np.array_equal(co[v], mono[v]) for v in ("time", "plant.x", "plant.y", "plant.vx"))
        steps = bw.summarize(co)["steps"]
        print(f"[{name}] {stop_time:g} s walk, {steps} steps, {len(co.events)} located events: "
              f"co-simulation {t_co:.2f} s wall ({stop_time / t_co:.2f}x real time), "
              f"monolithic {t_mono:.2f} s ({stop_time / t_mono:.2f}x); ratio "
              f"{t_co / t_mono:.2f}; identical trajectories: {same}")


if __name__ == "__main__":
    main(float(sys.argv[1]) if len(sys.argv) > 1 else 10.0)
