"""Speed of the biped plant (plant/biped.py). Printed, never asserted.

  * the walk (Figs. 12-14, vsaUT-II knee actuators, 2 s) under the in-process master: µs per
    call of ``BipedSimulator.advance`` (one 1 ms communication step, or a rollback trial),
    ``output_array`` (``fill_outputs`` when not cached) and ``VsaKneeActuator.step``, and
    wall time per 1 ms step, with this code and with the baseline: the previous compiled
    kernel, copied below (allocations in every call, helpers called instead of inlined, one
    step size carried from call to call), and the previous vsaUT-II kernel of
    benchmarks/bench_vsa.py;
  * the plant alone replaying the walk's recorded plant inputs at every point: µs per 1 ms
    step (advance() + output_array()), new, baseline and scipy's DOP853 stepped from Python
    ("scipy-DOP853"), at the walk's tolerances and at the defaults; in plain Python also the
    DOP853 steps per call and the share rejected, and how far each is from a rtol 1e-10 run;
  * wall time per simulated second for the drop test (2 cm drop, feet 0.3 m apart,
    ζ = 196.6 N m/rad, hip PD sampled at 1 ms): the first 0.5 s (impact, bounce) and
    0.5–3 s (settling, standing); flight without contact (free fall with moving legs);
    standing with advance() every 0.1 ms instead of 1 ms (restart cost);
with the numba-compiled kernel and, in a subprocess, in plain Python (as inside an FMU,
VSKWALK_NO_NUMBA=1); then the drop under the master with FMUs.
Run: ``python benchmarks/bench_biped.py`` (``--walk``: the walking comparisons only).
"""
import contextlib
import math
import os
import subprocess
import sys
import time

import numpy as np

import _common  # noqa: F401  (project root on sys.path)
import bench_vsa

import plant.biped as biped
import plant.components as components
import plant.dop853 as dop853
from plant import _jit, vsa
from plant._jit import njit
from plant.biped import (O_ALPHA, O_BETA, O_BETA_EQ, O_C, O_CONTACT, O_DBETA, O_DHIP_ANGLE,
                         O_DTHETA, O_E_CONTACT, O_E_GRAV, O_E_KIN, O_E_SPRING, O_E_TOTAL,
                         O_EV_LIFTOFF, O_EV_TOUCHDOWN, O_EVENT_TIME, O_FN, O_FOOT_Y, O_FT,
                         O_HIP_ANGLE, O_HIP_CURRENT, O_HIP_POWER, O_HIP_POWER_ELEC,
                         O_HIP_TORQUE, O_HIP_TORQUE_CMD, O_HIP_VOLTAGE, O_KNEE_TORQUE, O_L,
                         O_LEADING, O_PHASE, O_STANCE, O_STICK, O_THETA, O_VX, O_VY, O_X, O_Y,
                         O_ZETA, BipedSimulator, standing_state)
from plant.biped_model import (D_ECONTACT, D_EGRAV, D_EKIN, D_ESPRING, D_ESTOP, D_FN, D_FT,
                               D_GAP, D_I_HIP, D_P_ELEC, D_SIZE, D_STICK, D_TAU_HIP,
                               D_TKNEE, D_V_HIP, D_VXF, D_VYF, D_XF, D_YF, H_EVENT, H_S,
                               H_STEP, H_T, H_U,
                               IBE, ITH, IX, IY, IZ, LEFT, MOTOR_SIZE, NQ, NS, P_BHIP,
                               P_BKNEE, P_BMAX, P_BMIN, P_C1, P_C2, P_CALPHA, P_CBT, P_CK,
                               P_CKT, P_CMU, P_CMUV, P_CN, P_CONTACT, P_DSTOP, P_G, P_J1L,
                               P_J1R, P_J2, P_JM, P_KSTOP, P_LAM1, P_LAM2, P_M1L, P_M1R,
                               P_M2, P_MOTOR, P_PIN, P_YFALL, RIGHT, U_BEQ, U_TAU, U_ZETA,
                               BipedParams, contact_gaps, gravitational_energy)
