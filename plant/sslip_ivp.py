"""An independent formulation of one S-SLIP step on plain ``scipy.integrate.solve_ivp``.

It shares no code with the kernel: the force is the complex-step derivative of the potential V
of Sec. II-B written directly from eqs. (1), (3), (4), the Hamiltonian form (5) is integrated by
solve_ivp (DOP853) and the events are solve_ivp's terminal events. It is the ground truth of
the tests and the baseline of the speed benchmark.
"""
from __future__ import annotations

import cmath
import math

import numpy as np
from scipy.integrate import solve_ivp

from .params import SslipParams

_H = 1e-30  # complex step


def potential(params: SslipParams, q, feet, zetas):
    """V = m g y + Σ ½ ζ_i (β0 − β_i)² over the legs in contact (Sec. II-B), their feet at
    ``feet`` = [(c_i, ground height h_i)]; q may be complex."""
    x, y = q
    v = params.m * params.g * y
    for (c, h), zeta in zip(feet, zetas):
        L2 = (x - c) ** 2 + (y - h) ** 2                                     # eq. (3)
        beta = cmath.acos((params.lam1 ** 2 + params.lam2 ** 2 - L2)
                          / (2 * params.lam1 * params.lam2))                  # eq. (4)
        v = v + 0.5 * zeta * (params.beta0 - beta) ** 2
    return v


def grad_potential(params, q, feet, zetas):
    x, y = q
    return (potential(params, (x + 1j * _H, y), feet, zetas).imag / _H,
            potential(params, (x, y + 1j * _H), feet, zetas).imag / _H)


def hamiltonian_rhs(params, feet, zetas):
    """d/dt (q, p) = (∂H/∂p, −∂H/∂q), eq. (5)."""
    def f(_t, s):
        dvx, dvy = grad_potential(params, (s[0], s[1]), feet, zetas)
        return [s[2] / params.m, s[3] / params.m, -dvx, -dvy]
    return f


def _event(fn, direction):
    fn.terminal = True
    fn.direction = direction
    return fn


def _leg_length(s, foot):
    return math.hypot(s[0] - foot[0], s[1] - foot[1])


def ivp_step(params: SslipParams, alpha0: float, y0: float, vx0: float, vy0: float,
             rtol: float = 1e-10, atol: float = 1e-12, method: str = "DOP853",
             ground: float = 0.0):
    """One VLO→VLO step (SS, touch-down, DS, lift-off, SS, VLO) with solve_ivp, the stance
    foot at (0, 0) and the next foothold on ground at height ``ground`` (a step up or down).

    Returns dict(t_touchdown, t_liftoff, period, step_length, y, vx, vy) or raises RuntimeError
    (y in the frame of the start: the hip's height above the next foothold is y − ground).
    """
    L0, m, zeta = params.L0, params.m, params.zeta0
    y_td = ground + L0 * math.sin(alpha0)
    first = (0.0, 0.0)
    s = np.array([0.0, y0, m * vx0, m * vy0])
    opts = dict(rtol=rtol, atol=atol, method=method)
    ss1 = solve_ivp(hamiltonian_rhs(params, [first], [zeta]), (0, 20), s,
                    events=_event(lambda t, s: s[1] - y_td, -1), **opts)
    if ss1.status != 1:
        raise RuntimeError("solve_ivp: no touch-down")
    t_td, s = ss1.t_events[0][0], ss1.y_events[0][0]
    second = (s[0] + L0 * math.cos(alpha0), ground)
    c2 = second[0]
    ds = solve_ivp(hamiltonian_rhs(params, [first, second], [zeta, zeta]), (t_td, t_td + 20),
                   s, events=_event(lambda t, s: _leg_length(s, first) - L0, 1), **opts)
    if ds.status != 1:
        raise RuntimeError("solve_ivp: no lift-off")
    t_lo, s = ds.t_events[0][0], ds.y_events[0][0]
    ss2 = solve_ivp(hamiltonian_rhs(params, [second], [zeta]), (t_lo, t_lo + 20), s,
                    events=_event(lambda t, s: s[0] - c2, 1), **opts)
    if ss2.status != 1:
        raise RuntimeError("solve_ivp: no VLO")
    t_vlo, s = ss2.t_events[0][0], ss2.y_events[0][0]
    return {"t_touchdown": t_td, "t_liftoff": t_lo, "period": t_vlo, "step_length": c2,
            "y": s[1], "vx": s[2] / m, "vy": s[3] / m}
