"""S-SLIP hybrid model (paper Sec. II): simulator, energies and the plant's outputs.

Legs are physical (0 left, 1 right); the roles "stance"/"trailing" (leg 1 of eqs. 17–19) and
"leading" (leg 2) are derived from the phase. The knee stiffness of each physical leg,
ζ_i = ζ0 + u_i (Sec. III), is an input held constant between calls of :meth:`advance`, and so
is the angle of attack for the next touch-down, latched at each lift-off when the swing leg
starts (and at construction).
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np

from . import sslip_kernel as k
from .codes import LEFT, LEGS, RIGHT
from .component import one_of
from .params import TOLERANCE_RANGES, VLO_START_RANGES, SslipParams, check_alpha0, check_finite, check_positive

HALF_PI = 0.5 * math.pi
# Valid ranges of the simulator's settings: the DOP853 tolerances and the start's stance leg
SOLVER_RANGES = TOLERANCE_RANGES
STANCE_LEG_RANGE = one_of(LEFT, RIGHT, labels=LEGS)
_RUNNING_PHASES = (k.PHASE_SS, k.PHASE_DS)


ENERGY_NAMES = ("E_kin", "E_grav", "E_spring", "E_total")
INDICATOR_NAMES = ("ev_touchdown", "ev_liftoff", "ev_vlo")
_OUTPUT_INDEX = {name: i for i, name in enumerate(k.OUTPUT_NAMES)}
_OUTPUT_TYPES = {"phase": int, "stance_leg": int, "leading_leg": int, "outcome": int,
                 "steps": int, "contact_left": bool, "contact_right": bool}


@dataclass(frozen=True)
class Event:
    time: float
    kind: str          # one of sslip_kernel.EVENT_NAMES
    state: tuple       # (x, y, vx, vy) right after the event

    @property
    def is_failure(self) -> bool:
        return self.kind not in ("touchdown", "liftoff", "vlo")


class SslipSimulator:
    """The S-SLIP hybrid system integrated with exact internal event location.

    Start: single support on ``stance_leg`` with the foot at ``c_stance`` (default: under the
    hip, i.e. at VLO). ``rtol``/``atol`` are the DOP853 tolerances.
    """

    EVENT_BUFFER = 64

    def __init__(self, params: SslipParams, y0: float, vx0: float, vy0: float, alpha0: float,
                 x0: float = 0.0, t0: float = 0.0, stance_leg: int = LEFT,
                 c_stance: float | None = None, zeta: tuple[float, float] | None = None,
                 rtol: float = 1e-10, atol: float = 1e-12):
        self.params = params
        self.P = params.kernel_array(SOLVER_RANGES["rtol"].check("rtol", rtol),
                                     SOLVER_RANGES["atol"].check("atol", atol))
        STANCE_LEG_RANGE.check("stance_leg", stance_leg)
        alpha0 = check_alpha0(alpha0)
        hs = np.zeros(k.HS_SIZE)
        hs[k.H_T] = check_finite("t0", t0)
        hs[k.H_X], hs[k.H_Y], hs[k.H_VX], hs[k.H_VY] = (
            VLO_START_RANGES[name].check(name, value)
            for name, value in (("x0", x0), ("y0", y0), ("vx0", vx0), ("vy0", vy0)))
        hs[k.H_PHASE] = k.PHASE_SS
        hs[k.H_STANCE] = stance_leg
        hs[k.H_C1] = hs[k.H_X] if c_stance is None else check_finite("c_stance", c_stance)
        hs[k.H_C2] = hs[k.H_G2] = math.nan
        hs[k.H_C_LIFTED] = hs[k.H_G_LIFTED] = math.nan
        hs[k.H_ALPHA] = hs[k.H_ALPHA_NEXT] = alpha0
        hs[k.H_STEP] = 1e-3
        self.hs = hs
        self._check_start()
        self.set_knee_stiffness(*(zeta or (params.zeta0, params.zeta0)))
        self._ev_t = np.empty(self.EVENT_BUFFER)
        self._ev_code = np.empty(self.EVENT_BUFFER, dtype=np.int64)
        self._ev_state = np.empty((self.EVENT_BUFFER, 4))
        self._out = np.empty(k.N_OUTPUTS)

    def _check_start(self):
        L1 = self.leg_length(0)
        if not 0.0 < self.y <= self.params.L0 or L1 > self.params.L0:
            raise ValueError(
                f"initial state is not in single support: need 0 < y0 and stance leg length "
                f"<= L0 = {self.params.L0:.6g} m, got y0 = {self.y:.6g} m, L = {L1:.6g} m")

    # --- inputs -------------------------------------------------------------------------
    def set_knee_stiffness(self, zeta_left: float, zeta_right: float):
        """Actual knee stiffness per physical leg, ζ_i = ζ0 + u_i > 0 (Sec. III)."""
        self.hs[k.H_ZETA_L] = check_positive("zeta_left", zeta_left)
        self.hs[k.H_ZETA_R] = check_positive("zeta_right", zeta_right)

    def set_alpha0_next(self, alpha0: float):
        """Angle of attack for the touch-down after the next lift-off (latched there)."""
        self.hs[k.H_ALPHA_NEXT] = check_alpha0(alpha0)

    def set_inputs(self, zeta_left: float, zeta_right: float, alpha0_next: float):
        """All inputs at once (a co-simulation step): knee stiffness ζ_i > 0 (Sec. III) and
        the next angle of attack in (0, π/2); the checks of the single setters, in floats."""
        if zeta_left > 0.0 and zeta_right > 0.0 and 0.0 < alpha0_next < HALF_PI and \
                zeta_left < math.inf and zeta_right < math.inf:
            hs = self.hs
            hs[k.H_ZETA_L], hs[k.H_ZETA_R], hs[k.H_ALPHA_NEXT] = zeta_left, zeta_right, alpha0_next
            return
        self.set_knee_stiffness(zeta_left, zeta_right)   # raises, naming the bad input
        self.set_alpha0_next(alpha0_next)

    def push(self, impulse: float):
        """A horizontal impulse (N s, forward positive) on the hip, now: ẋ jumps by
        impulse / m, the position does not. A push that stops or reverses the hip ends the
        motion as "backwards" (the kernel watches ẋ through zero only while it is smooth)."""
        self.hs[k.H_VX] += check_finite("impulse", impulse) / self.params.m
        if self.running and not self.hs[k.H_VX] > 0.0:
            k.fail(self.hs, k.EV_BACKWARDS)

    def set_ground(self, height: float) -> list[Event]:
        """The ground ahead is at ``height`` (m) from now on: every later touch-down lands on
        it, the feet on the ground stay where they are (a step up or down before the next
        foothold; ``plant.sslip_kernel.set_ground``). Returns the touch-down (or its failure)
        it causes at once, as an Event list like :meth:`advance`'s."""
        code = k.set_ground(self.hs, self.P, check_finite("height", height))
        if code == k.EV_NONE:
            return []
        return [Event(self.t, k.EVENT_NAMES[code], self.state_tuple())]

    # --- running ------------------------------------------------------------------------
    def advance(self, t_end: float, stop_after_vlo: bool = False,
                stop_at_event: bool = False) -> list[Event]:
        """Integrate to t_end; with ``stop_after_vlo`` only to the end of the step (next VLO
        after a lift-off), with ``stop_at_event`` only to the first event."""
        mode = k.STOP_AFTER_STEP if stop_after_vlo else (
            k.STOP_AT_EVENT if stop_at_event else k.RUN_TO_END)
        events = []
        while True:
            n = k.advance(self.hs, self.P, float(t_end), mode, self._ev_t, self._ev_code,
                          self._ev_state)
            if n:
                events.extend(self._event(i) for i in range(n))
            if n < self.EVENT_BUFFER or not self.running or (mode != k.RUN_TO_END and events):
                return events

    def _event(self, i) -> Event:
        return Event(float(self._ev_t[i]), k.EVENT_NAMES[self._ev_code[i]],
                     tuple(float(v) for v in self._ev_state[i]))

    def __deepcopy__(self, memo):
        """Copy only the mutable state; parameters and scratch buffers are shared."""
        twin = copy.copy(self)
        twin.hs = self.hs.copy()
        return twin

    def snapshot(self) -> np.ndarray:
        """Complete state (continuous, discrete, inputs, integrator step) as one array."""
        return self.hs.copy()

    def restore(self, snapshot: np.ndarray):
        self.hs[:] = snapshot

    # --- state --------------------------------------------------------------------------
    @property
    def t(self) -> float:
        return float(self.hs[k.H_T])

    @property
    def x(self) -> float:
        return float(self.hs[k.H_X])

    @property
    def y(self) -> float:
        return float(self.hs[k.H_Y])

    @property
    def vx(self) -> float:
        return float(self.hs[k.H_VX])

    @property
    def vy(self) -> float:
        return float(self.hs[k.H_VY])

    def state_tuple(self) -> tuple:
        return tuple(float(v) for v in self.hs[k.H_X:k.H_VY + 1])

    @property
    def phase(self) -> int:
        return int(self.hs[k.H_PHASE])

    @property
    def running(self) -> bool:
        return self.hs[k.H_PHASE] in _RUNNING_PHASES   # (a phase is a whole number)

    @property
    def outcome(self) -> str:
        return k.EVENT_NAMES[int(self.hs[k.H_OUTCOME])]

    @property
    def stance_leg(self) -> int:
        """Physical index of leg 1 (stance in SS, trailing in DS)."""
        return int(self.hs[k.H_STANCE])

    @property
    def leading_leg(self) -> int:
        return 1 - self.stance_leg if self.phase == k.PHASE_DS else -1

    @property
    def alpha0(self) -> float:
        return float(self.hs[k.H_ALPHA])

    @property
    def y_td(self) -> float:
        """Touch-down height: the ground ahead + L0 sin α0 of the latched angle of attack."""
        return self.ground_ahead + self.params.L0 * math.sin(self.alpha0)

    @property
    def liftoffs(self) -> int:
        return int(self.hs[k.H_LIFTOFFS])

    def loaded_feet(self) -> list[tuple[int, float]]:
        """(role index, foot position) of the legs in contact: leg 1, then leg 2 in DS."""
        feet = [(0, float(self.hs[k.H_C1]))]
        if self.phase == k.PHASE_DS:
            feet.append((1, float(self.hs[k.H_C2])))
        return feet if self.running else []

    def foot_positions(self) -> tuple[float, float]:
        """(c_left, c_right): foot of each physical leg on the ground, NaN in swing."""
        feet = [math.nan, math.nan]
        for role, c in self.loaded_feet():
            feet[self.physical_leg(role)] = c
        return feet[0], feet[1]

    def physical_leg(self, role: int) -> int:
        return self.stance_leg if role == 0 else 1 - self.stance_leg

    def ground(self, role: int) -> float:
        """Height of the ground under the foot of leg ``role`` (0: leg 1, 1: leg 2 in DS)."""
        return float(self.hs[k.H_G1] if role == 0 else self.hs[k.H_G2])

    @property
    def ground_ahead(self) -> float:
        """Height of the ground the next touch-down lands on."""
        return float(self.hs[k.H_GROUND])

    def _geometry(self, role: int):
        c = self.hs[k.H_C1] if role == 0 else self.hs[k.H_C2]
        dy = self.y - self.ground(role)
        return c, dy, k.leg_geometry(self.x, dy, c, self.params.lam1, self.params.lam2)

    def leg_length(self, role: int) -> float:
        return self._geometry(role)[2][0]

    def knee_angles(self) -> tuple[float, float]:
        """(β_left, β_right), eq. (4); a swing leg sits at its rest angle β0 (Sec. II-A)."""
        betas = [self.params.beta0, self.params.beta0]
        for role, _ in self.loaded_feet():
            betas[self.physical_leg(role)] = self._geometry(role)[2][1]
        return betas[0], betas[1]

    def knee_rates(self) -> tuple[float, float]:
        """(β̇_left, β̇_right) = ∂β/∂q · q̇ (eqs. 3–4); zero for a swing leg."""
        rates = [0.0, 0.0]
        lam = self.params.lam1 * self.params.lam2
        for role, _ in self.loaded_feet():
            c, dy, (_, _, sb) = self._geometry(role)
            rates[self.physical_leg(role)] = ((self.x - c) * self.vx + dy * self.vy) / (lam * max(sb, 1e-12))
        return rates[0], rates[1]

    def knee_stiffness(self) -> tuple[float, float]:
        return self.hs.item(k.H_ZETA_L), self.hs.item(k.H_ZETA_R)

    # --- outputs (DESIGN contract; plant.sslip_kernel.outputs) ---------------------------
    def output_array(self) -> np.ndarray:
        """Every plant output, in the order of ``plant.sslip_kernel.OUTPUT_NAMES``."""
        k.outputs(self.hs, self.P, self._out)
        return self._out

    def outputs(self) -> dict[str, float]:
        """Every plant output of the DESIGN contract (SI units), all finite: positions,
        velocities, feet, knee angles and rates (eq. 4), leg lengths (eq. 3), phase and
        roles, energies (Sec. II-B) and event indicators (``plant.sslip_kernel.outputs``)."""
        return {name: _OUTPUT_TYPES.get(name, float)(value)
                for name, value in zip(k.OUTPUT_NAMES, self.output_array())}

    def energies(self) -> dict[str, float]:
        """Kinetic K = ½ pᵀM⁻¹p, gravitational m g y, spring Σ ½ ζ_i (β0 − β_i)², total H."""
        values = self.output_array()
        return {name: float(values[_OUTPUT_INDEX[name]]) for name in ENERGY_NAMES}

    def event_indicators(self) -> dict[str, float]:
        """ev_touchdown, ev_liftoff, ev_vlo (see ``plant.sslip_kernel.outputs``)."""
        values = self.output_array()
        return {name: float(values[_OUTPUT_INDEX[name]]) for name in INDICATOR_NAMES}
