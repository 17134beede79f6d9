"""DESIGN's claim, measured: coupling the knee by stiffness, not by torque. Printed.

Pass the knee *torque* across the FMU boundary (zero-order held over each communication
step) instead of the stiffness, and the stiff knee spring leaks energy at every step; with
the stiffness across the boundary (the SslipPlant + KneeActuator co-simulation) the energy
is conserved to the integrator's tolerance. Wall times and master overhead:
benchmarks/bench_master.py.
Run: python benchmarks/bench_cosim.py
"""
import math
import os
import sys

import numpy as np

from _common import ROOT  # noqa: E402  (puts the project on sys.path)

from fmus.build import cached_fmus  # noqa: E402
from orchestration.master import run  # noqa: E402
from orchestration.system import load_system  # noqa: E402
from plant.params import PAPER_SSLIP, SLOW_GAIT_START  # noqa: E402

SYSTEM = ROOT / "orchestration/systems/sslip_passive.json"
STOP = 10.0
PARAMS = PAPER_SSLIP
VLO = (SLOW_GAIT_START.y0, SLOW_GAIT_START.vx0, SLOW_GAIT_START.vy0)
ALPHA0 = SLOW_GAIT_START.alpha0


# --- torque across the boundary ------------------------------------------------------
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
    result = run(load_system(SYSTEM), cached_fmus(["KneeActuator", "SslipPlant"]),
                 stop_time=STOP)
    drift = np.max(np.abs(result["plant.E_total"] - result["plant.E_total"][0]))
    scale = PARAMS.m * PARAMS.g * PARAMS.L0
    for h in (1e-3, 1e-4):
        leak = torque_coupled_energy_leak(h)
        print(f"torque across the boundary, h = {h * 1e3:g} ms: |ΔH| per step = "
              f"{np.mean(leak):.2e} m g L0")
    print(f"stiffness across the boundary (co-simulation, {STOP:g} s): max |ΔH| = "
          f"{drift / scale:.1e} m g L0 over the whole run")


if __name__ == "__main__":
    main()
    sys.stdout.flush()
    os._exit(0)   # pythonfmu's library must not be finalised (docs/fmus.md)
