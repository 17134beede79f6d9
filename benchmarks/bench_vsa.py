"""Cost of the knee actuators' ``step`` (plant/vsa.py, plant/ideal_actuator.py). Printed, never
asserted.

Both knees, 1 ms communication steps (20 RK4 sub-steps of 50 µs per knee for the vsaUT-II
model, paper Sec. V), commands and knee angles varying from step to step: ``step`` with
(left, right) tuples of floats (as the KneeActuator component passes them) and with arrays,
and ``step_knees`` with the eight floats. The baseline is the previous compiled kernel and
``step``, copied below (one knee after the other, the drive constants passed as tuples,
quotients by the constants, the energies in a list); it runs on the same state, so the
printed agreement is that of the two kernels (round-off: the new one multiplies by
reciprocals). Also the ideal actuator against its previous numpy ``step``, and the snapshot,
restore and deepcopy costs. Numba on in this process; the same comparison in plain Python
(as inside an FMU, VSKWALK_NO_NUMBA=1) runs in a subprocess.
Run: ``python benchmarks/bench_vsa.py``.
"""
import copy
import math
import os
import subprocess
import sys
import time

import numpy as np

import _common  # noqa: F401  (the project root on sys.path)
from plant import _jit
from plant._jit import njit
from plant.ideal_actuator import (IdealActuatorParams, IdealKneeActuator, _jump_energy,
                                  _lag_energy, knee_pair)
from plant.vsa import (E_JOULE1, E_JOULE2, E_PORT1, E_STOP, N_ENERGIES, N_POWERS, STATE_BETA_EQ,
                       STATE_BETA_EQ_RATE, STATE_ENERGIES, STATE_PIVOT, STATE_PIVOT_RATE,
                       STATE_STEP_ENERGIES, STATE_TIME, VsaKneeActuator, VsaParams)

ZETA0, BETA0 = 196.6, math.radians(160.0)   # Table I (biped)
H = 1e-3
# the energy column of each of the kernel's powers (all but the hard stop's)
POWER_COLUMNS = tuple(j for j in range(N_ENERGIES) if j != E_STOP)
assert POWER_COLUMNS[-2:] == (E_JOULE1, E_JOULE2) and len(POWER_COLUMNS) == N_POWERS


# ---------------------------------------------------------------------- the baseline
def _baseline_drive_constants(params: VsaParams) -> tuple:
    g1 = params.pivot_gain
    j1 = params.m1_J + params.carriage_mass / (g1 * g1)   # motor-1 shaft inertia
    n2 = params.gear2_ratio
    j2 = params.m2_J + params.output_inertia / (n2 * n2)  # motor-2 shaft inertia
    m1 = params.pivot_mass
    w1 = params.pivot_bandwidth
    i2 = params.equilibrium_inertia
    w2 = params.equilibrium_bandwidth
    return tuple(float(value) for value in (
        params.K0, params.lever_length, g1, j1, m1 * w1 * w1, 2.0 * m1 * w1,
        params.m1_kt, params.m1_R, params.m1_U, params.m1_i_max, params.m1_b,
        1.0 / params.eta1 - 1.0,
        n2, j2, i2 * w2 * w2, 2.0 * i2 * w2,
        params.m2_kt, params.m2_R, params.m2_U, params.m2_i_max, params.m2_b,
        1.0 / params.eta2 - 1.0, params.omega_friction))


def _baseline_lever_constants(params: VsaParams) -> tuple:
    """(K0, L, p_min, p_max, M1): the lever map, its travel and the reflected pivot mass,
    used for the pivot set point and the hard stops."""
    return tuple(float(value) for value in (params.K0, params.lever_length, params.p_min,
                                            params.p_max, params.pivot_mass))


@njit(cache=True)
def _baseline_pivot_set_point(k0: float, length: float, p_min: float, p_max: float,
                     zeta_cmd: float) -> float:
    """:func:`pivot_for_stiffness` of one knee, on floats (the same arithmetic)."""
    p = length / (1.0 + math.sqrt(max(zeta_cmd, 0.0) / k0))
    return min(max(p, p_min), p_max)


@njit(cache=True)
def _baseline_current(i_cmd: float, omega: float, kt: float, r: float, u: float, i_max: float) -> float:
    """Amplifier current: the command limited to |i| ≤ i_max and |R i + k_t ω| ≤ U."""
    low = max(-i_max, (-u - kt * omega) / r)
    high = min(i_max, (u - kt * omega) / r)
    return min(max(i_cmd, low), high)


