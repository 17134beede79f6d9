"""Speed of the biped plant (plant/biped.py). Printed, never asserted.

  * walking: the passive walk (Fig. 11, 2 s) run once under the in-process master, its
    plant inputs at every communication point replayed on a fresh plant: µs per 1 ms
    communication step (advance() + outputs()), the compiled DOP853 ("DOP853") against
    scipy's solver stepped from Python ("scipy-DOP853", what advance() did before), at the
    walk's tolerances and at the defaults; and the master's trials per located event;
  * wall time per simulated second for the drop test (2 cm drop, feet 0.3 m apart,
    ζ = 196.6 N m/rad, hip PD sampled at 1 ms): the first 0.5 s (impact, bounce) and
    0.5–3 s (settling, standing); flight without contact (free fall with moving legs);
    standing with advance() every 0.1 ms instead of 1 ms (restart cost);
with the numba-compiled kernel and, in a subprocess, in plain Python (as inside an FMU,
VSKWALK_NO_NUMBA=1); then the drop under the master with FMUs.
Run: ``python benchmarks/bench_biped.py`` (``--walk``: the walking comparison only).
"""
import os
import subprocess
import sys
import time

import _common  # noqa: F401  (project root on sys.path)

from plant.biped import BipedSimulator, standing_state
from plant.biped_model import BipedParams

ZETA0 = 196.6
WALK_TIME = 2.0


def recorded_walk():
    """(start state, master result) of the passive walk under the in-process master."""
    from orchestration import biped_walk as bw
    from plant.biped_start import PASSIVE_START
    state = bw.start_state(BipedParams(), bw.PASSIVE_CONTROL, PASSIVE_START)
    return state, bw.run_passive(WALK_TIME)


def replay(state, data, method, rtol, atol):
    """Wall seconds of the plant calls replaying the recorded inputs at every point."""
    sim = BipedSimulator(BipedParams(), state, method=method, rtol=rtol, atol=atol)
    columns = [data[c] for c in ("actuator.zeta_left", "actuator.zeta_right",
                                 "actuator.beta_eq_left", "actuator.beta_eq_right",
                                 "controller.hip_torque_cmd")]
    times = data["time"]
    wall = 0.0
    for k in range(len(times) - 1):
        z_l, z_r, b_l, b_r, tau = (float(c[k]) for c in columns)
        start = time.perf_counter()
        sim.set_knee(z_l, z_r, b_l, b_r)
        sim.set_hip_torque(tau)
        sim.outputs()
        sim.advance(float(times[k + 1]))
        wall += time.perf_counter() - start
    return wall


def walking():
    from orchestration.biped_walk import SIM_OPTIONS
    recorded_walk()                                  # compile and load outside the timing
    state, result = recorded_walk()
    steps = round(WALK_TIME / 1e-3)
    trials = [e.iterations for e in result.events]
    print(f"[numba] passive walk, {WALK_TIME:g} s, {len(result.events)} events located by the "
          f"master in {min(trials)}–{max(trials)} trials each")
    for label, tol in (("walk's", SIM_OPTIONS), ("default", {"rtol": 1e-8, "atol": 1e-9})):
        cost = {m: min(replay(state, result.data, m, **tol) for _ in range(3)) / steps * 1e6
                for m in ("DOP853", "scipy-DOP853")}
        print(f"[numba] walking, {label} tolerances (rtol {tol['rtol']:g}, atol {tol['atol']:g}):"
              f" {cost['DOP853']:.0f} µs per 1 ms step compiled, {cost['scipy-DOP853']:.0f} µs "
              f"with scipy's DOP853: {cost['scipy-DOP853'] / cost['DOP853']:.1f}x")


