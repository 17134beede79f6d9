"""Controller of the four-link biped (paper Sec. VI, Fig. 9): phase logic, step
parametrisation ρ (21), minimum-jerk hip swing (22), swing-leg retraction (23) and the
S-SLIP knee-stiffness law (Sec. III, eqs. 16–20) on the stance knee(s): the S-SLIP
controller's kernel (``controller.stiffness_law.law_inputs_on_reference``), one call per
sample; the phase logic and the hip stay Python.

Sampled data: :meth:`BipedController.update` is called once per communication point with
the plant's outputs (names as in docs/biped.md, see ``INPUT_NAMES``) and returns the knee
stiffness/equilibrium commands per physical knee and the hip-torque command, held until
the next point. The controller's fields are immutable values (frozen parameters and reference,
numbers), so ``copy.copy`` is a complete copy (``controller.plain_state``).

Conventions (plant: docs/biped.md):

* α_i (``alpha_left/right``) is the virtual-leg angle of attack atan2(y − y_F, x_F − x):
  < 90° with the foot ahead of the hip, growing as the hip passes over a stance foot.
* The paper's hip angle θ_td = α0 − α_td is the swing minus the stance virtual leg in the
  α convention. Our legs are measured from the downward vertical, positive forward
  (ψ = 90° − α), so in "swing minus stance" form the touch-down target is
  θ_rel,td = ψ_sw − ψ_st = α_td − α0 = +28.3° (swing leg ahead). The plant's
  ``hip_angle`` is θ_r − θ_l (upper legs): θ_rel = σ·hip_angle with σ = +1 when the right
  leg swings, −1 when the left one swings. With both knees at the same angle the upper-leg
  difference equals the virtual-leg difference (the thigh–virtual-leg offset γ(β)
  cancels); at touch-down the swing knee is at β0 and the stance knee somewhat flexed, the
  residual is γ(β_st) − γ(β0) (≈ 1–2°), left uncorrected as in the paper.
* Phase from the contact sensors only (not the plant's ``phase``): SS, DS (the trailing leg
  is the one that was in stance), flight (ρ continues on the leg last in contact). A swing
  foot touching the ground with ρ < ``rho_touchdown_min`` is a scuff, not a touch-down.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from operator import itemgetter

from plant.codes import LEFT, PHASE_DS, PHASE_FLIGHT, PHASE_SS, RIGHT
from plant.component import FINITE, NON_NEGATIVE, between, one_of
from plant.ideal_actuator import U_MAX

from .plain_state import PlainState
from .min_jerk import min_jerk, min_jerk_piece
from .references import FourierReference
from .stiffness_law import LAW_RANGES, REGIME_OFF, LawParams, law_inputs_on_reference

HIP_DS_MODES = ("free", "hold")
# hip_in_ds as its index in HIP_DS_MODES (the controller component's Integer parameter)
HIP_IN_DS_RANGE = one_of(*range(len(HIP_DS_MODES)), labels=HIP_DS_MODES)
# Valid ranges of BipedControlParams: the hip PD gains and torque limit >= 0; the law's
# parameters (zeta0 > 0, eps, mu >= 0) as the law declares them (controller.stiffness_law)
BIPED_CONTROL_RANGES = {"kp_hip": NON_NEGATIVE, "kd_hip": NON_NEGATIVE, "tau_max": NON_NEGATIVE,
                        **{name: LAW_RANGES[name] for name in ("zeta0", "eps", "mu")}}
# Valid ranges of a start mid-swing (BipedController.start_single_support): the stance
# virtual leg's angle of attack at the swing lift-off, in (0, pi) with the hip above the
# foot; the swing-minus-stance hip angle then, in (-pi, pi); the stance foot position
START_RANGES = {"alpha_lo": between(0.0, math.pi, True, True),
                "theta_lo": between(-math.pi, math.pi, True, True), "c_stance": FINITE}

INPUT_NAMES = ("x", "y", "vx", "vy", "hip_angle", "dhip_angle", "alpha_left", "alpha_right",
               "c_left", "c_right", "contact_left", "contact_right")
_INPUTS = itemgetter(*INPUT_NAMES)   # a mapping's values of INPUT_NAMES, in that order


@dataclass(frozen=True)
class BipedControlParams:
    """Controller parameters (SI, rad). Defaults: Table I and Sec. VI–VII of the paper;
    hip PD gains are ours (docs/biped_walk.md)."""

    m_total: float = 15.917
    g: float = 9.81
    lam1: float = 0.515
    lam2: float = 0.495
    zeta0: float = 196.6
    beta0: float = math.radians(160.0)
    beta_ret: float = math.radians(137.5)
    alpha0: float = math.radians(70.0)
    alpha_td: float = math.radians(98.3)
    splits: tuple = (0.3, 0.6, 0.85)          # eq. (23)
    kp_hip: float = 400.0                      # N m/rad
    kd_hip: float = 30.0                       # N m s/rad
    ff_inertia: float = 0.0                    # kg m², hip feed-forward J·θ̈*
    tau_max: float = 20.0                      # N m, the gearbox rating (motor clips too)
    hip_in_ds: str = "free"                    # "free": no hip torque in DS; "hold": PD on θ*
    rho_touchdown_min: float = 0.5
    stiffness_control: bool = True
    eps: float = 0.1
    kp: float = 50.0
    kd: float = 25.0
    kv: float = 50.0
    u_min: float | None = None              # default −ζ0
    u_max: float = U_MAX                    # Sec. VII-B: u ∈ [−ζ0, 1000] N m/rad
    mu: float = 1e-3

    def __post_init__(self):
        if self.hip_in_ds not in HIP_DS_MODES:
            raise ValueError(f"hip_in_ds must be one of {HIP_DS_MODES}, got {self.hip_in_ds!r}")
        a, b, c = self.splits
        if not 0.0 < a < b < c < 1.0:
            raise ValueError(f"splits must satisfy 0 < s1 < s2 < s3 < 1, got {self.splits}")
        if not self.alpha_td > self.alpha0:
            raise ValueError("alpha_td must exceed alpha0")
        for name, valid in BIPED_CONTROL_RANGES.items():
            valid.check(name, getattr(self, name))

    @property
    def theta_td_rel(self) -> float:
        """Swing-minus-stance hip angle at touch-down, α_td − α0 (see module doc)."""
        return self.alpha_td - self.alpha0

    def law(self) -> LawParams:
        u_min = -self.zeta0 if self.u_min is None else self.u_min
        return LawParams(self.m_total, self.g, self.lam1, self.lam2, self.beta0, self.zeta0,
                         self.eps, self.kp, self.kd, self.kv, zeta_min=self.zeta0 + u_min,
                         zeta_max=self.zeta0 + self.u_max, mu=self.mu)


@dataclass
class BipedControlOutput:
    zeta_left: float
    zeta_right: float
    beta_eq_left: float
    beta_eq_right: float
    hip_torque: float
    u_left: float
    u_right: float
    phase: int
    stance_leg: int
    leading_leg: int
    rho: float
    alpha_lo: float
    theta_ref: float          # hip_angle* (θ_r − θ_l convention)
    dtheta_ref: float
    beta_ref: float           # swing knee β* (β0 outside swing)
    regime: int
    h1: float
    h2: float
    s: float                  # reference phase x − c_last
    steps: int                # touch-downs counted


def rho_of_alpha(alpha: float, alpha_lo: float, alpha_td: float) -> float:
    """Eq. (21): 0 for α ≤ α_lo, linear, 1 for α ≥ α_td (1 if α_td ≤ α_lo)."""
    if alpha >= alpha_td:
        return 1.0
    if alpha <= alpha_lo:
        return 0.0
    return (alpha - alpha_lo) / (alpha_td - alpha_lo)


def retraction(rho: float, beta0: float, beta_ret: float,
               splits=(0.3, 0.6, 0.85)) -> tuple[float, float]:
    """Eq. (23): (β*, dβ*/dρ) of the swing knee; r1 = β0 → β_ret on [0, s1], hold β_ret to
    s2, r2 = β_ret → β0 on [s2, s3], β0 after (min-jerk pieces, continuous to 2nd order)."""
    s1, s2, s3 = splits
    if rho <= 0.0 or rho >= s3:
        return beta0, 0.0
    if rho < s1:
        b, db, _ = min_jerk_piece(rho, 0.0, s1, beta0, beta_ret)
        return b, db
    if rho <= s2:
        return beta_ret, 0.0
    b, db, _ = min_jerk_piece(rho, s2, s3, beta_ret, beta0)
    return b, db


def swing_posture(params: BipedControlParams, alpha_lo: float, theta_lo: float, alpha: float,
                  dalpha: float) -> tuple[float, float, float, float]:
    """The swing leg on its trajectory with the stance leg at angle α, turning at α̇ = dα/dt,
    after a lift-off at α_lo with the swing-minus-stance hip angle θ_lo: (θ_rel*, dθ_rel*/dt,
    β*, dβ*/dt) from ρ (21), the hip swing (22) and the retraction (23)."""
    rho = rho_of_alpha(alpha, alpha_lo, params.alpha_td)
    drho = dalpha / (params.alpha_td - alpha_lo)
    theta, dtheta, _ = min_jerk(rho, theta_lo, params.theta_td_rel)
    beta, dbeta = retraction(rho, params.beta0, params.beta_ret, params.splits)
    return theta, dtheta * drho, beta, dbeta * drho


def alpha_rate(x, y, vx, vy, c) -> float:
    """dα/dt of a leg whose foot rests at (c, 0): α = atan2(y, c − x)."""
    dx = c - x
    return (dx * vy + y * vx) / (dx * dx + y * y)


@dataclass
class BipedController(PlainState):
    """Sec. VI controller; ``reference`` (FourierReference in s = x − c_last) is needed only
    when ``params.stiffness_control`` is on. Every field is an immutable value, so
    ``copy.copy`` (and ``copy.deepcopy``, the same) is complete and independent."""

    params: BipedControlParams = BipedControlParams()
    reference: FourierReference | None = None
    phase: int = 0            # 0: not yet initialised
    stance: int = LEFT        # SS stance / DS trailing / flight: leg last in contact
    leading: int = -1
    alpha_lo: float = math.nan
    theta_lo: float = math.nan   # swing-minus-stance hip angle at swing lift-off
    c_last: float = math.nan
    s_footfall: float = math.nan   # phase s at the last footfall (nan: none seen yet)
    steps: int = 0

    def __post_init__(self):
        self._law = self.params.law()
        if self.params.stiffness_control and self.reference is None:
            raise ValueError("stiffness control needs a reference")

    # --- initialisation ---------------------------------------------------------------
    def start_single_support(self, stance: int, alpha_lo: float, theta_lo: float,
                             c_stance: float):
        """Start in SS on ``stance`` as if the other leg had lifted off at α_lo with the
        swing-minus-stance hip angle θ_lo (for starts mid-swing, e.g. at VLO)."""
        for name, value in (("alpha_lo", alpha_lo), ("theta_lo", theta_lo),
                            ("c_stance", c_stance)):
            START_RANGES[name].check(name, value)
        self.phase, self.stance, self.leading = PHASE_SS, stance, -1
        self.alpha_lo, self.theta_lo, self.c_last = alpha_lo, theta_lo, c_stance
        self.s_footfall = math.nan

    def _initialise(self, hip_angle, alpha, feet_x, contact):
        self.s_footfall = math.nan
        cl, cr = contact
        if cl and cr:
            tr = LEFT if feet_x[LEFT] <= feet_x[RIGHT] else RIGHT
            self.phase, self.stance, self.leading = PHASE_DS, tr, 1 - tr
            self.c_last = feet_x[1 - tr]
        else:
            st = RIGHT if cr and not cl else LEFT     # flight at start: take the left leg
            self._lift_off(hip_angle, alpha, st, PHASE_SS if (cl or cr) else PHASE_FLIGHT)
            self.c_last = feet_x[st]

    def _lift_off(self, hip_angle, alpha, stance, phase):
        """The other leg leaves the ground: latch α_lo and θ_lo (eqs. 21–22)."""
        self.phase, self.stance, self.leading = phase, stance, -1
        self.alpha_lo = alpha[stance]
        self.theta_lo = self._sigma(1 - stance) * hip_angle

    @staticmethod
    def _sigma(swing: int) -> float:
        """θ_rel = σ·hip_angle: +1 with the right leg swinging, −1 with the left."""
        return 1.0 if swing == RIGHT else -1.0

    # --- phase logic --------------------------------------------------------------------
    # Below, the per-leg plant outputs are (left, right) pairs: ``alpha`` (alpha_left/right),
    # ``feet_x`` (c_left/right) and ``contact`` (contact_left/right, as bools).
    def rho(self, v) -> float:
        return self._rho((v["alpha_left"], v["alpha_right"]))

    def _rho(self, alpha) -> float:
        return rho_of_alpha(alpha[self.stance], self.alpha_lo, self.params.alpha_td)

    def _advance_phase(self, v):
        self._next_phase(v["x"], v["hip_angle"], (v["alpha_left"], v["alpha_right"]),
                         (v["c_left"], v["c_right"]),
                         (bool(v["contact_left"]), bool(v["contact_right"])))

    def _next_phase(self, x, hip_angle, alpha, feet_x, contact):
        if self.phase == 0:
            self._initialise(hip_angle, alpha, feet_x, contact)
            return
        if self.phase in (PHASE_SS, PHASE_FLIGHT):
            st, sw = self.stance, 1 - self.stance
            if contact[sw] and self._rho(alpha) >= self.params.rho_touchdown_min:
                self.phase, self.leading = PHASE_DS, sw          # touch-down of the swing leg
                self.c_last = feet_x[sw]
                self.s_footfall = x - self.c_last
                self.steps += 1
                if not contact[st]:                               # landed from flight
                    self._lift_off(hip_angle, alpha, sw, PHASE_SS)
            elif contact[st]:
                self.phase = PHASE_SS
            elif not contact[sw]:
                self.phase = PHASE_FLIGHT
        elif self.phase == PHASE_DS:
            tr, ld = self.stance, self.leading
            if contact[ld] and not contact[tr]:
                self._lift_off(hip_angle, alpha, ld, PHASE_SS)    # trailing leg lifts off
            elif not contact[ld] and not contact[tr]:
                self._lift_off(hip_angle, alpha, ld, PHASE_FLIGHT)
            elif contact[tr] and not contact[ld]:                 # leading foot bounced off
                self.phase, self.leading = PHASE_SS, -1
                self.steps -= 1
                self.c_last, self.s_footfall = feet_x[tr], math.nan

    # --- the control law ----------------------------------------------------------------
    def update(self, v: Mapping[str, float]) -> BipedControlOutput:
        """Commands at this sample from the plant outputs ``v`` (see ``INPUT_NAMES``);
        commits the controller state (phase, latches, step count)."""
        return self.update_from(*_INPUTS(v))

    def update_from(self, x, y, vx, vy, hip_angle, dhip_angle, alpha_left, alpha_right,
                    c_left, c_right, contact_left, contact_right) -> BipedControlOutput:
        """:meth:`update` with the plant outputs as arguments, in the order of
        ``INPUT_NAMES`` (what the BipedController component has)."""
        p = self.params
        alpha, feet_x = (alpha_left, alpha_right), (c_left, c_right)
        self._next_phase(x, hip_angle, alpha, feet_x, (bool(contact_left), bool(contact_right)))
        phase, stance = self.phase, self.stance
        beta_eq = [p.beta0, p.beta0]
        u = [0.0, 0.0]
        regime, h1, h2 = REGIME_OFF, math.nan, math.nan
        s = x - self.c_last
        if phase == PHASE_DS:
            rho, theta_ref, dtheta_ref, beta_ref = 1.0, math.nan, 0.0, p.beta0
            if p.hip_in_ds == "hold":
                theta_ref = self._sigma(stance) * p.theta_td_rel
                tau = p.kp_hip * (theta_ref - hip_angle) - p.kd_hip * dhip_angle
            else:
                tau = 0.0
        else:
            swing = 1 - stance
            rho = self._rho(alpha)
            span = p.alpha_td - self.alpha_lo
            linear = 0.0 < rho < 1.0 and span > 0.0
            drho = alpha_rate(x, y, vx, vy, feet_x[stance]) / span if linear else 0.0
            th, dth, ddth = min_jerk(rho, self.theta_lo, p.theta_td_rel)
            sig = self._sigma(swing)
            theta_ref, dtheta_ref = sig * th, sig * dth * drho
            tau = (p.kp_hip * (theta_ref - hip_angle)
                   + p.kd_hip * (dtheta_ref - dhip_angle)
                   + p.ff_inertia * sig * ddth * drho * drho)
            beta_ref, _ = retraction(rho, p.beta0, p.beta_ret, p.splits)
            beta_eq[swing] = beta_ref
        if p.stiffness_control and (phase == PHASE_SS or phase == PHASE_DS):
            double_support = phase == PHASE_DS      # leg 1 stance/trailing, 2 leading
            c2 = feet_x[self.leading] if double_support else math.nan
            u1, u2, regime, h1, h2 = law_inputs_on_reference(
                x, y, vx, vy, feet_x[stance], c2, double_support, s, self.s_footfall,
                self.reference.kernel_data, self._law.kernel_data)
            u[stance] = u1
            if double_support:
                u[self.leading] = u2
        elif self.reference is not None:
            y_ref, _, _, v_ref, _ = self.reference.evaluate(s, self.s_footfall)
            h1, h2 = y - y_ref, vx - v_ref
        tau = min(p.tau_max, max(-p.tau_max, tau))
        zmax = p.zeta0 + p.u_max
        u_left, u_right = u
        return BipedControlOutput(min(zmax, max(0.0, p.zeta0 + u_left)),
                                  min(zmax, max(0.0, p.zeta0 + u_right)), beta_eq[0],
                                  beta_eq[1], tau, u_left, u_right, phase, stance,
                                  self.leading, rho, self.alpha_lo, theta_ref, dtheta_ref,
                                  beta_ref, regime, h1, h2, s, self.steps)
