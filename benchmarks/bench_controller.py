"""Cost per sample of the two controllers, today's code vs the code before the numba kernels;
cost of the reference fits vs the per-count lstsq fits. Printed, never asserted.

A co-simulation master samples a controller at every 1 ms communication point (and at the
trial points of event location); each sample updates a copy of the controller (the FMU's
tentative sample, adopted at the next step). Inputs: the plant outputs at every point of
short in-process runs — the gait switch (StiffnessController, through the first blend) and
the controlled biped walk (BipedController, ideal knee actuators) — replayed as the FMU
replays them: ``controller = copy.copy(controller); output = controller.update(inputs)``,
the output published and dropped (timed so: keeping thousands of outputs alive would time
the garbage collector); a second, untimed replay keeps the outputs for the comparison.

Per-update baseline (below, kept only here): the code before the numba kernels —
``FourierReference.evaluate`` as the real part of one complex product of a 5 × (K + 1)
matrix with e^{ik·2πθ} (one ``np.exp``), the law (``unit_force``, ``lie_terms``, the closed
2 × 2 solve, ``stiffness_control``) as plain Python on LawParams, and the controllers'
``update`` calling them. Today's kernels are compiled unless VSKWALK_NO_NUMBA=1, which gives
the plain-Python figures (what an FMU runs by default).
Fit baseline: ``np.linalg.lstsq`` once per harmonic count tried (``fit_reference``) and
once per impact candidate (the biped's speed fit), timed with the BLAS threads the
environment gives (``OPENBLAS_NUM_THREADS``): many small lstsq calls are slow with threads
on busy cores.
Run: python benchmarks/bench_controller.py
"""
import contextlib
import copy
import math
import time
from dataclasses import dataclass

import numpy as np

import _common  # noqa: F401  (puts the project on sys.path)

from controller import biped_controller  # noqa: E402
from controller.biped_controller import (INPUT_NAMES, BipedController,  # noqa: E402
                                         BipedControlParams)
from controller.biped_reference import (IMPACT_WIDTHS, IMPACT_WINDOW,  # noqa: E402
                                       REFERENCE_HARMONICS, fit_step_reference)
from controller.plain_state import PlainState  # noqa: E402
from controller.gait_controller import (GaitSchedule, StiffnessController,  # noqa: E402
                                        eps_indicator)
from controller.references import (FAST_GAIT, SLOW_GAIT, FourierReference,  # noqa: E402
                                   design_matrix, fit_reference, fit_series_with_impact,
                                   impact_shape, sample_step)
from controller.stiffness_law import (REGIME_DOUBLE, REGIME_HEIGHT,  # noqa: E402
                                      REGIME_OFF, REGIME_VELOCITY, LawOutput, LawParams)
from orchestration import biped_walk as bw  # noqa: E402
from orchestration.biped_analysis import extract_step  # noqa: E402
from orchestration import gait_switch as gs  # noqa: E402
from plant._jit import COMPILED  # noqa: E402
from plant.biped_start import PASSIVE_START  # noqa: E402
from plant.codes import LEFT, PHASE_DS, PHASE_FLIGHT, PHASE_SS, RIGHT  # noqa: E402

# the baseline calls the plain Python functions, as it did before they were kernels
alpha_rate, retraction, rho_of_alpha, min_jerk = (
    getattr(function, "py_func", function) for function in (
        biped_controller.alpha_rate, biped_controller.retraction, biped_controller.rho_of_alpha,
        biped_controller.min_jerk))
from plant.params import PAPER_SSLIP, check_positive  # noqa: E402

PARAMS = PAPER_SSLIP   # the paper's S-SLIP
SWITCH_RUN = 3.0      # s of the gait switch: slow gait, the blend to the fast one
WALK_RUN = 2.0        # s of the biped walk (after a 1.5 s passive run for its reference)
REPEATS = 3          # fits
UPDATE_REPEATS = 7   # per-update replays


# --- per-update baseline: the code before the numba kernels ------------------------------
def complex_product_series(ref):
    """The 5 × (K + 1) complex matrix of y*, y*', y*'', ẋ*, ẋ*' (each x-derivative
    multiplies c_k = a_k − i b_k by ikω) and ik, as the previous FourierReference built them."""
    omega = 2.0 * math.pi / ref.step_length
    k = np.arange(ref.harmonics + 1, dtype=float)
    i_k_omega = 1j * (k * omega)
    cy, cv = (np.concatenate([[c[0]], c[1::2] - 1j * c[2::2]]) for c in (ref.y_coef, ref.v_coef))
    series = np.array([cy, i_k_omega * cy, -(k * omega) ** 2 * cy, cv, i_k_omega * cv])
    return omega, -ref.L0 * math.cos(ref.alpha0), 1j * k, series