from plant.codes import PHASE_DS, PHASE_FALLEN, PHASE_FLIGHT, PHASE_SS
from plant.contact import contact_gap, contact_potential, hunt_crossley, stick_spring
from plant.dc_motor import motor_output
from plant.dop853 import (DOP_A, DOP_B, DOP_E3, DOP_E5, ERROR_EXPONENT, LOCATE_ITERATIONS,
                          MAX_FACTOR, MIN_FACTOR, N_STAGES, SAFETY, T_TOL)

ZETA0 = 196.6
WALK_TIME = 2.0
REPLAY_TIME_PLAIN = 0.5


# --- the baseline: the previous compiled kernel (plant/biped_model.py, plant/dop853.py,
# plant/biped.py fill_outputs), names prefixed; the unused ``work`` only gives the new
# signatures, so that BipedSimulator can call it ------------------------------------------
@njit(cache=True)
def _baseline_add_point(M, Q, m, g, i, a, b, ct, st, cp, sp, wt, wp, fx, fy):
    jtx, jty = a * ct + b * cp, a * st + b * sp
    jbx, jby = b * cp, b * sp
    # J̇ q̇ = −a θ̇² e(θ) − b φ̇² e(φ), e(α) = (sin α, −cos α)
    ax = -a * wt * wt * st - b * wp * wp * sp
    ay = a * wt * wt * ct + b * wp * wp * cp
    gx_ = fx - m * ax
    gy_ = fy - m * ay - m * g
    th, be = ITH + i, IBE + i
    Q[IX] += gx_
    Q[IY] += gy_
    Q[th] += jtx * gx_ + jty * gy_
    Q[be] += jbx * gx_ + jby * gy_
    if m == 0.0:
        return
    M[IX, IX] += m
    M[IY, IY] += m
    for c, jx, jy in ((th, jtx, jty), (be, jbx, jby)):
        M[IX, c] += m * jx
        M[c, IX] += m * jx
        M[IY, c] += m * jy
        M[c, IY] += m * jy
    M[th, th] += m * (jtx * jtx + jty * jty)
    M[th, be] += m * (jtx * jbx + jty * jby)
    M[be, th] += m * (jtx * jbx + jty * jby)
    M[be, be] += m * (jbx * jbx + jby * jby)


@njit(cache=True)
def _baseline_add_leg(M, Q, s, P, i, ct, st, cp, sp, ft, fn, g):
    wt = s[NQ + ITH + i]
    wp = wt + s[NQ + IBE + i]
    m_upper = P[P_M1L] if i == LEFT else P[P_M1R]
    j_upper = P[P_J1L] if i == LEFT else P[P_J1R]
    _baseline_add_point(M, Q, m_upper, g, i, P[P_C1], 0.0, ct, st, cp, sp, wt, wp, 0.0, 0.0)
    _baseline_add_point(M, Q, P[P_M2], g, i, P[P_LAM1], P[P_C2], ct, st, cp, sp, wt, wp, 0.0, 0.0)
    _baseline_add_point(M, Q, 0.0, g, i, P[P_LAM1], P[P_LAM2], ct, st, cp, sp, wt, wp, ft, fn)
    a, b = ITH + i, IBE + i
    M[a, a] += j_upper + P[P_J2]
    M[a, b] += P[P_J2]
    M[b, a] += P[P_J2]
    M[b, b] += P[P_J2]


@njit(cache=True)
def _baseline_add_rotor(M, P):
    jm = P[P_JM]
    M[ITH, ITH] += jm
    M[ITH + 1, ITH + 1] += jm
    M[ITH, ITH + 1] -= jm
    M[ITH + 1, ITH] -= jm


