"""Dormand–Prince 8(5,3) integration of the biped ODE (plant.biped_model.dynamics), numba.

Tableau, error norm and step-size control are scipy's DOP853 (the coefficients imported from
scipy, as in plant/sslip_kernel.py), written out over the 14 state entries so that one
compiled call integrates a whole communication step. Steps never exceed ``max_step``.

Two step sizes are carried from call to call in the simulator's state array ``hs``: the size
proposed after a call's first step (hs[H_STEP]) starts the next call, the size proposed after
its last step (hs[H_STEP_LATER]) continues it (its second step takes the larger of the two
proposals). The inputs jump at every call (knee and hip torques), and in the walk a call's
first step has up to ten times the error of an equal step later in the same call: the
jump excites a fast, quickly damped transient. Carrying one size (the one reached at the
end of the call) made the first step of most calls fail its error test once or twice. A
step cut short at ``t_end`` keeps the size it tried.

Contact changes are located by the integrator. The Hunt–Crossley force (plant/contact.py)
is continuous but not smooth where a foot's contact state changes — at touch-down
F_n ∝ δⁿ (n = 1.5: unbounded second derivative), at lift-off the clip to F_n ≥ 0 — so a
step across such a point is accurate only to the low order the kink allows. When a foot's
contact function g (< 0 exactly when F_n > 0) changes sign over an accepted step of size h,
the step is recomputed from its start with a size τ ∈ (0, h] found by the Illinois method on
g(step(τ)), and the step taken ends at the right end of the final bracket (width ≤ T_TOL):
the next step starts on the far side of the kink. Its time is stored in hs[H_EVENT].
"""
import math

import numpy as np
from scipy.integrate._ivp import dop853_coefficients as _dop

from ._jit import njit
from .biped_model import (
    D_SIZE,
    H_EVENT,
    H_S,
    H_STEP,
    H_STEP_LATER,
    H_T,
    H_U,
    NQ,
    NS,
    NU,
    P_CONTACT,
    contact_gaps,
    dynamics,
)

N_STAGES = _dop.N_STAGES
DOP_A = np.ascontiguousarray(_dop.A[:N_STAGES, :N_STAGES])
DOP_B = np.ascontiguousarray(_dop.B)
DOP_E3 = np.ascontiguousarray(_dop.E3)
DOP_E5 = np.ascontiguousarray(_dop.E5)
SAFETY, MIN_FACTOR, MAX_FACTOR = 0.9, 0.2, 10.0
ERROR_EXPONENT = -1.0 / 8.0     # scipy: −1 / (error estimator order 7 + 1)
T_TOL = 1e-12                   # width of the final bracket around a contact change (s)
LOCATE_ITERATIONS = 100

# Layout of the workspace (one flat float64 array per simulator, see workspace()): the
# integrator's state vectors, the stages K (N_STAGES + 1 rows of NS), the workspace of
# plant.biped_model.dynamics (D, M, Q) and the contact functions at the step's start, end
# and trial point (2 each).
(W_S, W_F, W_S_NEW, W_S_TRIAL, W_TMP) = (k * NS for k in range(5))
W_K = 5 * NS
W_D = W_K + (N_STAGES + 1) * NS
W_M = W_D + D_SIZE
W_Q = W_M + NQ * NQ
W_G0 = W_Q + NQ
W_G1 = W_G0 + 2
W_G_TRIAL = W_G1 + 2
WORK_SIZE = W_G_TRIAL + 2


def workspace() -> np.ndarray:
    """Scratch memory of :func:`integrate` and :func:`rhs_workspace`: allocated once per
    simulator, nothing in it outlives a call."""
    return np.zeros(WORK_SIZE)


@njit(cache=True, inline="always")
def rhs_workspace(work):
    """(ds, D, M, Q): views of ``work`` for one plant.biped_model.dynamics/evaluate call."""
    return (work[W_F:W_F + NS], work[W_D:W_M], work[W_M:W_Q].reshape((NQ, NQ)),
            work[W_Q:W_G0])


@njit(cache=True)
def step(s, f, h, P, u, rtol, atol, K, s_new, tmp, W):
    """One DOP853 step of size h from s (f = ds/dt there); fills s_new and K[N_STAGES] =
    ds/dt at s_new. W = (D, M, Q): workspace of plant.biped_model.dynamics. Returns scipy's
    error norm (the step is accepted when it is < 1)."""
    D, M, Q = W
    for i in range(NS):
        K[0, i] = f[i]
    for st in range(1, N_STAGES):
        for i in range(NS):
            acc = 0.0
            for j in range(st):
                acc += DOP_A[st, j] * K[j, i]
            tmp[i] = s[i] + h * acc
        dynamics(tmp, P, u, K[st], D, M, Q)
    for i in range(NS):
        acc = 0.0
        for j in range(N_STAGES):
            acc += DOP_B[j] * K[j, i]
        s_new[i] = s[i] + h * acc
    dynamics(s_new, P, u, K[N_STAGES], D, M, Q)
    e5 = 0.0
    e3 = 0.0
    for i in range(NS):
        a5 = 0.0
        a3 = 0.0
        for j in range(N_STAGES + 1):
            a5 += DOP_E5[j] * K[j, i]
            a3 += DOP_E3[j] * K[j, i]
        scale = atol + max(abs(s[i]), abs(s_new[i])) * rtol
        e5 += (a5 / scale) ** 2
        e3 += (a3 / scale) ** 2
    if e5 == 0.0 and e3 == 0.0:
        return 0.0
    return abs(h) * e5 / math.sqrt((e5 + 0.01 * e3) * NS)