def complex_product_evaluate(self, s, s_footfall=math.nan):
    """FourierReference.evaluate, previous implementation: Re(series @ e^{ik·2πθ})."""
    distance = s - self._phase_origin
    held = self.clamp_phase and not 0.0 <= distance <= self.step_length
    if held:
        distance = min(max(distance, 0.0), self.step_length)
    phasors = np.exp(self._i_times_k * (self._omega * distance))
    y, dy, ddy, v, dv = (self._series @ phasors).real.tolist()
    if held:
        dy = ddy = dv = 0.0
    if self.v_jump:
        s_ff = s_footfall if math.isfinite(s_footfall) else self._phase_origin
        phi = (s - s_ff) / self.step_length
        value, slope = python_impact_saw(phi, self.v_jump_phase, self.v_jump_width)
        v, dv = v + self.v_jump * value, dv + self.v_jump * slope / self.step_length
    return y, dy, ddy, v, dv


def python_impact_saw(phi, phi_j, width):
    """impact_saw, previous implementation (plain Python)."""
    held = min(max(phi, 0.0), 1.0)
    if width > 0.0:
        value = held - 0.5 - min(1.0, max(0.0, (held - phi_j) / width + 0.5))
    else:
        value = held - 0.5 - (1.0 if held >= phi_j else 0.0)
    if held != phi:
        return value, 0.0
    in_drop = width > 0.0 and abs(phi - phi_j) < 0.5 * width
    return value, 1.0 - (1.0 / width if in_drop else 0.0)


def python_unit_force(x, y, c, p):
    dx = x - c
    L2 = dx * dx + y * y
    cb = (p.lam1 ** 2 + p.lam2 ** 2 - L2) / (2 * p.lam1 * p.lam2)
    cb = min(1.0, max(-1.0, cb))
    beta = math.acos(cb)
    sb = max(math.sqrt(1 - cb * cb), 1e-12)
    k = -(beta - p.beta0) / (p.lam1 * p.lam2 * sb)
    return k * dx, k * y


def python_lie_terms(state, feet, ref_values, p):
    x, y, vx, vy = state
    ys, dys, ddys, vs, dvs = ref_values
    forces = [python_unit_force(x, y, c, p) for c in feet]
    wx = [f[0] for f in forces]
    wy = [f[1] for f in forces]
    a0x = p.zeta0 * sum(wx) / p.m
    a0y = p.zeta0 * sum(wy) / p.m - p.g
    h1 = y - ys
    lf_h1 = vy - dys * vx
    lf2_h1 = a0y - ddys * vx * vx - dys * a0x
    lg_lf_h1 = [(wyi - dys * wxi) / p.m for wxi, wyi in zip(wx, wy)]
    h2 = vx - vs
    lf_h2 = a0x - dvs * vx
    lg_h2 = [wxi / p.m for wxi in wx]
    return h1, lf_h1, lf2_h1, lg_lf_h1, h2, lf_h2, lg_h2


def python_damped_solve_2x2(a11, a12, a21, a22, r1, r2, mu):
    mu2 = mu * mu
    n1, n2 = a11 * a11 + a12 * a12, a21 * a21 + a22 * a22
    m11, m22, m12 = n1 + mu2, n2 + mu2, a11 * a21 + a12 * a22
    det_a = a11 * a22 - a12 * a21
    det = det_a * det_a + mu2 * (n1 + n2 + mu2)
    z1 = (m22 * r1 - m12 * r2) / det
    z2 = (m11 * r2 - m12 * r1) / det
    return a11 * z1 + a21 * z2, a12 * z1 + a22 * z2