@njit(cache=True)
def _baseline_foot_point(s, P, i, ct, st, cp, sp):
    l1, l2 = P[P_LAM1], P[P_LAM2]
    wt = s[NQ + ITH + i]
    wp = wt + s[NQ + IBE + i]
    xf = s[IX] + l1 * st + l2 * sp
    yf = s[IY] - l1 * ct - l2 * cp
    vxf = s[NQ + IX] + l1 * ct * wt + l2 * cp * wp
    vyf = s[NQ + IY] + l1 * st * wt + l2 * sp * wp
    return xf, yf, vxf, vyf


@njit(cache=True)
def _baseline_cholesky_solve(M, b, x):
    n = b.shape[0]
    for j in range(n):
        d = M[j, j]
        for k in range(j):
            d -= M[j, k] * M[j, k]
        M[j, j] = math.sqrt(d)
        for r in range(j + 1, n):
            v = M[r, j]
            for k in range(j):
                v -= M[r, k] * M[j, k]
            M[r, j] = v / M[j, j]
    for r in range(n):
        v = b[r]
        for k in range(r):
            v -= M[r, k] * x[k]
        x[r] = v / M[r, r]
    for r in range(n - 1, -1, -1):
        v = x[r]
        for k in range(r + 1, n):
            v -= M[k, r] * x[k]
        x[r] = v / M[r, r]


@njit(cache=True)
def _baseline_dynamics(s, P, u, ds, D, M, Q):
    dq = s[NQ:2 * NQ]
    for r in range(NQ):
        Q[r] = 0.0
        for c in range(NQ):
            M[r, c] = 0.0
    contact = P[P_CONTACT] != 0.0
    for i in range(2):
        th = s[ITH + i]
        ph = th + s[IBE + i] - math.pi
        ct, st, cp, sp = math.cos(th), math.sin(th), math.cos(ph), math.sin(ph)
        xf, yf, vxf, vyf = _baseline_foot_point(s, P, i, ct, st, cp, sp)
        D[D_XF + i], D[D_YF + i], D[D_VXF + i], D[D_VYF + i] = xf, yf, vxf, vyf
        fn = 0.0
        if contact:
            fn = hunt_crossley(-yf, -vyf, P[P_CK], P[P_CN], P[P_CALPHA])
            ft, dz, stick = stick_spring(s[IZ + i], vxf, fn, P[P_CMU], P[P_CMUV], P[P_CKT],
                                         P[P_CBT])
            D[D_GAP + i] = contact_gap(-yf, -vyf, P[P_CALPHA])
        else:
            ft, dz, stick = 0.0, -P[P_CKT] * s[IZ + i] / P[P_CBT], False
            D[D_GAP + i] = yf
        D[D_FN + i], D[D_FT + i] = fn, ft
        D[D_STICK + i] = 1.0 if (stick and fn > 0.0) else 0.0
        ds[IZ + i] = dz
        _baseline_add_leg(M, Q, s, P, i, ct, st, cp, sp, ft, fn, P[P_G])
    _baseline_add_rotor(M, P)
    # knees: spring to the actuator's equilibrium, hard stops, viscous friction
    for i in range(2):
        b = s[IBE + i]
        db = dq[IBE + i]
        tau = u[U_ZETA + i] * (u[U_BEQ + i] - b) - P[P_BKNEE] * db
        p = P[P_BMIN] - b
        if p > 0.0:
            t = P[P_KSTOP] * p * (1.0 - P[P_DSTOP] * db)
            tau += t if t > 0.0 else 0.0
        p = b - P[P_BMAX]
        if p > 0.0:
            t = P[P_KSTOP] * p * (1.0 + P[P_DSTOP] * db)
            tau -= t if t > 0.0 else 0.0
        Q[IBE + i] += tau
        D[D_TKNEE + i] = tau
    # hip: motor torque on the relative angle θ_r − θ_l, plus viscous friction
    w = dq[ITH + 1] - dq[ITH]
    tau_h, cur, volt, pel = motor_output(u[U_TAU], w, P[P_MOTOR:P_MOTOR + MOTOR_SIZE])
    t_hip = tau_h - P[P_BHIP] * w
    Q[ITH + 1] += t_hip
    Q[ITH] -= t_hip
    D[D_TAU_HIP], D[D_I_HIP], D[D_V_HIP], D[D_P_ELEC] = tau_h, cur, volt, pel
    if P[P_PIN] != 0.0:
        for k in range(2):
            for c in range(NQ):
                M[k, c] = 0.0
                M[c, k] = 0.0
            M[k, k] = 1.0
            Q[k] = 0.0
    for k in range(NQ):
        ds[k] = dq[k]
    _baseline_cholesky_solve(M, Q, ds[NQ:2 * NQ])      # M q̈ = Q


