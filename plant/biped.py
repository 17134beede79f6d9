"""Four-link biped plant (paper Sec. V): simulator, inputs, outputs, energies, event indicators.

Physics in :mod:`plant.biped_model` (EOM), :mod:`plant.contact` (Hunt–Crossley feet,
stick-spring friction) and :mod:`plant.dc_motor` (hip drive). The contact is compliant, so
touch-down and lift-off need no discrete state change: the ODE is one system, integrated by
:mod:`plant.dop853` with a step landing on every touch-down and lift-off, and the phase,
stance and leading leg are functions of the state. Inputs (knee stiffness and equilibrium
from the knee actuator, hip torque command) are held constant between calls of
:meth:`BipedSimulator.advance`. See docs/biped.md.
"""
from __future__ import annotations

import copy
import math

import numpy as np
from scipy.integrate import DOP853

from . import biped_model as bm
from .codes import PHASE_DS, PHASE_FALLEN, PHASE_FLIGHT, PHASE_SS
from .ideal_actuator import U_MAX
from ._jit import njit
from .biped_model import (
    D_ECONTACT,
    D_EGRAV,
    D_EKIN,
    D_ESPRING,
    D_FN,
    D_FT,
    D_GAP,
    D_I_HIP,
    D_P_ELEC,
    D_SIZE,
    D_STICK,
    D_TAU_HIP,
    D_TKNEE,
    D_V_HIP,
    D_XF,
    D_YF,
    H_EVENT,
    H_S,
    H_STEP,
    H_STEP_LATER,
    H_T,
    H_U,
    HS_SIZE,
    IBE,
    ITH,
    IX,
    IY,
    LEFT,
    NQ,
    NS,
    NU,
    P_YFALL,
    RIGHT,
    U_BEQ,
    U_TAU,
    U_ZETA,
    BipedParams,
    leg_length,
)
from .dop853 import MAX_STEPS_PER_CALL, integrate, rhs_workspace, workspace
from .component import NON_NEGATIVE, POSITIVE, ComponentError
from .params import TOLERANCE_RANGES, ParameterError, check_finite, check_relative

# "DOP853": the compiled integrator of plant/dop853.py; "scipy-DOP853": scipy's solver
# stepped directly (no contact-change location), the reference it is checked against
METHODS = ("DOP853", "scipy-DOP853")
# Valid ranges of the simulator's settings and of the standing start (feet_apart is also
# below twice the leg length, checked by standing_state)
SOLVER_RANGES = {**TOLERANCE_RANGES, "max_step": POSITIVE}
STANDING_RANGES = {"feet_apart": NON_NEGATIVE, "drop": NON_NEGATIVE}

# --- outputs -----------------------------------------------------------------------------
# (name, kind, per leg): a per-leg entry is two outputs, name_left then name_right
_OUTPUT_SPEC = (
    ("x", "real", False), ("y", "real", False), ("vx", "real", False), ("vy", "real", False),
    ("theta", "real", True), ("beta", "real", True), ("dtheta", "real", True),
    ("dbeta", "real", True), ("hip_angle", "real", False), ("dhip_angle", "real", False),
    ("alpha", "real", True), ("L", "real", True), ("c", "real", True),
    ("foot_y", "real", True), ("contact", "boolean", True), ("Fn", "real", True),
    ("Ft", "real", True), ("stick", "boolean", True), ("phase", "integer", False),
    ("stance_leg", "integer", False), ("leading_leg", "integer", False),
    ("E_kin", "real", False), ("E_grav", "real", False), ("E_spring", "real", False),
    ("E_contact", "real", False), ("E_total", "real", False), ("hip_torque", "real", False),
    ("hip_power", "real", False), ("hip_current", "real", False),
    ("hip_voltage", "real", False), ("hip_power_elec", "real", False),
    ("knee_torque", "real", True), ("zeta", "real", True), ("beta_eq", "real", True),
    ("hip_torque_cmd", "real", False), ("ev_touchdown", "real", False),
    ("ev_liftoff", "real", False), ("event_time", "real", False), ("ground", "real", True),
    ("ev_vlo", "real", False),
)
OUTPUTS = tuple((f"{name}_{side}" if per_leg else name, kind)
                for name, kind, per_leg in _OUTPUT_SPEC
                for side in (("left", "right") if per_leg else ("",)))
