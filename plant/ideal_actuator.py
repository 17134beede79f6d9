"""Ideal knee actuator of the S-SLIP model (paper Sec. III).

Sec. III replaces each knee's constant stiffness by ζ_i = ζ0 + u_i with the control input
restricted to U_i = {u_i ∈ R | 0 < ζ0 + u_i < ∞}, so that the stiffness stays meaningful.
The ideal actuator realises the commanded stiffness ζ_cmd = ζ0 + u:

* the actual stiffness is the command clipped to [zeta_min, zeta_max] (by default
  [1 % of ζ0, ζ0 + 1000 N m/rad]; Sec. VII uses [0, ζ0 + 1000] for the biped); beyond the
  paper, ``gain`` scales the command first (gain · ζ_cmd, then clipped: a calibration error
  of the actuator that the controller does not know of; 1 by default);
* with ``tau = 0`` it follows the command instantly (direct feedthrough); with ``tau > 0``
  it follows through a first-order lag dζ/dt = (ζ_target − ζ)/tau, discretised exactly
  for a command held constant over the step, so the result does not depend on how a
  constant command is split into steps;
* the knee equilibrium angle β_eq is passed through in the same way (clipped by nothing).

Energy: the knee spring stores E_s = ½ ζ (β_eq − β)², eq. (14) with ζ0 → ζ. The actuator
puts energy into it at the rate P = ½ (β_eq − β)² dζ/dt + ζ (β_eq − β) dβ_eq/dt; the first
term is the stiffness-change power of the ideal actuator, the second vanishes for a fixed
equilibrium angle. A step change of ζ or β_eq (``tau = 0``) is an impulse of energy,
E = E_s(after) − E_s(before) at the knee angle of that instant, so the actuator reports the
energy of each step, ``energy``, and its mean power over the step, ``power``. Over a step
the knee angle is taken as β(t_k) + dβ(t_k)·s, from the plant's angle and rate at the
step start.

The state of both knees is one flat float64 array (layout ``STATE_*``), so a snapshot is a
copy of it. Arrays of shape (2,) hold the two knees in the order of
:data:`plant.codes.LEGS`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .component import NON_NEGATIVE, POSITIVE
from .params import PAPER_SSLIP, check_relative

# The stiffness range: ζ0 + u ≤ ζ0 + U_MAX (Sec. VII-B: u ∈ [−ζ0, 1000] N m/rad for the
# biped; the S-SLIP takes the same upper bound) and, for the S-SLIP, ζ ≥ 1 % of ζ0 (Sec. III
# asks only 0 < ζ0 + u).
U_MAX = 1000.0               # N m/rad
ZETA_MIN_FRACTION = 0.01
# Valid ranges of IdealActuatorParams (N m/rad, s); also zeta_min <= zeta_max.
IDEAL_ACTUATOR_RANGES = {"zeta0": POSITIVE, "zeta_min": NON_NEGATIVE, "zeta_max": NON_NEGATIVE,
                         "tau": NON_NEGATIVE, "gain": POSITIVE}


@dataclass(frozen=True)
class IdealActuatorParams:
    """Parameters of the ideal knee actuator, SI units; validated on construction. Defaults:
    the paper's S-SLIP (Sec. IV, ζ0 = 0.224 m g L0)."""

    zeta0: float = PAPER_SSLIP.zeta0
    zeta_min: float = ZETA_MIN_FRACTION * PAPER_SSLIP.zeta0
    zeta_max: float = PAPER_SSLIP.zeta0 + U_MAX
    tau: float = 0.0
    gain: float = 1.0

    def __post_init__(self):
        for name, valid in IDEAL_ACTUATOR_RANGES.items():
            valid.check(name, getattr(self, name))
        check_relative("zeta_min", self.zeta_min, 0.0, ("zeta_max", self.zeta_max))


def clip_stiffness(zeta_cmd: float, zeta_min: float, zeta_max: float,
                   gain: float = 1.0) -> float:
    """The stiffness one knee's actuator realises (Sec. III): gain · ζ_cmd clipped to
    [zeta_min, zeta_max]; the float form of :func:`clipped_stiffness`."""
    return min(max(gain * zeta_cmd, zeta_min), zeta_max)


def clipped_stiffness(zeta_cmd, zeta_min: float, zeta_max: float,
                      gain: float = 1.0) -> np.ndarray:
    """The stiffness the actuator can realise: gain · ζ_cmd clipped to [zeta_min, zeta_max]."""
    return np.clip(gain * np.asarray(zeta_cmd, dtype=float), zeta_min, zeta_max)


def spring_energy(zeta, beta_eq, beta):
    """Energy of the torsional knee spring, ½ ζ (β_eq − β)² (eq. (14) with ζ0 → ζ); of
    floats or arrays."""
    deflection = beta_eq - beta
    return 0.5 * zeta * (deflection * deflection)


