"""Cost per sample of the two controllers and cost of the reference fits, today's code vs the
previous implementation. Printed, never asserted.

A co-simulation master samples a controller at every 1 ms communication point (and at the
trial points of event location); each sample updates a copy of the controller (the FMU's
tentative sample, adopted at the next step). Inputs: the plant outputs at every point of
short in-process runs — the gait switch (StiffnessController, through the first blend) and
the controlled biped walk (BipedController, ideal knee actuators) — replayed as the FMU
replays them: ``controller = copy.copy(controller); controller.update(inputs)``.

Baseline (below, kept only here): ``FourierReference.evaluate`` as a Python loop over the
harmonics with the numpy-scalar impact term, the 2 × 2 Tikhonov solve by
``np.linalg.solve``, the default dataclass copy of StiffnessController, ``np.linalg.lstsq``
once per harmonic count tried (``fit_reference``) and once per impact candidate (the
biped's speed fit). The fits are timed with the BLAS threads the environment gives
(``OPENBLAS_NUM_THREADS``): many small lstsq calls are slow with threads on busy cores.
Run: python benchmarks/bench_controller.py
"""
import contextlib
import copy
import math
import time

import numpy as np

import _common  # noqa: F401  (puts the project on sys.path)

from controller import stiffness_law  # noqa: E402
from controller.biped_controller import INPUT_NAMES, BipedController  # noqa: E402
from controller.biped_reference import (IMPACT_WIDTHS, IMPACT_WINDOW,  # noqa: E402
                                       REFERENCE_HARMONICS, fit_step_reference)
from controller.gait_controller import GaitSchedule, StiffnessController  # noqa: E402
from controller.references import (FAST_GAIT, SLOW_GAIT, FourierReference,  # noqa: E402
                                   design_matrix, fit_reference, fit_series_with_impact,
                                   impact_shape, sample_step)
from controller.stiffness_law import LawParams  # noqa: E402
from orchestration import biped_walk as bw  # noqa: E402
from orchestration.biped_analysis import extract_step  # noqa: E402
from orchestration import gait_switch as gs  # noqa: E402
from plant.biped_start import PASSIVE_START  # noqa: E402
from plant.codes import LEFT  # noqa: E402
from plant.params import PAPER_SSLIP, check_positive  # noqa: E402

PARAMS = PAPER_SSLIP   # the paper's S-SLIP
SWITCH_RUN = 3.0      # s of the gait switch: slow gait, the blend to the fast one
WALK_RUN = 2.0        # s of the biped walk (after a 1.5 s passive run for its reference)
REPEATS = 3


# --- baseline: the previous implementation ---------------------------------------------
def loop_evaluate(ref, s, s_footfall=math.nan):
    """FourierReference.evaluate, previous implementation: a loop over the harmonics."""
    w = 2.0 * math.pi / ref.step_length
    x = s - ref.s_td
    held = ref.clamp_phase and not 0.0 <= x <= ref.step_length
    if held:
        x = min(max(x, 0.0), ref.step_length)
    theta = w * x
    y, dy, ddy = ref.y_coef[0], 0.0, 0.0
    v, dv = ref.v_coef[0], 0.0
    for k in range(1, ref.harmonics + 1):
        c, sn = math.cos(k * theta), math.sin(k * theta)
        kw = k * w
        ay, by = ref.y_coef[2 * k - 1], ref.y_coef[2 * k]
        av, bv = ref.v_coef[2 * k - 1], ref.v_coef[2 * k]
        y += ay * c + by * sn
        dy += kw * (by * c - ay * sn)
        ddy -= kw * kw * (ay * c + by * sn)
        v += av * c + bv * sn
        dv += kw * (bv * c - av * sn)
    if held:
        dy = ddy = dv = 0.0
    if ref.v_jump:
        s_ff = s_footfall if math.isfinite(s_footfall) else ref.s_td
        phi = (s - s_ff) / ref.step_length
        value, slope = numpy_impact_saw(phi, ref.v_jump_phase, ref.v_jump_width)
        v, dv = v + ref.v_jump * value, dv + ref.v_jump * slope / ref.step_length
    return y, dy, ddy, v, dv


