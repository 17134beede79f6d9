"""Fully compiled sampled-data reference of the controlled S-SLIP (paper Sec. II–IV).

Plant, knee-stiffness controller and ideal knee actuator in one numba loop. It is the speed
floor against which the co-simulation's overhead is measured, and an independent check of
the master's physics: it shares no stepping, exchange or event-location code with
``orchestration.master``, ``orchestration.monolithic``, ``orchestration.events`` or the
controller's stepping code (``controller.gait_controller``, ``controller.stiffness_law``).
It reuses only the plant's own hybrid integrator (``plant.sslip_kernel.advance``, which
locates the plant's internal transitions itself: the physics being sampled), the fitted
Fourier coefficients of ``controller.references`` as data, and the parameter classes.

Semantics, those of docs/master.md, so that the communication points coincide with the
master's:

* points t_k = k h computed from k, the last exactly ``stop_time``. At every point the
  controller samples (x, y, ẋ, ẏ, phase, stance leg, loaded feet), counts a footfall,
  evaluates its Fourier reference (11) at s = x − c_last and computes u by eqs. (16)–(20);
  its state (segment, blend progress, last footfall) is committed once per point. The ideal
  actuator clips ζ0 + u to [ζ_min, ζ_max]; u and the commanded α0 are held while the plant
  advances to the next point (zero-order hold).
* watched values: ev_touchdown (falling), ev_liftoff (rising), ev_vlo (rising), the phase
  (any change) and, with a controller, ev_eps = |x − c1| − ε in SS, +1 in DS (either
  direction). If any fires over a step, the earliest crossing is bracketed by redoing the
  step from the saved state with trial lengths: first (``plant_hints``, when a plant watch
  fired) at h ∓ tol/4 around the event time h the plant located itself, then Illinois
  regula falsi on the real indicator estimated to cross first (the stale end's value halved
  when one end is kept twice), bisection when only discrete values fired or when two
  Illinois trials did not halve the bracket. Once the bracket is narrower than
  ``event_tol`` the plant is left at its right end b and a point is recorded there: values
  at an event are right limits.

An event point lies anywhere inside its final bracket, and the controlled loop depends on
where, through the u sampled there: on the gait switch, locating with and without the
plant's hints gives event times 1.5e-9 s apart and states 2.5e-8 (relative) apart. To agree
to round-off two loops must bracket alike, so the scenario arguments take the hint
declarations from the shipped system files.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np

from controller.references import FourierReference, reference_for
from controller.stiffness_law import LawParams
from plant import sslip_kernel as kernel
from plant._jit import njit
from plant.params import PAPER_SSLIP, SslipParams, check_alpha0, check_finite, check_positive

from .results import CosimResult, EventRecord

SYSTEMS = Path(__file__).resolve().parent / "systems"
PASSIVE_SYSTEM = SYSTEMS / "sslip_passive.json"
GAIT_SWITCH_SYSTEM = SYSTEMS / "sslip_gait_switch.json"
PAPER_PARAMS = PAPER_SSLIP   # Sec. IV's S-SLIP
FIRST_STEP_PROPOSAL = 1e-3   # s, the plant simulator's first integrator step (plant.sslip)

# --- recorded columns: (name, integer-valued) in row order --------------------------------
COLUMNS = (("time", False), ("plant.x", False), ("plant.y", False), ("plant.vx", False),
           ("plant.vy", False), ("plant.phase", True), ("plant.stance_leg", True),
           ("plant.steps", True), ("plant.ev_touchdown", False), ("plant.ev_liftoff", False),
           ("plant.ev_vlo", False), ("actuator.zeta_left", False),
           ("actuator.zeta_right", False),
           ("controller.u_left", False), ("controller.u_right", False),
           ("controller.alpha0_next", False), ("controller.h1", False),
           ("controller.h2", False), ("controller.ev_eps", False),
           ("controller.regime", True), ("controller.segment", True),
           ("controller.blend_weight", False))
(C_TIME, C_X, C_Y, C_VX, C_VY, C_PHASE, C_STANCE, C_STEPS, C_EV_TOUCHDOWN, C_EV_LIFTOFF,
 C_EV_VLO, C_ZETA_LEFT, C_ZETA_RIGHT, C_U_LEFT, C_U_RIGHT, C_ALPHA0_NEXT, C_H1, C_H2,
 C_EV_EPS, C_REGIME, C_SEGMENT, C_BLEND_WEIGHT) = range(len(COLUMNS))
N_PASSIVE_COLUMNS = C_U_LEFT      # the controller's columns follow the actuator's

# --- watched values: (instance, variable, direction, discrete) in watch order --------------
WATCHES = (("plant", "ev_touchdown", -1, False), ("plant", "ev_liftoff", 1, False),
           ("plant", "ev_vlo", 1, False), ("plant", "phase", 0, True),
           ("controller", "ev_eps", 0, False))
N_PLANT_WATCHES = 4       # the plant's watches come first
W_EV_EPS = N_PLANT_WATCHES
WATCH_DIRECTION = np.array([w[2] for w in WATCHES], dtype=np.float64)
WATCH_DISCRETE = np.array([w[3] for w in WATCHES])
N_WATCHES = len(WATCHES)

# --- packed controller data ---------------------------------------------------------------
(L_M, L_G, L_LAM1, L_LAM2, L_BETA0, L_ZETA0, L_EPS, L_KP, L_KD, L_KV, L_MU, L_U_MIN, L_U_MAX,
 L_ZETA_MIN, L_ZETA_MAX) = range(15)
LAW_SIZE = 15
CS_SEGMENT, CS_BLEND_K, CS_LAST_FOOTFALL = range(3)    # controller state array
REGIME_HEIGHT, REGIME_VELOCITY, REGIME_DOUBLE = 1, 2, 3   # eqs. (17), (18), (19)

# --- loop status, event log layout ----------------------------------------------------------
DONE, PAUSED, TERMINATED = 0, 1, 2
E_TIME, E_WATCH, E_DIRECTION, E_ITERATIONS, E_ROLLBACKS = range(5)
CHUNK_EVENTS = 1024
CHUNK_EXTRA_POINTS = 1024
PLANT_EVENT_BUFFER = 64


class Schedule(NamedTuple):
    """Gait references in walking order (zero-padded Fourier coefficients, eq. 11) and
    where the next one is commanded; numba takes it as one tuple argument."""

    y_coef: np.ndarray          # (n_refs, n_coef): a0, a1, b1, a2, b2, ... of y*(θ)
    v_coef: np.ndarray          # (n_refs, n_coef): the same of ẋ*(θ)
    harmonics: np.ndarray       # (n_refs,) int64
    step_length: np.ndarray     # (n_refs,) L_g
    alpha0: np.ndarray          # (n_refs,) angle of attack of each gait
    L0: np.ndarray              # (n_refs,) rest length (s_td = −L0 cos α0)
    switch_x: np.ndarray        # (n_refs − 1,) hip positions commanding the next gait
    steps_to_blend: int         # footfalls a switch takes (1: abrupt)
    smoothstep: bool            # blend weights 3τ² − 2τ³ (else τ)


@dataclass(frozen=True)
class CompiledController:
    """The knee-stiffness controller's data: gains and bounds (``law``) and the schedule."""

    law: np.ndarray
    schedule: Schedule

    @classmethod
    def build(cls, law: LawParams, references: list[FourierReference], switch_x,
              blend_steps: int = 5, method: str = "blend",
              curve: str = "smoothstep") -> CompiledController:
        """``references`` in walking order, ``switch_x`` the positions commanding each next
        one; ``method`` "blend" (over ``blend_steps`` footfalls, ``curve`` "smoothstep" or
        "linear") or "abrupt"."""
        if len(switch_x) != len(references) - 1:
            raise ValueError(f"switch_x needs {len(references) - 1} positions for "
                             f"{len(references)} references, got {len(switch_x)}")
        if any(b <= a for a, b in zip(switch_x, switch_x[1:])):
            raise ValueError(f"switch_x must increase, got {list(switch_x)}")
        if method not in ("blend", "abrupt"):
            raise ValueError(f"switch method must be 'blend' or 'abrupt', got {method!r}")
        if curve not in ("smoothstep", "linear"):
            raise ValueError(f"blend curve must be 'smoothstep' or 'linear', got {curve!r}")
        if blend_steps < 1:
            raise ValueError(f"blend_steps must be >= 1, got {blend_steps}")
        for ref in references:
            if ref.v_jump or ref.clamp_phase or ref.angle_phase:
                raise ValueError(f"reference {ref.name!r}: the S-SLIP loop has no impact term, "
                                 f"phase clamping or stance-leg-angle phase")
        n_coef = max(len(ref.y_coef) for ref in references)
        y_coef = np.zeros((len(references), n_coef))
        v_coef = np.zeros((len(references), n_coef))
        for i, ref in enumerate(references):
            y_coef[i, :len(ref.y_coef)] = ref.y_coef
            v_coef[i, :len(ref.v_coef)] = ref.v_coef
        schedule = Schedule(
            y_coef, v_coef, np.array([ref.harmonics for ref in references], dtype=np.int64),
            np.array([ref.step_length for ref in references], dtype=np.float64),
            np.array([ref.alpha0 for ref in references], dtype=np.float64),
            np.array([ref.L0 for ref in references], dtype=np.float64),
            np.array(switch_x, dtype=np.float64).reshape(-1),
            1 if method == "abrupt" else int(blend_steps), curve == "smoothstep")
        packed = np.array([law.m, law.g, law.lam1, law.lam2, law.beta0, law.zeta0, law.eps,
                           law.kp, law.kd, law.kv, law.mu, law.u_min, law.u_max, law.lower,
                           law.upper], dtype=np.float64)
        return cls(packed, schedule)