@njit(cache=True)
def _baseline_evaluate(s, P, u, ds, D):
    M = np.empty((NQ, NQ))
    _baseline_dynamics(s, P, u, ds, D, M, np.empty(NQ))
    # E_kin = ½ q̇ᵀ M q̇ = ½ |Lᵀ q̇|² (pinned: the reduced M, and ẋ = ẏ = 0)
    ek = 0.0
    for j in range(NQ):
        v = 0.0
        for r in range(j, NQ):
            v += M[r, j] * s[NQ + r]
        ek += 0.5 * v * v
    D[D_EKIN] = ek
    D[D_EGRAV] = gravitational_energy(s, P)
    e_spring = 0.0
    e_stop = 0.0
    for i in range(2):
        b = s[IBE + i]
        e_spring += 0.5 * u[U_ZETA + i] * (u[U_BEQ + i] - b) ** 2
        for p in (P[P_BMIN] - b, b - P[P_BMAX]):
            if p > 0.0:
                e_stop += 0.5 * P[P_KSTOP] * p * p
    D[D_ESPRING] = e_spring + e_stop
    D[D_ESTOP] = e_stop
    e_contact = 0.0
    if P[P_CONTACT] != 0.0:
        for i in range(2):
            e_contact += contact_potential(-D[D_YF + i], P[P_CK], P[P_CN])
            e_contact += 0.5 * P[P_CKT] * s[IZ + i] ** 2
    D[D_ECONTACT] = e_contact


@njit(cache=True)
def _baseline_step(s, f, h, P, u, rtol, atol, K, s_new, tmp, W):
    D, M, Q = W
    for i in range(NS):
        K[0, i] = f[i]
    for st in range(1, N_STAGES):
        for i in range(NS):
            acc = 0.0
            for j in range(st):
                acc += DOP_A[st, j] * K[j, i]
            tmp[i] = s[i] + h * acc
        _baseline_dynamics(tmp, P, u, K[st], D, M, Q)
    for i in range(NS):
        acc = 0.0
        for j in range(N_STAGES):
            acc += DOP_B[j] * K[j, i]
        s_new[i] = s[i] + h * acc
    _baseline_dynamics(s_new, P, u, K[N_STAGES], D, M, Q)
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
def _baseline_locate_contact_change(foot, h, ga, gb, s, f, P, u, rtol, atol, K, s_trial, tmp, W, g):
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
        _baseline_step(s, f, c, P, u, rtol, atol, K, s_trial, tmp, W)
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


