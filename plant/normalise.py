"""Normalised notation of S-SLIP gaits, eqs. (7)–(10).

ζ̃ = ζ0/(m g L0), H̃ = H/(m g L0) (7); x̃ = x/L0, ỹ = y/L0, p̃ = p/(m √(L0 g)) (8);
velocities ẋ/√(L0 g) (10), the Froude number. Σ̃ (9) is unique only together with the
segment ratio λ1:λ2, which sets the knee geometry for a given β0; :class:`NaturalGait` holds it.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

from .params import G_EARTH, SslipParams, check_finite, check_positive, rest_length


@dataclass(frozen=True)
class Scales:
    """The scales of eqs. (7)–(10) for one SI system."""

    m: float
    L0: float
    g: float

    @classmethod
    def of(cls, params: SslipParams) -> "Scales":
        return cls(params.m, params.L0, params.g)

    @property
    def length(self) -> float:
        return self.L0

    @property
    def speed(self) -> float:
        return math.sqrt(self.L0 * self.g)

    @property
    def momentum(self) -> float:
        return self.m * self.speed

    @property
    def time(self) -> float:
        return math.sqrt(self.L0 / self.g)

    @property
    def energy(self) -> float:
        """Also the stiffness scale of ζ̃ (N m/rad per unit ζ̃), eq. (7)."""
        return self.m * self.g * self.L0


def normalise_state(scales: Scales, x, y, px, py):
    """(x, y, p_x, p_y) in SI → (x̃, ỹ, p̃_x, p̃_y), eq. (8)."""
    return x / scales.length, y / scales.length, px / scales.momentum, py / scales.momentum


def denormalise_state(scales: Scales, xn, yn, pxn, pyn):
    """Inverse of :func:`normalise_state`."""
    return xn * scales.length, yn * scales.length, pxn * scales.momentum, pyn * scales.momentum


def unit_system(beta0: float, zeta_n: float, lam_ratio: float = 1.0) -> SslipParams:
    """The S-SLIP with m = g = L0 = 1 for ζ̃, β0 and λ1:λ2: its SI values *are* normalised."""
    check_positive("lam_ratio", lam_ratio)
    lam2 = 1.0 / rest_length(lam_ratio, 1.0, beta0)
    return SslipParams(m=1.0, g=1.0, lam1=lam_ratio * lam2, lam2=lam2, beta0=beta0, zeta0=zeta_n)


@dataclass(frozen=True)
class NaturalGait:
    """A natural gait Σ̃ = (α0, ζ̃, β0, ỹ0, p̃x0, p̃y0) of eq. (9), with λ1:λ2 and its properties.

    ``period_n`` and ``step_length_n`` are T/√(L0/g) and L_g/L0; ``froude`` is the average
    forward speed L_g/T over √(g L0); ``floquet`` the two non-trivial multipliers of the VLO
    map reduced to fixed energy (|λ| > 1: open-loop unstable).
    """

    alpha0: float
    zeta_n: float
    beta0: float
    y0_n: float
    px0_n: float
    py0_n: float
    lam_ratio: float = 1.0
    period_n: float = math.nan
    step_length_n: float = math.nan
    froude: float = math.nan
    energy_n: float = math.nan
    floquet: tuple = field(default=())
    residual: float = math.nan

    def unit_params(self) -> SslipParams:
        return unit_system(self.beta0, self.zeta_n, self.lam_ratio)

    def si_params(self, m: float, lam1: float, lam2: float, g: float = G_EARTH) -> SslipParams:
        """The SI system for m, λ1, λ2 (λ1:λ2 must match the gait's) with ζ0 = ζ̃ m g L0."""
        check_positive("lam1", lam1)
        check_positive("lam2", lam2)
        if not math.isclose(lam1 / lam2, self.lam_ratio, rel_tol=1e-9):
            raise ValueError(f"lam1/lam2 = {lam1 / lam2:.6g} differs from the gait's "
                             f"lambda ratio {self.lam_ratio:.6g}: Σ̃ describes another geometry")
        return SslipParams.from_normalised(self.zeta_n, self.beta0, m=m, lam1=lam1, lam2=lam2,
                                           g=check_positive("g", g))

    def to_si(self, m: float = 80.0, lam1: float = 0.5, lam2: float = 0.5,
              g: float = G_EARTH) -> dict:
        """SI values of the gait on the system (m, λ1, λ2, g)."""
        params = self.si_params(check_positive("m", m), lam1, lam2, g)
        sc = Scales.of(params)
        _, y0, px0, py0 = denormalise_state(sc, 0.0, self.y0_n, self.px0_n, self.py0_n)
        return {"m": m, "lam1": lam1, "lam2": lam2, "g": g, "L0": params.L0,
                "zeta0": params.zeta0, "alpha0_deg": math.degrees(self.alpha0),
                "beta0_deg": math.degrees(self.beta0), "y0": y0, "vx0": px0 / m, "vy0": py0 / m,
                "period": self.period_n * sc.time, "step_length": self.step_length_n * sc.length,
                "speed_avg": self.froude * sc.speed, "energy": self.energy_n * sc.energy}

    def summary(self, m: float = 80.0, lam1: float = 0.5, lam2: float = 0.5,
                g: float = G_EARTH) -> dict:
        """The JSON record of the ``vskwalk gait`` command: SI and normalised values."""
        si = self.to_si(m, lam1, lam2, g)
        return {**si, "y0_n": self.y0_n, "vx0_n": self.px0_n, "vy0_n": self.py0_n,
                "alpha0": self.alpha0, "beta0": self.beta0, "zeta_n": self.zeta_n,
                "lam_ratio": self.lam_ratio, "period_n": self.period_n,
                "step_length_n": self.step_length_n, "froude": self.froude,
                "energy_n": self.energy_n, "residual": self.residual,
                "floquet": [[float(z.real), float(z.imag)] for z in self.floquet],
                "floquet_abs": [abs(z) for z in self.floquet]}

    def as_dict(self) -> dict:
        d = asdict(self)
        d["floquet"] = [[float(z.real), float(z.imag)] for z in self.floquet]
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "NaturalGait":
        d = dict(d)
        d["floquet"] = tuple(complex(re, im) for re, im in d.get("floquet", ()))
        return cls(**{k: (check_finite(k, v) if k not in ("floquet",) else v)
                      for k, v in d.items()})