@njit(cache=True)
def locate_contact_change(foot, h, ga, gb, s, f, P, u, rtol, atol, K, s_trial, tmp, W, g):
    """Step size τ ∈ (0, h] at which the contact function of ``foot`` changes sign, by the
    Illinois method on g(step(τ)) (ga, gb: its values at 0 and h). Returns the right end of
    the final bracket, where the sign has changed."""
    loaded = ga < 0.0
    a, b = 0.0, h
    side = 0
    for _ in range(LOCATE_ITERATIONS):
        width = b - a
        if width <= T_TOL:
            break
        c = b - gb * width / (gb - ga)
        margin = min(0.5 * T_TOL, 0.25 * width)
        c = min(max(c, a + margin), b - margin)
        step(s, f, c, P, u, rtol, atol, K, s_trial, tmp, W)
        contact_gaps(s_trial, P, g)
        gc = g[foot]
        if (gc < 0.0) != loaded:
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


MAX_STEPS_PER_CALL = 100_000   # per communication step (typically a few)


@njit(cache=True)
def integrate(hs, P, t_end, rtol, atol, max_step, work):
    """Advance hs (layout H_* of plant.biped_model) from its time to t_end with the inputs it
    holds, landing a step on every contact change (hs[H_EVENT]: the last one's time, NaN if
    none); ``work``: :func:`workspace`. Returns the time reached: t_end, or less if the step
    size underflowed or more than MAX_STEPS_PER_CALL steps were needed (hs is then left
    unchanged)."""
    s = work[W_S:W_S + NS]
    for i in range(NS):
        s[i] = hs[H_S + i]
    u = hs[H_U:H_U + NU]
    f, D, M, Q = rhs_workspace(work)
    W = (D, M, Q)
    s_new = work[W_S_NEW:W_S_NEW + NS]
    s_trial = work[W_S_TRIAL:W_S_TRIAL + NS]
    tmp = work[W_TMP:W_TMP + NS]
    K = work[W_K:W_D].reshape((N_STAGES + 1, NS))
    g0 = work[W_G0:W_G1]
    g1 = work[W_G1:W_G_TRIAL]
    g_trial = work[W_G_TRIAL:WORK_SIZE]
    watch = P[P_CONTACT] != 0.0
    dynamics(s, P, u, f, D, M, Q)
    contact_gaps(s, P, g0)
    t = hs[H_T]
    h = min(hs[H_STEP], max_step)               # the call's first step
    h_later = min(hs[H_STEP_LATER], max_step)   # the steps after it
    h_first = h
    steps = 0
    event_time = math.nan
    while t < t_end:
        remaining = t_end - t
        min_step = 10.0 * abs(np.nextafter(t, math.inf) - t)
        h_abs = max(h, min_step)
        rejected = False
        while True:
            h_try = min(h_abs, remaining)
            err = step(s, f, h_try, P, u, rtol, atol, K, s_new, tmp, W)
            if err < 1.0:
                break
            shrink = SAFETY * err ** ERROR_EXPONENT
            # not max(): a NaN error norm (a step into a singular state) shrinks by MIN_FACTOR
            h_abs = h_try * (shrink if shrink > MIN_FACTOR else MIN_FACTOR)
            rejected = True
            if h_abs < min_step:
                return t
        grow = MAX_FACTOR if err == 0.0 else min(MAX_FACTOR, SAFETY * err ** ERROR_EXPONENT)
        if rejected:
            grow = min(1.0, grow)
        # the next size; a step cut short at t_end keeps the size tried before the cut
        h = h_abs if h_try < h_abs else min(h_try * grow, max_step)
        steps += 1
        if steps > MAX_STEPS_PER_CALL:
            return t            # a model too stiff to follow: a stall, not a run
        if steps == 1:          # the first step of a call, and the sizes after it
            h_first = h
            h = max(h, h_later)
        else:
            h_later = h
        tau = h_try
        foot = -1
        if watch:
            contact_gaps(s_new, P, g1)
            for i in range(2):
                if (g0[i] < 0.0) != (g1[i] < 0.0):
                    tau_i = locate_contact_change(i, h_try, g0[i], g1[i], s, f, P, u, rtol,
                                                  atol, K, s_trial, tmp, W, g_trial)
                    if foot < 0 or tau_i < tau:
                        foot, tau = i, tau_i
            if foot >= 0:       # the trials overwrote K: take the step to the change again
                step(s, f, tau, P, u, rtol, atol, K, s_new, tmp, W)
                contact_gaps(s_new, P, g1)
            g0[0], g0[1] = g1[0], g1[1]
        t = t_end if tau == remaining else t + tau
        if foot >= 0:
            event_time = t
        for i in range(NS):
            s[i] = s_new[i]
            f[i] = K[N_STAGES, i]
    hs[H_T] = t
    for i in range(NS):
        hs[H_S + i] = s[i]
    hs[H_STEP] = h_first
    hs[H_STEP_LATER] = h_later
    hs[H_EVENT] = event_time
    return t
