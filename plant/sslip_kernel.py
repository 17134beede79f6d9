"""Numeric kernel of the S-SLIP hybrid dynamics (paper Sec. II), compiled with numba.

Everything here works on floats and small float64 arrays so that numba compiles it (see
``plant._jit``); the same code runs as plain Python inside FMUs.

Integrator: Dormand–Prince 8(5,3) with the coefficients and error norm of scipy's DOP853,
written out so that the tiny 4-state right-hand side is not dominated by call overhead.
Events are located *exactly by the integrator*: when a watched event function changes sign
over an accepted step of size h, the step is recomputed from its start with a trial size
τ ∈ (0, h], and τ is found by the Illinois method on g(RK-step(τ)). The state returned is the
right end of the final bracket (the event has happened), bracket width ≤ ``T_TOL``.

Hybrid state ``hs``: one float64 array (layout H_*), so a copy of it is a complete snapshot.

Terrain (beyond the paper, whose ground is flat at 0): each loaded foot stands on its own
ground height (H_G1, H_G2), and the leg geometry (3)–(4) uses the hip's height above it. The
ground ahead (H_GROUND) is where the next touch-down lands, at y_td = ground + L0 sin α0;
:func:`set_ground` changes it: a step up or down before the next foothold.
"""
import math

import numpy as np
from scipy.integrate._ivp import dop853_coefficients as _dop

from ._jit import njit
from .codes import PHASE_DS, PHASE_FALLEN, PHASE_FLIGHT, PHASE_SS, PHASE_STOPPED

# --- layout of the hybrid state array hs -----------------------------------------------
H_T, H_X, H_Y, H_VX, H_VY = 0, 1, 2, 3, 4
H_PHASE = 5          # PHASE_* of plant.codes
H_STANCE = 6         # physical index (0 left, 1 right) of leg 1: stance in SS, trailing in DS
H_C1, H_C2 = 7, 8    # foot of leg 1, foot of leg 2 (leading, DS only)
H_ALPHA = 9          # angle of attack latched for the next touch-down (rad)
H_ALPHA_NEXT = 10    # commanded angle of attack, latched at each lift-off
H_ZETA_L, H_ZETA_R = 11, 12  # actual knee stiffness per physical leg (N m/rad)
H_STEP = 13          # integrator's proposed step size (s)
H_LIFTOFFS = 14      # number of lift-offs since the start
H_OUTCOME = 15       # EV_* code of the failure that ended the motion, 0 while walking
H_C_LIFTED = 16      # foot position of the leg that lifted off last (NaN before any)
H_VLO_SEEN = 17      # 1 once VLO has been passed in the current single support
H_G1, H_G2 = 18, 19  # ground height under the foot of leg 1, of leg 2 (DS only)
H_G_LIFTED = 20      # ground height under the foot that lifted off last
H_GROUND = 21        # ground height ahead: where the next touch-down lands
HS_SIZE = 22

# --- layout of the parameter array P (SslipParams.kernel_array) --------------------------
P_M, P_G, P_LAM1, P_LAM2, P_BETA0, P_L0, P_BETA_FALL, P_RTOL, P_ATOL = range(9)

# --- event codes -----------------------------------------------------------------------
EV_NONE = 0
EV_TOUCHDOWN = 1      # SS -> DS, y reaches y_td from above
EV_LIFTOFF = 2        # DS -> SS, trailing leg reaches L0
EV_VLO = 3            # hip passes over the stance foot, x = c1
EV_FLIGHT = 4         # failure: stance leg reaches L0 in SS
EV_LEADING_LEAVES = 5  # failure: leading leg reaches L0 in DS
EV_FALL = 6           # failure: a loaded knee collapses below beta_fall
EV_BACKWARDS = 7      # failure: forward speed reaches zero
EV_NO_VLO = 8         # failure of a step: touch-down or time-out before VLO
EV_STEP_SIZE = 9      # failure: integrator step size underflow
EV_APEX = 10          # SS: top of the hip's arc (ẏ falls through 0); a touch-down if y ≤ y_td
EVENT_NAMES = ("none", "touchdown", "liftoff", "vlo", "flight", "leading_leg_leaves",
               "fall", "backwards", "no_vlo", "step_size_underflow", "apex")
FAILURE_PHASE = (0, 0, 0, 0, PHASE_FLIGHT, PHASE_FLIGHT, PHASE_FALLEN, PHASE_STOPPED,
                 PHASE_STOPPED, PHASE_FALLEN, 0)

