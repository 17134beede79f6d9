"""The gait-switch experiment (Sec. IV): wall time, and what event location buys. Printed.

1. Wall time of the whole run (12.5 s simulated, 1 ms): co-simulation (three FMUs under the
   master, events located) vs the monolithic sampled-data reference (numba), in one process.
2. The same system in DNV's libcosim (fixed step, Jacobi, no event location) and in our
   master with event location switched off: how far each lands from the event-located run
   (hip state at the grid points, VLO heights, whether it still walks).
Run: python benchmarks/bench_gait_switch.py
"""
import os
import sys
import tempfile
from pathlib import Path

os.environ.setdefault("VSKWALK_FMU_NUMBA", "1")   # as `vskwalk gait-switch` runs the FMUs

import numpy as np

from _common import timed  # noqa: E402  (puts the project on sys.path)

from fmus.build import build_fmus  # noqa: E402
from orchestration import gait_switch as gs  # noqa: E402
from orchestration.libcosim_host import LibcosimError, run_libcosim  # noqa: E402
from orchestration.system import load_system  # noqa: E402


def grid_rows(data, step):
    k = np.round(data["time"] / step)
    on_grid = np.abs(data["time"] - k * step) < 1e-12
    return data[on_grid]


def compare(name, data, reference, step):
    a, b = grid_rows(data, step), grid_rows(reference, step)
    n = min(len(a), len(b))
    dy = np.max(np.abs(a["plant.y"][:n] - b["plant.y"][:n]))
    dv = np.max(np.abs(a["plant.vx"][:n] - b["plant.vx"][:n]))
    walked = a["time"][n - 1]
    print(f"  {name:<34} walked to t = {walked:5.2f} s, max |Δy| = {dy:.2e} m, "
          f"max |Δvx| = {dv:.2e} m/s, x_end = {a['plant.x'][n - 1]:.3f} m "
          f"(event-located: {b['plant.x'][n - 1]:.3f} m)")


def main():
    scenario = gs.Scenario()
    fmu_dir = Path(tempfile.mkdtemp())
    build_fmus(fmu_dir)
    gs.run_monolithic(gs.Scenario(stop_time=0.05))  # compile
    gs.run_cosim(gs.Scenario(stop_time=0.01), fmu_dir)  # load, compile the FMU kernels
    t_mono, mono = timed(lambda: gs.run_monolithic(scenario))
    t_co, co = timed(lambda: gs.run_cosim(scenario, fmu_dir))
    sim_t = scenario.stop_time
    print(f"gait-switch, {sim_t:g} s simulated at h = {scenario.step * 1e3:g} ms "
          f"(FMU kernels: {'numba' if os.environ['VSKWALK_FMU_NUMBA'] == '1' else 'plain Python'}):")
    print(f"  co-simulation (3 FMUs, events located) {t_co:6.2f} s = {sim_t / t_co:.2f}x real time")
    print(f"  monolithic sampled-data (numba)        {t_mono:6.2f} s = {sim_t / t_mono:.1f}x real time"
          f" -> co-sim / monolithic = {t_co / t_mono:.1f}x")
    print("what event location buys (reference: our master with events located):")
    _, no_events = timed(lambda: gs.run_cosim(scenario, fmu_dir, locate_events=False))
    compare("our master, no event location", no_events.data, co.data, scenario.step)
    system = load_system(gs.SYSTEM)
    system.component("controller").parameters.update(scenario.controller_parameters())
    try:
        t_lc, lc = timed(lambda: run_libcosim(system, fmu_dir, scenario.stop_time, scenario.step))
        compare(f"libcosim (Jacobi, {t_lc:.1f} s wall)", lc, co.data, scenario.step)
    except LibcosimError as err:
        rows = getattr(err, "rows", None)
        print(f"  libcosim stopped: {err}")
        if rows is not None and len(rows):
            compare("libcosim (until it stopped)", rows, co.data, scenario.step)


if __name__ == "__main__":
    main()
    sys.stdout.flush()
    os._exit(0)   # pythonfmu at interpreter shutdown, see tests/conftest.py
