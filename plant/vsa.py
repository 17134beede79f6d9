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
from dataclasses import dataclass, fields

import numpy as np

from ._jit import njit
from .ideal_actuator import StateView, knee_pair
from .params import ParameterError

TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class VsaParam:
    """Metadata of one parameter: unit, description, valid range (text), check."""

    unit: str
    description: str


# name -> (unit, description); defaults and ranges are in VsaParams.
PARAMETER_INFO: dict[str, VsaParam] = {
    "K0": VsaParam("N.m/rad", "lever stiffness scale k_s r^2 (zeta = K0 ((L - p)/p)^2)"),
    "lever_length": VsaParam("m", "lever length L between output end and spring end"),
    "p_min": VsaParam("m", "pivot travel end (hard stop) on the stiff side, 0 < p_min < p_max"),
    "p_max": VsaParam("m", "pivot travel end (hard stop) on the soft side, p_max <= L"),
    "carriage_mass": VsaParam("kg", "mass of the pivot carriage"),
    "m1_kt": VsaParam("N.m/A", "motor 1 (pivot) torque constant"),
    "m1_R": VsaParam("Ohm", "motor 1 terminal resistance"),
    "m1_J": VsaParam("kg.m2", "motor 1 rotor inertia (gearbox inertia neglected)"),
    "m1_U": VsaParam("V", "motor 1 supply voltage"),
    "m1_i_max": VsaParam("A", "motor 1 amplifier current limit"),
    "m1_b": VsaParam("N.m.s/rad", "motor 1 viscous friction at the rotor"),
    "gear1_ratio": VsaParam("1", "gearbox ratio N1 between motor 1 and the spindle"),
    "spindle_lead": VsaParam("m", "spindle lead l (pivot travel per spindle turn)"),
    "eta1": VsaParam("1", "forward efficiency of gearbox + spindle of motor 1, (0, 1]"),
    "pivot_bandwidth": VsaParam("rad/s", "closed-loop bandwidth of the pivot position loop"),
    "m2_kt": VsaParam("N.m/A", "motor 2 (equilibrium) torque constant"),
    "m2_R": VsaParam("Ohm", "motor 2 terminal resistance"),
    "m2_J": VsaParam("kg.m2", "motor 2 rotor inertia (gearbox inertia neglected)"),
    "m2_U": VsaParam("V", "motor 2 supply voltage"),
    "m2_i_max": VsaParam("A", "motor 2 amplifier current limit"),
    "m2_b": VsaParam("N.m.s/rad", "motor 2 viscous friction at the rotor"),
    "gear2_ratio": VsaParam("1", "gearbox ratio N2 between motor 2 and the equilibrium shaft"),
    "eta2": VsaParam("1", "forward efficiency of the gearbox of motor 2, (0, 1]"),
    "output_inertia": VsaParam("kg.m2", "inertia of the lever/spring assembly moved by "
                                        "motor 2, at the equilibrium shaft"),
    "equilibrium_bandwidth": VsaParam("rad/s", "closed-loop bandwidth of the equilibrium "
                                               "position loop"),
    "omega_friction": VsaParam("rad/s", "motor speed of the tanh regularisation of the "
                                        "load-dependent gear friction"),
    "substep": VsaParam("s", "fixed internal RK4 sub-step, (0, 1e-3]"),
}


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
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in ("m1_b", "m2_b", "carriage_mass", "output_inertia"):
                _require(value >= 0.0, f.name, value, f"[0, inf) {PARAMETER_INFO[f.name].unit}")
            elif f.name not in ("p_min", "p_max", "eta1", "eta2", "substep"):
                _require(value > 0.0, f.name, value, f"(0, inf) {PARAMETER_INFO[f.name].unit}")
        _require(0.0 < self.p_max <= self.lever_length, "p_max", self.p_max,
                 f"(p_min, lever_length = {self.lever_length!r}] m")
        _require(0.0 < self.p_min < self.p_max, "p_min", self.p_min,
                 f"(0, p_max = {self.p_max!r}) m")
        _require(0.0 < self.eta1 <= 1.0, "eta1", self.eta1, "(0, 1]")
        _require(0.0 < self.eta2 <= 1.0, "eta2", self.eta2, "(0, 1]")
        _require(0.0 < self.substep <= 1e-3, "substep", self.substep, "(0, 0.001] s")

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