@dataclass(frozen=True)
class Start:
    """Initial single support on the left leg with its foot under the hip (a VLO state)."""

    y0: float
    vx0: float
    vy0: float
    alpha0: float      # angle of attack of the first touch-down (rad)
    ground: float = 0.0  # height of the ground the first touch-down lands on (m; stance foot at 0)


# --- controller: reference (eq. 11) and law (eqs. 16-20) ---------------------------------
@njit(cache=True)
def _blend_weight(blend_k, schedule):
    """Weight of the next gait after ``blend_k`` footfalls of a switch: τ or 3τ² − 2τ³."""
    tau = blend_k / schedule.steps_to_blend
    if schedule.smoothstep:
        return tau * tau * (3.0 - 2.0 * tau)
    return tau


@njit(cache=True)
def _reference_mix(segment, blend_k, schedule):
    """(gait a, gait b, weight of b) of the reference walked at (segment, blend_k): during a
    switch (0 < blend_k < steps_to_blend) its coefficients, step length and α0 are
    (1 − w)·a + w·b with 0 < w < 1."""
    if blend_k == 0 or segment + 1 >= schedule.step_length.shape[0]:
        return segment, segment, 0.0
    return segment, segment + 1, _blend_weight(blend_k, schedule)


@njit(cache=True)
def _mix(values, a, b, w):
    return (1.0 - w) * values[a] + w * values[b]