@njit(cache=True)
def _baseline_integrate(hs, P, t_end, rtol, atol, max_step, work):  # work: unused
    s = hs[H_S:H_U].copy()
    u = hs[H_U:H_STEP].copy()
    f = np.empty(NS)
    s_new = np.empty(NS)
    s_trial = np.empty(NS)
    tmp = np.empty(NS)
    K = np.empty((N_STAGES + 1, NS))
    W = (np.empty(D_SIZE), np.empty((NQ, NQ)), np.empty(NQ))
    g0 = np.empty(2)
    g1 = np.empty(2)
    g_trial = np.empty(2)
    watch = P[P_CONTACT] != 0.0
    _baseline_dynamics(s, P, u, f, W[0], W[1], W[2])
    contact_gaps(s, P, g0)
    t = hs[H_T]
    h = min(hs[H_STEP], max_step)
    event_time = math.nan
    while t < t_end:
        remaining = t_end - t
        min_step = 10.0 * abs(np.nextafter(t, math.inf) - t)
        h_abs = max(h, min_step)
        rejected = False
        while True:
            h_try = min(h_abs, remaining)
            err = _baseline_step(s, f, h_try, P, u, rtol, atol, K, s_new, tmp, W)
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
        h = h_try * grow
        if h_try < h_abs:       # cut short at t_end: keep the unclipped proposal
            h = max(h_abs, h)
        h = min(h, max_step)
        tau = h_try
        foot = -1
        if watch:
            contact_gaps(s_new, P, g1)
            for i in range(2):
                if (g0[i] < 0.0) != (g1[i] < 0.0):
                    tau_i = _baseline_locate_contact_change(i, h_try, g0[i], g1[i], s, f, P, u, rtol,
                                                  atol, K, s_trial, tmp, W, g_trial)
                    if foot < 0 or tau_i < tau:
                        foot, tau = i, tau_i
            if foot >= 0:       # the trials overwrote K: take the step to the change again
                _baseline_step(s, f, tau, P, u, rtol, atol, K, s_new, tmp, W)
                contact_gaps(s_new, P, g1)
            g0[0], g0[1] = g1[0], g1[1]
        t = t_end if tau == remaining else t + tau
        if foot >= 0:
            event_time = t
        for i in range(NS):
            s[i] = s_new[i]
            f[i] = K[N_STAGES, i]
    hs[H_T] = t
    hs[H_S:H_U] = s
    hs[H_STEP] = h
    hs[H_EVENT] = event_time
    return t


