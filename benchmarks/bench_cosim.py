"""Co-simulation cost and the stiffness-vs-torque coupling (issue: FMUs and master). Printed.

1. 10 s of passive walking (slow natural gait), 1 ms grid:
   co-simulation (master + SslipPlant + KneeActuator FMUs, events located) against
   the monolithic reference on the same grid with the same restarts, in plain Python (the
   kernel mode inside the FMUs, run in a subprocess with VSKWALK_NO_NUMBA=1) and numba-compiled,
   and against one free-running monolithic solve.
2. The master's own overhead: the same FMUs driven by a bare fmpy loop (set inputs, doStep,
   get outputs) vs the master without and with event location.
3. DESIGN's claim, measured: pass the knee *torque* across the boundary (zero-order held over
   each communication step) instead of the stiffness, and the stiff knee spring leaks energy.
Run: python benchmarks/bench_cosim.py
"""
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from _common import ROOT, timed  # noqa: E402  (puts the project on sys.path)

from fmus.build import build_fmus  # noqa: E402
from orchestration.master import run  # noqa: E402
from orchestration.monolithic import run_sslip  # noqa: E402
from orchestration.system import load_system  # noqa: E402
from plant.params import SslipParams  # noqa: E402
from plant.sslip import SslipSimulator  # noqa: E402

SYSTEM = ROOT / "orchestration/systems/sslip_passive.json"
STOP, H = 10.0, 1e-3
PARAMS = SslipParams.from_normalised(0.224, math.radians(170))
VLO = (0.9617184088363573, 0.8073701987236002, 0.0)
ALPHA0 = math.radians(70)


def new_sim():
    return SslipSimulator(PARAMS, *VLO, ALPHA0)


def monolithic_seconds():
    run_sslip(new_sim(), 0.01, H)  # compile / warm up
    return timed(lambda: run_sslip(new_sim(), STOP, H))[0]


