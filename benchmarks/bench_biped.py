"""Speed of the biped plant (plant/biped.py). Printed, never asserted.

Wall time per simulated second for
  * the drop test (2 cm drop, feet 0.3 m apart, ζ = 196.6 N m/rad, hip PD sampled at 1 ms):
    the first 0.5 s (impact, bounce) and 0.5–3 s (settling, standing);
  * flight without contact (free fall with moving legs);
  * standing with advance() every 0.1 ms instead of 1 ms (restart cost);
with the numba-compiled kernel and, in a subprocess, in plain Python (as inside an FMU,
VSKWALK_NO_NUMBA=1). Run: ``python benchmarks/bench_biped.py``.
"""
import os
import subprocess
import sys
import time

from plant.biped import BipedSimulator, standing_state
from plant.biped_model import BipedParams

ZETA0 = 196.6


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
    if "--plain" in sys.argv:
        main(plain=True)
    elif "--master" in sys.argv:
        under_master(fmu_numba="--numba" in sys.argv)
        sys.stdout.flush()
        os._exit(0)   # pythonfmu at interpreter shutdown, see tests/conftest.py
    else:
        main()
        env = dict(os.environ, VSKWALK_NO_NUMBA="1")
        subprocess.run([sys.executable, __file__, "--plain"], env=env, check=True)
        for flags in (["--master"], ["--master", "--numba"]):
            subprocess.run([sys.executable, __file__, *flags], check=True)