N_EVENTS = 6
SS_CODES = np.array([EV_TOUCHDOWN, EV_VLO, EV_FLIGHT, EV_FALL, EV_BACKWARDS, EV_APEX],
                    dtype=np.int64)
SS_DIRS = np.array([-1.0, 1.0, 1.0, -1.0, -1.0, -1.0])
DS_CODES = np.array([EV_LIFTOFF, EV_LEADING_LEAVES, EV_FALL, EV_BACKWARDS, EV_NONE, EV_NONE],
                    dtype=np.int64)
DS_DIRS = np.array([1.0, 1.0, -1.0, -1.0, 0.0, 0.0])

T_TOL = 1e-12  # width of the final event bracket (s)

# --- DOP853 tableau (scipy.integrate.DOP853) ---------------------------------------------
N_STAGES = _dop.N_STAGES
DOP_A = np.ascontiguousarray(_dop.A[:N_STAGES, :N_STAGES])
DOP_B = np.ascontiguousarray(_dop.B)
DOP_E3 = np.ascontiguousarray(_dop.E3)
DOP_E5 = np.ascontiguousarray(_dop.E5)
SAFETY, MIN_FACTOR, MAX_FACTOR = 0.9, 0.2, 10.0


@njit(cache=True)
def leg_geometry(x, y, c, lam1, lam2):
    """Virtual leg length L (eq. 3), knee angle β (eq. 4) and sin β."""
    dx = x - c
    length = math.sqrt(dx * dx + y * y)
    cb = (lam1 * lam1 + lam2 * lam2 - length * length) / (2.0 * lam1 * lam2)
    cb = min(1.0, max(-1.0, cb))
    return length, math.acos(cb), math.sqrt(1.0 - cb * cb)


@njit(cache=True)
def leg_force(x, y, c, zeta, P):
    """Force of one loaded leg on the hip, −∂/∂q of ½ζ(β0 − β)² (Sec. II-B, eqs. 3–5).

    ∂β/∂q = (x − c, y) / (λ1 λ2 sin β), so F = −ζ (β − β0) (x − c, y) / (λ1 λ2 sin β): a
    compressed leg (β < β0) pushes the hip away from its foot.
    """
    _, beta, sb = leg_geometry(x, y, c, P[P_LAM1], P[P_LAM2])
    sb = max(sb, 1e-12)
    coef = -zeta * (beta - P[P_BETA0]) / (P[P_LAM1] * P[P_LAM2] * sb)
    return coef * (x - c), coef * y


@njit(cache=True)
def rhs(phase, s, P, c1, g1, c2, g2, z1, z2, out):
    """Hamiltonian vector field (5) in velocity form: q̇ = v, m v̇ = −∂V/∂q; the foot of
    leg i at (c_i, g_i) (g_i the height of the ground it stands on)."""
    fx, fy = leg_force(s[0], s[1] - g1, c1, z1, P)
    if phase == PHASE_DS:
        fx2, fy2 = leg_force(s[0], s[1] - g2, c2, z2, P)
        fx += fx2
        fy += fy2
    out[0] = s[2]
    out[1] = s[3]
    out[2] = fx / P[P_M]
    out[3] = fy / P[P_M] - P[P_G]


@njit(cache=True)
def event_values(phase, s, P, c1, g1, c2, g2, y_td, out):
    """Event functions of the current phase; codes and directions in SS_*/DS_*."""
    x, y = s[0], s[1]
    L1, b1, _ = leg_geometry(x, y - g1, c1, P[P_LAM1], P[P_LAM2])
    if phase == PHASE_SS:
        out[0] = y - y_td
        out[1] = x - c1
        out[2] = L1 - P[P_L0]
        out[3] = b1 - P[P_BETA_FALL]
        out[4] = s[2]
        out[5] = s[3]
    else:
        L2, b2, _ = leg_geometry(x, y - g2, c2, P[P_LAM1], P[P_LAM2])
        out[0] = L1 - P[P_L0]
        out[1] = L2 - P[P_L0]
        out[2] = min(b1, b2) - P[P_BETA_FALL]
        out[3] = s[2]
        out[4] = 1.0
        out[5] = 1.0