@njit(cache=True)
def _mixed_coefficient(coef, a, b, w, j):
    return (1.0 - w) * coef[a, j] + w * coef[b, j]


@njit(cache=True)
def _evaluate_reference(s, a, b, w, schedule):
    """(y*, dy*/dx, d²y*/dx², ẋ*, dẋ*/dx) of the blended reference at phase s, eq. (11):
    Fourier series in θ = (s + L0 cos α0)/L_g, blended coefficient by coefficient."""
    step_length = _mix(schedule.step_length, a, b, w)
    alpha0 = _mix(schedule.alpha0, a, b, w)
    omega = 2.0 * math.pi / step_length
    theta = omega * (s - (-schedule.L0[a] * math.cos(alpha0)))
    yc, vc = schedule.y_coef, schedule.v_coef
    y = _mixed_coefficient(yc, a, b, w, 0)
    v = _mixed_coefficient(vc, a, b, w, 0)
    dy = ddy = dv = 0.0
    for k in range(1, max(schedule.harmonics[a], schedule.harmonics[b]) + 1):
        c, sn = math.cos(k * theta), math.sin(k * theta)
        kw = k * omega
        ay, by = _mixed_coefficient(yc, a, b, w, 2 * k - 1), _mixed_coefficient(yc, a, b, w, 2 * k)
        av, bv = _mixed_coefficient(vc, a, b, w, 2 * k - 1), _mixed_coefficient(vc, a, b, w, 2 * k)
        y += ay * c + by * sn
        dy += kw * (by * c - ay * sn)
        ddy -= kw * kw * (ay * c + by * sn)
        v += av * c + bv * sn
        dv += kw * (bv * c - av * sn)
    return y, dy, ddy, v, dv


@njit(cache=True)
def _after_footfall(c_new, segment, blend_k, schedule):
    """(segment, blend_k) once a footfall at ``c_new`` is counted: a switch starts at the
    first footfall past its position and advances one increment per footfall."""
    switching = segment < schedule.switch_x.shape[0]
    if switching and (blend_k > 0 or c_new > schedule.switch_x[segment]):
        blend_k += 1
        if blend_k >= schedule.steps_to_blend:
            segment, blend_k = segment + 1, 0
    return segment, blend_k


@njit(cache=True)
def _unit_force(x, y, c, law):
    """w = −∂φ/∂q of one loaded leg (eqs. 3, 4, 14): hip force per unit knee stiffness."""
    lam1, lam2 = law[L_LAM1], law[L_LAM2]
    dx = x - c
    cb = (lam1 ** 2 + lam2 ** 2 - (dx * dx + y * y)) / (2 * lam1 * lam2)
    cb = min(1.0, max(-1.0, cb))
    sb = max(math.sqrt(1 - cb * cb), 1e-12)
    k = -(math.acos(cb) - law[L_BETA0]) / (lam1 * lam2 * sb)
    return k * dx, k * y