def drop_run(t_end, h=1e-3, sub=1, t_split=0.5):
    p = BipedParams()
    s = standing_state(p, 0.3, 0.02)
    sim = BipedSimulator(p, s, zeta=(ZETA0, ZETA0))
    ref = s[3] - s[2]
    sim.outputs()                                   # compile outside the timing
    times = []
    t = time.perf_counter()
    n = int(round(t_end / h))
    for k in range(n):
        o = sim.outputs()
        sim.set_hip_torque(-200.0 * (o["hip_angle"] - ref) - 10.0 * o["dhip_angle"])
        for j in range(sub):
            sim.advance(k * h + (j + 1) * h / sub)
        if abs((k + 1) * h - t_split) < 0.5 * h:
            times.append(time.perf_counter() - t)
            t = time.perf_counter()
    times.append(time.perf_counter() - t)
    return times, sim


def flight_run(t_end):
    p = BipedParams(contact_enabled=False)
    s = standing_state(p, 0.3, 5.0)
    s[6:12] = [0.3, 2.0, 1.0, -2.0, 1.5, -1.0]
    sim = BipedSimulator(p, s)
    sim.outputs()
    t = time.perf_counter()
    for k in range(int(t_end / 1e-3)):
        sim.advance((k + 1) * 1e-3)
    return time.perf_counter() - t


def main(plain=False):
    label = "plain Python" if plain else "numba"
    T = 1.0 if plain else 3.0
    times, sim = drop_run(T)
    print(f"[{label}] drop test, impact 0–0.5 s: {times[0] / 0.5:.3f} s wall per simulated s")
    print(f"[{label}] drop test, standing 0.5–{T:g} s: {times[1] / (T - 0.5):.3f} s wall per "
          f"simulated s")
    if not plain:
        o = sim.outputs()
        print(f"          at t = {sim.t:g} s: ΣFn/W − 1 = "
              f"{(o['Fn_left'] + o['Fn_right']) / (sim.params.m_total * sim.params.g) - 1:.2e}")
        t_fine, _ = drop_run(1.0, sub=10)
        print(f"[{label}] drop test with advance() every 0.1 ms: "
              f"{sum(t_fine) / 1.0:.3f} s wall per simulated s")
    print(f"[{label}] flight (no contact), advance() every 1 ms: "
          f"{flight_run(T) / T:.3f} s wall per simulated s")


def under_master(fmu_numba: bool, T=0.5):
    """orchestration/systems/biped_drop.json (BipedPlant + ideal KneeActuator) under the
    master, events located; the FMUs' kernels in plain Python or numba-compiled."""
    import tempfile
    from pathlib import Path
    os.environ["VSKWALK_FMU_NUMBA"] = "1" if fmu_numba else "0"
    os.environ["VSKWALK_CACHE"] = tempfile.mkdtemp()
    from fmus.build import build_fmus
    from orchestration.master import run
    from orchestration.system import load_system
    fmu_dir = Path(tempfile.mkdtemp())
    build_fmus(fmu_dir, ["BipedPlant", "KneeActuator"])
    system = load_system(Path(__file__).resolve().parents[1] / "orchestration/systems/biped_drop.json")
    run(system, fmu_dir, stop_time=0.002)          # load (and compile) outside the timing
    t = time.perf_counter()
    result = run(system, fmu_dir, stop_time=T)
    wall = time.perf_counter() - t
    label = "numba" if fmu_numba else "plain Python"
    print(f"[under the master, FMU kernels {label}] biped drop: {wall / T:.3f} s wall per "
          f"simulated s ({len(result.events)} events located)")


if __name__ == "__main__":
    if "--walk" in sys.argv:
        walking()
    elif "--plain" in sys.argv:
        main(plain=True)
    elif "--master" in sys.argv:
        under_master(fmu_numba="--numba" in sys.argv)
        sys.stdout.flush()
        os._exit(0)   # pythonfmu at interpreter shutdown, see tests/conftest.py
    else:
        walking()
        main()
        env = dict(os.environ, VSKWALK_NO_NUMBA="1")
        subprocess.run([sys.executable, __file__, "--plain"], env=env, check=True)
        for flags in (["--master"], ["--master", "--numba"]):
            subprocess.run([sys.executable, __file__, *flags], check=True)