@njit(cache=True)
def dop853_step(phase, s, f, h, P, c1, g1, c2, g2, z1, z2, K, s_new, tmp):
    """One DOP853 step of size h from (s, f); fills s_new and K[12] = f(s_new).

    Returns scipy's DOP853 error norm (accept when < 1).
    """
    n = 4
    for i in range(n):
        K[0, i] = f[i]
    for st in range(1, N_STAGES):
        for i in range(n):
            acc = 0.0
            for j in range(st):
                acc += DOP_A[st, j] * K[j, i]
            tmp[i] = s[i] + h * acc
        rhs(phase, tmp, P, c1, g1, c2, g2, z1, z2, K[st])
    for i in range(n):
        acc = 0.0
        for j in range(N_STAGES):
            acc += DOP_B[j] * K[j, i]
        s_new[i] = s[i] + h * acc
    rhs(phase, s_new, P, c1, g1, c2, g2, z1, z2, K[N_STAGES])
    e5 = 0.0
    e3 = 0.0
    for i in range(n):
        a5 = 0.0
        a3 = 0.0
        for j in range(N_STAGES + 1):
            a5 += DOP_E5[j] * K[j, i]
            a3 += DOP_E3[j] * K[j, i]
        scale = P[P_ATOL] + max(abs(s[i]), abs(s_new[i])) * P[P_RTOL]
        e5 += (a5 / scale) ** 2
        e3 += (a3 / scale) ** 2
    if e5 == 0.0 and e3 == 0.0:
        return 0.0
    return abs(h) * e5 / math.sqrt((e5 + 0.01 * e3) * n)


@njit(cache=True)
def _passed(g, direction):
    return direction * g >= 0.0


@njit(cache=True)
def _crossed(g0, g1, direction):
    """Strict crossing in the watched direction; starting exactly on zero does not count."""
    if direction == 0.0:
        return False
    return direction * g0 < 0.0 and direction * g1 >= 0.0


@njit(cache=True)
def _event_at(tau, k, phase, s, f, P, feet, z1, z2, y_td, K, s_trial, tmp, g):
    c1, g1, c2, g2 = feet
    dop853_step(phase, s, f, tau, P, c1, g1, c2, g2, z1, z2, K, s_trial, tmp)
    event_values(phase, s_trial, P, c1, g1, c2, g2, y_td, g)
    return g[k]


@njit(cache=True)
def locate_event(k, direction, h, ga, gb, phase, s, f, P, feet, z1, z2, y_td,
                 K, s_trial, tmp, g):
    """Illinois iteration for the step size τ at which event k crosses zero.

    Bracket [a, b] with event k not passed at a and passed at b; bisection replaces a
    regula-falsi point that would not shrink the bracket by a useful amount.
    Returns the right end b.
    """
    a, b = 0.0, h
    side = 0
    for _ in range(200):
        width = b - a
        if width <= T_TOL:
            break
        c = b - gb * width / (gb - ga) if gb != ga else 0.5 * (a + b)
        if not (a + 0.001 * width < c < b - 0.001 * width):
            c = 0.5 * (a + b)
        gc = _event_at(c, k, phase, s, f, P, feet, z1, z2, y_td, K, s_trial, tmp, g)
        if _passed(gc, direction):
            b, gb = c, gc
            if side == -1:
                ga *= 0.5
            side = -1
        else:
            a, ga = c, gc
            if side == 1:
                gb *= 0.5
            side = 1
    return b


@njit(cache=True)
def role_stiffness(hs):
    """(ζ of leg 1, ζ of leg 2) from the per-physical-leg inputs."""
    if int(hs[H_STANCE]) == 0:
        return hs[H_ZETA_L], hs[H_ZETA_R]
    return hs[H_ZETA_R], hs[H_ZETA_L]