def _require(condition: bool, name: str, value: float, valid_range: str):
    """Raise a ParameterError naming the parameter and its valid range (NaN fails too)."""
    if not condition or not math.isfinite(value):
        raise ParameterError(f"parameter {name} = {value!r} is outside its valid range "
                             f"{valid_range}")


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
E_EL1, E_EL2, E_LOSS1, E_LOSS2, E_PORT1, E_PORT2, E_KNEE, E_STOP = range(8)
ENERGY_NAMES = ("el1", "el2", "loss1", "loss2", "port1", "port2", "knee", "stop")
N_ENERGIES = len(ENERGY_NAMES)
N_POWERS = 7  # accumulators integrated by RK4 (all but E_STOP)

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
    """Floats of the two drives used by :func:`_rhs`, in its fixed order."""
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


def _lever_constants(params: VsaParams) -> tuple:
    """(K0, L, p_min, p_max, M1): the lever map, its travel and the reflected pivot mass,
    used for the pivot set point and the hard stops."""
    return tuple(float(value) for value in (params.K0, params.lever_length, params.p_min,
                                            params.p_max, params.pivot_mass))


@njit(cache=True)
def _pivot_set_point(k0: float, length: float, p_min: float, p_max: float,
                     zeta_cmd: float) -> float:
    """:func:`pivot_for_stiffness` of one knee, on floats (the same arithmetic)."""
    p = length / (1.0 + math.sqrt(max(zeta_cmd, 0.0) / k0))
    return min(max(p, p_min), p_max)


@njit(cache=True)
def _current(i_cmd: float, omega: float, kt: float, r: float, u: float, i_max: float) -> float:
    """Amplifier current: the command limited to |i| ≤ i_max and |R i + k_t ω| ≤ U."""
    low = max(-i_max, (-u - kt * omega) / r)
    high = min(i_max, (u - kt * omega) / r)
    return min(max(i_cmd, low), high)


@njit(cache=True)
def _rhs(drive: tuple, p: float, v: float, q: float, w: float, p_star: float, q_star: float,
         beta: float, dbeta: float):
    """Derivatives of (p, p', β_eq, β_eq') and the seven powers at one instant."""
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
    i1 = _current((kp1 * (p_star - p) - kd1 * v - force_p) / (g1 * kt1), omega1,
                  kt1, r1, u1, imax1)
    load1 = force_p / g1
    fric1 = loss1 * abs(load1) * math.tanh(omega1 / w_s) + b1 * omega1
    domega1 = (kt1 * i1 - fric1 + load1) / j1
    # drive 2: equilibrium
    omega2 = n2 * w
    i2 = _current((kp2 * (q_star - q) - kd2 * w + tau_s) / (n2 * kt2), omega2,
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
              tau_s * dbeta)                        # from the spring to the knee
    return v, domega1 / g1, w, domega2 / n2, powers


