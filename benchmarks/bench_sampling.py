"""Sampling error of the co-simulated controller: sampled-data loop vs continuous time. Printed.

The co-simulation samples the knee-stiffness law at every communication point and holds u
(zero-order hold) over the step h. The monolithic run (the master over the same components
in-process, ``gait_switch.run_monolithic``) reproduces the co-simulation, so its error
against the continuous-time loop (``orchestration.continuous.run_continuous``, u recomputed
at every right-hand-side evaluation: the limit h → 0) *is* the co-simulation's sampling error.

Scenario: the gait switch of Sec. IV (slow → fast at x = 1.0 m → slow at x = 5.5 m, blended
over 5 footfalls, smoothstep), from the slow natural gait's VLO, ~8 s. Errors are the max over the common
1 ms grid of |Δy| and |Δẋ|, and the differences of the VLO states at the last VLO both runs
reach; observed order p = log(e(h1)/e(h2)) / log(h1/h2) between successive h.
Run: python benchmarks/bench_sampling.py [stop_time]
"""
import math
import sys
import time

import numpy as np

import _common  # noqa: E402,F401  (puts the project on sys.path)

from controller.gait_controller import GaitSchedule, StiffnessController  # noqa: E402
from controller.references import FAST_GAIT, SLOW_GAIT, reference_for  # noqa: E402
from controller.stiffness_law import LawParams  # noqa: E402
from orchestration.continuous import run_continuous  # noqa: E402
from orchestration import gait_switch as gs  # noqa: E402
from plant import sslip_kernel as k  # noqa: E402
from plant.params import SslipParams  # noqa: E402

PARAMS = SslipParams.from_normalised(0.224, math.radians(170))
VLO = (0.9617184088363573, 0.8073701987236002, 0.0)
ALPHA0 = math.radians(70)
STEPS = (1e-3, 5e-4, 2.5e-4, 1e-4)
GRID = 1e-3


def make_controller(refs, law):
    return StiffnessController(law, GaitSchedule([refs["slow"], refs["fast"], refs["slow"]],
                                                 [1.0, 5.5]))


def on_grid(result, grid):
    """Rows of ``result`` at the times ``grid`` (within 1e-12 s)."""
    t = result.data["time"]
    idx = np.searchsorted(t, grid - 1e-12)
    idx = np.minimum(idx, len(t) - 1)
    ok = np.abs(t[idx] - grid) < 1e-12
    return result.data[idx], ok


def vlo_rows(result):
    times = [e.time for e in result.events if e.indicator == "ev_vlo"]
    return result.data[np.isin(result.data["time"], times)]


def u_max(result, t_max=math.inf):
    d = result.data[result.data["time"] <= t_max]
    return float(np.max(np.abs(np.concatenate([d["controller.u_left"], d["controller.u_right"]]))))


def fate(result):
    if result.completed:
        return f"walks to {result['time'][-1]:.1f} s"
    outcome = k.EVENT_NAMES[int(result["plant.outcome"][-1])]
    return (f"{result.stop_reason} ({outcome}) at t = {result.failure_time:.3f} s, "
            f"x = {result['plant.x'][-1]:.2f} m, y = {result['plant.y'][-1]:.2f} m")


def apex_margins(result):
    """y − y_td at each VLO: the height above the touch-down height of the angle of attack
    latched at the preceding lift-off. A negative margin means the hip never falls *through*
    y_td, so the touch-down event cannot fire."""
    v = vlo_rows(result)
    return v["plant.y"] - v["plant.y_td"]


