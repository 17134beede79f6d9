"""Parameters of the S-SLIP model (paper Sec. II, Fig. 1) and their validation.

Every public entry point checks its inputs here, so a bad value fails with a message that
names the parameter and its valid range instead of surfacing as NaN deep in an integrator.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .component import FINITE, POSITIVE, Range, between
from .component import ParameterError  # noqa: F401  (re-exported: plant.params.ParameterError)

G_EARTH = 9.81


def check_finite(name: str, value: float) -> float:
    return float(FINITE.check(name, value, what=""))


def check_positive(name: str, value: float) -> float:
    return float(POSITIVE.check(name, value, what=""))


def check_relative(name: str, value, low=None, high=None, open_low: bool = False,
                   open_high: bool = False, what: str = "parameter"):
    """A cross-parameter check: ``value`` if it lies between ``low`` and ``high``, else a
    ParameterError of the standard form naming the parameter(s) that bound it. Each bound is
    a number, None (unbounded) or a (name, value) pair of another parameter::

        parameter zeta_min = 2000.0 is outside its valid range [0, zeta_max = 1175.126]
    """
    bounds = [b[1] if isinstance(b, tuple) else b for b in (low, high)]
    if Range(bounds[0], bounds[1], open_low, open_high).contains(value):
        return value

    def shown(bound, unbounded):
        if bound is None:
            return unbounded
        return f"{bound[0]} = {bound[1]!r}" if isinstance(bound, tuple) else f"{bound:g}"

    text = (f"{'(' if open_low or low is None else '['}{shown(low, '-inf')}, "
            f"{shown(high, 'inf')}{')' if open_high or high is None else ']'}")
    raise ParameterError(f"{what + ' ' if what else ''}{name} = {value!r} is outside its valid "
                         f"range {text}")


# Valid ranges of the S-SLIP's parameters (SI, angles in rad), used by SslipParams, the
# components' variables (and so the FMUs' min/max) and the CLI flags.
BETA0_RANGE = between(0.0, math.pi, True, True)       # knee rest angle, (0, 180) deg
ALPHA0_RANGE = between(0.0, math.pi / 2, True, True)  # angle of attack, (0, 90) deg
# integrator tolerances of the plants (a relative tolerance of 1 or more accepts anything)
TOLERANCE_RANGES = {"rtol": between(0.0, 1.0, True, True), "atol": POSITIVE}
ZETA_N_RANGE = POSITIVE    # normalised knee stiffness ζ̃ = ζ0 / (m g L0), eq. (7)
FROUDE_RANGE = POSITIVE    # average Froude number of a gait
# beta_fall: a knee angle, (0, pi) here and below beta0 (checked by SslipParams)
SSLIP_RANGES = {"m": POSITIVE, "lam1": POSITIVE, "lam2": POSITIVE, "beta0": BETA0_RANGE,
                "g": POSITIVE, "zeta0": POSITIVE, "beta_fall": BETA0_RANGE}


def rest_length(lam1: float, lam2: float, beta0: float) -> float:
    """Virtual leg rest length L0, eq. (1)."""
    return math.sqrt(lam1 * lam1 + lam2 * lam2 - 2.0 * lam1 * lam2 * math.cos(beta0))


@dataclass(frozen=True)
class SslipParams:
    """Physical parameters of an S-SLIP system, SI units, angles in rad.

    ``zeta0`` is the nominal knee stiffness; the actual stiffness of each knee,
    ζ_i = ζ0 + u_i (Sec. III), is an input of the simulator. ``beta_fall`` is the knee
    angle below which a loaded leg counts as collapsed (the outcome "fall").
    """

    m: float = 80.0
    lam1: float = 0.5
    lam2: float = 0.5
    beta0: float = math.radians(170.0)
    g: float = G_EARTH
    zeta0: float = 175.0
    beta_fall: float = math.radians(30.0)

    def __post_init__(self):
        for name, valid in SSLIP_RANGES.items():
            valid.check(name, getattr(self, name))
        check_relative("beta_fall", self.beta_fall, 0.0, ("beta0", self.beta0), True, True)

    @property
    def L0(self) -> float:
        """Rest length of the virtual leg, eq. (1)."""
        return rest_length(self.lam1, self.lam2, self.beta0)

    @property
    def zeta_n(self) -> float:
        """Normalised nominal knee stiffness ζ̃ = ζ0 / (m g L0), eq. (7)."""
        return self.zeta0 / (self.m * self.g * self.L0)

    @classmethod
    def from_normalised(cls, zeta_n: float, beta0: float, m: float = 80.0, lam1: float = 0.5,
                        lam2: float = 0.5, g: float = G_EARTH, **kw) -> "SslipParams":
        """Build the SI system whose ζ̃ (eq. 7) is ``zeta_n``."""
        ZETA_N_RANGE.check("zeta", zeta_n)
        for name, value in (("m", m), ("lam1", lam1), ("lam2", lam2), ("beta0", beta0), ("g", g)):
            SSLIP_RANGES[name].check(name, value)
        return cls(m=m, lam1=lam1, lam2=lam2, beta0=beta0, g=g,
                   zeta0=zeta_n * m * g * rest_length(lam1, lam2, beta0), **kw)

    def kernel_array(self, rtol: float, atol: float) -> np.ndarray:
        """Packed parameters for the numeric kernel (see plant.sslip_kernel.P_*)."""
        return np.array([self.m, self.g, self.lam1, self.lam2, self.beta0, self.L0,
                         self.beta_fall, rtol, atol], dtype=np.float64)


def check_alpha0(alpha0: float) -> float:
    """Angle of attack α0 (rad) in (0°, 90°)."""
    return float(ALPHA0_RANGE.check("alpha0", alpha0))


# Valid ranges of a VLO start (plant.sslip.SslipSimulator checks them; y0 is also at most
# L0, checked there, and the angle of attack is ALPHA0_RANGE).
VLO_START_RANGES = {"x0": FINITE, "y0": POSITIVE, "vx0": FINITE, "vy0": FINITE}
# a horizontal push on the hip (a disturbance of the robustness maps): when and how hard
PUSH_RANGES = {"push_time": Range(0.0), "push_impulse": FINITE}
GROUND_STEP_RANGE = FINITE    # m: the ground ahead after a step up (> 0) or down (< 0)


@dataclass(frozen=True)
class VloStart:
    """A single-support start at VLO (SI units): hip height, velocities, angle of attack."""

    y0: float
    vx0: float
    vy0: float
    alpha0: float


# Sec. IV: the paper's S-SLIP (m 80 kg, λ1 = λ2 = 0.5 m, β0 170°, ζ̃ 0.224, so
# ζ0 = 0.224 m g L0 = 175.126 N m/rad) and the VLO of its slow natural gait (Fr 0.259,
# α0 70°), as plant.gaits finds it (tests/test_gaits.py checks these digits).
PAPER_SSLIP = SslipParams.from_normalised(0.224, math.radians(170.0))
SLOW_GAIT_START = VloStart(0.9617184088363573, 0.8073701987236002, 0.0, math.radians(70.0))