_FIRST = np.cumsum([0] + [2 if per_leg else 1 for *_, per_leg in _OUTPUT_SPEC]).tolist()
# index in OUTPUTS of each spec entry (of its _left output for a per-leg one), in spec order
(O_X, O_Y, O_VX, O_VY, O_THETA, O_BETA, O_DTHETA, O_DBETA, O_HIP_ANGLE, O_DHIP_ANGLE,
 O_ALPHA, O_L, O_C, O_FOOT_Y, O_CONTACT, O_FN, O_FT, O_STICK, O_PHASE, O_STANCE, O_LEADING,
 O_E_KIN, O_E_GRAV, O_E_SPRING, O_E_CONTACT, O_E_TOTAL, O_HIP_TORQUE, O_HIP_POWER,
 O_HIP_CURRENT, O_HIP_VOLTAGE, O_HIP_POWER_ELEC, O_KNEE_TORQUE, O_ZETA, O_BETA_EQ,
 O_HIP_TORQUE_CMD, O_EV_TOUCHDOWN, O_EV_LIFTOFF, O_EVENT_TIME, O_GROUND, O_EV_VLO) = _FIRST[:-1]
N_OUTPUTS = len(OUTPUTS)
_NAMES = tuple(name for name, _ in OUTPUTS)
_BOOLEANS = tuple(name for name, kind in OUTPUTS if kind == "boolean")
_INTEGERS = tuple(name for name, kind in OUTPUTS if kind == "integer")

TWO_PI = 2.0 * math.pi
# the inputs in hs: zeta_left, zeta_right, beta_eq_left, beta_eq_right, hip torque (U_*)
_INPUTS = slice(H_U, H_U + NU)
assert (U_ZETA, U_BEQ, U_TAU, NU) == (0, 2, 4, 5)


@njit(cache=True)
def fill_outputs(hs, P, out, work):
    """All outputs at the state and inputs in hs, in the order of OUTPUTS (booleans 0/1);
    ``work``: plant.dop853.workspace().

    Roles (functions of the state): phase 4 (fallen) below y_fall, else 2 with both feet
    in contact (contact function <= 0), 1 with one, 3 with none; stance leg the loaded foot in SS, the rear foot in DS,
    the lower one otherwise; leading leg the front foot in DS, −1 otherwise. Touch-down and
    lift-off indicator: the larger of the feet's contact functions (plant.contact.contact_gap),
    negative exactly in double support. VLO indicator: x − c of the front loaded foot (of
    the stance foot in flight); it rises continuously through 0 only where the hip passes
    over its stance foot, falls (a jump) at every touch-down ahead, and jumps up where a
    leading foot bounces off or a foot scuffs ahead of the hip (far from 0 after the jump).
    """
    s = hs[H_S:H_U]
    u = hs[H_U:H_U + NU]
    ds, D, M, Q = rhs_workspace(work)
    bm.evaluate(s, P, u, ds, D, M, Q)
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
        out[O_GROUND + i] = bm.ground_height(xf, P)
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
    if y - bm.ground_height(x, P) < P[P_YFALL]:     # the hip's height above its ground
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
    else:   # the foot nearer its ground
        stance = LEFT if (D[D_YF] - bm.ground_height(D[D_XF], P)
                          <= D[D_YF + 1] - bm.ground_height(D[D_XF + 1], P)) else RIGHT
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
    front = 1 - stance if phase == PHASE_DS else stance
    out[O_EV_VLO] = x - D[D_XF + front]


@njit(cache=True)
def integrate_with_outputs(hs, P, t_end, rtol, atol, max_step, work, out):
    """:func:`plant.dop853.integrate`, then :func:`fill_outputs` at the time reached: a
    step and its outputs in one kernel call."""
    reached = integrate(hs, P, t_end, rtol, atol, max_step, work)
    fill_outputs(hs, P, out, work)
    return reached