def main(stop_time=8.0):
    p = PARAMS
    t0 = time.perf_counter()
    refs = {"slow": reference_for(SLOW_GAIT, p), "fast": reference_for(FAST_GAIT, p)}
    law = LawParams(p.m, p.g, p.lam1, p.lam2, p.beta0, p.zeta0)
    bounds = (law.lower, law.upper)
    print(f"references fitted in {time.perf_counter() - t0:.2f} s "
          f"(slow {refs['slow'].harmonics}, fast {refs['fast'].harmonics} harmonics); "
          f"scenario slow -> fast at x = 1.0 m -> slow at x = 5.5 m, {stop_time:g} s")
    gs.run_monolithic(gs.Scenario(stop_time=0.01))  # warm up numba

    conts = {}
    for rtol, atol in ((1e-10, 1e-12), (1e-12, 1e-14)):
        t0 = time.perf_counter()
        conts[rtol] = run_continuous(p, *VLO, ALPHA0, make_controller(refs, law), stop_time,
                                     rtol=rtol, atol=atol, output_step=GRID, zeta_bounds=bounds)
        c = conts[rtol]
        print(f"\ncontinuous-time loop (u inside the ODE; DOP853 rtol {rtol:g}, atol {atol:g}): "
              f"{time.perf_counter() - t0:.2f} s wall\n  {fate(c)}; {len(vlo_rows(c))} VLOs; "
              f"{', '.join(c.logs['continuous'])}; "
              f"eps crossings: {sum(e.indicator == 'ev_eps' for e in c.events)}")
    cont, tight = conts[1e-10], conts[1e-12]
    vc = vlo_rows(cont)
    # compare where both trajectories exist and have not yet begun to fail
    t_cmp = float(vc["time"][-1]) if not cont.completed else stop_time
    n = int(math.floor(t_cmp / GRID + 1e-9))
    grid = np.arange(1, n + 1) * GRID
    cg, cok = on_grid(cont, grid)
    tg, tok = on_grid(tight, grid)
    print(f"  tolerance check: rtol 1e-10 vs 1e-12 over t <= {t_cmp:.3f} s: max |dy| = "
          f"{np.max(np.abs(cg['plant.y'] - tg['plant.y'])[cok & tok]):.1e} m")
    print(f"  apex margin y_VLO - y_td per VLO (mm): "
          f"{np.array2string(apex_margins(cont) * 1e3, precision=2)}")
    print(f"  max |u| up to t = {t_cmp:.3f} s: {u_max(cont, t_cmp):.1f} N m/rad, "
          f"over the whole run {u_max(cont):.1f} (zeta0 = {p.zeta0:.1f}, "
          f"u in [{law.u_min:.1f}, {law.u_max:.1f}])")

    m = len(vc)
    print("\nsampled-data loop = the monolithic run, which equals the co-simulation (master +"
          " FMUs);\nits errors against the continuous-time loop over the 1 ms grid"
          f" up to t = {t_cmp:.3f} s (VLO #{m} of the continuous run) and at VLO #{m}:")
    print(f"{'h (s)':>9} {'wall (s)':>9} {'max|dy| (m)':>12} {'p':>5} {'max|dvx| (m/s)':>15}"
          f" {'p':>5} {'dy VLO (m)':>11} {'p':>5} {'dvx VLO':>10} {'dt VLO (s)':>11}"
          f" {'max|u|':>7} {'margin':>8}  fate")
    prev = None
    for h in STEPS:
        t0 = time.perf_counter()
        res = gs.run_monolithic(gs.Scenario(stop_time=stop_time, step=h))
        wall = time.perf_counter() - t0
        sg, sok = on_grid(res, grid)
        ok = cok & sok
        ey = float(np.max(np.abs(sg["plant.y"][ok] - cg["plant.y"][ok])))
        ev = float(np.max(np.abs(sg["plant.vx"][ok] - cg["plant.vx"][ok])))
        vs = vlo_rows(res)
        dyl = abs(float(vs["plant.y"][m - 1] - vc["plant.y"][m - 1]))
        dvl = abs(float(vs["plant.vx"][m - 1] - vc["plant.vx"][m - 1]))
        dtl = abs(float(vs["time"][m - 1] - vc["time"][m - 1]))
        margin = float(apex_margins(res)[m - 1])
        orders = ["", "", ""]
        if prev is not None:
            r = math.log(prev[0] / h)
            orders = [f"{math.log(a / b) / r:5.2f}" for a, b in zip(prev[1:], (ey, ev, dyl))]
        print(f"{h:9.2e} {wall:9.2f} {ey:12.3e} {orders[0]:>5} {ev:15.3e} {orders[1]:>5} "
              f"{dyl:11.3e} {orders[2]:>5} {dvl:10.3e} {dtl:11.3e} {u_max(res, t_cmp):7.1f} "
              f"{margin * 1e3:+7.3f}mm  {fate(res)}, {len(vs)} VLOs")
        prev = (h, ey, ev, dyl)
    print("\nZOH of u over h: first order expected (p ≈ 1). 'margin' = y − y_td at VLO "
          f"#{m}, the first VLO after the switch back to the slow gait latched the larger "
          "alpha0: where it is negative the hip never falls through y_td, no touch-down "
          "fires and the plant sinks until the stance leg reaches L0 below ground ('flight').")


if __name__ == "__main__":
    main(float(sys.argv[1]) if len(sys.argv) > 1 else 8.0)