@njit(cache=True)
def _advance_knee(drive: tuple, lever: tuple, state, knee: int, n: int, hs: float,
                  zeta_cmd: float, q_star: float, beta: float, dbeta: float):
    """Advance one knee's part of ``state`` (its vsaUT-II drives, Sec. V) over n RK4
    sub-steps of hs with the commands held: its step energies become those of these
    sub-steps, and are added to its cumulative energies."""
    k0, length, p_lo, p_hi, m1 = lever
    p_star = _pivot_set_point(k0, length, p_lo, p_hi, zeta_cmd)
    p = float(state[STATE_PIVOT + knee])
    v = float(state[STATE_PIVOT_RATE + knee])
    q = float(state[STATE_BETA_EQ + knee])
    w = float(state[STATE_BETA_EQ_RATE + knee])
    acc = [0.0] * N_ENERGIES
    for k in range(n):
        b0 = beta + dbeta * (k * hs)
        bm = beta + dbeta * ((k + 0.5) * hs)
        b1 = beta + dbeta * ((k + 1) * hs)
        d1 = _rhs(drive, p, v, q, w, p_star, q_star, b0, dbeta)
        h2 = 0.5 * hs
        d2 = _rhs(drive, p + h2 * d1[0], v + h2 * d1[1], q + h2 * d1[2], w + h2 * d1[3],
                  p_star, q_star, bm, dbeta)
        d3 = _rhs(drive, p + h2 * d2[0], v + h2 * d2[1], q + h2 * d2[2], w + h2 * d2[3],
                  p_star, q_star, bm, dbeta)
        d4 = _rhs(drive, p + hs * d3[0], v + hs * d3[1], q + hs * d3[2], w + hs * d3[3],
                  p_star, q_star, b1, dbeta)
        h6 = hs / 6.0
        p += h6 * (d1[0] + 2.0 * d2[0] + 2.0 * d3[0] + d4[0])
        v += h6 * (d1[1] + 2.0 * d2[1] + 2.0 * d3[1] + d4[1])
        q += h6 * (d1[2] + 2.0 * d2[2] + 2.0 * d3[2] + d4[2])
        w += h6 * (d1[3] + 2.0 * d2[3] + 2.0 * d3[3] + d4[3])
        for j in range(N_POWERS):
            acc[j] += h6 * (d1[4][j] + 2.0 * d2[4][j] + 2.0 * d3[4][j] + d4[4][j])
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
def _advance_knees(drive: tuple, lever: tuple, state, h: float, n: int,
                   zeta_cmd_left: float, zeta_cmd_right: float,
                   beta_eq_cmd_left: float, beta_eq_cmd_right: float,
                   beta_left: float, beta_right: float, dbeta_left: float, dbeta_right: float):
    """Advance both knees over one communication step h split into n equal sub-steps
    (``drive``: :func:`_drive_constants`, ``lever``: :func:`_lever_constants`)."""
    hs = h / n
    _advance_knee(drive, lever, state, 0, n, hs, zeta_cmd_left, beta_eq_cmd_left, beta_left,
                  dbeta_left)
    _advance_knee(drive, lever, state, 1, n, hs, zeta_cmd_right, beta_eq_cmd_right, beta_right,
                  dbeta_right)
    state[STATE_TIME] += h


# ---------------------------------------------------------------------- model
class VsaKneeActuator:
    """vsaUT-II actuators of both knees (paper Sec. V; model in docs/vsa.md).

    State per knee: pivot position ``p`` (m) and rate ``dp`` (m/s), equilibrium angle
    ``beta_eq`` (rad) and rate ``dbeta_eq`` (rad/s), and the cumulative energies
    ``energies`` (J, shape (2, 8), columns :data:`ENERGY_NAMES`); ``step_energies`` are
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
        self._drive = _drive_constants(params)
        self._lever = _lever_constants(params)
        self._state = np.zeros(STATE_SIZE)
        self.p = pivot_for_stiffness(params, np.broadcast_to(zeta_cmd, (2,)))
        self.beta_eq = np.broadcast_to(np.asarray(beta_eq_cmd, dtype=float), (2,))

    def __deepcopy__(self, memo):
        new = object.__new__(VsaKneeActuator)
        new.params, new._drive, new._lever = self.params, self._drive, self._lever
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
        if not h > 0.0:
            raise ValueError(f"step size must be > 0 s, got {h!r}")
        h = float(h)
        n = max(1, math.ceil(h / self.params.substep - 1e-9))
        _advance_knees(self._drive, self._lever, self._state, h, n, *knee_pair(zeta_cmd),
                       *knee_pair(beta_eq_cmd), *knee_pair(beta), *knee_pair(dbeta))