@njit(cache=True)
def _stiffness_law(x, y, vx, vy, double_support, c1, g1, c2, g2, ref, law):
    """(u1, u2, regime, h1, h2), u per role (leg 1 stance/trailing, leg 2 leading), the foot
    of leg i at (c_i, g_i), g_i its ground's height.

    Errors (16) h1 = y − g_last − y*, h2 = ẋ − ẋ*, g_last the ground of the last footfall; with the drift a0 (ζ0 in the loaded legs) and the
    unit forces w_i: L_f h1 = ẏ − y*'ẋ, L_f² h1 = a0_y − y*''ẋ² − y*'a0_x,
    L_gi L_f h1 = (w_iy − y*'w_ix)/m, L_f h2 = a0_x − ẋ*'ẋ, L_gi h2 = w_ix/m. SS: height law
    (17) within ε of the stance foot, velocity law (18) outside; DS: both, (19)–(20). The
    inverses are damped, u = Aᵀ(AAᵀ + μ²I)⁻¹r (scalar: L r/(L² + μ²)), then u is clipped to
    [ζ_min − ζ0, ζ_max − ζ0].
    """
    ys, dys, ddys, vs, dvs = ref
    m = law[L_M]
    w1x, w1y = _unit_force(x, y - g1, c1, law)
    w2x, w2y = _unit_force(x, y - g2, c2, law) if double_support else (0.0, 0.0)
    a0x = law[L_ZETA0] * (w1x + w2x) / m
    a0y = law[L_ZETA0] * (w1y + w2y) / m - law[L_G]
    h1 = y - (g2 if double_support else g1) - ys
    h2 = vx - vs
    r1 = -(a0y - ddys * vx * vx - dys * a0x) - law[L_KD] * (vy - dys * vx) - law[L_KP] * h1
    r2 = -(a0x - dvs * vx) - law[L_KV] * h2
    mu2 = law[L_MU] * law[L_MU]
    g11, g12 = (w1y - dys * w1x) / m, (w2y - dys * w2x) / m     # L_g L_f h1
    g21, g22 = w1x / m, w2x / m                                 # L_g h2
    if double_support:
        row1, row2 = g11 * g11 + g12 * g12, g21 * g21 + g22 * g22
        m11, m12, m22 = row1 + mu2, g11 * g21 + g12 * g22, row2 + mu2      # AAᵀ + μ²I
        # det(AAᵀ + μ²I) = det(A)² + μ²(‖A‖² + μ²): no cancellation where A is near singular
        det_a = g11 * g22 - g12 * g21
        det = det_a * det_a + mu2 * (row1 + row2 + mu2)
        z1 = (m22 * r1 - m12 * r2) / det
        z2 = (m11 * r2 - m12 * r1) / det
        u1, u2, regime = g11 * z1 + g21 * z2, g12 * z1 + g22 * z2, REGIME_DOUBLE
    else:
        if abs(x - c1) <= law[L_EPS]:
            gain, r, regime = g11, r1, REGIME_HEIGHT
        else:
            gain, r, regime = g21, r2, REGIME_VELOCITY
        u1, u2 = gain * r / (gain * gain + mu2), 0.0
    u1 = min(law[L_U_MAX], max(law[L_U_MIN], u1))
    u2 = min(law[L_U_MAX], max(law[L_U_MIN], u2))
    return u1, u2, regime, h1, h2


@njit(cache=True)
def _sample_controller(hs, cs, law, schedule, row):
    """The controller at this point: count a footfall (commit ``cs``), compute u per physical
    knee and the α0 for the touch-down after the next lift-off (that of the reference holding
    after the next footfall); the ideal actuator clips ζ0 + u and both go to the plant."""
    double_support = hs[kernel.H_PHASE] == kernel.PHASE_DS
    x, c1 = hs[kernel.H_X], hs[kernel.H_C1]
    c2 = hs[kernel.H_C2] if double_support else math.nan
    c_last = c2 if double_support else c1
    segment, blend_k = int(cs[CS_SEGMENT]), int(cs[CS_BLEND_K])
    if c_last != cs[CS_LAST_FOOTFALL]:
        if not math.isnan(cs[CS_LAST_FOOTFALL]):
            segment, blend_k = _after_footfall(c_last, segment, blend_k, schedule)
            cs[CS_SEGMENT], cs[CS_BLEND_K] = segment, blend_k
        cs[CS_LAST_FOOTFALL] = c_last
    a, b, w = _reference_mix(segment, blend_k, schedule)
    ref = _evaluate_reference(x - c_last, a, b, w, schedule)
    u1, u2, regime, h1, h2 = _stiffness_law(x, hs[kernel.H_Y], hs[kernel.H_VX],
                                            hs[kernel.H_VY], double_support, c1,
                                            hs[kernel.H_G1], c2, hs[kernel.H_G2], ref, law)
    stance = int(hs[kernel.H_STANCE])
    u_left, u_right = (u1, u2) if stance == 0 else (u2, u1)
    next_segment, next_k = _after_footfall(c_last + _mix(schedule.step_length, a, b, w),
                                           segment, blend_k, schedule)
    na, nb, nw = _reference_mix(next_segment, next_k, schedule)
    alpha0_next = _mix(schedule.alpha0, na, nb, nw)
    zeta0, zeta_min, zeta_max = law[L_ZETA0], law[L_ZETA_MIN], law[L_ZETA_MAX]
    hs[kernel.H_ZETA_L] = min(max(zeta0 + u_left, zeta_min), zeta_max)
    hs[kernel.H_ZETA_R] = min(max(zeta0 + u_right, zeta_min), zeta_max)
    hs[kernel.H_ALPHA_NEXT] = alpha0_next
    row[C_U_LEFT], row[C_U_RIGHT], row[C_ALPHA0_NEXT] = u_left, u_right, alpha0_next
    row[C_H1], row[C_H2], row[C_REGIME] = h1, h2, regime
    row[C_SEGMENT], row[C_BLEND_WEIGHT] = segment, _blend_weight(blend_k, schedule)