@njit(cache=True)
def integrate_phase(hs, P, t_end):
    """Integrate the current smooth phase until t_end or the first event.

    Updates the continuous state, time and proposed step in hs; returns the event code
    (EV_NONE if t_end was reached). The event's transition is not applied here.
    """
    phase = int(hs[H_PHASE])
    c1, c2, g1, g2 = hs[H_C1], hs[H_C2], hs[H_G1], hs[H_G2]
    feet = (c1, g1, c2, g2)
    z1, z2 = role_stiffness(hs)
    y_td = touchdown_height(hs, P)
    dirs = SS_DIRS if phase == PHASE_SS else DS_DIRS
    codes = SS_CODES if phase == PHASE_SS else DS_CODES
    s = hs[H_X:H_VY + 1].copy()
    f = np.empty(4)
    s_new = np.empty(4)
    s_trial = np.empty(4)
    tmp = np.empty(4)
    K = np.empty((N_STAGES + 1, 4))
    ev0 = np.empty(N_EVENTS)
    ev1 = np.empty(N_EVENTS)
    gt = np.empty(N_EVENTS)
    rhs(phase, s, P, c1, g1, c2, g2, z1, z2, f)
    event_values(phase, s, P, c1, g1, c2, g2, y_td, ev0)
    t = hs[H_T]
    h = hs[H_STEP]
    code = EV_NONE
    while t < t_end:
        remaining = t_end - t
        h_try = min(h, remaining)
        if h_try < 1e-14 * max(1.0, abs(t)) and h_try < remaining:
            code = EV_STEP_SIZE
            break
        err = dop853_step(phase, s, f, h_try, P, c1, g1, c2, g2, z1, z2, K, s_new, tmp)
        if not err < 1.0:
            h = h_try * max(MIN_FACTOR, SAFETY * err ** (-1.0 / 8.0))
            continue
        event_values(phase, s_new, P, c1, g1, c2, g2, y_td, ev1)
        tau_min = 2.0 * h_try
        for k in range(N_EVENTS):
            if _crossed(ev0[k], ev1[k], dirs[k]):
                tau = locate_event(k, dirs[k], h_try, ev0[k], ev1[k], phase, s, f, P, feet,
                                   z1, z2, y_td, K, s_trial, tmp, gt)
                if tau < tau_min:
                    tau_min = tau
                    code = codes[k]
        if code != EV_NONE:
            dop853_step(phase, s, f, tau_min, P, c1, g1, c2, g2, z1, z2, K, s_new, tmp)
            t = t + tau_min
            for i in range(4):
                s[i] = s_new[i]
            break
        t = t_end if h_try == remaining else t + h_try
        for i in range(4):
            s[i] = s_new[i]
            f[i] = K[N_STAGES, i]
        for i in range(N_EVENTS):
            ev0[i] = ev1[i]
        factor = MAX_FACTOR if err == 0.0 else min(MAX_FACTOR, SAFETY * err ** (-1.0 / 8.0))
        if h_try == h:
            h = h_try * factor
        else:  # truncated at t_end: keep the proposal unless the short step says otherwise
            h = max(h, h_try * factor) if factor < 1.0 else h
    hs[H_T] = t
    hs[H_X:H_VY + 1] = s
    hs[H_STEP] = h
    return code


@njit(cache=True)
def fail(hs, code):
    hs[H_OUTCOME] = code
    hs[H_PHASE] = FAILURE_PHASE[code]


@njit(cache=True)
def touchdown_height(hs, P):
    """y_td: the ground ahead plus L0 sin α0 (Sec. II-A; the paper's ground is at 0)."""
    return hs[H_GROUND] + P[P_L0] * math.sin(hs[H_ALPHA])


@njit(cache=True)
def below_touchdown_height(hs, P):
    return hs[H_Y] <= touchdown_height(hs, P)


@njit(cache=True)
def touch_down(hs, P):
    """SS → DS. The leading foot lands at rest length on the ground ahead (height g):
    c2 = x + √(L0² − (y − g)²), which is the paper's x + L0 cos α0 when y = y_td. It differs
    only for a hip that never rose to y_td after a change of α0 (or of the ground) and
    touches down at the top of its arc, below y_td. A hip at or below the ground ahead (a
    step up higher than the hip) cannot land on it: a fall."""
    dy = hs[H_Y] - hs[H_GROUND]
    if not dy > 0.0:
        fail(hs, EV_FALL)
        return
    hs[H_PHASE] = PHASE_DS
    hs[H_C2] = hs[H_X] + math.sqrt(max(P[P_L0] ** 2 - dy ** 2, 0.0))
    hs[H_G2] = hs[H_GROUND]
    if (hs[H_X] - hs[H_C2]) * hs[H_VX] + dy * hs[H_VY] > 0.0:
        fail(hs, EV_LEADING_LEAVES)