def numpy_impact_saw(phi, phi_j, width):
    """impact_saw, previous implementation (numpy on scalars)."""
    if not 0.0 <= phi <= 1.0:
        return impact_shape(min(max(phi, 0.0), 1.0), phi_j, width), 0.0
    in_drop = width > 0.0 and abs(phi - phi_j) < 0.5 * width
    return impact_shape(phi, phi_j, width), 1.0 - (1.0 / width if in_drop else 0.0)


def numpy_damped_solve_2x2(a11, a12, a21, a22, r1, r2, mu):
    """damped_solve_2x2, previous implementation: Aᵀ(AAᵀ + μ²I)⁻¹r with np.linalg.solve."""
    A, r = np.array([[a11, a12], [a21, a22]]), np.array([r1, r2])
    u = A.T @ np.linalg.solve(A @ A.T + mu * mu * np.eye(2), r)
    return float(u[0]), float(u[1])


@contextlib.contextmanager
def previous_implementation():
    """The controllers with the baseline evaluation, solve and StiffnessController copy."""
    saved = (FourierReference.evaluate, stiffness_law.damped_solve_2x2,
             StiffnessController.__copy__)
    FourierReference.evaluate = loop_evaluate
    stiffness_law.damped_solve_2x2 = numpy_damped_solve_2x2
    del StiffnessController.__copy__          # copy.copy falls back to __reduce_ex__
    try:
        yield
    finally:
        (FourierReference.evaluate, stiffness_law.damped_solve_2x2,
         StiffnessController.__copy__) = saved


def lstsq_fit_reference(gait, params, tol_y=1e-6, tol_v=1e-4, max_harmonics=60):
    """fit_reference, previous implementation: one lstsq per harmonic count tried."""
    check_positive("tol_y", tol_y)
    check_positive("tol_v", tol_v)
    (s, y, v), si = sample_step(gait, params)
    L0, Lg = params.L0, si["step_length"]
    X = design_matrix((s + L0 * math.cos(gait.alpha0)) / Lg, max_harmonics)
    v_scale = math.sqrt(params.g * L0)
    for k in range(1, max_harmonics + 1):
        Xk = X[:, :2 * k + 1]
        cy, cv = (np.linalg.lstsq(Xk, f, rcond=None)[0] for f in (y, v))
        ey = np.max(np.abs(Xk @ cy - y)) / L0
        ev = np.max(np.abs(Xk @ cv - v)) / v_scale
        if ey < tol_y and ev < tol_v:
            break
    return FourierReference(cy, cv, Lg, gait.alpha0, L0, float(ey), float(ev))


def lstsq_fit_with_impact(X, theta, f, phases, widths):
    """fit_series_with_impact, previous implementation: one lstsq per (width, phase)."""
    best = None
    for width in widths:
        for theta_j in phases:
            A = np.column_stack([X, impact_shape(theta, theta_j, width)])
            sol = np.linalg.lstsq(A, f, rcond=None)[0]
            r = float(np.sum((A @ sol - f) ** 2))
            if best is None or r < best[0]:
                best = (r, sol, float(theta_j), width)
    _, sol, theta_j, width = best
    return sol[:-1], float(sol[-1]), theta_j, width


# --- measurement -------------------------------------------------------------------------
def best_time(fn, repeats=REPEATS):
    """(least wall seconds over ``repeats`` calls, the last result)."""
    best, out = math.inf, None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def replay(controller, samples, update):
    """The FMU's sampling: at every point a copy is updated and adopted; the outputs."""
    outputs = []
    for inputs in samples:
        controller = copy.copy(controller)
        outputs.append(update(controller, inputs))
    return outputs


def max_relative_difference(a_outputs, b_outputs) -> float:
    worst = 0.0
    for a, b in zip(a_outputs, b_outputs):
        for name, x in vars(a).items():
            y = getattr(b, name)
            if isinstance(x, float) and not (math.isnan(x) and math.isnan(y)):
                worst = max(worst, abs(x - y) / max(1.0, abs(x)))
            elif x != y:
                return math.inf
    return worst


def per_update(name, controller, samples, update):
    t_new, new = best_time(lambda: replay(controller, samples, update))
    with previous_implementation():
        t_old, old = best_time(lambda: replay(controller, samples, update))
    n = len(samples)
    print(f"{name:22s} {n:6d} {t_old / n * 1e6:9.1f} {t_new / n * 1e6:9.1f} "
          f"{t_old / t_new:7.1f}   {max_relative_difference(old, new):.1e}")


