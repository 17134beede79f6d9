"""Knee-stiffness control law of the S-SLIP (paper Sec. III, eqs. 12–20).

Model (12)–(15) in velocity form, ζ_i = ζ0 + u_i:

    q̇ = v,    m v̇ = −m g ŷ + Σ_i (ζ0 + u_i) w_i(q),   w_i = −∂φ_i/∂q,   φ_i = ½(β0 − β_i)²  (14)

with ∂β_i/∂q = (x − c_i, y)/(λ1 λ2 sin β_i) from (3)–(4). So f is the ζ0 field and
g_i = (0, w_i/m): note the sign, −∂φ_i/∂q, where (12)–(13) print +B u with B = ∂φ/∂q
(a compressed knee, β < β0, pushes the hip away from its foot; more stiffness, more push).

Errors (16): h1 = y − y*(s), h2 = ẋ − ẋ*(s), with s the reference phase (ds/dx = 1).

Terrain (beyond the paper's flat ground): leg i's foot stands at (c_i, g_i); its geometry
uses the hip's height above its own ground, y − g_i, and the height error is measured above
the ground of the foot the phase counts from (the last footfall: leg 1 in SS, leg 2 in DS),
h1 = y − g_last − y*(s), so that the reference's height and its phase refer to one foot (both
restart at a footfall). The ground is constant while a foot stands on it, so the Lie
derivatives below are those of flat ground.

Stance-leg-angle phase (the paper's suggestion for future work, Sec. VIII): s = Y (x − c)/(y − g)
= Y tan φ, φ the angle from the vertical of the leg of the last footfall (foot at (c, g)),
scaled by Y = L0 sin α0 so that s = x − c at both ends of the step (the hip at y_td) and the
series keeps its period L_g. Then s depends on y too: with ṡ = s_x ẋ + s_y ẏ (s_x = Y/d,
s_y = −s/d, d = y − g; s_xx = 0, s_xy = −Y/d², s_yy = 2s/d²),
    L_f h1 = ẏ − y*' ṡ,   L_f² h1 = a0_y − y*'' ṡ² − y*' (s_x a0_x + s_y a0_y + 2 s_xy ẋẏ + s_yy ẏ²),
    L_gi L_f h1 = (w_iy − y*' (s_x w_ix + s_y w_iy))/m,   L_f h2 = a0_x − ẋ*' ṡ,   L_gi h2 = w_ix/m,
which are the forward-position terms below for s_x = 1, s_y = 0 (``angle_scale`` Y = 0).
    L_f h1 = ẏ − y*' ẋ,   L_f² h1 = a0_y − y*'' ẋ² − y*' a0_x,   L_gi L_f h1 = (w_iy − y*' w_ix)/m
    L_f h2 = a0_x − ẋ*' ẋ,                                       L_gi h2 = w_ix / m
where a0 is the drift acceleration (ζ0 in both loaded legs). h2 has relative degree one, so
the second row of A (20) is (L_g1 h2, L_g2 h2); the printed L_g L_f h2 is a typo.

Regimes: SS and |x − c1| ≤ ε: height control (17); SS otherwise: velocity control (18);
DS: both (19)–(20). At touch-down and near lift-off a leg at rest length exerts no force, its
L_g terms vanish and the exact inverse asks for unbounded u. The inverse is therefore damped
(Tikhonov): u = Aᵀ(AAᵀ + μ²I)⁻¹ r, and for a scalar u = L r/(L² + μ²). For |L| ≫ μ this is the
paper's law; as L → 0 it tends to 0 instead of dividing by zero. Then u is clipped to the
stiffness bounds [ζ_min − ζ0, ζ_max − ζ0].

Cost: the law runs at every sample, as numba kernels on floats (``plant._jit``; plain Python
inside an FMU unless the host compiles it), the 2 × 2 inverse in closed form. They use only
scalar arithmetic in a fixed order and libm's acos/sqrt, so the compiled and the plain
kernel give the same bits (tests/test_controller.py compares them).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

from plant._jit import njit
from plant.component import NON_NEGATIVE, POSITIVE
from plant.ideal_actuator import U_MAX, ZETA_MIN_FRACTION
from plant.params import SSLIP_RANGES, check_relative

from .references import fourier_values, kernel_vector

REGIME_OFF, REGIME_HEIGHT, REGIME_VELOCITY, REGIME_DOUBLE = 0, 1, 2, 3

# Valid ranges of LawParams: the model's constants are the S-SLIP's (plant.params); the gains,
# the zone half-width ε (eq. 17) >= 0, the damping μ > 0 (with μ = 0 the inverse divides by
# zero where a leg's stiffness has no effect, e.g. a straight leg); the stiffness bounds given are >= 0
# and also satisfy zeta_min < zeta0 < zeta_max (checked by LawParams).
LAW_RANGES = {**{name: SSLIP_RANGES[name] for name in ("m", "g", "lam1", "lam2", "beta0",
                                                        "zeta0")},
              "eps": NON_NEGATIVE, "kp": NON_NEGATIVE, "kd": NON_NEGATIVE, "kv": NON_NEGATIVE,
              "mu": POSITIVE, "zeta_min": NON_NEGATIVE, "zeta_max": POSITIVE}

# Layout of LawParams.kernel_data, the law's constants as one float vector for the kernels.
(LAW_M, LAW_G, LAW_LAM_SQUARES, LAW_TWO_LAM_PRODUCT, LAW_LAM_PRODUCT, LAW_BETA0, LAW_ZETA0,
 LAW_EPS, LAW_KP, LAW_KD, LAW_KV, LAW_MU, LAW_U_MIN, LAW_U_MAX) = range(14)


@dataclass(frozen=True)
class LawParams:
    """Gains {ε, κp, κd, κv} (Sec. IV: {0.1 m, 50 s⁻², 25 s⁻¹, 50 s⁻¹}), system constants and
    stiffness bounds (default: the S-SLIP actuator's [1 % ζ0, ζ0 + 1000 N m/rad],
    ``plant.ideal_actuator``). ``kernel_data``: the constants the kernels use (layout: the
    ``LAW_*`` indices; ``controller.references.kernel_vector``), built once."""

    m: float
    g: float
    lam1: float
    lam2: float
    beta0: float
    zeta0: float
    eps: float = 0.1
    kp: float = 50.0
    kd: float = 25.0
    kv: float = 50.0
    zeta_min: float | None = None
    zeta_max: float | None = None
    mu: float = 1e-3      # Tikhonov damping of the inverse, in the units of L_g (m/s² per N m/rad)
    kernel_data: object = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        for name, valid in LAW_RANGES.items():
            if getattr(self, name) is not None:     # (zeta_min, zeta_max: None, the default)
                valid.check(name, getattr(self, name))
        check_relative("zeta_min", self.lower, 0.0, ("zeta0", self.zeta0), open_high=True)
        check_relative("zeta_max", self.upper, ("zeta0", self.zeta0), None, open_low=True)
        lam1, lam2 = self.lam1, self.lam2
        object.__setattr__(self, "kernel_data", kernel_vector([
            self.m, self.g, lam1 ** 2 + lam2 ** 2, 2 * lam1 * lam2, lam1 * lam2, self.beta0,
            self.zeta0, self.eps, self.kp, self.kd, self.kv, self.mu, self.u_min, self.u_max]))

    def __reduce__(self):
        """Pickled through the constructor, so ``kernel_data`` suits the unpickling process."""
        return type(self), tuple(getattr(self, f.name) for f in fields(self) if f.init)

    @property
    def lower(self) -> float:
        return ZETA_MIN_FRACTION * self.zeta0 if self.zeta_min is None else self.zeta_min

    @property
    def upper(self) -> float:
        return self.zeta0 + U_MAX if self.zeta_max is None else self.zeta_max

    @property
    def u_min(self) -> float:
        return self.lower - self.zeta0

    @property
    def u_max(self) -> float:
        return self.upper - self.zeta0


@njit(cache=True)
def unit_force(x, y, c, law):
    """w = −∂φ/∂q of the leg whose foot is at c (eqs. 3, 4, 14): hip force per unit knee
    stiffness, y the hip's height above that foot's ground; ``law`` a LawParams'
    ``kernel_data``."""
    dx = x - c
    L2 = dx * dx + y * y
    cb = (law[LAW_LAM_SQUARES] - L2) / law[LAW_TWO_LAM_PRODUCT]
    cb = min(1.0, max(-1.0, cb))
    beta = math.acos(cb)
    sb = max(math.sqrt(1 - cb * cb), 1e-12)
    k = -(beta - law[LAW_BETA0]) / (law[LAW_LAM_PRODUCT] * sb)
    return k * dx, k * y


@dataclass(frozen=True)
class LawOutput:
    u1: float          # leg 1: stance (SS) / trailing (DS)
    u2: float          # leg 2: leading (DS); 0 in SS
    regime: int
    h1: float
    h2: float


@njit(cache=True)
def lie_terms(x, y, vx, vy, c1, g1, c2, g2, double_support, ys, dys, ddys, vs, dvs, law,
              angle_scale=0.0):
    """(h1, L_f h1, L_f² h1, L_g1 L_f h1, L_g2 L_f h1, h2, L_f h2, L_g1 h2, L_g2 h2), eqs. (16),
    (20), module doc: leg 1's foot at (c1, g1); leg 2's at (c2, g2), loaded in double support
    only (its terms 0 otherwise); reference values (y*, y*', y*'', ẋ*, ẋ*') at the phase; the
    phase the forward position from the last footfall, or with ``angle_scale`` Y > 0 the
    stance-leg angle Y tan φ (module doc)."""
    m = law[LAW_M]
    w1x, w1y = unit_force(x, y - g1, c1, law)
    w2x, w2y = unit_force(x, y - g2, c2, law) if double_support else (0.0, 0.0)
    a0x = law[LAW_ZETA0] * (w1x + w2x) / m
    a0y = law[LAW_ZETA0] * (w1y + w2y) / m - law[LAW_G]
    g_last = g2 if double_support else g1
    h1 = y - g_last - ys
    h2 = vx - vs
    if angle_scale == 0.0:
        lf_h1 = vy - dys * vx
        lf2_h1 = a0y - ddys * vx * vx - dys * a0x
        lf_h2 = a0x - dvs * vx
        return (h1, lf_h1, lf2_h1, (w1y - dys * w1x) / m, (w2y - dys * w2x) / m,
                h2, lf_h2, w1x / m, w2x / m)
    d = y - g_last
    s = angle_scale * (x - (c2 if double_support else c1)) / d
    s_x, s_y = angle_scale / d, -s / d
    s_xy, s_yy = -angle_scale / (d * d), 2.0 * s / (d * d)
    s_dot = s_x * vx + s_y * vy
    s_ddot_drift = s_x * a0x + s_y * a0y + 2.0 * s_xy * vx * vy + s_yy * vy * vy
    lf_h1 = vy - dys * s_dot
    lf2_h1 = a0y - ddys * s_dot * s_dot - dys * s_ddot_drift
    lf_h2 = a0x - dvs * s_dot
    return (h1, lf_h1, lf2_h1, (w1y - dys * (s_x * w1x + s_y * w1y)) / m,
            (w2y - dys * (s_x * w2x + s_y * w2y)) / m, h2, lf_h2, w1x / m, w2x / m)


@njit(cache=True)
def damped_solve_2x2(a11, a12, a21, a22, r1, r2, mu):
    """u = Aᵀ(AAᵀ + μ²I)⁻¹ r for A = [[a11, a12], [a21, a22]] (the DS law (19)–(20), damped):
    the exact inverse where A is well conditioned, → 0 where not. Closed form, with
    det(AAᵀ + μ²I) = det(A)² + μ²(‖A‖²_F + μ²) (Lagrange's identity: no cancellation when A
    is near singular)."""
    mu2 = mu * mu
    n1, n2 = a11 * a11 + a12 * a12, a21 * a21 + a22 * a22      # |rows of A|²
    m11, m22, m12 = n1 + mu2, n2 + mu2, a11 * a21 + a12 * a22   # AAᵀ + μ²I
    det_a = a11 * a22 - a12 * a21
    det = det_a * det_a + mu2 * (n1 + n2 + mu2)
    z1 = (m22 * r1 - m12 * r2) / det
    z2 = (m11 * r2 - m12 * r1) / det
    return a11 * z1 + a21 * z2, a12 * z1 + a22 * z2


@njit(cache=True)
def law_inputs(x, y, vx, vy, c1, g1, c2, g2, double_support, ys, dys, ddys, vs, dvs, law,
               angle_scale=0.0):
    """(u1, u2, regime, h1, h2): u per leg role, eqs. (17)–(19), on reference values at the
    phase: SS (leg 1 at (c1, g1)) within ε of c1 the height law (17), outside it the velocity
    law (18); DS (leg 2 at (c2, g2) too) both, (19)–(20); damped inverses, then u clipped to
    [ζ_min − ζ0, ζ_max − ζ0]; ``angle_scale`` as :func:`lie_terms`."""
    h1, lf_h1, lf2_h1, lg1_lf_h1, lg2_lf_h1, h2, lf_h2, lg1_h2, lg2_h2 = lie_terms(
        x, y, vx, vy, c1, g1, c2, g2, double_support, ys, dys, ddys, vs, dvs, law, angle_scale)
    r1 = -lf2_h1 - law[LAW_KD] * lf_h1 - law[LAW_KP] * h1
    r2 = -lf_h2 - law[LAW_KV] * h2
    mu = law[LAW_MU]
    if double_support:
        u1, u2 = damped_solve_2x2(lg1_lf_h1, lg2_lf_h1, lg1_h2, lg2_h2, r1, r2, mu)
        regime = REGIME_DOUBLE
    else:
        if abs(x - c1) <= law[LAW_EPS]:
            gain, r, regime = lg1_lf_h1, r1, REGIME_HEIGHT
        else:
            gain, r, regime = lg1_h2, r2, REGIME_VELOCITY
        u1, u2 = gain * r / (gain * gain + mu * mu), 0.0
    lo, hi = law[LAW_U_MIN], law[LAW_U_MAX]
    return min(hi, max(lo, u1)), min(hi, max(lo, u2)), regime, h1, h2


@njit(cache=True)
def law_inputs_on_reference(x, y, vx, vy, c1, g1, c2, g2, double_support, s, s_footfall,
                            ref, law, angle_scale=0.0):
    """:func:`law_inputs` on the reference ``ref`` (a FourierReference's ``kernel_data``) at
    phase s, the last footfall at phase ``s_footfall`` (eq. 11, ``fourier_values``): one
    sample of the law, in one kernel call; ``angle_scale`` as :func:`lie_terms`."""
    ys, dys, ddys, vs, dvs = fourier_values(s, s_footfall, ref)
    return law_inputs(x, y, vx, vy, c1, g1, c2, g2, double_support, ys, dys, ddys, vs, dvs,
                      law, angle_scale)


def stiffness_control(state, feet, ref_values, p: LawParams, grounds=(0.0, 0.0)) -> LawOutput:
    """u for the loaded legs, eqs. (17)–(19); ``feet`` = [c1] in SS, [c1, c2] in DS, standing
    on ground heights ``grounds`` (g1, g2)."""
    double_support = len(feet) == 2
    c2 = feet[1] if double_support else math.nan
    return LawOutput(*law_inputs(*state, feet[0], grounds[0], c2, grounds[1], double_support,
                                 *ref_values, p.kernel_data))
