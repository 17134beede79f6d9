"""Compliant point-foot ground contact: Hunt–Crossley normal force and stick-spring friction.

Normal force (Marhefka & Orin 1999, eq. 2; λ = 3/2 α k, their eq. 12)::

    F_n = max(0, k δⁿ + λ δⁿ δ̇) = max(0, k δⁿ (1 + 3/2 α δ̇)),   δ = −y_foot > 0

Tangential force: the viscoelastic stick-spring ("bristle") model of Featherstone, *Rigid
Body Dynamics Algorithms* §11.8 (as in RigidBodyDynamics.jl's ViscoelasticCoulombModel),
with one extra state per foot, the spring deflection z = x_foot − x_anchor:

* stick force  f_s = −k_t z − b_t v  (v: foot tangential velocity);
* cone F_c = μ F_n; if |f_s| ≤ F_c the foot sticks: f = f_s, ż = v (anchor fixed);
* otherwise it slides with slip velocity v_s (anchor moving) chosen so that
  f = f_s + b_t v_s = −sign(v_s) (F_c + μ_v F_n |v_s|), i.e.
  v_s = −sign(f_s) (|f_s| − F_c) / (b_t + μ_v F_n),  ż = v − v_s.

Both branches agree on |f_s| = F_c, so f and ż are continuous. A sticking foot holds any
load inside the cone with zero steady drift (ż = v → 0 at rest). Without contact (F_n = 0)
f = 0 and the deflection relaxes, ż = −k_t z / b_t. A single coefficient μ serves for
stiction and sliding (μ_s = μ_d), which keeps the model free of discrete modes; μ_v is an
extra viscous (velocity-proportional, load-scaled) sliding friction in s/m.

All functions are numba-compatible scalar code (compiled where numba is used, plain Python
inside FMUs).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._jit import njit
from .component import NON_NEGATIVE, POSITIVE, between
from .params import check_positive

GAP_RATE_LENGTH = 0.01   # m, see contact_gap
# Valid ranges of ContactParams (named contact.<field> in messages)
CONTACT_RANGES = {"k": POSITIVE, "n": between(1.0, 3.0), "alpha": NON_NEGATIVE,
                  "mu": NON_NEGATIVE, "mu_v": NON_NEGATIVE, "k_t": POSITIVE, "b_t": POSITIVE}


@dataclass(frozen=True)
class ContactParams:
    """Ground contact of each point foot (SI). See docs/biped.md for the choice of values.

    k [N/m^n], n [-], alpha [s/m] (Hunt–Crossley, λ = 1.5 α k); mu [-] Coulomb coefficient
    (stiction = sliding); mu_v [s/m] viscous sliding friction per newton of normal load;
    k_t [N/m], b_t [N s/m] stick spring and damper.
    """

    k: float = 5.0e6
    n: float = 1.5
    alpha: float = 2.0
    mu: float = 0.8
    mu_v: float = 0.0
    k_t: float = 1.0e5
    b_t: float = 1.5e3

    def __post_init__(self):
        for name, valid in CONTACT_RANGES.items():
            valid.check("contact." + name, getattr(self, name))

    def array(self) -> np.ndarray:
        return np.array([self.k, self.n, self.alpha, self.mu, self.mu_v, self.k_t, self.b_t])


@njit(cache=True)
def hunt_crossley(delta, ddelta, k, n, alpha):
    """Normal force for penetration δ (m, > 0 in contact) and its rate δ̇ (m/s)."""
    if delta <= 0.0:
        return 0.0
    f = k * delta ** n * (1.0 + 1.5 * alpha * ddelta)
    return f if f > 0.0 else 0.0


@njit(cache=True)
def contact_gap(delta, ddelta, alpha):
    """Signed contact function g, < 0 exactly when F_n > 0, 0 on the boundary of contact.

    F_n > 0 needs both δ > 0 and 1 + 3/2 α δ̇ > 0, so g = max(−δ, −ℓ (1 + 3/2 α δ̇)): the
    foot height, or the Hunt–Crossley damping factor scaled by ℓ = ``GAP_RATE_LENGTH`` to a
    length. A foot meets the ground and (when it is lifted slowly) leaves it through a zero of
    its height; pulled off fast it leaves where the damping factor reaches 0 while still in
    the ground. Either way the other argument is negative there, so g follows one smooth
    function of time through its zero (a root finder converges fast on it). ℓ sets only where
    g switches between its arguments, at 1 + 3/2 α δ̇ = δ/ℓ inside the contact.
    """
    return max(-delta, -GAP_RATE_LENGTH * (1.0 + 1.5 * alpha * ddelta))


@njit(cache=True)
def contact_potential(delta, k, n):
    """Elastic energy of the normal spring, k δ^(n+1) / (n+1)."""
    if delta <= 0.0:
        return 0.0
    return k * delta ** (n + 1.0) / (n + 1.0)


@njit(cache=True)
def stick_spring(z, v, fn, mu, mu_v, k_t, b_t):
    """(tangential force f, dz/dt, sticking?) of the stick-spring friction model."""
    fs = -k_t * z - b_t * v
    fc = mu * fn
    if abs(fs) <= fc:
        return fs, v, True
    sgn = 1.0 if fs > 0.0 else -1.0
    vs = -sgn * (abs(fs) - fc) / (b_t + mu_v * fn)
    return fs + b_t * vs, v - vs, False


def static_sink(load: float, params: ContactParams) -> float:
    """Static penetration (m) under a normal load (N): (F/k)^(1/n)."""
    return (check_positive("load", load) / params.k) ** (1.0 / params.n)


__all__ = ["ContactParams", "hunt_crossley", "contact_gap", "contact_potential",
           "stick_spring", "static_sink"]