@njit(cache=True)
def set_ground(hs, P, height):
    """The ground ahead is at ``height`` from now on: every later touch-down lands on it
    (a step up or down between the feet on the ground and the next foothold). A hip left
    at or below the new touch-down height while descending in single support touches down
    at once, as after a lift-off (rising, it does at the top of its arc: EV_APEX). Returns
    the event that caused (EV_TOUCHDOWN, or the failure of that touch-down), EV_NONE if
    none."""
    hs[H_GROUND] = height
    if (int(hs[H_PHASE]) == PHASE_SS and below_touchdown_height(hs, P)
            and hs[H_VY] <= 0.0):
        touch_down(hs, P)
        code = int(hs[H_OUTCOME])
        return code if code != EV_NONE else EV_TOUCHDOWN
    return EV_NONE


@njit(cache=True)
def apply_transition(hs, P, code):
    """Discrete part of the hybrid automaton (Sec. II-A): touch-down, lift-off, VLO, failures.

    Touch-down happens when the hip falls through y_td = L0 sin α0 (EV_TOUCHDOWN) or, if it
    stays below y_td, at the top of its arc (EV_APEX, passed here as EV_TOUCHDOWN) or right
    at a lift-off that leaves it below y_td and descending.
    """
    if code == EV_TOUCHDOWN:
        touch_down(hs, P)
    elif code == EV_LIFTOFF:
        hs[H_PHASE] = PHASE_SS
        hs[H_C_LIFTED] = hs[H_C1]
        hs[H_G_LIFTED] = hs[H_G1]
        hs[H_C1] = hs[H_C2]
        hs[H_G1] = hs[H_G2]
        hs[H_C2] = math.nan
        hs[H_G2] = math.nan
        hs[H_STANCE] = 1.0 - hs[H_STANCE]
        hs[H_ALPHA] = hs[H_ALPHA_NEXT]
        hs[H_LIFTOFFS] += 1.0
        hs[H_VLO_SEEN] = 0.0
        if below_touchdown_height(hs, P) and hs[H_VY] <= 0.0:
            touch_down(hs, P)
    elif code == EV_VLO:
        hs[H_VLO_SEEN] = 1.0
    elif code != EV_NONE:
        fail(hs, code)


RUN_TO_END, STOP_AFTER_STEP, STOP_AT_EVENT = 0, 1, 2


@njit(cache=True)
def advance(hs, P, t_end, stop_mode, ev_t, ev_code, ev_state):
    """Run the hybrid system to t_end, logging events into (ev_t, ev_code, ev_state).

    ``stop_mode`` STOP_AFTER_STEP ends the run at the first VLO after a lift-off (one step of
    the VLO→VLO map; a touch-down before that VLO is the failure EV_NO_VLO); STOP_AT_EVENT
    ends it right after the first event. Returns the number of events logged; the run also
    pauses when the buffer is full.
    """
    stop_after_vlo = stop_mode == STOP_AFTER_STEP
    n = 0
    while n < ev_t.shape[0] and hs[H_T] < t_end and hs[H_PHASE] <= PHASE_DS:
        code = integrate_phase(hs, P, t_end)
        if code == EV_NONE:
            break
        if code == EV_APEX:
            if not below_touchdown_height(hs, P):
                continue
            code = EV_TOUCHDOWN
        if (stop_after_vlo and code == EV_TOUCHDOWN and hs[H_LIFTOFFS] >= 1.0
                and hs[H_VLO_SEEN] == 0.0):
            code = EV_NO_VLO
        apply_transition(hs, P, code)
        ev_t[n] = hs[H_T]
        ev_code[n] = code
        ev_state[n, :] = hs[H_X:H_VY + 1]
        n += 1
        if code == EV_LIFTOFF and hs[H_PHASE] == PHASE_DS and n < ev_t.shape[0]:
            ev_t[n] = hs[H_T]            # touched down again at once (below y_td, descending)
            ev_code[n] = EV_TOUCHDOWN
            ev_state[n, :] = hs[H_X:H_VY + 1]
            n += 1
        if stop_after_vlo and code == EV_VLO and hs[H_LIFTOFFS] >= 1.0:
            break
        if stop_mode == STOP_AT_EVENT:
            break
    return n


# --- contract outputs (DESIGN), in the order of OUTPUT_NAMES --------------------------------
OUTPUT_NAMES = ("x", "y", "vx", "vy", "c_left", "c_right", "contact_left", "contact_right",
                "beta_left", "beta_right", "dbeta_left", "dbeta_right", "L_left", "L_right",
                "phase", "stance_leg", "leading_leg", "outcome", "steps", "alpha0", "y_td",
                "E_kin", "E_grav", "E_spring", "E_total", "ev_touchdown", "ev_liftoff",
                "ev_vlo", "ground_left", "ground_right")