def standing_state(params: BipedParams, feet_apart: float = 0.3, drop: float = 0.0,
                   beta: float | None = None, x: float = 0.0) -> np.ndarray:
    """State (q, q̇, z) of the robot at rest with both knees at ``beta`` (default β0), the
    right foot ``feet_apart``/2 in front of and the left foot as far behind the hip at x,
    the feet ``drop`` above the ground (0: touching it). Returns an array of size 14."""
    d = float(STANDING_RANGES["feet_apart"].check("feet_apart", feet_apart))
    drop = float(STANDING_RANGES["drop"].check("drop", drop))
    beta = params.beta0 if beta is None else check_relative(
        "beta", beta, ("beta_min", params.beta_min), ("beta_max", params.beta_max))
    lam1, lam2 = params.lam1, params.lam2
    L = leg_length(beta, lam1, lam2)
    check_relative("feet_apart", feet_apart, 0.0, ("2 L(beta)", 2.0 * L), open_high=True)
    h = math.sqrt(L * L - 0.25 * d * d)
    # angle between thigh and virtual leg at the hip (knee in front of the hip-foot line)
    gamma = math.acos(max(-1.0, min(1.0, (lam1 * lam1 + L * L - lam2 * lam2) / (2 * lam1 * L))))
    s = np.zeros(bm.NS)
    s[bm.IX] = check_finite("x", x)
    s[bm.IY] = h + drop
    for i, sign in ((LEFT, -1.0), (RIGHT, 1.0)):
        psi = math.atan2(sign * 0.5 * d, h)      # virtual leg from the downward vertical
        s[bm.ITH + i] = psi + gamma
        s[bm.IBE + i] = beta
    return s


