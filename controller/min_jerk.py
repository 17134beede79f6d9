"""Minimum-jerk interpolation (paper Sec. VI-C/D, used by eqs. 22–23).

    p(ρ) = a + (b − a) (10ρ³ − 15ρ⁴ + 6ρ⁵),   ρ ∈ [0, 1]

p(0) = a, p(1) = b, and the first and second derivatives vanish at both ends. Outside
[0, 1] the value is held at the end values (derivatives 0).
"""
from __future__ import annotations

from plant._jit import njit


@njit(cache=True)
def min_jerk_shape(rho: float) -> tuple[float, float, float]:
    """(σ, dσ/dρ, d²σ/dρ²) of σ(ρ) = 10ρ³ − 15ρ⁴ + 6ρ⁵, clamped to [0, 1]."""
    if rho <= 0.0:
        return 0.0, 0.0, 0.0
    if rho >= 1.0:
        return 1.0, 0.0, 0.0
    r2 = rho * rho
    r3 = r2 * rho
    s = r3 * (10.0 - 15.0 * rho + 6.0 * r2)
    rest = 1.0 - rho
    ds = 30.0 * r2 * (rest * rest)   # not ** 2: compiled and plain Python give the same bits
    dds = 60.0 * rho * (1.0 - 3.0 * rho + 2.0 * r2)
    return s, ds, dds


@njit(cache=True)
def min_jerk(rho: float, start: float, end: float) -> tuple[float, float, float]:
    """(p, dp/dρ, d²p/dρ²) of the minimum-jerk curve from ``start`` (ρ = 0) to ``end`` (ρ = 1)."""
    s, ds, dds = min_jerk_shape(rho)
    d = end - start
    return start + d * s, d * ds, d * dds


@njit(cache=True)
def min_jerk_piece(rho: float, rho0: float, rho1: float, start: float,
                   end: float) -> tuple[float, float, float]:
    """Minimum-jerk from ``start`` at ρ0 to ``end`` at ρ1 (derivatives w.r.t. ρ)."""
    w = rho1 - rho0
    p, dp, ddp = min_jerk((rho - rho0) / w, start, end)
    return p, dp / w, ddp / (w * w)