@njit(cache=True)
def _baseline_fill_outputs(hs, P, out, work):  # work: unused
    s = hs[H_S:H_U].copy()
    u = hs[H_U:H_STEP].copy()
    ds = np.empty(NS)
    D = np.empty(D_SIZE)
    _baseline_evaluate(s, P, u, ds, D)
    x, y = s[IX], s[IY]
    out[O_X], out[O_Y], out[O_VX], out[O_VY] = x, y, s[NQ + IX], s[NQ + IY]
    for i in range(2):
        xf, yf = D[D_XF + i], D[D_YF + i]
        out[O_THETA + i] = s[ITH + i]
        out[O_BETA + i] = s[IBE + i]
        out[O_DTHETA + i] = s[NQ + ITH + i]
        out[O_DBETA + i] = s[NQ + IBE + i]
        # virtual-leg angle of attack, S-SLIP convention (Fig. 2): atan2(y − y_F, x_F − x)
        out[O_ALPHA + i] = math.atan2(y - yf, xf - x)
        out[O_L + i] = math.hypot(x - xf, y - yf)      # virtual-leg length, eq. (3)
        out[O_C + i] = xf
        out[O_FOOT_Y + i] = yf
        out[O_CONTACT + i] = 1.0 if D[D_GAP + i] <= 0.0 else 0.0
        out[O_FN + i] = D[D_FN + i]
        out[O_FT + i] = D[D_FT + i]
        out[O_STICK + i] = D[D_STICK + i]
        out[O_KNEE_TORQUE + i] = D[D_TKNEE + i]
        out[O_ZETA + i] = u[U_ZETA + i]
        out[O_BETA_EQ + i] = u[U_BEQ + i]
    # in contact where the contact function is <= 0 (the normal force >= 0): exactly where
    # the event indicators below have crossed, so a located touch-down is seen at its point
    loaded_l, loaded_r = D[D_GAP] <= 0.0, D[D_GAP + 1] <= 0.0
    if y < P[P_YFALL]:
        phase = PHASE_FALLEN
    elif loaded_l and loaded_r:
        phase = PHASE_DS
    elif loaded_l or loaded_r:
        phase = PHASE_SS
    else:
        phase = PHASE_FLIGHT
    if phase == PHASE_SS:
        stance = LEFT if loaded_l else RIGHT
    elif phase == PHASE_DS:
        stance = LEFT if D[D_XF] <= D[D_XF + 1] else RIGHT
    else:
        stance = LEFT if D[D_YF] <= D[D_YF + 1] else RIGHT
    out[O_PHASE] = phase
    out[O_STANCE] = stance
    out[O_LEADING] = 1 - stance if phase == PHASE_DS else -1
    out[O_HIP_ANGLE] = s[ITH + 1] - s[ITH]
    w_hip = s[NQ + ITH + 1] - s[NQ + ITH]
    out[O_DHIP_ANGLE] = w_hip
    out[O_E_KIN], out[O_E_GRAV] = D[D_EKIN], D[D_EGRAV]
    out[O_E_SPRING], out[O_E_CONTACT] = D[D_ESPRING], D[D_ECONTACT]
    out[O_E_TOTAL] = D[D_EKIN] + D[D_EGRAV] + D[D_ESPRING] + D[D_ECONTACT]
    out[O_HIP_TORQUE] = D[D_TAU_HIP]
    out[O_HIP_POWER] = D[D_TAU_HIP] * w_hip
    out[O_HIP_CURRENT], out[O_HIP_VOLTAGE] = D[D_I_HIP], D[D_V_HIP]
    out[O_HIP_POWER_ELEC] = D[D_P_ELEC]
    out[O_HIP_TORQUE_CMD] = u[U_TAU]
    ev = max(D[D_GAP], D[D_GAP + 1])
    out[O_EV_TOUCHDOWN] = ev
    out[O_EV_LIFTOFF] = ev
    out[O_EVENT_TIME] = hs[H_EVENT]


@contextlib.contextmanager
def baseline_kernels():
    """BipedSimulator (and the KneeActuator component's vsaUT-II model) on the baseline
    kernels, inside the block."""
    saved = biped.integrate, biped.fill_outputs, components.VsaKneeActuator
    biped.integrate, biped.fill_outputs = _baseline_integrate, _baseline_fill_outputs
    components.VsaKneeActuator = bench_vsa.BaselineVsa
    try:
        yield
    finally:
        biped.integrate, biped.fill_outputs, components.VsaKneeActuator = saved


KERNELS = {"new": contextlib.nullcontext, "old": baseline_kernels}


# --- the walk under the in-process master ------------------------------------------------
def walk_reference():
    from orchestration import biped_walk as bw
    return bw.passive_reference(bw.run_passive())[0]


@contextlib.contextmanager
def timed_calls(costs):
    """Wall time of every call of the plant's and the actuator's per-step methods (and of
    fill_outputs) into ``costs`` (name -> list of seconds), inside the block."""
    targets = [(BipedSimulator, "advance"), (BipedSimulator, "output_array"),
               (vsa.VsaKneeActuator, "step"), (bench_vsa.BaselineVsa, "step")]
    saved = [(cls, name, cls.__dict__[name]) for cls, name in targets]

    def wrap(fn, label):
        record = costs.setdefault(label, [])

        def timed(*args):
            start = time.perf_counter()
            result = fn(*args)
            record.append(time.perf_counter() - start)
            return result
        return timed

    for cls, name, fn in saved:
        setattr(cls, name, wrap(fn, f"{'VsaKneeActuator' if 'Vsa' in cls.__name__ else cls.__name__}.{name}"))
    fill = biped.fill_outputs
    biped.fill_outputs = wrap(fill, "fill_outputs")
    try:
        yield
    finally:
        for cls, name, fn in saved:
            setattr(cls, name, fn)
        biped.fill_outputs = fill