class BipedSimulator:
    """The biped's ODE, integrated between input changes.

    ``state``: array (q, q̇, z_l, z_r) of size 14 (see :func:`standing_state`);
    inputs start at ζ = ζ0, β_eq = β0 and zero hip torque unless given.
    ``method`` "DOP853" (the compiled integrator of :mod:`plant.dop853`, which lands a step on
    every touch-down and lift-off) or "scipy-DOP853" (scipy's solver, the reference);
    ``rtol``/``atol`` its tolerances, ``max_step`` its largest step. The step size reached is
    carried over from one :meth:`advance` to the next, so the result depends on the call
    boundaries only through the restart at each of them, at the tolerance level.

    The whole state — time, state, inputs, step size, last event time (layout ``H_*`` of
    :mod:`plant.biped_model`) — is the float64 array ``hs``; change it only through the
    methods (they drop the cached outputs).
    """

    def __init__(self, params: BipedParams, state, t0: float = 0.0,
                 zeta: tuple[float, float] | None = None,
                 beta_eq: tuple[float, float] | None = None, hip_torque: float = 0.0,
                 method: str = "DOP853", rtol: float = 1e-8, atol: float = 1e-9,
                 max_step: float = 2e-3):
        if not isinstance(params, BipedParams):
            raise ParameterError("params must be a BipedParams")
        self.params = params
        self.P = params.kernel_array()
        if method not in METHODS:
            raise ParameterError(f"method must be one of {list(METHODS)}, got {method!r}")
        self.method = method
        self.rtol, self.atol, self.max_step = (
            float(SOLVER_RANGES[name].check(name, value))
            for name, value in (("rtol", rtol), ("atol", atol), ("max_step", max_step)))
        state = np.asarray(state, dtype=np.float64)
        if state.shape != (NS,):
            raise ParameterError(f"state must have {NS} entries (q, dq, z_l, z_r), got "
                                 f"shape {state.shape}")
        if not np.all(np.isfinite(state)):
            raise ParameterError("state must be finite")
        self.hs = np.zeros(HS_SIZE)
        self.hs[H_T] = check_finite("t0", t0)
        self.hs[H_S:H_U] = state
        if params.pin_hip:
            self.hs[H_S + NQ + IX] = self.hs[H_S + NQ + IY] = 0.0
        self.hs[H_STEP] = self.hs[H_STEP_LATER] = 1e-4
        self.hs[H_EVENT] = math.nan
        self._work = workspace()
        self._outputs = None
        z = zeta or (params.zeta0, params.zeta0)
        b = beta_eq or (params.beta0, params.beta0)
        self.set_knee(z[0], z[1], b[0], b[1])
        self.set_hip_torque(hip_torque)

    @classmethod
    def standing(cls, params: BipedParams | None = None, feet_apart: float = 0.3,
                 drop: float = 0.0, **kw) -> "BipedSimulator":
        params = params or BipedParams()
        return cls(params, standing_state(params, feet_apart, drop), **kw)

    # --- inputs -------------------------------------------------------------------------
    def set_knee(self, zeta_left: float, zeta_right: float, beta_eq_left: float,
                 beta_eq_right: float):
        """Actual knee stiffness (N m/rad, in [0, ζ0 + 1000]) and equilibrium angle (rad)
        of each knee, as the knee actuator realises them; held until the next call."""
        hi = self.params.zeta0 + U_MAX   # Sec. VII-B: ζ ∈ [0, ζ0 + 1000] N m/rad
        for name, v in (("zeta_left", zeta_left), ("zeta_right", zeta_right)):
            v = check_finite(name, v)
            if not 0.0 <= v <= hi:
                raise ParameterError(f"{name} must lie in [0, {hi:g}] N m/rad, got {v!r}")
        for name, v in (("beta_eq_left", beta_eq_left), ("beta_eq_right", beta_eq_right)):
            v = check_finite(name, v)
            if not 0.0 < v < 2.0 * math.pi:
                raise ParameterError(f"{name} must lie in (0, 2 pi) rad, got {v!r}")
        self.hs[H_U + U_ZETA:H_U + U_ZETA + 2] = (zeta_left, zeta_right)
        self.hs[H_U + U_BEQ:H_U + U_BEQ + 2] = (beta_eq_left, beta_eq_right)
        self._outputs = None

    def set_inputs(self, zeta_left: float, zeta_right: float, beta_eq_left: float,
                   beta_eq_right: float, hip_torque_cmd: float):
        """All inputs at once (a co-simulation step), with the checks of :meth:`set_knee`
        and :meth:`set_hip_torque` done on floats; unchanged inputs keep the cached
        outputs."""
        hi = self.params.zeta0 + U_MAX
        if (0.0 <= zeta_left <= hi and 0.0 <= zeta_right <= hi and 0.0 < beta_eq_left < TWO_PI
                and 0.0 < beta_eq_right < TWO_PI and -math.inf < hip_torque_cmd < math.inf):
            values = [zeta_left, zeta_right, beta_eq_left, beta_eq_right, hip_torque_cmd]
            if values != self.hs[_INPUTS].tolist():
                self.hs[_INPUTS] = values
                self._outputs = None
            return
        self.set_knee(zeta_left, zeta_right, beta_eq_left, beta_eq_right)  # raises, naming it
        self.set_hip_torque(hip_torque_cmd)

    def set_hip_torque(self, cmd: float):
        """Hip torque command (N m at the joint, on θ_r − θ_l); the motor may limit it."""
        self.hs[H_U + U_TAU] = check_finite("hip_torque_cmd", cmd)
        self._outputs = None

    # --- running ------------------------------------------------------------------------
    def advance(self, t_end: float):
        """Integrate from the current time to ``t_end`` with the held inputs."""
        t_end = check_finite("t_end", t_end)
        t0 = self.hs[H_T]
        if t_end < t0:
            raise ParameterError(f"t_end must be >= the current time {t0!r}, got {t_end!r}")
        self._outputs = None
        if self.method == "scipy-DOP853":
            self._advance_scipy(t_end)
            return
        out = np.empty(N_OUTPUTS)
        reached = integrate_with_outputs(self.hs, self.P, t_end, self.rtol, self.atol,
                                         self.max_step, self._work, out)
        out.flags.writeable = False
        self._outputs = out
        if reached < t_end:
            raise ComponentError(f"biped integration stalled at t = {reached!r} s: the step "
                                 f"size fell below 10 ulp of t, or more than "
                                 f"{MAX_STEPS_PER_CALL} steps were needed to reach "
                                 f"{t_end!r} s (a model too stiff to follow: check the "
                                 f"contact, gravity and inertia parameters)")

    def _advance_scipy(self, t_end: float):
        self.hs[H_EVENT] = math.nan
        t0 = self.hs[H_T]
        if t_end == t0:
            return
        u = self.hs[H_U:H_U + NU].copy()
        ds, D, M, Q = rhs_workspace(self._work)

        def fun(t, s):
            bm.evaluate(s, self.P, u, ds, D, M, Q)
            return ds.copy()

        solver = DOP853(fun, t0, self.hs[H_S:H_U].copy(), t_end, rtol=self.rtol,
                        atol=self.atol, max_step=self.max_step,
                        first_step=min(self.hs[H_STEP], t_end - t0))
        h_next = self.hs[H_STEP]
        while solver.status == "running":
            h_before = solver.h_abs
            msg = solver.step()
            if solver.status == "failed":
                raise ComponentError(f"biped integration failed at t = {solver.t!r}: {msg}")
            # the last step was clipped to t_end: keep the unclipped size
            h_next = solver.h_abs if solver.t < t_end else max(h_before, solver.h_abs)
        self.hs[H_S:H_U] = solver.y
        self.hs[H_T] = t_end
        self.hs[H_STEP] = min(h_next, self.max_step)

    def __deepcopy__(self, memo):
        twin = copy.copy(self)
        twin.hs = self.hs.copy()
        twin._work = workspace()
        return twin

    def push(self, impulse: float):
        """A horizontal impulse (N s, forward positive) on the hip, now: the equations of
        motion of Sec. V, M(q) q̈ = Q, integrated over the impulse give a jump of q̇ by
        M(q)⁻¹ e_x · impulse (the hip's position is q[IX], so e_x is the impulse's
        generalised direction); q does not move. The contact is compliant, so the ground takes
        no impulse of its own."""
        impulse = check_finite("impulse", impulse)
        if self.params.pin_hip:
            raise ParameterError("a push needs a free hip (pin_hip is set)")
        q = self.hs[H_S:H_S + NS]
        force = np.zeros(NQ)
        force[IX] = impulse
        self.hs[H_S + NQ:H_S + 2 * NQ] += np.linalg.solve(bm.mass_matrix(q, self.P), force)
        self._outputs = None

    def snapshot(self) -> np.ndarray:
        """Complete state (time, q, q̇, friction anchors, inputs, step size, last event
        time) as one array."""
        return self.hs.copy()

    def restore(self, snapshot: np.ndarray):
        snapshot = np.asarray(snapshot, dtype=np.float64)
        if snapshot.shape != self.hs.shape:
            raise ParameterError(f"snapshot must have shape {self.hs.shape}, got {snapshot.shape}")
        self.hs[:] = snapshot
        self._outputs = None

    # --- state --------------------------------------------------------------------------
    @property
    def t(self) -> float:
        return float(self.hs[H_T])

    @property
    def last_event_time(self) -> float:
        """Time of the last touch-down or lift-off the latest :meth:`advance` landed a step
        on (NaN if it met none; always NaN with "scipy-DOP853")."""
        return float(self.hs[H_EVENT])

    @property
    def state(self) -> np.ndarray:
        return self.hs[H_S:H_U].copy()

    @property
    def q(self) -> np.ndarray:
        return self.hs[H_S:H_S + NQ].copy()

    @property
    def dq(self) -> np.ndarray:
        return self.hs[H_S + NQ:H_S + 2 * NQ].copy()

    def derivatives(self) -> tuple[np.ndarray, np.ndarray]:
        """(ds/dt, diagnostics) at the current state and inputs."""
        ds = np.empty(NS)
        D = np.empty(D_SIZE)
        bm.evaluate(self.hs[H_S:H_U].copy(), self.P, self.hs[H_U:H_U + NU].copy(), ds, D,
                    np.empty((NQ, NQ)), np.empty(NQ))
        return ds, D

    def mass_matrix(self) -> np.ndarray:
        return bm.mass_matrix(self.hs[H_S:H_U].copy(), self.P)

    # --- outputs ------------------------------------------------------------------------
    def output_array(self) -> np.ndarray:
        """All outputs (SI units) in the order of :data:`OUTPUTS`, booleans as 0/1; read-only,
        computed once per state and inputs."""
        if self._outputs is None:
            out = np.empty(N_OUTPUTS)
            fill_outputs(self.hs, self.P, out, self._work)
            out.flags.writeable = False
            self._outputs = out
        return self._outputs

    def outputs(self) -> dict:
        """:meth:`output_array` as a dict name -> float, bool or int; see docs/biped.md."""
        out = dict(zip(_NAMES, self.output_array().tolist()))
        for name in _BOOLEANS:
            out[name] = out[name] != 0.0
        for name in _INTEGERS:
            out[name] = int(out[name])
        return out
