"""The gait-switch experiment (Sec. IV): what event location buys. Printed.

The same system in DNV's libcosim (fixed step, Jacobi, no event location) and in our master
with event location switched off: how far each lands from the event-located run (hip state
at the grid points, whether it still walks). Wall times of the experiment against the
compiled floor and the monolithic run: benchmarks/bench_master.py.
Run: python benchmarks/bench_gait_switch.py
"""
import os
import sys

os.environ.setdefault("VSKWALK_FMU_NUMBA", "1")   # as `vskwalk gait-switch` runs the FMUs

import numpy as np

from _common import timed  # noqa: E402  (puts the project on sys.path)

from fmus.build import cached_fmus  # noqa: E402
from orchestration import gait_switch as gs  # noqa: E402
from orchestration.libcosim_host import LibcosimError, run_libcosim  # noqa: E402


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
    fmu_dir = cached_fmus()
    co = gs.run_cosim(scenario, fmu_dir)
    print(f"gait-switch, {scenario.stop_time:g} s simulated at h = {scenario.step * 1e3:g} ms; "
          "what event location buys (reference: our master with events located):")
    _, no_events = timed(lambda: gs.run_cosim(scenario, fmu_dir, locate_events=False))
    compare("our master, no event location", no_events.data, co.data, scenario.step)
    system = gs.scenario_system(scenario)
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
    os._exit(0)   # pythonfmu's library must not be finalised (docs/fmus.md)