def python_stiffness_control(state, feet, ref_values, p):
    """stiffness_control, previous implementation (plain Python on LawParams)."""
    h1, lf_h1, lf2_h1, lg_lf_h1, h2, lf_h2, lg_h2 = python_lie_terms(state, feet, ref_values, p)
    r1 = -lf2_h1 - p.kd * lf_h1 - p.kp * h1
    r2 = -lf_h2 - p.kv * h2
    if len(feet) == 2:
        u1, u2 = python_damped_solve_2x2(lg_lf_h1[0], lg_lf_h1[1], lg_h2[0], lg_h2[1], r1, r2,
                                         p.mu)
        regime = REGIME_DOUBLE
    else:
        if abs(state[0] - feet[0]) <= p.eps:
            L, r, regime = lg_lf_h1[0], r1, REGIME_HEIGHT
        else:
            L, r, regime = lg_h2[0], r2, REGIME_VELOCITY
        u1, u2 = L * r / (L * L + p.mu * p.mu), 0.0
    lo, hi = p.u_min, p.u_max
    return LawOutput(min(hi, max(lo, u1)), min(hi, max(lo, u2)), regime, h1, h2)


def previous_stiffness_update(self, x, y, vx, vy, phase, stance_leg, feet):
    """StiffnessController.update, previous implementation."""
    if phase not in (PHASE_SS, PHASE_DS):
        return self._output(0.0, 0.0, stance_leg, REGIME_OFF, 0.0, 0.0, 1.0)
    c_last = feet[-1]
    if c_last != self.last_footfall:
        self.on_footfall(c_last)
    ref_values = self.reference().evaluate(x - c_last)
    ev_eps = eps_indicator(phase, x, feet[0], self.law.eps)
    if not self.enabled:
        return self._output(0.0, 0.0, stance_leg, REGIME_OFF, y - ref_values[0],
                            vx - ref_values[3], ev_eps)
    out = python_stiffness_control((x, y, vx, vy), feet, ref_values, self.law)
    return self._output(out.u1, out.u2, stance_leg, out.regime, out.h1, out.h2, ev_eps)


def previous_biped_update(self, v):
    """BipedController.update, previous implementation."""
    p = self.params
    self._advance_phase(v)
    x, y, vx, vy = v["x"], v["y"], v["vx"], v["vy"]
    feet_x = (v["c_left"], v["c_right"])
    zeta = [p.zeta0, p.zeta0]
    beta_eq = [p.beta0, p.beta0]
    u = [0.0, 0.0]
    regime, h1, h2 = REGIME_OFF, math.nan, math.nan
    s = x - self.c_last
    ref_values = (self.reference.evaluate(s, self.s_footfall)
                  if self.reference is not None else None)
    if ref_values is not None:
        h1, h2 = y - ref_values[0], vx - ref_values[3]
    if self.phase == PHASE_DS:
        rho, theta_ref, dtheta_ref, beta_ref = 1.0, math.nan, 0.0, p.beta0
        if p.hip_in_ds == "hold":
            theta_ref = self._sigma(self.stance) * p.theta_td_rel
            tau = p.kp_hip * (theta_ref - v["hip_angle"]) - p.kd_hip * v["dhip_angle"]
        else:
            tau = 0.0
        if p.stiffness_control:
            out = python_stiffness_control(
                (x, y, vx, vy), [feet_x[self.stance], feet_x[self.leading]], ref_values,
                self._law)
            u[self.stance], u[self.leading] = out.u1, out.u2
            regime, h1, h2 = out.regime, out.h1, out.h2
    else:
        st, sw = self.stance, 1 - self.stance
        rho = self.rho(v)
        span = p.alpha_td - self.alpha_lo
        linear = 0.0 < rho < 1.0 and span > 0.0
        drho = alpha_rate(x, y, vx, vy, feet_x[st]) / span if linear else 0.0
        th, dth, ddth = min_jerk(rho, self.theta_lo, p.theta_td_rel)
        sig = self._sigma(sw)
        theta_ref, dtheta_ref = sig * th, sig * dth * drho
        tau = (p.kp_hip * (theta_ref - v["hip_angle"])
               + p.kd_hip * (dtheta_ref - v["dhip_angle"])
               + p.ff_inertia * sig * ddth * drho * drho)
        beta_ref, _ = retraction(rho, p.beta0, p.beta_ret, p.splits)
        beta_eq[sw] = beta_ref
        if p.stiffness_control and self.phase == PHASE_SS:
            out = python_stiffness_control((x, y, vx, vy), [feet_x[st]], ref_values, self._law)
            u[st] = out.u1
            regime, h1, h2 = out.regime, out.h1, out.h2
    tau = min(p.tau_max, max(-p.tau_max, tau))
    zmax = p.zeta0 + p.u_max
    for i in (LEFT, RIGHT):
        zeta[i] = min(zmax, max(0.0, p.zeta0 + u[i]))
    return biped_controller.BipedControlOutput(
        zeta[0], zeta[1], beta_eq[0], beta_eq[1], tau, u[0], u[1], self.phase, self.stance,
        self.leading, rho, self.alpha_lo, theta_ref, dtheta_ref, beta_ref, regime, h1, h2, s,
        self.steps)