def sslip_samples(result):
    """StiffnessController.update arguments at every point of a gait-switch run."""
    d = result.data
    samples = []
    for row in d:
        feet = [row["plant.c_left"] if row["plant.stance_leg"] == 0 else row["plant.c_right"]]
        if row["plant.phase"] == 2:
            feet.append(row["plant.c_left"] if row["plant.leading_leg"] == 0
                        else row["plant.c_right"])
        samples.append((float(row["plant.x"]), float(row["plant.y"]), float(row["plant.vx"]),
                        float(row["plant.vy"]), int(row["plant.phase"]),
                        int(row["plant.stance_leg"]), [float(c) for c in feet]))
    return samples


def biped_samples(result):
    """BipedController.update inputs at every point of a walk."""
    d = result.data
    return [{name: row[f"plant.{name}"].item() for name in INPUT_NAMES} for row in d]


def main():
    print(f"fits (BLAS threads as the environment sets them), best of {REPEATS}:")
    print(f"{'fit':34s} {'old s':>8s} {'new s':>8s} {'ratio':>7s}   max |Δ coefficient|")
    gaits = {spec.name: spec.find(PARAMS.lam1 / PARAMS.lam2) for spec in (SLOW_GAIT, FAST_GAIT)}
    refs = {}
    for name, gait in gaits.items():
        t_old, old = best_time(lambda gait=gait: lstsq_fit_reference(gait, PARAMS))
        t_new, new = best_time(lambda gait=gait, name=name: fit_reference(gait, PARAMS,
                                                                          name=name))
        refs[name] = new
        delta = max(np.max(np.abs(old.y_coef - new.y_coef)), np.max(np.abs(old.v_coef - new.v_coef)))
        print(f"{'fit_reference ' + name + f' ({new.harmonics} harmonics)':34s} {t_old:8.3f} "
              f"{t_new:8.3f} {t_old / t_new:7.1f}   {delta:.1e}"
              + ("" if old.harmonics == new.harmonics else f"  (old: {old.harmonics})"))

    passive = bw.run_passive(1.5)
    step = extract_step(passive.data, bw.REFERENCE_STEP)
    theta = (step.s - step.s_td) / step.step_length
    X = design_matrix(theta, REFERENCE_HARMONICS)
    phases = theta[theta < IMPACT_WINDOW]
    t_old, old = best_time(lambda: lstsq_fit_with_impact(X, theta, step.vx, phases,
                                                         IMPACT_WIDTHS))
    t_new, new = best_time(lambda: fit_series_with_impact(X, theta, step.vx, phases,
                                                          IMPACT_WIDTHS))
    same = (old[2], old[3]) == (new[2], new[3])
    print(f"{'biped speed + impact':34s} {t_old:8.3f} {t_new:8.3f} {t_old / t_new:7.1f}   "
          f"{max(np.max(np.abs(old[0] - new[0])), abs(old[1] - new[1])):.1e}"
          f"  ({len(phases) * len(IMPACT_WIDTHS)} candidates, "
          f"{'same' if same else 'DIFFERENT'} phase and width)")

    print(f"\nper update (copy + update), best of {REPEATS}:")
    print(f"{'controller':22s} {'points':>6s} {'old µs':>9s} {'new µs':>9s} {'ratio':>7s}   "
          f"max rel. output difference")
    law = LawParams(PARAMS.m, PARAMS.g, PARAMS.lam1, PARAMS.lam2, PARAMS.beta0, PARAMS.zeta0)
    schedule = GaitSchedule([refs["slow"], refs["fast"], refs["slow"]], [1.0, 5.5])
    switch = gs.run_monolithic(gs.Scenario(stop_time=SWITCH_RUN))
    per_update("StiffnessController", StiffnessController(law, schedule), sslip_samples(switch),
               lambda c, args: c.update(*args))
    reference, _ = fit_step_reference(step, REFERENCE_HARMONICS)
    walk = bw.run_walk(reference, stop_time=WALK_RUN)
    start = PASSIVE_START
    biped = BipedController(bw.WALK_CONTROL, reference)
    biped.start_single_support(LEFT, start.alpha_lo, start.theta_lo, start.x0)
    per_update("BipedController", biped, biped_samples(walk), lambda c, v: c.update(v))


if __name__ == "__main__":
    main()