# --- watched values and the plant step -----------------------------------------------------
@njit(cache=True)
def _watch_values(hs, P, eps, n_watch, out):
    """ev_touchdown = y − y_td in SS, min(y − y_td, 0) in DS; ev_liftoff = L1 − L0 in DS, the
    distance to the last lifted foot − L0 (≥ 0) in SS, +1 before any lift-off; ev_vlo = x − c1;
    phase; ev_eps = |x − c1| − ε in SS, +1 in DS (the switch between (17) and (18))."""
    x, y, c1 = hs[kernel.H_X], hs[kernel.H_Y], hs[kernel.H_C1]
    L0 = P[kernel.P_L0]
    dy = y - hs[kernel.H_GROUND] - L0 * math.sin(hs[kernel.H_ALPHA])
    single_support = hs[kernel.H_PHASE] == kernel.PHASE_SS
    if single_support:
        out[0] = dy
        c_lifted = hs[kernel.H_C_LIFTED]
        out[1] = 1.0 if math.isnan(c_lifted) else max(
            math.hypot(x - c_lifted, y - hs[kernel.H_G_LIFTED]) - L0, 0.0)
    else:
        out[0] = min(dy, 0.0)
        out[1] = kernel.leg_geometry(x, y - hs[kernel.H_G1], c1, P[kernel.P_LAM1],
                                     P[kernel.P_LAM2])[0] - L0
    out[2] = x - c1
    out[3] = hs[kernel.H_PHASE]
    if n_watch > W_EV_EPS:
        out[W_EV_EPS] = abs(x - c1) - eps if single_support else 1.0


@njit(cache=True)
def _plant_step(hs, P, time, end, ev_t, ev_code, ev_state):
    """Advance the plant with its inputs held from ``time`` to ``end`` (as time + (end −
    time), the length of the co-simulation step). Returns (still running, time of the last
    event the plant located itself in the step, NaN if none)."""
    t_end = time + (end - time)
    last_event = math.nan
    while True:
        n = kernel.advance(hs, P, t_end, kernel.RUN_TO_END, ev_t, ev_code, ev_state)
        if n > 0:
            last_event = ev_t[n - 1]
        if n < ev_t.shape[0] or hs[kernel.H_PHASE] > kernel.PHASE_DS:
            break
    return hs[kernel.H_PHASE] <= kernel.PHASE_DS, last_event


@njit(cache=True)
def _fired(i, before, after):
    """Watch i fired between two values: a discrete one on any change; a real one on a sign
    change in its direction (a value starting at exactly 0 never fires)."""
    if WATCH_DISCRETE[i]:
        return before != after
    falling = before > 0.0 and after <= 0.0
    rising = before < 0.0 and after >= 0.0
    if WATCH_DIRECTION[i] < 0.0:
        return falling
    if WATCH_DIRECTION[i] > 0.0:
        return rising
    return falling or rising


@njit(cache=True)
def _any_fired(n_watch, before, after):
    for i in range(n_watch):
        if _fired(i, before[i], after[i]):
            return True
    return False


@njit(cache=True)
def _crossing_estimate(i, a, b, left, right):
    """Linear estimate of watch i's crossing in [a, b]; b for a discrete one."""
    if WATCH_DISCRETE[i] or left == right:
        return b
    return a + (b - a) * left / (left - right)


@njit(cache=True)
def _first_real_crossing(n_watch, a, b, before, left, right):
    """The fired real watch estimated to cross first, −1 if only discrete ones fired."""
    target, first = -1, 0.0
    for i in range(n_watch):
        if _fired(i, before[i], right[i]) and not WATCH_DISCRETE[i]:
            estimate = _crossing_estimate(i, a, b, left[i], right[i])
            if target < 0 or estimate < first:
                target, first = i, estimate
    return target


@njit(cache=True)
def _log_events(n_watch, a, b, before, left, right, iterations, rollbacks, events, n_events):
    """Log every watch fired over the final bracket at b, earliest estimate first."""
    order = np.empty(n_watch, dtype=np.int64)
    estimates = np.empty(n_watch)
    n = 0
    for i in range(n_watch):
        if _fired(i, before[i], right[i]):
            estimate = _crossing_estimate(i, a, b, left[i], right[i])
            j = n
            while j > 0 and estimates[j - 1] > estimate:
                order[j], estimates[j] = order[j - 1], estimates[j - 1]
                j -= 1
            order[j], estimates[j] = i, estimate
            n += 1
    for j in range(n):
        i = order[j]
        event = events[n_events + j]
        event[E_TIME], event[E_WATCH] = b, i
        event[E_DIRECTION] = 0.0 if WATCH_DISCRETE[i] else (1.0 if right[i] > before[i] else -1.0)
        event[E_ITERATIONS], event[E_ROLLBACKS] = iterations, rollbacks
    return n_events + n