N_OUTPUTS = len(OUTPUT_NAMES)


@njit(cache=True)
def outputs(hs, P, out):
    """Every plant output of the DESIGN contract into ``out`` (order of OUTPUT_NAMES).

    The massless swing leg "disappears" (Sec. II-A): its knee reads β0, its length L0, its
    rate 0 and its foot the place where it last left the ground (the stance foot before any
    lift-off); ``ground_*`` the height of the ground that foot stands or stood on.
    Energies as Sec. II-B: K = ½ m |v|², m g y, Σ ½ ζ_i (β0 − β_i)². Event indicators (continuous at their own events, so a master can locate them by regula
    falsi; +1 once the motion has failed):

        ev_touchdown = y − y_td in SS, min(y − y_td, 0) in DS        (watch falling)
        ev_liftoff   = L_trailing − L0 in DS, distance to the foot that
                       lifted last minus L0 (≥ 0) in SS, +1 before any (watch rising)
        ev_vlo       = x − c_1 in SS and DS (jumps down at lift-off)  (watch rising)
    """
    x, y, vx, vy = hs[H_X], hs[H_Y], hs[H_VX], hs[H_VY]
    lam1, lam2, beta0, L0 = P[P_LAM1], P[P_LAM2], P[P_BETA0], P[P_L0]
    phase = int(hs[H_PHASE])
    stance = int(hs[H_STANCE])
    running = phase == PHASE_SS or phase == PHASE_DS
    feet = np.full(2, np.nan)
    betas = np.full(2, beta0)
    rates = np.zeros(2)
    lengths = np.full(2, L0)
    grounds = np.full(2, np.nan)
    if running:
        for role in range(2 if phase == PHASE_DS else 1):
            c = hs[H_C1] if role == 0 else hs[H_C2]
            ground = hs[H_G1] if role == 0 else hs[H_G2]
            dy = y - ground
            leg = stance if role == 0 else 1 - stance
            length, beta, sb = leg_geometry(x, dy, c, lam1, lam2)
            feet[leg], betas[leg], lengths[leg], grounds[leg] = c, beta, length, ground
            rates[leg] = ((x - c) * vx + dy * vy) / (lam1 * lam2 * max(sb, 1e-12))
    lifted = hs[H_C_LIFTED]
    for leg in range(2):
        out[6 + leg] = 0.0 if math.isnan(feet[leg]) else 1.0
        if math.isnan(feet[leg]):
            feet[leg] = hs[H_C1] if math.isnan(lifted) else lifted
            grounds[leg] = hs[H_G1] if math.isnan(lifted) else hs[H_G_LIFTED]
    y_td = touchdown_height(hs, P)
    e_kin = 0.5 * P[P_M] * (vx * vx + vy * vy)
    e_grav = P[P_M] * P[P_G] * y
    e_spring = (0.5 * hs[H_ZETA_L] * (beta0 - betas[0]) ** 2
                + 0.5 * hs[H_ZETA_R] * (beta0 - betas[1]) ** 2)
    out[0], out[1], out[2], out[3] = x, y, vx, vy
    out[4], out[5] = feet[0], feet[1]
    out[8], out[9], out[10], out[11] = betas[0], betas[1], rates[0], rates[1]
    out[12], out[13] = lengths[0], lengths[1]
    out[14], out[15] = phase, stance
    out[16] = 1 - stance if phase == PHASE_DS else -1
    out[17], out[18], out[19], out[20] = hs[H_OUTCOME], hs[H_LIFTOFFS], hs[H_ALPHA], y_td
    out[21], out[22], out[23] = e_kin, e_grav, e_spring
    out[24] = e_kin + e_grav + e_spring
    out[28], out[29] = grounds[0], grounds[1]
    if not running:
        out[25] = out[26] = out[27] = 1.0
        return
    dy = y - y_td
    c1 = hs[H_C1]
    if phase == PHASE_DS:
        out[25] = min(dy, 0.0)
        out[26] = leg_geometry(x, y - hs[H_G1], c1, lam1, lam2)[0] - L0
    else:
        out[25] = dy
        out[26] = 1.0 if math.isnan(lifted) else max(
            math.hypot(x - lifted, y - hs[H_G_LIFTED]) - L0, 0.0)
    out[27] = x - c1