@njit(cache=True)
def _baseline_rhs(drive: tuple, p: float, v: float, q: float, w: float, p_star: float, q_star: float,
         beta: float, dbeta: float):
    """Derivatives of (p, p', β_eq, β_eq') and the nine powers at one instant."""
    (k0, length, g1, j1, kp1, kd1, kt1, r1, u1, imax1, b1, loss1,
     n2, j2, kp2, kd2, kt2, r2, u2, imax2, b2, loss2, w_s) = drive
    phi = q - beta
    ratio = (length - p) / p
    zeta = k0 * ratio * ratio
    dzeta = -2.0 * k0 * length * (length - p) / (p * p * p)
    force_p = -0.5 * dzeta * phi * phi              # spring force on the pivot, +p
    tau_s = zeta * phi                              # spring torque (knee torque)
    # drive 1: pivot
    omega1 = g1 * v
    i1 = _baseline_current((kp1 * (p_star - p) - kd1 * v - force_p) / (g1 * kt1), omega1,
                  kt1, r1, u1, imax1)
    load1 = force_p / g1
    fric1 = loss1 * abs(load1) * math.tanh(omega1 / w_s) + b1 * omega1
    domega1 = (kt1 * i1 - fric1 + load1) / j1
    # drive 2: equilibrium
    omega2 = n2 * w
    i2 = _baseline_current((kp2 * (q_star - q) - kd2 * w + tau_s) / (n2 * kt2), omega2,
                  kt2, r2, u2, imax2)
    load2 = -tau_s / n2
    fric2 = loss2 * abs(load2) * math.tanh(omega2 / w_s) + b2 * omega2
    domega2 = (kt2 * i2 - fric2 + load2) / j2
    powers = ((r1 * i1 + kt1 * omega1) * i1,        # electrical, motor 1
              (r2 * i2 + kt2 * omega2) * i2,        # electrical, motor 2
              r1 * i1 * i1 + fric1 * omega1,        # Joule + friction, drive 1
              r2 * i2 * i2 + fric2 * omega2,        # Joule + friction, drive 2
              -force_p * v,                         # into the spring via the pivot
              tau_s * w,                            # into the spring via β_eq
              tau_s * dbeta,                        # from the spring to the knee
              r1 * i1 * i1,                         # Joule, motor 1
              r2 * i2 * i2)                         # Joule, motor 2
    return v, domega1 / g1, w, domega2 / n2, powers


@njit(cache=True)
def _baseline_advance_knee(drive: tuple, lever: tuple, state, knee: int, n: int, hs: float,
                  zeta_cmd: float, q_star: float, beta: float, dbeta: float):
    """Advance one knee's part of ``state`` (its vsaUT-II drives, Sec. V) over n RK4
    sub-steps of hs with the commands held: its step energies become those of these
    sub-steps, and are added to its cumulative energies."""
    k0, length, p_lo, p_hi, m1 = lever
    p_star = _baseline_pivot_set_point(k0, length, p_lo, p_hi, zeta_cmd)
    p = float(state[STATE_PIVOT + knee])
    v = float(state[STATE_PIVOT_RATE + knee])
    q = float(state[STATE_BETA_EQ + knee])
    w = float(state[STATE_BETA_EQ_RATE + knee])
    acc = [0.0] * N_ENERGIES
    for k in range(n):
        b0 = beta + dbeta * (k * hs)
        bm = beta + dbeta * ((k + 0.5) * hs)
        b1 = beta + dbeta * ((k + 1) * hs)
        d1 = _baseline_rhs(drive, p, v, q, w, p_star, q_star, b0, dbeta)
        h2 = 0.5 * hs
        d2 = _baseline_rhs(drive, p + h2 * d1[0], v + h2 * d1[1], q + h2 * d1[2], w + h2 * d1[3],
                  p_star, q_star, bm, dbeta)
        d3 = _baseline_rhs(drive, p + h2 * d2[0], v + h2 * d2[1], q + h2 * d2[2], w + h2 * d2[3],
                  p_star, q_star, bm, dbeta)
        d4 = _baseline_rhs(drive, p + hs * d3[0], v + hs * d3[1], q + hs * d3[2], w + hs * d3[3],
                  p_star, q_star, b1, dbeta)
        h6 = hs / 6.0
        p += h6 * (d1[0] + 2.0 * d2[0] + 2.0 * d3[0] + d4[0])
        v += h6 * (d1[1] + 2.0 * d2[1] + 2.0 * d3[1] + d4[1])
        q += h6 * (d1[2] + 2.0 * d2[2] + 2.0 * d3[2] + d4[2])
        w += h6 * (d1[3] + 2.0 * d2[3] + 2.0 * d3[3] + d4[3])
        for j in range(N_POWERS):
            acc[POWER_COLUMNS[j]] += h6 * (d1[4][j] + 2.0 * d2[4][j] + 2.0 * d3[4][j] + d4[4][j])
        if p < p_lo or p > p_hi:  # rigid inelastic hard stop of the pivot travel
            p_stop = p_lo if p < p_lo else p_hi
            phi = q - b1
            r_old, r_new = (length - p) / p, (length - p_stop) / p_stop
            delta_spring = 0.5 * k0 * (r_new * r_new - r_old * r_old) * phi * phi
            acc[E_STOP] += 0.5 * m1 * v * v - delta_spring
            acc[E_PORT1] += delta_spring
            p, v = p_stop, 0.0
    state[STATE_PIVOT + knee] = p
    state[STATE_PIVOT_RATE + knee] = v
    state[STATE_BETA_EQ + knee] = q
    state[STATE_BETA_EQ_RATE + knee] = w
    for j in range(N_ENERGIES):
        state[STATE_STEP_ENERGIES + N_ENERGIES * knee + j] = acc[j]
        state[STATE_ENERGIES + N_ENERGIES * knee + j] += acc[j]