@njit(cache=True)
def _advance_to(time, end, hs, P, eps, n_watch, plant_hints, event_tol, events, n_events,
                work):
    """One co-simulation step from ``time`` towards ``end``; returns (time reached, events
    logged so far, plant still running). With an event the plant is left just after it.

    With ``plant_hints``, when a plant watch fired the first trials straddle the last event
    time h the plant located itself over the step at h ∓ tol/4 (two trials when h is the
    earliest event), before Illinois and bisection take over.
    """
    snapshot, before, after, left, right, values, ev_t, ev_code, ev_state = work
    snapshot[:] = hs
    _watch_values(hs, P, eps, n_watch, before)
    running, plant_event = _plant_step(hs, P, time, end, ev_t, ev_code, ev_state)
    if not running:
        return time, n_events, False
    _watch_values(hs, P, eps, n_watch, after)
    if not _any_fired(n_watch, before, after):
        return end, n_events, True
    a, b = time, end
    left[:] = before
    right[:] = after
    hint_trials, hint_next, hint_last = 0, 0.0, 0.0     # pending trials around the hint
    if plant_hints and _any_fired(N_PLANT_WATCHES, before, after) and a < plant_event <= b:
        for trial in (plant_event - 0.25 * event_tol, plant_event + 0.25 * event_tol):
            if a < trial < b:
                if hint_trials == 0:
                    hint_next = trial
                hint_last = trial
                hint_trials += 1
    target = _first_real_crossing(n_watch, a, b, before, left, right)
    f_a = left[target] if target >= 0 else 0.0
    f_b = right[target] if target >= 0 else 0.0
    kept = 0                # end of the bracket the last Illinois trial replaced: -1 a, +1 b
    width_mark, illinois_trials, bisect_next = b - a, 0, False
    iterations = rollbacks = 0
    at_right_end = True
    while b - a >= event_tol:
        hint_trial = hint_trials > 0
        bisection = target < 0 or bisect_next or hint_trial
        if hint_trial:
            trial = hint_next
        elif bisection or f_a == f_b:
            trial = 0.5 * (a + b)
        else:
            margin = min(0.5 * event_tol, 0.25 * (b - a))
            trial = min(max(b - f_b * (b - a) / (f_b - f_a), a + margin), b - margin)
        hs[:] = snapshot
        if not _plant_step(hs, P, time, trial, ev_t, ev_code, ev_state)[0]:
            return time, n_events, False
        iterations += 1
        rollbacks += 1
        _watch_values(hs, P, eps, n_watch, values)
        at_right_end = _any_fired(n_watch, before, values)
        if hint_trial:
            hint_trials = 0 if at_right_end else hint_trials - 1
            hint_next = hint_last
        if at_right_end:
            b = trial
            right[:] = values
        else:
            a = trial
            left[:] = values
        if target >= 0 and at_right_end and not _fired(target, before[target], values[target]):
            target = _first_real_crossing(n_watch, a, b, before, left, right)
            f_a = left[target] if target >= 0 else 0.0
            f_b = right[target] if target >= 0 else 0.0
            kept = 0
        elif target >= 0:
            if at_right_end:
                f_b = values[target]
                if kept == 1:
                    f_a *= 0.5
                kept = 1
            else:
                f_a = values[target]
                if kept == -1:
                    f_b *= 0.5
                kept = -1
            if hint_trial:
                kept = 0
        if bisection:
            width_mark, illinois_trials, bisect_next = b - a, 0, False
        else:
            illinois_trials += 1
            if illinois_trials == 2:
                bisect_next = b - a > 0.5 * width_mark
                width_mark, illinois_trials = b - a, 0
    if not at_right_end:
        hs[:] = snapshot
        if not _plant_step(hs, P, time, b, ev_t, ev_code, ev_state)[0]:
            return time, n_events, False
        rollbacks += 1
    n_events = _log_events(n_watch, a, b, before, left, right, iterations, rollbacks,
                           events, n_events)
    return b, n_events, True


@njit(cache=True)
def _record(time, hs, P, cs, controlled, law, schedule, n_watch, work, row):
    """The values at a communication point; with a controller, its sample there is taken
    and applied to the plant's inputs first (direct feedthrough)."""
    if controlled:
        _sample_controller(hs, cs, law, schedule, row)
    values = work[5]
    _watch_values(hs, P, law[L_EPS], n_watch, values)
    row[C_TIME] = time
    row[C_X], row[C_Y] = hs[kernel.H_X], hs[kernel.H_Y]
    row[C_VX], row[C_VY] = hs[kernel.H_VX], hs[kernel.H_VY]
    row[C_PHASE], row[C_STANCE] = hs[kernel.H_PHASE], hs[kernel.H_STANCE]
    row[C_STEPS] = hs[kernel.H_LIFTOFFS]
    row[C_EV_TOUCHDOWN], row[C_EV_LIFTOFF], row[C_EV_VLO] = values[0], values[1], values[2]
    row[C_ZETA_LEFT], row[C_ZETA_RIGHT] = hs[kernel.H_ZETA_L], hs[kernel.H_ZETA_R]
    if controlled:
        row[C_EV_EPS] = values[W_EV_EPS]


