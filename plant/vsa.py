"""vsaUT-II knee actuator: a lumped, parametrised model (paper Sec. V, ref. [12]).

The vsaUT-II (Groothuis et al., IEEE/ASME TMech 19(2), 2014) sets its output stiffness by
moving the pivot of a lever between its internal springs and its output, and sets its
output equilibrium angle with a second motor. The exact design numbers of the prototype
were not available (docs/research_biped.md §1.3), so this is a lumped model whose every
number is documented, with source or reason, in ``docs/vsa.md``.

Per knee there are two internally driven degrees of freedom:

(a) the pivot position p ∈ [p_min, p_max] (m, distance of the pivot from the output end of
    the lever of length L). The output stiffness follows from the lever principle
    (research notes §1.2, small deflections)::

        ζ(p) = K0 ((L − p)/p)²,            K0 = k_s r²

    monotonically decreasing in p; ζ(L) = 0. The pivot carriage is driven by DC motor 1
    through a gearbox (ratio N1) and a spindle (lead ℓ): p' = ω1/G1 with G1 = 2π N1/ℓ
    (rad/m). The travel ends p_min and p_max are rigid, inelastic hard stops, so the
    stiffness stays in [ζ(p_max), ζ(p_min)] by the mechanics, never by clipping.
(b) the equilibrium angle β_eq, driven by DC motor 2 through a gearbox (ratio N2):
    β_eq' = ω2/N2.

The knee spring stores E_s = ½ ζ(p) φ², φ = β_eq − β (eq. (14) with ζ0 → ζ(p)). It pushes
the pivot towards softer settings with the force F_p = −∂E_s/∂p = −½ ζ'(p) φ² ≥ 0 and loads
the equilibrium shaft with the torque −ζ φ; the knee receives τ_knee = ζ φ.

Each motor: J ω' = k_t i − τ_f + τ_L (τ_L the load reflected to the motor shaft),
electrical inductance neglected (τ_e ≈ 0.25 ms), current i from a current-controlled
amplifier limited to |i| ≤ i_max and by the supply, |R i + k_t ω| ≤ U (which is also the
speed limit). Gear losses: a load-dependent friction τ_f = (1/η − 1)|τ_L| tanh(ω/ω_s)
+ b ω, so that driving a load forward costs τ_L/η (the catalogue efficiency η). The position
controllers are PD loops with feedforward of the spring load, tuned for a critically damped
closed loop of bandwidth ω_c on the reflected inertia; the pivot set point
p* = ζ⁻¹(ζ_cmd) is limited to the travel (software limits of the servo).

Integration: classical RK4 with a fixed internal sub-step (``substep``, default 50 µs);
a communication step h is split into n = ceil(h/substep) equal sub-steps. For
communication steps that are multiples of ``substep`` the arithmetic is identical however
the time is split, so the result does not depend on the communication step. Over a step
the knee angle is taken as β(t_k) + β'(t_k)·s (as in ``plant.ideal_actuator``).

Powers: motor electrical power U i = R i² + k_t i ω (signed; negative = regeneration
into the supply), mechanical port powers into the spring (pivot port −F_p p', equilibrium
port ζ φ β_eq'), and the power the spring delivers to the knee ζ φ β'. Energy balance:
E_el1 + E_el2 = ΔE_s + ΔE_kin + E_loss + E_stop + E_knee.

Implementation: one numba-compiled call per communication step (:func:`_advance_knees`)
runs all sub-steps of both knees on one flat float64 state array (layout ``STATE_*``), so a
snapshot is a copy of that array; inside an FMU the same code runs as plain Python unless
VSKWALK_FMU_NUMBA=1 (plant/_jit.py), with the same numbers.

Arrays of shape (2,) hold the two knees in the order of :data:`plant.codes.LEGS`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._jit import njit
from .component import NON_NEGATIVE, POSITIVE, Range, between
from .dc_motor import EFFICIENCY_RANGE
from .ideal_actuator import StateView, knee_pair
from .params import check_relative

TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class VsaParam:
    """Metadata of one parameter: unit, description, valid range (besides it: p_min < p_max
    <= lever_length, checked by VsaParams)."""

    unit: str
    description: str
    valid: Range = POSITIVE


SUBSTEP_RANGE = between(0.0, 1e-3, open_low=True)
# name -> (unit, description, valid range); the defaults are in VsaParams.
PARAMETER_INFO: dict[str, VsaParam] = {
    "K0": VsaParam("N.m/rad", "lever stiffness scale k_s r^2 (zeta = K0 ((L - p)/p)^2)"),
    "lever_length": VsaParam("m", "lever length L between output end and spring end"),
    "p_min": VsaParam("m", "pivot travel end (hard stop) on the stiff side, 0 < p_min < p_max"),
    "p_max": VsaParam("m", "pivot travel end (hard stop) on the soft side, p_max <= L"),
    "carriage_mass": VsaParam("kg", "mass of the pivot carriage", NON_NEGATIVE),
    "m1_kt": VsaParam("N.m/A", "motor 1 (pivot) torque constant"),
    "m1_R": VsaParam("Ohm", "motor 1 terminal resistance"),
    "m1_J": VsaParam("kg.m2", "motor 1 rotor inertia (gearbox inertia neglected)"),
    "m1_U": VsaParam("V", "motor 1 supply voltage"),
    "m1_i_max": VsaParam("A", "motor 1 amplifier current limit"),
    "m1_b": VsaParam("N.m.s/rad", "motor 1 viscous friction at the rotor", NON_NEGATIVE),
    "gear1_ratio": VsaParam("1", "gearbox ratio N1 between motor 1 and the spindle"),
    "spindle_lead": VsaParam("m", "spindle lead l (pivot travel per spindle turn)"),
    "eta1": VsaParam("1", "forward efficiency of gearbox + spindle of motor 1, (0, 1]",
                     EFFICIENCY_RANGE),
    "pivot_bandwidth": VsaParam("rad/s", "closed-loop bandwidth of the pivot position loop"),
    "m2_kt": VsaParam("N.m/A", "motor 2 (equilibrium) torque constant"),
    "m2_R": VsaParam("Ohm", "motor 2 terminal resistance"),
    "m2_J": VsaParam("kg.m2", "motor 2 rotor inertia (gearbox inertia neglected)"),
    "m2_U": VsaParam("V", "motor 2 supply voltage"),
    "m2_i_max": VsaParam("A", "motor 2 amplifier current limit"),
    "m2_b": VsaParam("N.m.s/rad", "motor 2 viscous friction at the rotor", NON_NEGATIVE),
    "gear2_ratio": VsaParam("1", "gearbox ratio N2 between motor 2 and the equilibrium shaft"),
    "eta2": VsaParam("1", "forward efficiency of the gearbox of motor 2, (0, 1]",
                     EFFICIENCY_RANGE),
    "output_inertia": VsaParam("kg.m2", "inertia of the lever/spring assembly moved by "
                                        "motor 2, at the equilibrium shaft", NON_NEGATIVE),
    "equilibrium_bandwidth": VsaParam("rad/s", "closed-loop bandwidth of the equilibrium "
                                               "position loop"),
    "omega_friction": VsaParam("rad/s", "motor speed of the tanh regularisation of the "
                                        "load-dependent gear friction"),
    "substep": VsaParam("s", "fixed internal RK4 sub-step, (0, 1e-3]", SUBSTEP_RANGE),
}

VSA_RANGES = {name: info.valid for name, info in PARAMETER_INFO.items()}


@dataclass(frozen=True)
class VsaParams:
    """Parameters of one vsaUT-II knee actuator (both knees alike), SI units.

    Defaults: see docs/vsa.md for the source or assumption behind each number.
    """

    K0: float = 200.0
    lever_length: float = 0.07
    p_min: float = 0.02
    p_max: float = 0.07
    carriage_mass: float = 0.05
    m1_kt: float = 25.9e-3
    m1_R: float = 0.611
    m1_J: float = 33.5e-7
    m1_U: float = 24.0
    m1_i_max: float = 5.0
    m1_b: float = 5e-6
    gear1_ratio: float = 3.5
    spindle_lead: float = 0.01
    eta1: float = 0.8
    pivot_bandwidth: float = 30.0
    m2_kt: float = 30.2e-3
    m2_R: float = 0.316
    m2_J: float = 134e-7
    m2_U: float = 24.0
    m2_i_max: float = 20.0
    m2_b: float = 5e-6
    gear2_ratio: float = 66.0
    eta2: float = 0.72
    output_inertia: float = 2e-3
    equilibrium_bandwidth: float = 60.0
    omega_friction: float = 50.0
    substep: float = 5e-5

    def __post_init__(self):
        for name, valid in VSA_RANGES.items():
            valid.check(name, getattr(self, name))
        check_relative("p_max", self.p_max, 0.0, ("lever_length", self.lever_length),
                       open_low=True)
        check_relative("p_min", self.p_min, 0.0, ("p_max", self.p_max), True, True)

    # ------------------------------------------------------------------ derived
    @property
    def pivot_gain(self) -> float:
        """G1 = 2π N1 / ℓ: motor-1 angle per pivot travel (rad/m)."""
        return TWO_PI * self.gear1_ratio / self.spindle_lead

    @property
    def pivot_mass(self) -> float:
        """Inertia of drive 1 reflected to the pivot travel, M1 = J1 G1² + m_c (kg)."""
        return self.m1_J * self.pivot_gain ** 2 + self.carriage_mass

    @property
    def equilibrium_inertia(self) -> float:
        """Inertia of drive 2 reflected to the equilibrium shaft, J2 N2² + J_out (kg m²)."""
        return self.m2_J * self.gear2_ratio ** 2 + self.output_inertia

    @property
    def zeta_range(self) -> tuple[float, float]:
        """The stiffness range the pivot travel allows, [ζ(p_max), ζ(p_min)]."""
        return lever_stiffness(self, self.p_max), lever_stiffness(self, self.p_min)


# ---------------------------------------------------------------------- lever map
def lever_stiffness(params: VsaParams, p):
    """Output stiffness ζ(p) = K0 ((L − p)/p)² of the pivot position p (m)."""
    p = np.asarray(p, dtype=float)
    ratio = (params.lever_length - p) / p
    return params.K0 * ratio * ratio


def lever_stiffness_derivative(params: VsaParams, p):
    """dζ/dp = −2 K0 L (L − p) / p³ (N m/rad per m), ≤ 0 on (0, L]."""
    p = np.asarray(p, dtype=float)
    length = params.lever_length
    return -2.0 * params.K0 * length * (length - p) / (p * p * p)


def pivot_for_stiffness(params: VsaParams, zeta):
    """p*(ζ) = L / (1 + √(ζ/K0)), the inverse of :func:`lever_stiffness` for ζ ≥ 0
    (negative ζ is treated as 0), limited to the travel [p_min, p_max]."""
    zeta = np.maximum(np.asarray(zeta, dtype=float), 0.0)
    p = params.lever_length / (1.0 + np.sqrt(zeta / params.K0))
    return np.clip(p, params.p_min, params.p_max)


# ---------------------------------------------------------------------- kernel
# Index of the energy accumulators (J) in VsaKneeActuator.energies[:, k].
# joule1, joule2 are the winding part R i² of loss1, loss2 (a breakdown, not an addend).
E_EL1, E_EL2, E_LOSS1, E_LOSS2, E_PORT1, E_PORT2, E_KNEE, E_STOP, E_JOULE1, E_JOULE2 = range(10)
ENERGY_NAMES = ("el1", "el2", "loss1", "loss2", "port1", "port2", "knee", "stop", "joule1",
                "joule2")
N_ENERGIES = len(ENERGY_NAMES)
N_POWERS = 9  # accumulators integrated by RK4 (all but E_STOP)

# The whole mutable state of both knees in one flat float64 array (VsaKneeActuator.snapshot
# is a copy of it): each per-knee quantity at [offset + knee], the cumulative and the
# last-step energies at [offset + N_ENERGIES knee + column], then the time.
STATE_PIVOT = 0                    # p (m)
STATE_PIVOT_RATE = 2               # p' (m/s)
STATE_BETA_EQ = 4                  # β_eq (rad)
STATE_BETA_EQ_RATE = 6             # β_eq' (rad/s)
STATE_ENERGIES = 8                 # cumulative energies (J), 2 × N_ENERGIES
STATE_STEP_ENERGIES = STATE_ENERGIES + 2 * N_ENERGIES   # energies of the last step (J)
STATE_TIME = STATE_STEP_ENERGIES + 2 * N_ENERGIES       # t (s)
STATE_SIZE = STATE_TIME + 1


def _drive_constants(params: VsaParams) -> tuple:
    """Floats of the two drives used by :func:`_rhs`, in its fixed order; divisors as
    reciprocals (a product is cheaper than a quotient)."""
    g1 = params.pivot_gain
    j1 = params.m1_J + params.carriage_mass / (g1 * g1)   # motor-1 shaft inertia
    n2 = params.gear2_ratio
    j2 = params.m2_J + params.output_inertia / (n2 * n2)  # motor-2 shaft inertia
    m1 = params.pivot_mass
    w1 = params.pivot_bandwidth
    i2 = params.equilibrium_inertia
    w2 = params.equilibrium_bandwidth
    return tuple(float(value) for value in (
        params.K0, params.lever_length, g1, 1.0 / g1, 1.0 / j1, m1 * w1 * w1, 2.0 * m1 * w1,
        params.m1_kt, 1.0 / (g1 * params.m1_kt), params.m1_R, 1.0 / params.m1_R, params.m1_U,
        params.m1_i_max, params.m1_b, 1.0 / params.eta1 - 1.0,
        n2, 1.0 / n2, 1.0 / j2, i2 * w2 * w2, 2.0 * i2 * w2,
        params.m2_kt, 1.0 / (n2 * params.m2_kt), params.m2_R, 1.0 / params.m2_R, params.m2_U,
        params.m2_i_max, params.m2_b, 1.0 / params.eta2 - 1.0, 1.0 / params.omega_friction))


N_DRIVE = 29            # floats of _drive_constants, the entries _drive_tuple reads
C_INV_R1, C_INV_R2 = 10, 23   # the motors' 1/R among them
C_P_MIN, C_P_MAX, C_PIVOT_MASS = N_DRIVE, N_DRIVE + 1, N_DRIVE + 2


def _kernel_constants(params: VsaParams) -> np.ndarray:
    """The constants of :func:`_advance_knees` as one float64 array (numba's dispatcher
    takes an array faster than tuples): :func:`_drive_constants`, then the pivot travel
    [p_min, p_max] and the reflected pivot mass M1 of the hard stops."""
    return np.array(_drive_constants(params) + (float(params.p_min), float(params.p_max),
                                                float(params.pivot_mass)))


@njit(cache=True, inline="always")
def _drive_tuple(c):
    """The :func:`_drive_constants` part of the constants array as the tuple of floats
    :func:`_rhs` unpacks (values, not loads that a store into the state might alias; Python
    floats in plain Python, where numpy scalars would be slow)."""
    return (float(c[0]), float(c[1]), float(c[2]), float(c[3]), float(c[4]),
            float(c[5]), float(c[6]), float(c[7]), float(c[8]), float(c[9]),
            float(c[10]), float(c[11]), float(c[12]), float(c[13]), float(c[14]),
            float(c[15]), float(c[16]), float(c[17]), float(c[18]), float(c[19]),
            float(c[20]), float(c[21]), float(c[22]), float(c[23]), float(c[24]),
            float(c[25]), float(c[26]), float(c[27]), float(c[28]))


@njit(cache=True, inline="always")
def _pivot_set_point(k0: float, length: float, p_min: float, p_max: float,
                     zeta_cmd: float) -> float:
    """:func:`pivot_for_stiffness` of one knee, on floats (the same arithmetic)."""
    p = length / (1.0 + math.sqrt(max(zeta_cmd, 0.0) / k0))
    return min(max(p, p_min), p_max)


@njit(cache=True, inline="always")
def _current(i_cmd: float, omega: float, kt: float, inv_r: float, u: float,
             i_max: float) -> float:
    """Amplifier current: the command limited to |i| ≤ i_max and |R i + k_t ω| ≤ U
    (inv_r = 1/R)."""
    low = max(-i_max, (-u - kt * omega) * inv_r)
    high = min(i_max, (u - kt * omega) * inv_r)
    return min(max(i_cmd, low), high)


@njit(cache=True, inline="always")
def _rhs(drive: tuple, p: float, v: float, q: float, w: float, p_star: float, q_star: float,
         beta: float, dbeta: float):
    """Derivatives of (p, p', β_eq, β_eq') and the nine powers at one instant (in the order
    of ENERGY_NAMES without stop)."""
    (k0, length, g1, inv_g1, inv_j1, kp1, kd1, kt1, inv_g1_kt1, r1, inv_r1, u1, imax1, b1,
     loss1, n2, inv_n2, inv_j2, kp2, kd2, kt2, inv_n2_kt2, r2, inv_r2, u2, imax2, b2, loss2,
     inv_w_s) = drive
    phi = q - beta
    inv_p = 1.0 / p
    ratio = (length - p) * inv_p
    zeta = k0 * ratio * ratio
    dzeta = -2.0 * k0 * length * ratio * inv_p * inv_p
    force_p = -0.5 * dzeta * phi * phi              # spring force on the pivot, +p
    tau_s = zeta * phi                              # spring torque (knee torque)
    # drive 1: pivot
    omega1 = g1 * v
    i1 = _current((kp1 * (p_star - p) - kd1 * v - force_p) * inv_g1_kt1, omega1,
                  kt1, inv_r1, u1, imax1)
    joule1 = r1 * i1 * i1
    load1 = force_p * inv_g1
    fric1 = loss1 * abs(load1) * math.tanh(omega1 * inv_w_s) + b1 * omega1
    domega1 = (kt1 * i1 - fric1 + load1) * inv_j1
    # drive 2: equilibrium
    omega2 = n2 * w
    i2 = _current((kp2 * (q_star - q) - kd2 * w + tau_s) * inv_n2_kt2, omega2,
                  kt2, inv_r2, u2, imax2)
    joule2 = r2 * i2 * i2
    load2 = -tau_s * inv_n2
    fric2 = loss2 * abs(load2) * math.tanh(omega2 * inv_w_s) + b2 * omega2
    domega2 = (kt2 * i2 - fric2 + load2) * inv_j2
    powers = ((r1 * i1 + kt1 * omega1) * i1,        # electrical, motor 1
              (r2 * i2 + kt2 * omega2) * i2,        # electrical, motor 2
              joule1 + fric1 * omega1,              # Joule + friction, drive 1
              joule2 + fric2 * omega2,              # Joule + friction, drive 2
              -force_p * v,                         # into the spring via the pivot
              tau_s * w,                            # into the spring via β_eq
              tau_s * dbeta,                        # from the spring to the knee
              joule1,                               # Joule, motor 1
              joule2)                               # Joule, motor 2
    return v, domega1 * inv_g1, w, domega2 * inv_n2, powers


@njit(cache=True, inline="always")
def _rk4(h6: float, k1: float, k2: float, k3: float, k4: float) -> float:
    """The RK4 increment h/6 (k1 + 2 k2 + 2 k3 + k4)."""
    return h6 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


@njit(cache=True, inline="always")
def _substep(drive: tuple, p: float, v: float, q: float, w: float, p_star: float,
             q_star: float, b0: float, bm: float, b1: float, dbeta: float, hs: float):
    """One RK4 sub-step of hs of one knee from (p, p', β_eq, β_eq') with the knee angle b0,
    bm, b1 at its start, middle and end: the new (p, p', β_eq, β_eq') and the integrals of
    the nine powers of :func:`_rhs` over it."""
    d1 = _rhs(drive, p, v, q, w, p_star, q_star, b0, dbeta)
    h2 = 0.5 * hs
    d2 = _rhs(drive, p + h2 * d1[0], v + h2 * d1[1], q + h2 * d1[2], w + h2 * d1[3],
              p_star, q_star, bm, dbeta)
    d3 = _rhs(drive, p + h2 * d2[0], v + h2 * d2[1], q + h2 * d2[2], w + h2 * d2[3],
              p_star, q_star, bm, dbeta)
    d4 = _rhs(drive, p + hs * d3[0], v + hs * d3[1], q + hs * d3[2], w + hs * d3[3],
              p_star, q_star, b1, dbeta)
    h6 = hs / 6.0
    e1, e2, e3, e4 = d1[4], d2[4], d3[4], d4[4]
    return (p + _rk4(h6, d1[0], d2[0], d3[0], d4[0]), v + _rk4(h6, d1[1], d2[1], d3[1], d4[1]),
            q + _rk4(h6, d1[2], d2[2], d3[2], d4[2]), w + _rk4(h6, d1[3], d2[3], d3[3], d4[3]),
            (_rk4(h6, e1[0], e2[0], e3[0], e4[0]), _rk4(h6, e1[1], e2[1], e3[1], e4[1]),
             _rk4(h6, e1[2], e2[2], e3[2], e4[2]), _rk4(h6, e1[3], e2[3], e3[3], e4[3]),
             _rk4(h6, e1[4], e2[4], e3[4], e4[4]), _rk4(h6, e1[5], e2[5], e3[5], e4[5]),
             _rk4(h6, e1[6], e2[6], e3[6], e4[6]), _rk4(h6, e1[7], e2[7], e3[7], e4[7]),
             _rk4(h6, e1[8], e2[8], e3[8], e4[8])))


@njit(cache=True, inline="always")
def _book_substep(lever: tuple, energies: tuple, p: float, v: float, q: float, b1: float,
                  powers: tuple):
    """After one sub-step of a knee: its energies (a tuple in the order of ENERGY_NAMES,
    E_EL1 … E_KNEE = 0 … 6, E_STOP = 7, E_JOULE1, E_JOULE2 = 8, 9; the powers skip E_STOP)
    plus the sub-step's power integrals, and if the
    pivot has left its travel, the pivot put on the stop (rigid, inelastic) with the
    energies of that booked. Returns (energies, p, p')."""
    k0, length, p_lo, p_hi, m1 = lever
    port1 = energies[E_PORT1] + powers[E_PORT1]
    stop = energies[E_STOP]
    if p < p_lo or p > p_hi:  # rigid inelastic hard stop of the pivot travel
        p_stop = p_lo if p < p_lo else p_hi
        phi = q - b1
        r_old, r_new = (length - p) / p, (length - p_stop) / p_stop
        delta_spring = 0.5 * k0 * (r_new * r_new - r_old * r_old) * phi * phi
        stop += 0.5 * m1 * v * v - delta_spring
        port1 += delta_spring
        p, v = p_stop, 0.0
    return ((energies[0] + powers[0], energies[1] + powers[1], energies[2] + powers[2],
             energies[3] + powers[3], port1, energies[5] + powers[5],
             energies[6] + powers[6], stop, energies[8] + powers[7],
             energies[9] + powers[8]), p, v)


@njit(cache=True)
def _advance_knees(constants, state, h: float, n: int,
                   zeta_cmd_left: float, zeta_cmd_right: float,
                   beta_eq_cmd_left: float, beta_eq_cmd_right: float,
                   beta_left: float, beta_right: float, dbeta_left: float, dbeta_right: float):
    """Advance both knees' part of ``state`` (their vsaUT-II drives, Sec. V) over one
    communication step h, n RK4 sub-steps of h/n with the commands held (``constants``:
    :func:`_kernel_constants`): the step energies become those of these sub-steps and are
    added to the cumulative ones. The two knees are independent; they advance in the same
    loop so that the processor overlaps their arithmetic. Everything in the loop is a float
    or a tuple of floats (no array, no list: the same fast code in plain Python)."""
    drive = _drive_tuple(constants)
    k0, length = drive[0], drive[1]
    p_lo, p_hi = float(constants[C_P_MIN]), float(constants[C_P_MAX])
    lever = (k0, length, p_lo, p_hi, float(constants[C_PIVOT_MASS]))
    hs = h / n
    p_star_l = _pivot_set_point(k0, length, p_lo, p_hi, zeta_cmd_left)
    p_star_r = _pivot_set_point(k0, length, p_lo, p_hi, zeta_cmd_right)
    p_l, p_r = float(state[STATE_PIVOT]), float(state[STATE_PIVOT + 1])
    v_l, v_r = float(state[STATE_PIVOT_RATE]), float(state[STATE_PIVOT_RATE + 1])
    q_l, q_r = float(state[STATE_BETA_EQ]), float(state[STATE_BETA_EQ + 1])
    w_l, w_r = float(state[STATE_BETA_EQ_RATE]), float(state[STATE_BETA_EQ_RATE + 1])
    energies_l = energies_r = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    for k in range(n):
        # the knee angle over the sub-step: β(t_k) + β'(t_k) s at its start, middle and end
        s0, sm, s1 = k * hs, (k + 0.5) * hs, (k + 1) * hs
        b0_l, bm_l, b1_l = (beta_left + dbeta_left * s0, beta_left + dbeta_left * sm,
                            beta_left + dbeta_left * s1)
        b0_r, bm_r, b1_r = (beta_right + dbeta_right * s0, beta_right + dbeta_right * sm,
                            beta_right + dbeta_right * s1)
        p_l, v_l, q_l, w_l, powers_l = _substep(drive, p_l, v_l, q_l, w_l, p_star_l,
                                                beta_eq_cmd_left, b0_l, bm_l, b1_l,
                                                dbeta_left, hs)
        p_r, v_r, q_r, w_r, powers_r = _substep(drive, p_r, v_r, q_r, w_r, p_star_r,
                                                beta_eq_cmd_right, b0_r, bm_r, b1_r,
                                                dbeta_right, hs)
        energies_l, p_l, v_l = _book_substep(lever, energies_l, p_l, v_l, q_l, b1_l, powers_l)
        energies_r, p_r, v_r = _book_substep(lever, energies_r, p_r, v_r, q_r, b1_r, powers_r)
    state[STATE_PIVOT], state[STATE_PIVOT + 1] = p_l, p_r
    state[STATE_PIVOT_RATE], state[STATE_PIVOT_RATE + 1] = v_l, v_r
    state[STATE_BETA_EQ], state[STATE_BETA_EQ + 1] = q_l, q_r
    state[STATE_BETA_EQ_RATE], state[STATE_BETA_EQ_RATE + 1] = w_l, w_r
    for j in range(N_ENERGIES):
        state[STATE_STEP_ENERGIES + j] = energies_l[j]
        state[STATE_STEP_ENERGIES + N_ENERGIES + j] = energies_r[j]
        state[STATE_ENERGIES + j] += energies_l[j]
        state[STATE_ENERGIES + N_ENERGIES + j] += energies_r[j]
    state[STATE_TIME] += h


#: the values :meth:`VsaKneeActuator.step_outputs` writes for each knee, left knee first:
#: actual stiffness, equilibrium angle, mean power into the spring over the step, energy
#: into the spring, mean electrical powers of the pivot and equilibrium motors, pivot
#: position, RMS currents of the pivot and equilibrium motors over the step
STEP_OUTPUTS = ("zeta", "beta_eq", "power", "E_act", "power_stiffness", "power_equilibrium",
                "pivot", "current_stiffness", "current_equilibrium")


@njit(cache=True)
def _advance_knees_with_outputs(constants, state, h: float, n: int,
                                zeta_cmd_left: float, zeta_cmd_right: float,
                                beta_eq_cmd_left: float, beta_eq_cmd_right: float,
                                beta_left: float, beta_right: float, dbeta_left: float,
                                dbeta_right: float, out):
    """:func:`_advance_knees`, then the :data:`STEP_OUTPUTS` of both knees into ``out``."""
    _advance_knees(constants, state, h, n, zeta_cmd_left, zeta_cmd_right, beta_eq_cmd_left,
                   beta_eq_cmd_right, beta_left, beta_right, dbeta_left, dbeta_right)
    k0, length = float(constants[0]), float(constants[1])
    inv_r1_h, inv_r2_h = float(constants[C_INV_R1]) / h, float(constants[C_INV_R2]) / h
    for leg in range(2):
        p = state[STATE_PIVOT + leg]
        ratio = (length - p) / p
        energies = STATE_STEP_ENERGIES + leg * N_ENERGIES
        spring = state[energies + E_PORT1] + state[energies + E_PORT2]
        j = leg * len(STEP_OUTPUTS)
        out[j], out[j + 1] = k0 * ratio * ratio, state[STATE_BETA_EQ + leg]
        out[j + 2], out[j + 3] = spring / h, spring
        out[j + 4] = state[energies + E_EL1] / h
        out[j + 5] = state[energies + E_EL2] / h
        out[j + 6] = p
        out[j + 7] = math.sqrt(max(state[energies + E_JOULE1], 0.0) * inv_r1_h)
        out[j + 8] = math.sqrt(max(state[energies + E_JOULE2], 0.0) * inv_r2_h)


# ---------------------------------------------------------------------- model
class VsaKneeActuator:
    """vsaUT-II actuators of both knees (paper Sec. V; model in docs/vsa.md).

    State per knee: pivot position ``p`` (m) and rate ``dp`` (m/s), equilibrium angle
    ``beta_eq`` (rad) and rate ``dbeta_eq`` (rad/s), and the cumulative energies
    ``energies`` (J, shape (2, N_ENERGIES), columns :data:`ENERGY_NAMES`); ``step_energies`` are
    those of the last step. These attributes are views into one flat float64 array (layout
    ``STATE_*``): they follow the state as it advances (copy to keep a value), and
    assigning to them writes the state. :meth:`snapshot` and :meth:`restore` save and put
    back the whole state. The initial state is the steady state of the initial commands
    (at rest, the pivot at p*(ζ_cmd)).

    The RK4 sub-steps run in one numba-compiled call per step (plain Python inside an FMU
    unless VSKWALK_FMU_NUMBA=1, see plant/_jit.py); both give the same numbers.
    """

    p = StateView(STATE_PIVOT, (2,), "Pivot position of each knee (m).")
    dp = StateView(STATE_PIVOT_RATE, (2,), "Pivot rate of each knee (m/s).")
    beta_eq = StateView(STATE_BETA_EQ, (2,), "Equilibrium angle of each knee (rad).")
    dbeta_eq = StateView(STATE_BETA_EQ_RATE, (2,), "Equilibrium rate of each knee (rad/s).")
    energies = StateView(STATE_ENERGIES, (2, N_ENERGIES),
                         "Cumulative energies (J), columns ENERGY_NAMES.")
    step_energies = StateView(STATE_STEP_ENERGIES, (2, N_ENERGIES),
                              "Energies of the last step (J), columns ENERGY_NAMES.")

    def __init__(self, params: VsaParams, zeta_cmd, beta_eq_cmd):
        self.params = params
        self._constants = _kernel_constants(params)
        self._state = np.zeros(STATE_SIZE)
        self.p = pivot_for_stiffness(params, np.broadcast_to(zeta_cmd, (2,)))
        self.beta_eq = np.broadcast_to(np.asarray(beta_eq_cmd, dtype=float), (2,))

    def __deepcopy__(self, memo):
        new = object.__new__(VsaKneeActuator)
        new.params, new._constants = self.params, self._constants
        new._state = self._state.copy()
        memo[id(self)] = new
        return new

    @property
    def time(self) -> float:
        """Time advanced since construction (s)."""
        return float(self._state[STATE_TIME])

    @time.setter
    def time(self, value: float):
        self._state[STATE_TIME] = value

    # ------------------------------------------------------------ state
    def snapshot(self) -> np.ndarray:
        """A copy of the whole mutable state (flat float64 array, layout ``STATE_*``)."""
        return self._state.copy()

    def restore(self, snap: np.ndarray) -> None:
        """Put back a state from :meth:`snapshot` (copied: it can be restored again)."""
        if np.shape(snap) != (STATE_SIZE,):
            raise ValueError(f"a VsaKneeActuator snapshot has shape ({STATE_SIZE},), "
                             f"got {np.shape(snap)}")
        self._state[:] = snap

    # ------------------------------------------------------------ outputs
    @property
    def zeta(self) -> np.ndarray:
        """Actual output stiffness ζ(p) of each knee (N m/rad)."""
        return lever_stiffness(self.params, self.p)

    def knee_values(self) -> tuple[float, float, float, float, float, float]:
        """(ζ_left, ζ_right, β_eq,left, β_eq,right, p_left, p_right) as floats: :attr:`zeta`,
        :attr:`beta_eq` and :attr:`p` at once, without arrays (the same numbers)."""
        # p, p' and beta_eq of both knees (layout STATE_*) in one conversion
        p_left, p_right, _, _, beta_eq_left, beta_eq_right = \
            self._state[STATE_PIVOT:STATE_BETA_EQ + 2].tolist()
        k0, length = self.params.K0, self.params.lever_length
        ratio_left, ratio_right = (length - p_left) / p_left, (length - p_right) / p_right
        return (k0 * ratio_left * ratio_left, k0 * ratio_right * ratio_right, beta_eq_left,
                beta_eq_right, p_left, p_right)

    def outputs(self, zeta_cmd=None, beta_eq_cmd=None) -> tuple[np.ndarray, np.ndarray]:
        """Actual stiffness and equilibrium angle now (the state: no feedthrough of the
        commands, which are accepted for the interface of ``IdealKneeActuator.outputs``)."""
        return self.zeta, self.beta_eq.copy()

    def knee_torque(self, beta) -> np.ndarray:
        """Torque the spring applies to the knee, ζ (β_eq − β) (N m)."""
        return self.zeta * (self.beta_eq - np.asarray(beta, dtype=float))

    def spring_energy(self, beta) -> np.ndarray:
        """Energy stored in each knee spring, ½ ζ (β_eq − β)² (J)."""
        return 0.5 * self.zeta * (self.beta_eq - np.asarray(beta, dtype=float)) ** 2

    def kinetic_energy(self) -> np.ndarray:
        """Kinetic energy of both drives (reflected inertias) (J)."""
        p = self.params
        return 0.5 * p.pivot_mass * self.dp ** 2 + 0.5 * p.equilibrium_inertia * self.dbeta_eq ** 2

    def mean_powers(self, h: float) -> dict[str, np.ndarray]:
        """Mean powers over the last step of length h (W), by :data:`ENERGY_NAMES`."""
        powers = self.step_energies / h
        return {name: powers[:, j] for j, name in enumerate(ENERGY_NAMES)}

    # ------------------------------------------------------------ dynamics
    def step(self, h: float, zeta_cmd, beta_eq_cmd, beta, dbeta) -> None:
        """Advance over [t, t + h] with the commands held; ``beta``/``dbeta`` are the knee
        angles and rates at t (the knee angle is extrapolated linearly over the step).
        Each argument is a (left, right) pair or one value for both knees."""
        self.step_knees(float(h), *knee_pair(zeta_cmd), *knee_pair(beta_eq_cmd),
                        *knee_pair(beta), *knee_pair(dbeta))

    def step_knees(self, h: float, zeta_cmd_left: float, zeta_cmd_right: float,
                   beta_eq_cmd_left: float, beta_eq_cmd_right: float, beta_left: float,
                   beta_right: float, dbeta_left: float,
                   dbeta_right: float) -> tuple[list[float], list[float]]:
        """:meth:`step` with every argument a float, per knee (no conversion: the caller's
        floats go to the compiled kernel as they are). Returns the energies of the step,
        :attr:`step_energies` as floats: (left, right), each in the order of
        :data:`ENERGY_NAMES`."""
        _advance_knees(self._constants, self._state, h, self._substeps(h), zeta_cmd_left,
                       zeta_cmd_right, beta_eq_cmd_left, beta_eq_cmd_right, beta_left,
                       beta_right, dbeta_left, dbeta_right)
        energies = self._state[STATE_STEP_ENERGIES:STATE_TIME].tolist()
        return energies[:N_ENERGIES], energies[N_ENERGIES:]

    def step_outputs(self, out: np.ndarray, h: float, *knee_inputs: float) -> np.ndarray:
        """:meth:`step_knees` (the same arguments after ``out``), writing the
        :data:`STEP_OUTPUTS` of the left then the right knee into the float vector ``out``
        (a step and its outputs in one kernel call); returns ``out``."""
        _advance_knees_with_outputs(self._constants, self._state, h, self._substeps(h),
                                    *knee_inputs, out)
        return out

    def _substeps(self, h: float) -> int:
        """The number of RK4 sub-steps of a step h: ceil(h / substep)."""
        if not h > 0.0:
            raise ValueError(f"step size must be > 0 s, got {h!r}")
        return max(1, math.ceil(h / self.params.substep - 1e-9))
