"""Natural gaits of the passive S-SLIP (paper Sec. II-C/D, Fig. 3).

Everything here runs in the unit system m = g = L0 = 1 (:func:`plant.normalise.unit_system`),
so states are the normalised ones of eqs. (8)–(10) and a velocity is a Froude number.

* :func:`vlo_map` — the VLO→VLO Poincaré map z = (ỹ, p̃x, p̃y) ↦ z' of one step.
* :func:`trace_family` — the one-parameter family of fixed points at given (α0, ζ̃, β0),
  followed by pseudo-arclength continuation, so folds in energy *and* speed are passed.
* :func:`find_gaits` — all fixed points at a target average Froude number, each refined by
  Newton on [ỹ' − ỹ, p̃y' − p̃y, Fr − Fr*] (speed, not energy, parametrises the family).
* :func:`floquet_multipliers` — the two non-trivial eigenvalues of the map reduced to the
  energy surface: J restricted to ker ∇H̃, which the map leaves invariant.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ._jit import COMPILED
from .component import between
from .normalise import NaturalGait, unit_system
from .params import (BETA0_RANGE, ZETA_N_RANGE, SslipParams, check_alpha0, check_finite,
                     check_positive)
from .sslip import SslipSimulator

MAP_RTOL, MAP_ATOL = 1e-12, 1e-13
FD_STEP = 1e-6
NEWTON_TOL = 1e-12
T_MAX_STEP = 20.0
# s of wall time find_gaits spends tracing a family before giving up (the kernels in plain
# Python are some 30x slower, and get the time to trace the same family)
SEARCH_BUDGET = 10.0 if COMPILED else 300.0
FROUDE_MAX = 1.0  # normalised time allowed for one step before "no VLO reached"


class GaitNotFound(ValueError):
    """No natural gait at the requested speed; carries the speed range that exists there."""

    def __init__(self, message: str, froude_range: tuple[float, float] | None):
        super().__init__(message)
        self.froude_range = froude_range


@dataclass(frozen=True)
class StepResult:
    """One evaluation of the VLO map: ``outcome`` is "vlo" on success, else the failure."""

    outcome: str
    z: np.ndarray          # (ỹ, p̃x, p̃y) at the next VLO
    period: float
    step_length: float

    @property
    def ok(self) -> bool:
        return self.outcome == "vlo"

    @property
    def froude(self) -> float:
        return self.step_length / self.period


@dataclass(frozen=True)
class GaitSystem:
    """(α0, ζ̃, β0, λ1:λ2): what fixes the family of natural gaits."""

    alpha0: float
    zeta_n: float
    beta0: float
    lam_ratio: float = 1.0

    def __post_init__(self):
        check_alpha0(self.alpha0)
        ZETA_N_RANGE.check("zeta", self.zeta_n)
        BETA0_RANGE.check("beta0", self.beta0)
        check_positive("lam_ratio", self.lam_ratio)

    @property
    def params(self) -> SslipParams:
        return unit_system(self.beta0, self.zeta_n, self.lam_ratio)

    @property
    def y_td(self) -> float:
        return math.sin(self.alpha0)

    @classmethod
    def from_degrees(cls, alpha0_deg, zeta_n, beta0_deg, lam_ratio=1.0) -> "GaitSystem":
        return cls(math.radians(check_finite("alpha0", alpha0_deg)), zeta_n,
                   math.radians(check_finite("beta0", beta0_deg)), lam_ratio)


def vlo_map(system: GaitSystem, z, params: SslipParams | None = None) -> StepResult:
    """One step from VLO (x = c1 = 0, state z) to the next VLO, relabelled (Sec. II-A)."""
    y, px, py = (float(v) for v in z)
    nan3 = np.full(3, math.nan)
    if not (0.0 < y <= 1.0) or not px > 0.0:
        return StepResult("outside_single_support" if px > 0.0 else "backwards", nan3,
                          math.nan, math.nan)
    sim = SslipSimulator(params or system.params, y, px, py, system.alpha0,
                         rtol=MAP_RTOL, atol=MAP_ATOL)
    events = sim.advance(T_MAX_STEP, stop_after_vlo=True)
    if not events or events[-1].kind != "vlo" or sim.liftoffs < 1:
        outcome = events[-1].kind if events and events[-1].is_failure else "no_vlo"
        return StepResult(outcome, nan3, math.nan, math.nan)
    return StepResult("vlo", np.array([sim.y, sim.vx, sim.vy]), sim.t, sim.x)


def energy_n(system: GaitSystem, z) -> float:
    """H̃ at VLO (x = c1): ½|p̃|² + ỹ + ½ ζ̃ (β0 − β1)² (Sec. II-B with eq. 7)."""
    y, px, py = z
    p = system.params
    cb = (p.lam1 ** 2 + p.lam2 ** 2 - y * y) / (2 * p.lam1 * p.lam2)
    beta = math.acos(min(1.0, max(-1.0, cb)))
    return 0.5 * (px * px + py * py) + y + 0.5 * p.zeta0 * (p.beta0 - beta) ** 2


def _map_jacobian(system, z, base: StepResult):
    """Central-difference Jacobian of z ↦ (z', Fr); None where a perturbed step fails."""
    jac = np.empty((4, 3))
    for j in range(3):
        dz = np.zeros(3)
        dz[j] = FD_STEP
        hi, lo = vlo_map(system, z + dz), vlo_map(system, z - dz)
        if not (hi.ok and lo.ok):
            return None
        jac[:3, j] = (hi.z - lo.z) / (2 * FD_STEP)
        jac[3, j] = (hi.froude - lo.froude) / (2 * FD_STEP)
    return jac


def periodicity_residual(step: StepResult, z) -> np.ndarray:
    """[ỹ' − ỹ, p̃y' − p̃y]; p̃x' − p̃x follows from energy conservation."""
    return np.array([step.z[0] - z[0], step.z[2] - z[2]])


def _newton(system, z, residual_fn, jac_rows, max_iter=30):
    """Minimum-norm damped Newton on residual_fn(step, z) with FD Jacobian rows."""
    z = np.asarray(z, dtype=float)
    step = vlo_map(system, z)
    if not step.ok:
        return None, step
    r = residual_fn(step, z)
    for _ in range(max_iter):
        if np.max(np.abs(r)) < NEWTON_TOL:
            return z, step
        jac = _map_jacobian(system, z, step)
        if jac is None:
            return None, step
        J = jac_rows(jac)
        dz = -np.linalg.lstsq(J, r, rcond=None)[0]
        lam = 1.0
        while lam > 1e-4:
            z_try = z + lam * dz
            s_try = vlo_map(system, z_try)
            if s_try.ok:
                r_try = residual_fn(s_try, z_try)
                if np.max(np.abs(r_try)) < np.max(np.abs(r)) * (1 - 0.25 * lam) or lam < 1e-3:
                    z, step, r = z_try, s_try, r_try
                    break
            lam *= 0.5
        else:
            return None, step
    return (z, step) if np.max(np.abs(r)) < 1e3 * NEWTON_TOL else (None, step)


def _fixed_point_rows(jac):
    return np.vstack([jac[0] - [1, 0, 0], jac[2] - [0, 0, 1]])


def refine_on_family(system: GaitSystem, z):
    """Newton onto the family of fixed points from a nearby z (2 equations, 3 unknowns)."""
    return _newton(system, z, periodicity_residual, _fixed_point_rows)


def refine_at_speed(system: GaitSystem, z, froude: float):
    """Newton onto the fixed point with average Froude number ``froude``."""
    def residual(step, zz):
        return np.append(periodicity_residual(step, zz), step.froude - froude)

    return _newton(system, z, residual, lambda jac: np.vstack([_fixed_point_rows(jac), jac[3]]))


def floquet_multipliers(system: GaitSystem, z) -> tuple[complex, complex]:
    """Eigenvalues of the VLO map reduced to fixed energy (the map preserves H̃).

    DP maps ker ∇H̃ into itself, so with an orthonormal basis B of that plane the reduced map's
    Jacobian is Bᵀ DP B; its eigenvalues are the two non-trivial multipliers.
    """
    base = vlo_map(system, z)
    jac = _map_jacobian(system, np.asarray(z, float), base)
    if jac is None:
        return (complex(math.nan), complex(math.nan))
    return energy_surface_multipliers(system, z, jac[:3])


def energy_surface_multipliers(system: GaitSystem, z, jac) -> tuple[complex, complex]:
    """The two eigenvalues of a 3×3 Jacobian ``jac`` of the VLO map at ``z`` restricted to
    the plane ker ∇H̃ (see :func:`floquet_multipliers`), larger modulus first."""
    z = np.asarray(z, float)
    grad = np.array([(energy_n(system, z + d) - energy_n(system, z - d)) / (2 * FD_STEP)
                     for d in np.eye(3) * FD_STEP])
    basis = np.linalg.svd(grad[None, :])[2][1:].T   # 3×2, orthonormal, ⟂ ∇H̃
    eig = np.linalg.eigvals(basis.T @ np.asarray(jac, float) @ basis)
    eig = sorted(eig, key=lambda e: (-abs(e), -e.imag))
    return complex(eig[0]), complex(eig[1])


def make_gait(system: GaitSystem, z, step: StepResult, with_floquet=True) -> NaturalGait:
    r = periodicity_residual(step, z)
    return NaturalGait(system.alpha0, system.zeta_n, system.beta0, float(z[0]), float(z[1]),
                       float(z[2]), system.lam_ratio, step.period, step.step_length,
                       step.froude, energy_n(system, z),
                       floquet_multipliers(system, z) if with_floquet else (),
                       float(np.max(np.abs(r))))


# --- the family of natural gaits -----------------------------------------------------------
def seed_points(system: GaitSystem, n_y=24, n_v=30, v_max=2.0):
    """Grid of VLO states (ỹ, p̃x, 0) ranked by periodicity residual: starting guesses.

    Heights are spaced linearly over (y_td, 1) and geometrically towards 1, where the
    families of nearly straight, stiff knees (β0 → 180°) live.
    """
    linear = np.linspace(system.y_td, 1.0, n_y + 2)[1:-1]
    near_rest = 1.0 - np.geomspace(1e-5, 0.5 * (1.0 - system.y_td), n_y // 2)  # stiff legs
    ys = np.unique(np.concatenate([linear, near_rest]))
    vs = np.linspace(0.02, v_max, n_v)
    scored = []
    for y in ys:
        for v in vs:
            z = np.array([y, v, 0.0])
            step = vlo_map(system, z)
            if step.ok:
                scored.append((float(np.max(np.abs(periodicity_residual(step, z)))), z))
    scored.sort(key=lambda t: t[0])
    return [z for _, z in scored]


def _tangent(system, z, previous=None):
    jac = _map_jacobian(system, z, None)
    if jac is None:
        return None
    t = np.linalg.svd(_fixed_point_rows(jac))[2][-1]
    if previous is not None and t @ previous < 0:
        t = -t
    return t


def _continue(system, z, t, ds, max_points, froude_max, deadline=None):
    """Pseudo-arclength continuation of the fixed-point curve from z along tangent t, until
    the family ends (the map fails or Newton cannot follow), Fr exceeds ``froude_max`` or
    the ``deadline`` (time.monotonic()) passes."""
    points = []
    for _ in range(max_points):
        if _expired(deadline):
            return points
        for _attempt in range(6):
            z_pred = z + ds * t

            def residual(step, zz, z_pred=z_pred, t=t):
                return np.append(periodicity_residual(step, zz), t @ (zz - z_pred))

            z_new, step = _newton(system, z_pred, residual,
                                  lambda jac, t=t: np.vstack([_fixed_point_rows(jac), t]),
                                  max_iter=12)
            if z_new is not None:
                break
            ds *= 0.5
        else:
            return points
        t_new = _tangent(system, z_new, t)
        if t_new is None:
            return points
        points.append((z_new, step))
        if step.froude > froude_max:
            return points
        z, t = z_new, t_new
        ds = min(ds * 1.3, 0.02)
    return points


def _expired(deadline) -> bool:
    return deadline is not None and time.monotonic() > deadline


def trace_family(system: GaitSystem, max_points=200, ds=0.005, seeds=None,
                 froude_max=FROUDE_MAX, deadline=None):
    """Fixed points of the VLO map at (α0, ζ̃, β0), ordered along the family curve.

    The curve is followed up to ``froude_max`` (default 1, the walking limit of an inverted
    pendulum, v²/(gL0) < 1; the S-SLIP family itself goes on to near-level, all-double-
    support gaits far beyond it), or as far as it got when the ``deadline``
    (time.monotonic()) passes. Returns a list of (z, StepResult); empty if none found.
    """
    for z0 in (seeds if seeds is not None else seed_points(system))[:8]:
        if _expired(deadline):
            return []
        z, step = refine_on_family(system, z0)
        if z is None:
            continue
        t = _tangent(system, z)
        if t is None:
            continue
        fwd = _continue(system, z, t, ds, max_points, froude_max, deadline)
        bwd = _continue(system, z, -t, ds, max_points, froude_max, deadline)
        return bwd[::-1] + [(z, step)] + fwd
    return []


def froude_range(family) -> tuple[float, float] | None:
    if not family:
        return None
    fr = [s.froude for _, s in family]
    return min(fr), max(fr)


def find_gaits(system: GaitSystem, froude: float, y0_guess: float | None = None,
               family=None, with_floquet: bool = True) -> list[NaturalGait]:
    """All natural gaits with average Froude number ``froude`` (highest ỹ0 first).

    With ``y0_guess`` only the fixed point reached by Newton from (ỹ0_guess, Fr, 0) is returned.
    Raises GaitNotFound, with the speed range found, when there is none, or none within the
    part of the family traced in ``SEARCH_BUDGET`` seconds.
    """
    froude = check_positive("froude", froude)
    if y0_guess is not None:
        check_finite("y0_guess", y0_guess)
        z, step = refine_at_speed(system, np.array([y0_guess, froude, 0.0]), froude)
        if z is not None:
            return [make_gait(system, z, step, with_floquet)]
    searched = ""
    where = (f"alpha0 = {math.degrees(system.alpha0):g} deg, zeta = {system.zeta_n:g}, "
             f"beta0 = {math.degrees(system.beta0):g} deg, lambda1:lambda2 = "
             f"{system.lam_ratio:g}")
    if family is None:
        deadline = time.monotonic() + SEARCH_BUDGET
        family = trace_family(system, froude_max=max(FROUDE_MAX, 1.5 * froude),
                              deadline=deadline)
        if _expired(deadline):   # not "none exists": the family was not traced to its ends
            searched = (f" (the search stopped after {SEARCH_BUDGET:g} s, before the whole "
                        f"family was traced; a y0 guess searches near one height)")
    rng = froude_range(family)
    if rng is None:
        raise GaitNotFound(("no natural gait was found at " if searched else
                            "no natural gait exists at ") + where + searched, None)
    gaits = []
    for (za, sa), (zb, sb) in zip(family, family[1:]):
        if (sa.froude - froude) * (sb.froude - froude) <= 0 and sa.froude != sb.froude:
            w = (froude - sa.froude) / (sb.froude - sa.froude)
            z, step = refine_at_speed(system, za + w * (zb - za), froude)
            if z is not None and not any(np.allclose(z, [g.y0_n, g.px0_n, g.py0_n], atol=1e-7)
                                         for g in gaits):
                gaits.append(make_gait(system, z, step, with_floquet))
    if not gaits:
        raise GaitNotFound(
            f"no natural gait at Froude number {froude:g} for {where}: natural gaits found "
            f"there span Fr {rng[0]:.4g} to {rng[1]:.4g}{searched}", rng)
    if y0_guess is not None:
        gaits.sort(key=lambda g: abs(g.y0_n - y0_guess))
        return gaits[:1]
    return sorted(gaits, key=lambda g: -g.y0_n)


Y0_GUESS_RANGE = between(0.0, 1.0, open_low=True)   # a normalised VLO height ỹ0


def check_y0_guess(y0_guess: float | None):
    return None if y0_guess is None else Y0_GUESS_RANGE.check("y0_guess", y0_guess)

