"""Parameters of the S-SLIP model (paper Sec. II, Fig. 1) and their validation.

Every public entry point checks its inputs here, so a bad value fails with a message that
names the parameter and its valid range instead of surfacing as NaN deep in an integrator.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .component import ComponentError

G_EARTH = 9.81


class ParameterError(ComponentError, ValueError):
    """A model parameter outside its valid range; the message names both."""


def check_finite(name: str, value: float) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a finite real number, got {value!r}") from None
    if not math.isfinite(value):
        raise ParameterError(f"{name} must be a finite real number, got {value!r}")
    return value


def check_positive(name: str, value: float, unit: str = "") -> float:
    value = check_finite(name, value)
    if value <= 0.0:
        raise ParameterError(f"{name} must be > 0{(' ' + unit) if unit else ''}, got {value!r}")
    return value


def check_open_interval(name: str, value: float, low: float, high: float, unit: str) -> float:
    value = check_finite(name, value)
    if not low < value < high:
        raise ParameterError(f"{name} must lie in ({low:g}, {high:g}) {unit}, got {value!r}")
    return value


def check_angle_deg(name: str, value_rad: float, low_deg: float, high_deg: float) -> float:
    """Validate an angle given in rad against an open interval stated in degrees."""
    value_rad = check_finite(name, value_rad)
    check_open_interval(name + " (deg)", math.degrees(value_rad), low_deg, high_deg, "deg")
    return value_rad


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
        check_positive("m", self.m, "kg")
        check_positive("lam1", self.lam1, "m")
        check_positive("lam2", self.lam2, "m")
        check_angle_deg("beta0", self.beta0, 0.0, 180.0)
        check_positive("g", self.g, "m/s^2")
        check_positive("zeta0", self.zeta0, "N m/rad")
        check_angle_deg("beta_fall", self.beta_fall, 0.0, math.degrees(self.beta0))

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
        check_positive("zeta", zeta_n)
        L0 = rest_length(check_positive("lam1", lam1, "m"), check_positive("lam2", lam2, "m"),
                         check_angle_deg("beta0", beta0, 0.0, 180.0))
        return cls(m=m, lam1=lam1, lam2=lam2, beta0=beta0, g=g,
                   zeta0=zeta_n * check_positive("m", m, "kg") * check_positive("g", g) * L0, **kw)

    def kernel_array(self, rtol: float, atol: float) -> np.ndarray:
        """Packed parameters for the numeric kernel (see plant.sslip_kernel.P_*)."""
        return np.array([self.m, self.g, self.lam1, self.lam2, self.beta0, self.L0,
                         self.beta_fall, rtol, atol], dtype=np.float64)


def check_alpha0(alpha0: float) -> float:
    """Angle of attack α0 (rad) in (0°, 90°)."""
    return check_angle_deg("alpha0", alpha0, 0.0, 90.0)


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