@njit(cache=True)
def _baseline_advance_knees(drive: tuple, lever: tuple, state, h: float, n: int,
                   zeta_cmd_left: float, zeta_cmd_right: float,
                   beta_eq_cmd_left: float, beta_eq_cmd_right: float,
                   beta_left: float, beta_right: float, dbeta_left: float, dbeta_right: float):
    """Advance both knees over one communication step h split into n equal sub-steps
    (``drive``: :func:`_baseline_drive_constants`, ``lever``: :func:`_baseline_lever_constants`)."""
    hs = h / n
    _baseline_advance_knee(drive, lever, state, 0, n, hs, zeta_cmd_left, beta_eq_cmd_left, beta_left,
                  dbeta_left)
    _baseline_advance_knee(drive, lever, state, 1, n, hs, zeta_cmd_right, beta_eq_cmd_right, beta_right,
                  dbeta_right)
    state[STATE_TIME] += h


# ---------------------------------------------------------------------- model


class BaselineVsa(VsaKneeActuator):
    """The previous ``VsaKneeActuator.step``: the kernel above on the same state layout."""

    def __init__(self, params, zeta_cmd, beta_eq_cmd):
        super().__init__(params, zeta_cmd, beta_eq_cmd)
        self._drive = _baseline_drive_constants(params)
        self._lever = _baseline_lever_constants(params)

    def step(self, h, zeta_cmd, beta_eq_cmd, beta, dbeta):
        if not h > 0.0:
            raise ValueError(f"step size must be > 0 s, got {h!r}")
        h = float(h)
        n = max(1, math.ceil(h / self.params.substep - 1e-9))
        _baseline_advance_knees(self._drive, self._lever, self._state, h, n,
                                *knee_pair(zeta_cmd), *knee_pair(beta_eq_cmd),
                                *knee_pair(beta), *knee_pair(dbeta))


class BaselineIdeal(IdealKneeActuator):
    """The previous ``IdealKneeActuator.step`` (numpy on the (2,) arrays)."""

    def step(self, h, zeta_cmd, beta_eq_cmd, beta, dbeta):
        if not h > 0.0:
            raise ValueError(f"step size must be > 0 s, got {h!r}")
        zeta_target, beta_eq_target = self.targets(zeta_cmd, beta_eq_cmd)
        beta = np.asarray(beta, dtype=float)
        dbeta = np.asarray(dbeta, dtype=float)
        if self.params.tau == 0.0:
            self.energy = _jump_energy(self.zeta, self.beta_eq, zeta_target,
                                       beta_eq_target, beta)
            self.zeta, self.beta_eq = zeta_target, beta_eq_target
        else:
            decay = math.exp(-h / self.params.tau)
            zeta_end = zeta_target + (self.zeta - zeta_target) * decay
            beta_eq_end = beta_eq_target + (self.beta_eq - beta_eq_target) * decay
            self.energy = _lag_energy(h, self.params.tau, self.zeta, self.beta_eq,
                                      zeta_target, beta_eq_target, zeta_end, beta_eq_end,
                                      beta, dbeta)
            self.zeta, self.beta_eq = zeta_end, beta_eq_end
        self.power = self.energy / h


# ---------------------------------------------------------------------- measurement
def inputs(n_steps, as_arrays):
    """Per-step (zeta_cmd, beta_eq_cmd, beta, dbeta): stiffness sweeps and steps up to the
    hard stops, equilibrium steps, a swinging knee."""
    rows = []
    for k in range(n_steps):
        t = k * H
        row = ((ZETA0 + 300.0 + 700.0 * math.sin(7.0 * t), 1400.0 * (math.sin(20.0 * t) > 0.0)),
               (BETA0 - 0.4 * (math.sin(5.0 * t) > 0.0), BETA0 + 0.1 * math.sin(11.0 * t)),
               (BETA0 - 0.05 + 0.1 * math.sin(8.0 * t), BETA0 + 0.2 * math.cos(3.0 * t)),
               (0.8 * math.cos(8.0 * t), -0.6 * math.sin(3.0 * t)))
        rows.append(tuple(np.array(x) for x in row) if as_arrays else row)
    return rows