def knee_pair(values) -> tuple[float, float]:
    """(left, right) floats of a per-knee argument: a pair, or one value for both knees."""
    if isinstance(values, np.ndarray):
        values = values.tolist()      # Python floats, cheaper than iterating the array
    try:
        left, right = values
    except (TypeError, ValueError):   # a scalar or a length-1 sequence
        left, right = np.broadcast_to(np.asarray(values, dtype=float), (2,))
    return float(left), float(right)


class StateView:
    """A named part of an actuator's flat state array ``_state``: read as a view into it
    (it follows the state as it advances), assigned in place."""

    def __init__(self, start: int, shape: tuple[int, ...], doc: str):
        self.start, self.stop, self.shape = start, start + math.prod(shape), shape
        self.__doc__ = doc

    def __get__(self, actuator, owner=None):
        if actuator is None:
            return self
        view = actuator._state[self.start:self.stop]
        return view if len(self.shape) == 1 else view.reshape(self.shape)

    def __set__(self, actuator, value):
        self.__get__(actuator)[...] = value


# The whole mutable state of both knees in one flat float64 array (IdealKneeActuator.snapshot
# is a copy of it), each quantity at [offset + knee].
STATE_ZETA = 0       # actual stiffness (N m/rad)
STATE_BETA_EQ = 2    # actual equilibrium angle (rad)
STATE_ENERGY = 4     # energy put into the spring over the last step (J)
STATE_POWER = 6      # its mean power over the last step (W)
STATE_SIZE = 8


class IdealKneeActuator:
    """Both knees' ideal actuators (paper Sec. III); the state is the actual stiffness and
    equilibrium angle, with the energy and mean power of the last step.

    ``zeta``, ``beta_eq``, ``energy`` and ``power`` are views into one flat float64 array
    (layout ``STATE_*``): they follow the state as it advances (copy to keep a value), and
    assigning to them writes the state. :meth:`snapshot` and :meth:`restore` save and put
    back the whole state. The initial state is the steady state of the initial commands.
    """

    zeta = StateView(STATE_ZETA, (2,), "Actual stiffness of each knee (N m/rad).")
    beta_eq = StateView(STATE_BETA_EQ, (2,), "Actual equilibrium angle of each knee (rad).")
    energy = StateView(STATE_ENERGY, (2,), "Energy put into each knee spring over the last "
                                           "step (J).")
    power = StateView(STATE_POWER, (2,), "Mean power put into each knee spring over the "
                                         "last step (W).")

    def __init__(self, params: IdealActuatorParams, zeta_cmd, beta_eq_cmd):
        self.params = params
        self._state = np.zeros(STATE_SIZE)
        self.zeta = clipped_stiffness(zeta_cmd, params.zeta_min, params.zeta_max, params.gain)
        self.beta_eq = beta_eq_cmd

    def __deepcopy__(self, memo):
        new = object.__new__(IdealKneeActuator)
        new.params, new._state = self.params, self._state.copy()
        memo[id(self)] = new
        return new

    def snapshot(self) -> np.ndarray:
        """A copy of the whole mutable state (flat float64 array, layout ``STATE_*``)."""
        return self._state.copy()

    def restore(self, snap: np.ndarray) -> None:
        """Put back a state from :meth:`snapshot` (copied: it can be restored again)."""
        if np.shape(snap) != (STATE_SIZE,):
            raise ValueError(f"an IdealKneeActuator snapshot has shape ({STATE_SIZE},), "
                             f"got {np.shape(snap)}")
        self._state[:] = snap

    def targets(self, zeta_cmd, beta_eq_cmd) -> tuple[np.ndarray, np.ndarray]:
        """Stiffness and equilibrium angle the actuator moves towards for these commands."""
        p = self.params
        return clipped_stiffness(zeta_cmd, p.zeta_min, p.zeta_max, p.gain), \
            np.array(beta_eq_cmd, dtype=float)

    def outputs(self, zeta_cmd, beta_eq_cmd) -> tuple[np.ndarray, np.ndarray]:
        """Actual stiffness and equilibrium angle now: the targets if ``tau = 0`` (direct
        feedthrough of the commands), else the lag state."""
        if self.params.tau == 0.0:
            return self.targets(zeta_cmd, beta_eq_cmd)
        return self.zeta.copy(), self.beta_eq.copy()

    def step(self, h: float, zeta_cmd, beta_eq_cmd, beta, dbeta) -> None:
        """Advance over [t, t + h] with commands held; record the energy put into the springs.

        ``beta`` and ``dbeta`` are the knee angles and rates at t. Each argument is a
        (left, right) pair or one value for both knees.
        """
        self.step_knees(h, *knee_pair(zeta_cmd), *knee_pair(beta_eq_cmd), *knee_pair(beta),
                        *knee_pair(dbeta))

    def step_knees(self, h: float, zeta_cmd_left: float, zeta_cmd_right: float,
                   beta_eq_cmd_left: float, beta_eq_cmd_right: float, beta_left: float,
                   beta_right: float, dbeta_left: float,
                   dbeta_right: float) -> tuple[float, float, float, float]:
        """:meth:`step` with every argument a float, per knee (what the KneeActuator component
        has; no conversion). Returns the step's (energy_left, energy_right, power_left,
        power_right), the new :attr:`energy` and :attr:`power` as floats."""
        if not h > 0.0:
            raise ValueError(f"step size must be > 0 s, got {h!r}")
        # zeta then beta_eq of both knees (layout STATE_*), as floats
        zeta_left, zeta_right, beta_eq_left, beta_eq_right = \
            self._state[STATE_ZETA:STATE_BETA_EQ + 2].tolist()
        params = self.params
        zeta_left, beta_eq_left, energy_left = _knee_step(
            params, h, zeta_cmd_left, beta_eq_cmd_left, beta_left, dbeta_left, zeta_left,
            beta_eq_left)
        zeta_right, beta_eq_right, energy_right = _knee_step(
            params, h, zeta_cmd_right, beta_eq_cmd_right, beta_right, dbeta_right, zeta_right,
            beta_eq_right)
        power_left, power_right = energy_left / h, energy_right / h
        self._state[:] = (zeta_left, zeta_right, beta_eq_left, beta_eq_right,
                          energy_left, energy_right, power_left, power_right)
        return energy_left, energy_right, power_left, power_right