@njit(cache=True)
def _run_loop(hs, P, cs, controlled, law, schedule, clock, stop_time, step, steps,
              plant_hints, event_tol, rows, events):
    """Run the sampled-data loop from ``clock`` = [time, k of the next grid point] until
    ``stop_time`` (DONE), a failed plant (TERMINATED; ``clock[0]`` is the start of the
    failing step) or full buffers (PAUSED: call again with fresh ones).
    Returns (status, rows written, events written)."""
    n_watch = N_WATCHES if controlled else N_PLANT_WATCHES
    eps = law[L_EPS]
    work = (np.empty(kernel.HS_SIZE), np.empty(N_WATCHES), np.empty(N_WATCHES),
            np.empty(N_WATCHES), np.empty(N_WATCHES), np.empty(N_WATCHES),
            np.empty(PLANT_EVENT_BUFFER), np.empty(PLANT_EVENT_BUFFER, dtype=np.int64),
            np.empty((PLANT_EVENT_BUFFER, 4)))
    n_rows = n_events = 0
    if clock[1] == 0.0:
        _record(0.0, hs, P, cs, controlled, law, schedule, n_watch, work, rows[0])
        n_rows, clock[1] = 1, 1.0
    while clock[1] <= steps:
        k = int(clock[1])
        grid_time = stop_time if k == steps else k * step
        while clock[0] < grid_time:
            if n_rows == rows.shape[0] or n_events + n_watch > events.shape[0]:
                return PAUSED, n_rows, n_events
            time, n_events, running = _advance_to(clock[0], grid_time, hs, P, eps, n_watch,
                                                  plant_hints, event_tol, events, n_events,
                                                  work)
            if not running:
                return TERMINATED, n_rows, n_events
            clock[0] = time
            _record(time, hs, P, cs, controlled, law, schedule, n_watch, work, rows[n_rows])
            n_rows += 1
        clock[1] += 1.0
    return DONE, n_rows, n_events


# --- Python entry points -------------------------------------------------------------------
# the passive loop's placeholder: numba needs a schedule of the same type
_NO_SCHEDULE = Schedule(np.zeros((1, 1)), np.zeros((1, 1)), np.zeros(1, dtype=np.int64),
                        np.ones(1), np.ones(1), np.ones(1), np.zeros(0), 1, False)


def _initial_state(params: SslipParams, start: Start, zeta) -> np.ndarray:
    """The plant's hybrid state array (plant.sslip_kernel layout) at ``start``."""
    hs = np.zeros(kernel.HS_SIZE)
    hs[kernel.H_Y] = check_finite("y0", start.y0)
    hs[kernel.H_VX] = check_finite("vx0", start.vx0)
    hs[kernel.H_VY] = check_finite("vy0", start.vy0)
    if not 0.0 < start.y0 <= params.L0:
        raise ValueError(f"initial state is not in single support: need 0 < y0 <= L0 = "
                         f"{params.L0:.6g} m, got y0 = {start.y0:.6g} m")
    hs[kernel.H_PHASE] = kernel.PHASE_SS
    hs[kernel.H_C2] = hs[kernel.H_C_LIFTED] = math.nan
    hs[kernel.H_G2] = hs[kernel.H_G_LIFTED] = math.nan
    hs[kernel.H_GROUND] = check_finite("ground", start.ground)
    if not start.y0 > start.ground + params.L0 * math.sin(start.alpha0):
        raise ValueError(f"the start is at or below the touch-down height on ground "
                         f"{start.ground:.6g} m (y0 = {start.y0:.6g} m): it would touch down "
                         f"at once")
    hs[kernel.H_ALPHA] = hs[kernel.H_ALPHA_NEXT] = check_alpha0(start.alpha0)
    hs[kernel.H_ZETA_L] = check_positive("zeta_left", zeta[0])
    hs[kernel.H_ZETA_R] = check_positive("zeta_right", zeta[1])
    hs[kernel.H_STEP] = FIRST_STEP_PROPOSAL
    return hs


def run_compiled(params: SslipParams, start: Start, stop_time: float, step: float,
                 controller: CompiledController | None = None, zeta=None,
                 plant_hints: bool = True, event_tol: float = 1e-9, rtol: float = 1e-10,
                 atol: float = 1e-12) -> CosimResult:
    """Run the S-SLIP from ``start`` on the grid k·step to ``stop_time``: with ``controller``
    the knee-stiffness controller and ideal actuators close the loop (from ζ0 at t = 0),
    without it the knees keep the stiffness ``zeta`` (default ζ0 of ``params``).
    ``plant_hints``: start locating an event at the time the plant located it (as the master
    does for events declaring the plant's ``event_time`` as hint).

    Returns a ``CosimResult`` named like the master's: columns ``time``, ``plant.*``,
    ``actuator.zeta_*`` and (controlled) ``controller.*``; events as ``EventRecord``s;
    ``stop_reason`` "stop_time" or "terminated" (the plant failed; ``failure_time`` is the
    start of the failing step, which is not recorded).
    """
    check_positive("stop_time", stop_time)
    check_positive("step", step)
    check_positive("event_tol", event_tol)
    controlled = controller is not None
    if controlled and zeta is not None:
        raise ValueError("zeta is the stiffness of a run without controller; the controller "
                         "sets it")
    if controlled:
        law, schedule = controller.law, controller.schedule
        zeta = (law[L_ZETA0], law[L_ZETA0])
    else:
        law, schedule = np.zeros(LAW_SIZE), _NO_SCHEDULE
        zeta = zeta or (params.zeta0, params.zeta0)
    hs = _initial_state(params, start, zeta)
    P = params.kernel_array(check_positive("rtol", rtol), check_positive("atol", atol))
    cs = np.array([0.0, 0.0, math.nan])
    clock = np.zeros(2)
    steps = max(1, math.ceil(stop_time / step - 1e-9))
    row_chunks, event_chunks = [], []
    status = PAUSED
    while status == PAUSED:
        rows = np.empty((steps + 1 - int(clock[1]) + CHUNK_EXTRA_POINTS, len(COLUMNS)))
        events = np.empty((CHUNK_EVENTS, 5))
        status, n_rows, n_events = _run_loop(hs, P, cs, controlled, law, schedule, clock,
                                             float(stop_time), float(step), steps,
                                             bool(plant_hints), float(event_tol), rows, events)
        row_chunks.append(rows[:n_rows])
        event_chunks.append(events[:n_events])
    columns = COLUMNS if controlled else COLUMNS[:N_PASSIVE_COLUMNS]
    data = _structured(np.concatenate(row_chunks), columns)
    records = [EventRecord(float(e[E_TIME]), WATCHES[int(e[E_WATCH])][0],
                           WATCHES[int(e[E_WATCH])][1], int(e[E_DIRECTION]),
                           int(e[E_ITERATIONS]), int(e[E_ROLLBACKS]))
               for e in np.concatenate(event_chunks)]
    if status == TERMINATED:
        return CosimResult(data, records, stop_reason="terminated", failed_instance="plant",
                           failure_time=float(clock[0]))
    return CosimResult(data, records)