def cost_per_step(actuator, rows, repeats=5):
    """Best wall time of one ``step`` over ``repeats`` passes through ``rows`` (s); the best
    pass, because the machine may be shared."""
    best = math.inf
    for _ in range(repeats):
        t = time.perf_counter()
        for row in rows:
            actuator.step(H, *row)
        best = min(best, (time.perf_counter() - t) / len(rows))
    return best


def cost_of_call(fn, n=20000, repeats=10):
    best = math.inf
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, (time.perf_counter() - t) / n)
    return best


def agreement(new, old, rows):
    """Largest difference of the state after ``rows`` steps, relative to each quantity's
    magnitude."""
    for row in rows:
        new.step(H, *row)
        old.step(H, *row)
    a, b = new.snapshot(), old.snapshot()
    return float(np.max(np.abs(a - b) / np.maximum(np.abs(b), 1e-300)))


def vsa(zeta_cmd=(ZETA0, ZETA0), cls=VsaKneeActuator):
    return cls(VsaParams(), zeta_cmd, (BETA0, BETA0))


def ideal(tau, cls=IdealKneeActuator):
    return cls(IdealActuatorParams(tau=tau), (175.0, 175.0), (BETA0, BETA0))


def cost_per_step_knees(actuator, rows, repeats=5):
    """:func:`cost_per_step` of ``step_knees`` on the rows' floats."""
    flat = [sum(row, ()) for row in rows]
    best = math.inf
    for _ in range(repeats):
        t = time.perf_counter()
        for values in flat:
            actuator.step_knees(H, *values)
        best = min(best, (time.perf_counter() - t) / len(flat))
    return best


def report():
    mode = "numba" if _jit.COMPILED else "plain Python"
    print(f"kernels: {mode}; both knees, h = {H * 1e3:g} ms")
    tuples, arrays = inputs(600, False), inputs(600, True)
    vsa().step(H, *tuples[0])                     # compile (or load the cache) outside
    vsa(cls=BaselineVsa).step(H, *tuples[0])
    rows, repeats = (tuples, 20) if _jit.COMPILED else (tuples[:100], 3)
    print("  VsaKneeActuator          new (us)   old (us)   old/new   (old: step with tuples)")
    t_old = cost_per_step(vsa(cls=BaselineVsa), rows, repeats)
    for name, t_new in (
            ("step, tuples", cost_per_step(vsa(), rows, repeats)),
            ("step, arrays", cost_per_step(vsa(), arrays[:len(rows)], repeats)),
            ("step_knees, floats", cost_per_step_knees(vsa(), rows, repeats))):
        print(f"    {name:20s} {t_new * 1e6:8.2f}   {t_old * 1e6:8.2f}   {t_old / t_new:7.2f}x")
    new, old = vsa((1200.0, 0.05)), vsa((1200.0, 0.05), BaselineVsa)
    new.dp = old.dp = (-0.3, 0.3)                 # flung at the stiff and the soft stop
    difference = agreement(new, old, tuples)
    print(f"    agreement over 600 steps (hard-stop energy {new.energies[:, E_STOP].sum():.2f} J): "
          f"max relative difference {difference:.1e}")
    print("  IdealKneeActuator.step   new (us)   old (us)   old/new")
    for tau in (0.0, 0.02):
        t_new = cost_per_step(ideal(tau), tuples, repeats=20)
        t_old = cost_per_step(ideal(tau, BaselineIdeal), tuples, repeats=20)
        difference = agreement(ideal(tau), ideal(tau, BaselineIdeal), tuples)
        print(f"    tau = {tau:<4g}            {t_new * 1e6:8.2f}   {t_old * 1e6:8.1f}   "
              f"{t_old / t_new:7.1f}x   agreement {difference:.1e}")
    print("  state (us)               snapshot   restore   deepcopy")
    for name, actuator in (("VsaKneeActuator", vsa()), ("IdealKneeActuator", ideal(0.02))):
        snap = actuator.snapshot()
        print(f"    {name:20s}   {cost_of_call(actuator.snapshot) * 1e6:8.2f}  "
              f"{cost_of_call(lambda: actuator.restore(snap)) * 1e6:8.2f}  "
              f"{cost_of_call(lambda: copy.deepcopy(actuator)) * 1e6:9.2f}")


if __name__ == "__main__":
    report()
    if _jit.COMPILED and "--no-plain" not in sys.argv:
        print()
        subprocess.run([sys.executable, __file__, "--no-plain"], check=True,
                       env=dict(os.environ, VSKWALK_NO_NUMBA="1"))