def _knee_step(params: IdealActuatorParams, h: float, zeta_cmd: float, beta_eq_target: float,
               beta: float, dbeta: float, zeta_old: float,
               beta_eq_old: float) -> tuple[float, float, float]:
    """One knee over one step: its stiffness and equilibrium angle at the end (a jump to the
    targets if ``tau = 0``, else the exact first-order lag) and the energy put into its
    spring."""
    zeta_target = clip_stiffness(zeta_cmd, params.zeta_min, params.zeta_max, params.gain)
    if params.tau == 0.0:
        return zeta_target, beta_eq_target, _jump_energy(zeta_old, beta_eq_old, zeta_target,
                                                         beta_eq_target, beta)
    decay = math.exp(-h / params.tau)
    zeta_end = zeta_target + (zeta_old - zeta_target) * decay
    beta_eq_end = beta_eq_target + (beta_eq_old - beta_eq_target) * decay
    return zeta_end, beta_eq_end, _lag_energy(h, params.tau, zeta_old, beta_eq_old,
                                              zeta_target, beta_eq_target, zeta_end,
                                              beta_eq_end, beta, dbeta)


def _jump_energy(zeta_old, beta_eq_old, zeta_new, beta_eq_new, beta):
    """Energy impulse of an instantaneous change of stiffness and equilibrium angle."""
    return spring_energy(zeta_new, beta_eq_new, beta) - spring_energy(zeta_old, beta_eq_old, beta)


def _lag_energy(h, tau, zeta_old, beta_eq_old, zeta_target, beta_eq_target, zeta_end,
                beta_eq_end, beta, dbeta):
    """Energy the lagging actuator puts into the spring of one knee over one step, in
    closed form.

    With d = β_eq − β, the actuator power is dE_s/dt + ζ d dβ/dt; for the knee angle
    β(s) = β + dβ·s this integrates to ΔE_s + dβ ∫₀ʰ ζ(s) d(s) ds, where
    ζ(s) = ζ_t + A e^(−s/τ), d(s) = D + B e^(−s/τ) − dβ·s.
    """
    x = h / tau
    a = zeta_old - zeta_target
    b = beta_eq_old - beta_eq_target
    d = beta_eq_target - beta
    int_e = -tau * math.expm1(-x)                       # ∫ e^(−s/τ) ds
    int_e2 = -0.5 * tau * math.expm1(-2.0 * x)          # ∫ e^(−2s/τ) ds
    int_se = tau * tau * (-math.expm1(-x) - x * math.exp(-x))  # ∫ s e^(−s/τ) ds
    int_zeta_d = (zeta_target * d * h + (zeta_target * b + a * d) * int_e + a * b * int_e2
                  - zeta_target * dbeta * 0.5 * h * h - a * dbeta * int_se)
    delta_spring = (spring_energy(zeta_end, beta_eq_end, beta + dbeta * h)
                    - spring_energy(zeta_old, beta_eq_old, beta))
    return delta_spring + dbeta * int_zeta_d