def _structured(rows: np.ndarray, columns) -> np.ndarray:
    data = np.empty(len(rows), dtype=[(name, np.int32 if integer else np.float64)
                                      for name, integer in columns])
    for j, (name, _) in enumerate(columns):
        data[name] = rows[:, j]
    return data


# --- the two scenarios ---------------------------------------------------------------------
def system_plant_hints(system: dict, controlled: bool) -> bool:
    """Whether a system file's plant events declare the plant's ``event_time`` as hint,
    after checking that it watches what this loop watches, in the same order."""
    events = system["events"]
    watched = [(e["instance"], e["variable"], e.get("direction", 0), e.get("kind") == "discrete")
               for e in events]
    expected = list(WATCHES if controlled else WATCHES[:N_PLANT_WATCHES])
    if watched != expected:
        raise ValueError(f"system {system.get('name')!r} watches {watched}; the compiled loop "
                         f"watches {expected}")
    hints = {e.get("hint") for e in events if e["instance"] == "plant"}
    if hints not in ({None}, {"event_time"}):
        raise ValueError(f"system {system.get('name')!r}: the plant's events must all or none "
                         f"declare the hint event_time, got {hints}")
    return hints == {"event_time"}


def passive_arguments(system_file=PASSIVE_SYSTEM) -> dict:
    """``run_compiled`` keyword arguments of a passive system file (as
    ``orchestration/systems/sslip_passive.json``): its plant parameters and start, the
    actuator's commanded stiffness clipped to its bounds, its step and stop time, its event
    hints."""
    system = json.loads(Path(system_file).read_text())
    parameters = {c["name"]: c.get("parameters", {}) for c in system["components"]}
    plant, actuator = parameters["plant"], parameters["actuator"]
    if plant["alpha0_next"] != plant["alpha0_init"]:
        raise ValueError("a passive run holds one angle of attack: alpha0_next must equal "
                         "alpha0_init")
    params = SslipParams(zeta0=actuator["zeta0"], **{
        name: plant[name] for name in ("m", "lam1", "lam2", "beta0", "g", "beta_fall")
        if name in plant})
    zeta = tuple(min(max(actuator[f"zeta_cmd_{leg}"], actuator["zeta_min"]), actuator["zeta_max"])
                 for leg in ("left", "right"))
    start = Start(plant["y0"], plant["vx0"], plant["vy0"], plant["alpha0_init"])
    return {"params": params, "start": start, "stop_time": system["stop_time"],
            "step": system["step"], "zeta": zeta,
            "plant_hints": system_plant_hints(system, controlled=False)}


def gait_switch_arguments(scenario, params: SslipParams = PAPER_PARAMS,
                          system_file=GAIT_SWITCH_SYSTEM) -> dict:
    """``run_compiled`` keyword arguments of a gait-switch scenario (an object with the
    fields of ``orchestration.gait_switch.Scenario``: ``gaits``, ``switch_x``,
    ``switch_method``, ``blend_steps``, ``blend_curve``, ``step``, ``stop_time``): the paper's
    gains (Sec. IV), the gaits' fitted references, the start at the first gait's VLO, the
    event hints of ``system_file``."""
    gaits = list(scenario.gaits)
    fitted = {spec: reference_for(spec, params) for spec in set(gaits)}
    law = LawParams(params.m, params.g, params.lam1, params.lam2, params.beta0, params.zeta0)
    controller = CompiledController.build(law, [fitted[spec] for spec in gaits],
                                          list(scenario.switch_x), scenario.blend_steps,
                                          scenario.switch_method, scenario.blend_curve)
    vlo = gaits[0].find(params.lam1 / params.lam2).to_si(params.m, params.lam1, params.lam2,
                                                         params.g)
    return {"params": params, "start": Start(vlo["y0"], vlo["vx0"], vlo["vy0"], gaits[0].alpha0),
            "stop_time": scenario.stop_time, "step": scenario.step, "controller": controller,
            "plant_hints": system_plant_hints(json.loads(Path(system_file).read_text()),
                                              controlled=True)}