def raw_fmpy_loop(fmu_dir, n_steps):
    """The same two FMUs driven by the least a host must do: no snapshots, no events."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    inst = {}
    for name in ("KneeActuator", "SslipPlant"):
        path = str(fmu_dir / f"{name}.fmu")
        md = read_model_description(path)
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier=name,
                        instanceName=name)
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        vrs = {v.name: v.valueReference for v in md.modelVariables}
        outs = [v.valueReference for v in md.modelVariables
                if v.causality == "output" and v.type == "Real"]
        inst[name] = (fmu, vrs, outs)
    act, avr, aout = inst["KneeActuator"]
    pl, pvr, pout = inst["SslipPlant"]
    t0 = time.perf_counter()
    for k in range(n_steps):
        t = k * H
        act.doStep(t, H)
        z = act.getReal([avr["zeta_left"], avr["zeta_right"]])
        act.getReal(aout)
        pl.setReal([pvr["zeta_left"], pvr["zeta_right"]], z)
        pl.doStep(t, H)
        b = pl.getReal([pvr["beta_left"], pvr["beta_right"], pvr["dbeta_left"], pvr["dbeta_right"]])
        pl.getReal(pout)
        act.setReal([avr["beta_left"], avr["beta_right"], avr["dbeta_left"], avr["dbeta_right"]], b)
    elapsed = time.perf_counter() - t0
    for fmu, _, _ in inst.values():
        fmu.terminate()
        fmu.fmi2FreeInstance(fmu.component)  # keep the library loaded (see tests/fmu_host.py)
    return elapsed


# --- 3. torque across the boundary ------------------------------------------------------
def torque_coupled_energy_leak(h, steps=3, substeps=50):
    """Walk the slow gait with each knee torque τ = −ζ(β − β0) sampled every h and held,
    integrated by RK4 with ``substeps`` per h (phase switches at substep resolution).
    Returns the relative change of H per step, |ΔH| / (m g L0)."""
    p = PARAMS
    lam = p.lam1 * p.lam2
    y_td = p.L0 * math.sin(ALPHA0)

    def geometry(s, c):
        L = math.hypot(s[0] - c, s[1])
        cb = (p.lam1 ** 2 + p.lam2 ** 2 - L * L) / (2 * lam)
        beta = math.acos(max(-1.0, min(1.0, cb)))
        return L, beta, math.sqrt(max(1e-24, 1 - cb * cb))

    def accel(s, feet, torques):
        fx, fy = 0.0, -p.m * p.g
        for c, tau in zip(feet, torques):
            _, _, sb = geometry(s, c)
            fx += tau * (s[0] - c) / (lam * sb)
            fy += tau * s[1] / (lam * sb)
        return np.array([s[2], s[3], fx / p.m, fy / p.m])

    def energy(s, feet):
        e = 0.5 * p.m * (s[2] ** 2 + s[3] ** 2) + p.m * p.g * s[1]
        return e + sum(0.5 * p.zeta0 * (p.beta0 - geometry(s, c)[1]) ** 2 for c in feet)

    s = np.array([0.0, VLO[0], VLO[1], VLO[2]])
    feet, vlo_energies, dt = [0.0], [energy(s, [0.0])], h / substeps
    passed_vlo = True
    while len(vlo_energies) <= steps:
        torques = [-p.zeta0 * (geometry(s, c)[1] - p.beta0) for c in feet]
        for _ in range(substeps):
            k1 = accel(s, feet, torques)
            k2 = accel(s + 0.5 * dt * k1, feet, torques)
            k3 = accel(s + 0.5 * dt * k2, feet, torques)
            k4 = accel(s + dt * k3, feet, torques)
            s = s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            if len(feet) == 1 and s[1] < y_td and s[3] < 0 and passed_vlo:
                feet.append(s[0] + p.L0 * math.cos(ALPHA0))
                passed_vlo = False
            elif len(feet) == 2 and geometry(s, feet[0])[0] >= p.L0:
                feet.pop(0)
            elif len(feet) == 1 and not passed_vlo and s[0] >= feet[0]:
                passed_vlo = True
                vlo_energies.append(energy(s, feet))
    return np.abs(np.diff(vlo_energies)) / (p.m * p.g * p.L0)


def main():
    if "--monolithic-only" in sys.argv:
        print(json.dumps({"seconds": monolithic_seconds()}))
        return
    fmu_dir = Path(tempfile.mkdtemp())
    build_fmus(fmu_dir)
    system = load_system(SYSTEM)
    t_cosim, result = timed(lambda: run(system, fmu_dir, stop_time=STOP, step=H))
    t_cosim_noev, _ = timed(lambda: run(system, fmu_dir, stop_time=STOP, step=H,
                                        locate_events=False))
    t_raw = raw_fmpy_loop(fmu_dir, int(STOP / H))
    env = dict(os.environ, VSKWALK_NO_NUMBA="1")
    out = subprocess.run([sys.executable, __file__, "--monolithic-only"], env=env, check=True,
                         capture_output=True, text=True)
    t_mono_py = json.loads(out.stdout)["seconds"]
    t_mono_nb = monolithic_seconds()
    sim = new_sim()
    t_free, _ = timed(lambda: sim.advance(STOP))
    n_events = len(result.events)
    print(f"{STOP:g} s of passive walking at h = {H * 1e3:g} ms ({n_events} events located):")
    print(f"  co-simulation (events located)      {t_cosim:7.2f} s  ({STOP / t_cosim:.1f}x real time)")
    print(f"  same-grid monolithic, plain Python  {t_mono_py:7.2f} s  -> co-sim / monolithic = "
          f"{t_cosim / t_mono_py:.2f}x")
    print(f"  same-grid monolithic, numba         {t_mono_nb:7.3f} s  -> co-sim / monolithic = "
          f"{t_cosim / t_mono_nb:.1f}x")
    print(f"  free-running monolithic, numba      {t_free:7.3f} s")
    print(f"  bare fmpy loop (no master)          {t_raw:7.2f} s  ({t_raw / (STOP / H) * 1e6:.0f} us/step)")
    print(f"  master, events off                  {t_cosim_noev:7.2f} s  -> master overhead "
          f"{(t_cosim_noev - t_raw) / (STOP / H) * 1e6:+.0f} us/step over the bare loop")
    print(f"  master, events on                   {t_cosim:7.2f} s  -> snapshots + location "
          f"{(t_cosim - t_cosim_noev) / (STOP / H) * 1e6:+.0f} us/step")
    for h in (1e-3, 1e-4):
        leak = torque_coupled_energy_leak(h)
        print(f"torque across the boundary, h = {h * 1e3:g} ms: |ΔH| per step = "
              f"{np.mean(leak):.2e} m g L0 (stiffness across the boundary: 0 up to the "
              f"integrator's {np.max(np.abs(result['plant.E_total'] - result['plant.E_total'][0])) / (PARAMS.m * PARAMS.g * PARAMS.L0):.1e} over the whole run)")


if __name__ == "__main__":
    main()