def walk_costs(reference):
    """Per-call costs (µs) and wall µs per 1 ms step of the 2 s walk, new and old kernels,
    best of two runs each (the machine may be shared)."""
    from orchestration import biped_walk as bw

    def walk():
        return bw.run_walk(reference, WALK_TIME, vsa=bw.KNEE_ACTUATORS["vsa"])
    best = {}
    for _ in range(2):
        for kernels, use in KERNELS.items():
            with use():
                walk()                                   # compile, load, warm up
                start = time.perf_counter()
                result = walk()
                wall = time.perf_counter() - start
                costs = {}
                with timed_calls(costs):
                    walk()
            row = {name: np.mean(v) * 1e6 for name, v in costs.items()}
            row["calls"] = {name: len(v) for name, v in costs.items()}
            row["wall"] = wall / round(WALK_TIME / 1e-3) * 1e6
            if kernels not in best or row["wall"] < best[kernels]["wall"]:
                best[kernels] = row
    trials = [e.iterations for e in result.events]
    print(f"[numba] walk (vsaUT-II), {WALK_TIME:g} s in-process, {len(result.events)} events "
          f"located by the master in {min(trials)}–{max(trials)} trials each; µs per call "
          f"(mean), best of two runs")
    print("          call                            calls      new      old   old/new")
    for name in ("BipedSimulator.advance", "BipedSimulator.output_array", "fill_outputs",
                 "VsaKneeActuator.step"):
        new, old = best["new"][name], best["old"][name]
        print(f"          {name:30s} {best['new']['calls'][name]:6d} {new:8.2f} {old:8.2f} "
              f"{old / new:8.2f}x")
    new, old = best["new"]["wall"], best["old"]["wall"]
    print(f"          whole walk per 1 ms step (unwrapped) {new:8.1f} {old:8.1f} {old / new:8.2f}x"
          f"  ({1e3 / new:.1f}x real time)")


# --- the plant alone, replaying the walk's plant inputs ----------------------------------
def recorded_walk(reference):
    """(start state, master result) of the 2 s walk under the in-process master."""
    from orchestration import biped_walk as bw
    from plant.biped_start import PASSIVE_START
    state = bw.start_state(BipedParams(), bw.WALK_CONTROL, PASSIVE_START)
    return state, bw.run_walk(reference, WALK_TIME, vsa=bw.KNEE_ACTUATORS["vsa"])


def replay(state, data, method, rtol, atol, stop_time=WALK_TIME):
    """(wall seconds of the plant calls, q at every point) replaying the recorded inputs."""
    sim = BipedSimulator(BipedParams(), state, method=method, rtol=rtol, atol=atol)
    columns = [data[c].tolist() for c in ("actuator.zeta_left", "actuator.zeta_right",
                                          "actuator.beta_eq_left", "actuator.beta_eq_right",
                                          "controller.hip_torque_cmd")]
    times = data["time"].tolist()
    wall, qs = 0.0, []
    for k in range(len(times) - 1):
        if times[k + 1] > stop_time + 1e-12:
            break
        inputs = [c[k] for c in columns]
        start = time.perf_counter()
        sim.set_inputs(*inputs)
        sim.output_array()
        sim.advance(times[k + 1])
        wall += time.perf_counter() - start
        qs.append(sim.q)
    return wall, np.array(qs)