@dataclass
class PreviousBipedController(PlainState):
    """BipedController before the sample kernel (kept only here): the phase logic in Python
    on attributes; ``update`` is :func:`previous_biped_update`."""

    params: BipedControlParams = BipedControlParams()
    reference: FourierReference | None = None
    phase: int = 0            # 0: not yet initialised
    stance: int = LEFT        # SS stance / DS trailing / flight: leg last in contact
    leading: int = -1
    alpha_lo: float = math.nan
    theta_lo: float = math.nan   # swing-minus-stance hip angle at swing lift-off
    c_last: float = math.nan
    s_footfall: float = math.nan   # phase s at the last footfall (nan: none seen yet)
    steps: int = 0

    def __post_init__(self):
        self._law = self.params.law()

    # --- initialisation ---------------------------------------------------------------
    def start_single_support(self, stance: int, alpha_lo: float, theta_lo: float,
                             c_stance: float):
        """Start in SS on ``stance`` as if the other leg had lifted off at α_lo with the
        swing-minus-stance hip angle θ_lo (for starts mid-swing, e.g. at VLO)."""
        for name, value in (("alpha_lo", alpha_lo), ("theta_lo", theta_lo),
                            ("c_stance", c_stance)):
            biped_controller.START_RANGES[name].check(name, value)
        self.phase, self.stance, self.leading = PHASE_SS, stance, -1
        self.alpha_lo, self.theta_lo, self.c_last = alpha_lo, theta_lo, c_stance
        self.s_footfall = math.nan

    def _initialise(self, hip_angle, alpha, feet_x, contact):
        self.s_footfall = math.nan
        cl, cr = contact
        if cl and cr:
            tr = LEFT if feet_x[LEFT] <= feet_x[RIGHT] else RIGHT
            self.phase, self.stance, self.leading = PHASE_DS, tr, 1 - tr
            self.c_last = feet_x[1 - tr]
        else:
            st = RIGHT if cr and not cl else LEFT     # flight at start: take the left leg
            self._lift_off(hip_angle, alpha, st, PHASE_SS if (cl or cr) else PHASE_FLIGHT)
            self.c_last = feet_x[st]

    def _lift_off(self, hip_angle, alpha, stance, phase):
        """The other leg leaves the ground: latch α_lo and θ_lo (eqs. 21–22)."""
        self.phase, self.stance, self.leading = phase, stance, -1
        self.alpha_lo = alpha[stance]
        self.theta_lo = self._sigma(1 - stance) * hip_angle

    @staticmethod
    def _sigma(swing: int) -> float:
        """θ_rel = σ·hip_angle: +1 with the right leg swinging, −1 with the left."""
        return 1.0 if swing == RIGHT else -1.0

    # --- phase logic --------------------------------------------------------------------
    # Below, the per-leg plant outputs are (left, right) pairs: ``alpha`` (alpha_left/right),
    # ``feet_x`` (c_left/right) and ``contact`` (contact_left/right, as bools).
    def rho(self, v) -> float:
        return self._rho((v["alpha_left"], v["alpha_right"]))

    def _rho(self, alpha) -> float:
        return rho_of_alpha(alpha[self.stance], self.alpha_lo, self.params.alpha_td)

    def _advance_phase(self, v):
        self._next_phase(v["x"], v["hip_angle"], (v["alpha_left"], v["alpha_right"]),
                         (v["c_left"], v["c_right"]),
                         (bool(v["contact_left"]), bool(v["contact_right"])))

    def _next_phase(self, x, hip_angle, alpha, feet_x, contact):
        if self.phase == 0:
            self._initialise(hip_angle, alpha, feet_x, contact)
            return
        if self.phase in (PHASE_SS, PHASE_FLIGHT):
            st, sw = self.stance, 1 - self.stance
            if contact[sw] and self._rho(alpha) >= self.params.rho_touchdown_min:
                self.phase, self.leading = PHASE_DS, sw          # touch-down of the swing leg
                self.c_last = feet_x[sw]
                self.s_footfall = x - self.c_last
                self.steps += 1
                if not contact[st]:                               # landed from flight
                    self._lift_off(hip_angle, alpha, sw, PHASE_SS)
            elif contact[st]:
                self.phase = PHASE_SS
            elif not contact[sw]:
                self.phase = PHASE_FLIGHT
        elif self.phase == PHASE_DS:
            tr, ld = self.stance, self.leading
            if contact[ld] and not contact[tr]:
                self._lift_off(hip_angle, alpha, ld, PHASE_SS)    # trailing leg lifts off
            elif not contact[ld] and not contact[tr]:
                self._lift_off(hip_angle, alpha, ld, PHASE_FLIGHT)
            elif contact[tr] and not contact[ld]:                 # leading foot bounced off
                self.phase, self.leading = PHASE_SS, -1
                self.steps -= 1
                self.c_last, self.s_footfall = feet_x[tr], math.nan

    update = previous_biped_update