def walking_replay(reference):
    from orchestration.biped_walk import SIM_OPTIONS
    state, result = recorded_walk(reference)
    steps = round(WALK_TIME / 1e-3)
    print(f"[numba] the plant replaying the walk's inputs ({WALK_TIME:g} s), µs per 1 ms step "
          "(advance() + output_array()), best of three")
    for label, tol in (("walk's", SIM_OPTIONS), ("default", {"rtol": 1e-8, "atol": 1e-9})):
        cost = {}
        for kernels, use in KERNELS.items():
            with use():
                cost[kernels] = min(replay(state, result.data, "DOP853", **tol)[0]
                                    for _ in range(3)) / steps * 1e6
        cost["scipy"] = min(replay(state, result.data, "scipy-DOP853", **tol)[0]
                            for _ in range(3)) / steps * 1e6
        print(f"          {label} tolerances (rtol {tol['rtol']:g}, atol {tol['atol']:g}): "
              f"{cost['new']:.1f} new, {cost['old']:.1f} old ({cost['old'] / cost['new']:.2f}x), "
              f"{cost['scipy']:.0f} scipy's DOP853 ({cost['scipy'] / cost['new']:.1f}x)")


def step_counts(reference):
    """Plain Python: DOP853 steps per advance() and the share rejected, new and old, on the
    replayed walk; each one's distance from a rtol 1e-10 replay."""
    from orchestration.biped_walk import SIM_OPTIONS
    state, result = recorded_walk(reference)
    counts = {}

    def counting(fn, kernels):
        def counted(*args):
            err = fn(*args)
            counts[kernels][0] += 1
            counts[kernels][1] += err >= 1.0
            return err
        return counted

    qs = {}
    for kernels, use, module, name in (("new", contextlib.nullcontext, dop853, "step"),
                                       ("old", baseline_kernels, sys.modules[__name__],
                                        "_baseline_step")):
        counts[kernels] = [0, 0]
        fn = getattr(module, name)
        setattr(module, name, counting(fn, kernels))
        with use():
            qs[kernels] = replay(state, result.data, "DOP853", **SIM_OPTIONS,
                                 stop_time=REPLAY_TIME_PLAIN)[1]
        setattr(module, name, fn)
    exact = replay(state, result.data, "DOP853", 1e-10, 1e-12, stop_time=REPLAY_TIME_PLAIN)[1]
    calls = len(exact)
    print(f"[plain Python] the plant replaying the walk's inputs ({REPLAY_TIME_PLAIN:g} s, {calls} "
          "calls), walk's tolerances")
    for kernels in ("new", "old"):
        steps, rejected = counts[kernels]
        print(f"          {kernels}: {steps / calls:.2f} DOP853 steps per call, "
              f"{100 * rejected / steps:.0f} % rejected; max |q - q(rtol 1e-10)| "
              f"{np.max(np.abs(qs[kernels] - exact)):.1e}")


def walking():
    reference = walk_reference()
    if _jit.COMPILED:
        walk_costs(reference)
        walking_replay(reference)
    else:
        step_counts(reference)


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
    """The drop and flight runs, new and old kernels: s wall per simulated s."""
    label = "plain Python" if plain else "numba"
    T = 1.0 if plain else 3.0
    rows = {}
    for kernels, use in KERNELS.items():
        with use():
            drop_run(0.01, sub=10)                     # compile outside the timing
            times, sim = drop_run(T)
            fine = sum(drop_run(1.0, sub=10)[0]) if not plain else math.nan
            rows[kernels] = (times[0] / 0.5, times[1] / (T - 0.5), fine, flight_run(T) / T)
    print(f"[{label}] s wall per simulated s            new      old   old/new")
    for k, name in enumerate(("drop test, impact 0–0.5 s", f"drop test, standing 0.5–{T:g} s",
                              "drop test, advance() every 0.1 ms",
                              "flight (no contact), 1 ms calls")):
        new, old = rows["new"][k], rows["old"][k]
        if not math.isnan(new):
            print(f"          {name:34s} {new:7.3f}  {old:7.3f}  {old / new:7.2f}x")
    if not plain:
        o = sim.outputs()
        print(f"          (at t = {sim.t:g} s: ΣFn/W − 1 = "
              f"{(o['Fn_left'] + o['Fn_right']) / (sim.params.m_total * sim.params.g) - 1:.2e})")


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
        step_counts(walk_reference())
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