PREVIOUS_REFERENCE_FIELDS = ("_omega", "_phase_origin", "_i_times_k", "_series")


@contextlib.contextmanager
def previous_implementation(references):
    """The controllers with the baseline update and evaluation; ``references`` (every one
    the controllers evaluate) get the complex matrices the previous constructor built."""
    saved = (FourierReference.evaluate, StiffnessController.update)
    for ref in references:
        for name, value in zip(PREVIOUS_REFERENCE_FIELDS, complex_product_series(ref)):
            object.__setattr__(ref, name, value)
    FourierReference.evaluate = complex_product_evaluate
    StiffnessController.update = previous_stiffness_update
    try:
        yield
    finally:
        FourierReference.evaluate, StiffnessController.update = saved
        for ref in references:
            for name in PREVIOUS_REFERENCE_FIELDS:
                object.__delattr__(ref, name)


# --- fit baseline: one lstsq per harmonic count / impact candidate -------------------------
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
    """The FMU's sampling: at every point a copy is updated and adopted, its output
    published and dropped."""
    for inputs in samples:
        controller = copy.copy(controller)
        update(controller, inputs)


def replay_outputs(controller, samples, update):
    """The outputs of :func:`replay`, kept."""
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


def per_update(name, controller, samples, update, references, previous=None):
    """``previous``: the baseline controller object, where it is not ``controller`` with the
    baseline methods."""
    replay_outputs(controller, samples[:20], update)         # compiles (or loads) the kernels
    t_new, _ = best_time(lambda: replay(controller, samples, update), UPDATE_REPEATS)
    new = replay_outputs(controller, samples, update)
    baseline = previous or controller
    with previous_implementation(references):
        t_old, _ = best_time(lambda: replay(baseline, samples, update), UPDATE_REPEATS)
        old = replay_outputs(baseline, samples, update)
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

    print(f"\nper update (copy + update), best of {UPDATE_REPEATS}; kernels "
          f"{'compiled' if COMPILED else 'plain Python (VSKWALK_NO_NUMBA=1)'}:")
    print(f"{'controller':22s} {'points':>6s} {'old µs':>9s} {'new µs':>9s} {'ratio':>7s}   "
          f"max rel. output difference")
    law = LawParams(PARAMS.m, PARAMS.g, PARAMS.lam1, PARAMS.lam2, PARAMS.beta0, PARAMS.zeta0)
    schedule = GaitSchedule([refs["slow"], refs["fast"], refs["slow"]], [1.0, 5.5])
    switch = gs.run_monolithic(gs.Scenario(stop_time=SWITCH_RUN))
    walked = {id(ref): ref for ref in (schedule.reference(segment, k)
                                       for segment in range(len(schedule.references))
                                       for k in range(schedule.steps_to_blend))}
    per_update("StiffnessController", StiffnessController(law, schedule), sslip_samples(switch),
               lambda c, args: c.update(*args), list(walked.values()))
    reference, _ = fit_step_reference(step, REFERENCE_HARMONICS)
    walk = bw.run_walk(reference, stop_time=WALK_RUN)
    start = PASSIVE_START
    biped = BipedController(bw.WALK_CONTROL, reference)
    previous = PreviousBipedController(bw.WALK_CONTROL, reference)
    for controller in (biped, previous):
        controller.start_single_support(LEFT, start.alpha_lo, start.theta_lo, start.x0)
    per_update("BipedController", biped, biped_samples(walk), lambda c, v: c.update(v),
               [reference], previous)


if __name__ == "__main__":
    main()
