"""Gait references reparametrised on the forward position (paper eq. 11, Sec. III).

A natural gait's hip height y°(x) and forward speed ẋ°(x) over one step are approximated by
Fourier series, as the paper does (no analytic solution of the spring-loaded pendulum exists).

Phase variable. The paper parametrises on x; *which* x origin it uses is left to its ref.
[11]. Here the phase is measured from the most recent footfall: s = x − c_last, with c_last the
stance foot in single support and the leading foot in double support. It resets at every
touch-down, exactly where the new leg lands, so the reference can never run a whole step out
of phase with the body (a reference reset at VLO can: a touch-down before the hip passes over
the stance foot means the reset never comes, see the paper's conclusion). Over one step s
runs from −L0 cos α0 (touch-down) to the next touch-down, one step length L_g later, so the
series is periodic in θ = (s + L0 cos α0) / L_g.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from plant.gaits import GaitSystem, find_gaits
from plant.normalise import NaturalGait
from plant.params import SslipParams, check_positive
from plant.sslip import SslipSimulator

FIT_SAMPLES = 1200
MAX_HARMONICS = 60


@dataclass(frozen=True)
class GaitSpec:
    """A natural gait to look up: (α0, ζ̃, β0) and average Froude number (Sec. IV)."""

    alpha0: float          # rad
    zeta_n: float
    beta0: float           # rad
    froude: float
    y0_guess: float | None = None
    name: str = ""

    def find(self, lam_ratio: float = 1.0) -> NaturalGait:
        system = GaitSystem(self.alpha0, self.zeta_n, self.beta0, lam_ratio)
        return find_gaits(system, self.froude, self.y0_guess, with_floquet=False)[0]


SLOW_GAIT = GaitSpec(math.radians(70), 0.224, math.radians(170), 0.259, 0.9654, "slow")
FAST_GAIT = GaitSpec(math.radians(65), 0.224, math.radians(170), 0.457, 0.9178, "fast")


@dataclass(frozen=True)
class FourierReference:
    """y*(s) and ẋ*(s) as Fourier series in θ = (s − s_td)/L_g (SI units).

    ``y_coef``/``v_coef`` hold [a0, a1, b1, a2, b2, ...]; ``alpha0`` is the gait's angle of
    attack (also the touch-down command), s_td = −L0 cos α0.

    A reference taken from one measured step (the biped's) may add to ẋ* the term
    J·impact_saw(φ) (``v_jump``, :func:`impact_saw`) in the phase since the last footfall,
    φ = (s − s_ff)/L_g held in [0, 1]: the series stays smooth while ẋ* drops by J within
    ``v_jump_width`` of φ_j = ``v_jump_phase``, just after the footfall, as ẋ does at the
    impact, wherever the foot lands (s_ff = s_td when no footfall is known). Such a
    reference also sets ``clamp_phase``: θ is held in [0, 1] (the step's end values, zero
    slopes) so that a step longer or shorter than the reference's does not wrap the series
    across the impact before the footfall does.
    """

    y_coef: np.ndarray
    v_coef: np.ndarray
    step_length: float
    alpha0: float
    L0: float
    y_fit_error: float = math.nan
    v_fit_error: float = math.nan
    name: str = ""
    v_jump: float = 0.0
    v_jump_phase: float = 0.0
    v_jump_width: float = 0.0
    clamp_phase: bool = False

    @property
    def harmonics(self) -> int:
        return (len(self.y_coef) - 1) // 2

    @property
    def s_td(self) -> float:
        return -self.L0 * math.cos(self.alpha0)

    def evaluate(self, s: float, s_footfall: float = math.nan):
        """(y*, dy*/dx, d²y*/dx², ẋ*, dẋ*/dx) at phase s (ds/dx = 1), the last footfall at
        phase ``s_footfall``."""
        w = 2.0 * math.pi / self.step_length
        x = s - self.s_td
        held = self.clamp_phase and not 0.0 <= x <= self.step_length
        if held:
            x = min(max(x, 0.0), self.step_length)
        theta = w * x
        y, dy, ddy = self.y_coef[0], 0.0, 0.0
        v, dv = self.v_coef[0], 0.0
        for k in range(1, self.harmonics + 1):
            c, sn = math.cos(k * theta), math.sin(k * theta)
            kw = k * w
            ay, by = self.y_coef[2 * k - 1], self.y_coef[2 * k]
            av, bv = self.v_coef[2 * k - 1], self.v_coef[2 * k]
            y += ay * c + by * sn
            dy += kw * (by * c - ay * sn)
            ddy -= kw * kw * (ay * c + by * sn)
            v += av * c + bv * sn
            dv += kw * (bv * c - av * sn)
        if held:
            dy = ddy = dv = 0.0
        if self.v_jump:
            vj, dvj = self._jump(s, s_footfall)
            v, dv = v + vj, dv + dvj
        return y, dy, ddy, v, dv

    def _jump(self, s: float, s_footfall: float) -> tuple[float, float]:
        """The impact term J·impact_saw(φ) and its slope d/dx."""
        s_ff = s_footfall if math.isfinite(s_footfall) else self.s_td
        phi = (s - s_ff) / self.step_length
        value, slope = impact_saw(phi, self.v_jump_phase, self.v_jump_width)
        return self.v_jump * value, self.v_jump * slope / self.step_length


def impact_saw(phi: float, phi_j: float, width: float) -> tuple[float, float]:
    """(g, dg/dφ) of g(φ) = φ − ½ − ramp((φ − φ_j)/width + ½), ramp clipped to [0, 1], φ held
    in [0, 1]: slope 1 except a drop by 1 over [φ_j − width/2, φ_j + width/2] (a jump at φ_j
    for width 0); g(0) = g(1) when the drop lies inside the step."""
    if not 0.0 <= phi <= 1.0:
        return impact_shape(min(max(phi, 0.0), 1.0), phi_j, width), 0.0
    in_drop = width > 0.0 and abs(phi - phi_j) < 0.5 * width
    return impact_shape(phi, phi_j, width), 1.0 - (1.0 / width if in_drop else 0.0)


def impact_shape(phi, phi_j: float, width: float):
    """g(φ) = φ − ½ − ramp((φ − φ_j)/width + ½) for φ in [0, 1] (scalar or array)."""
    return phi - 0.5 - _impact_ramp(phi, phi_j, width)


def _impact_ramp(phi, phi_j, width):
    """0 before the drop, 1 after it, linear across its width (a step for width 0)."""
    if width <= 0.0:
        return np.greater_equal(phi, phi_j) * 1.0
    return np.clip((phi - phi_j) / width + 0.5, 0.0, 1.0)


def blend(a: FourierReference, b: FourierReference, w: float) -> FourierReference:
    """Linear blend of two references' coefficients, step length and α0 (w = 0 → a, 1 → b)."""
    if w <= 0.0:
        return a
    if w >= 1.0:
        return b
    impact = lambda r: (r.v_jump_phase, r.v_jump_width, r.clamp_phase)   # noqa: E731
    if impact(a) != impact(b):
        raise ValueError(f"blend: references {a.name!r} and {b.name!r} differ in the impact "
                         f"term's phase, width or clamping: {impact(a)} vs {impact(b)}")
    n = max(len(a.y_coef), len(b.y_coef))
    pad = lambda c: np.pad(c, (0, n - len(c)))  # noqa: E731
    mix = lambda p, q: (1 - w) * p + w * q      # noqa: E731
    return replace(a, y_coef=mix(pad(a.y_coef), pad(b.y_coef)),
                   v_coef=mix(pad(a.v_coef), pad(b.v_coef)),
                   step_length=mix(a.step_length, b.step_length), alpha0=mix(a.alpha0, b.alpha0),
                   v_jump=mix(a.v_jump, b.v_jump),
                   name=f"{a.name}->{b.name}@{w:.3g}")


def sample_step(gait: NaturalGait, params: SslipParams, n: int = FIT_SAMPLES):
    """(s, y, ẋ) along one step of the natural gait on the SI system ``params``."""
    si = gait.to_si(params.m, params.lam1, params.lam2, params.g)
    sim = SslipSimulator(params, si["y0"], si["vx0"], si["vy0"], gait.alpha0,
                         rtol=1e-11, atol=1e-12)
    rows = []
    for t in np.linspace(0.0, si["period"], n, endpoint=False):
        sim.advance(t)
        feet = sim.loaded_feet()
        rows.append((sim.x - feet[-1][1], sim.y, sim.vx))
    return np.array(rows).T, si


def design_matrix(theta: np.ndarray, harmonics: int) -> np.ndarray:
    """Columns [1, cos 2πθ, sin 2πθ, ..., cos 2πKθ, sin 2πKθ] (θ in periods)."""
    cols = [np.ones_like(theta)]
    for k in range(1, harmonics + 1):
        cols += [np.cos(2 * np.pi * k * theta), np.sin(2 * np.pi * k * theta)]
    return np.column_stack(cols)


def fit_reference(gait: NaturalGait, params: SslipParams, tol_y: float = 1e-6,
                  tol_v: float = 1e-4, max_harmonics: int = MAX_HARMONICS,
                  name: str = "") -> FourierReference:
    """The smallest least-squares series whose max fit errors over the sampled step are
    below tol_y·L0 (height) and tol_v·√(gL0) (speed); the errors reached are recorded."""
    check_positive("tol_y", tol_y)
    check_positive("tol_v", tol_v)
    (s, y, v), si = sample_step(gait, params)
    L0, Lg = params.L0, si["step_length"]
    X = design_matrix((s + L0 * math.cos(gait.alpha0)) / Lg, max_harmonics)
    v_scale = math.sqrt(params.g * L0)
    for k in range(1, max_harmonics + 1):
        Xk = X[:, :2 * k + 1]
        cy, cv = (np.linalg.lstsq(Xk, f, rcond=None)[0] for f in (y, v))
        ey = np.max(np.abs(Xk @ cy - y)) / L0
        ev = np.max(np.abs(Xk @ cv - v)) / v_scale
        if ey < tol_y and ev < tol_v:
            break
    return FourierReference(cy, cv, Lg, gait.alpha0, L0, float(ey), float(ev), name)


def reference_for(spec: GaitSpec, params: SslipParams, **fit_options) -> FourierReference:
    """Find the natural gait of ``spec`` and fit its reference on the SI system ``params``."""
    gait = spec.find(params.lam1 / params.lam2)
    return fit_reference(gait, params, name=spec.name, **fit_options)


# --- precomputed references shipped with an FMU ------------------------------------------
def reference_key(spec: GaitSpec, params: SslipParams) -> str:
    """Everything a fitted reference depends on, as a string."""
    return json.dumps({"alpha0": spec.alpha0, "zeta_n": spec.zeta_n, "beta0": spec.beta0,
                       "froude": spec.froude, "y0_guess": spec.y0_guess, "m": params.m,
                       "lam1": params.lam1, "lam2": params.lam2, "g": params.g},
                      sort_keys=True)


def write_store(path: Path, pairs) -> None:
    """Save fitted references, keyed by :func:`reference_key`, as JSON."""
    store = {reference_key(spec, params): reference_record(reference_for(spec, params))
             for spec, params in pairs}
    Path(path).write_text(json.dumps(store, indent=1, sort_keys=True))


def load_or_fit(spec: GaitSpec, params: SslipParams, store_path: Path) -> FourierReference:
    """The stored reference of (spec, params) if the store has it, else a fresh fit."""
    store = json.loads(Path(store_path).read_text()) if Path(store_path).exists() else {}
    record = store.get(reference_key(spec, params))
    return reference_for(spec, params) if record is None else reference_from_record(record)


def reference_from_record(record: dict) -> FourierReference:
    """Inverse of :func:`reference_record`."""
    return FourierReference(np.array(record["y_coef"], float), np.array(record["v_coef"], float),
                            record["step_length"], record["alpha0"], record["L0"],
                            record.get("y_fit_error", math.nan),
                            record.get("v_fit_error", math.nan), record.get("name", ""),
                            record.get("v_jump", 0.0), record.get("v_jump_phase", 0.0),
                            record.get("v_jump_width", 0.0), record.get("clamp_phase", False))


def reference_record(ref: FourierReference) -> dict:
    """A reference as plain JSON-able data (coefficients, step length, α0, L0, fit errors)."""
    return {"y_coef": ref.y_coef.tolist(), "v_coef": ref.v_coef.tolist(),
            "step_length": ref.step_length, "alpha0": ref.alpha0, "L0": ref.L0,
            "y_fit_error": ref.y_fit_error, "v_fit_error": ref.v_fit_error, "name": ref.name,
            "v_jump": ref.v_jump, "v_jump_phase": ref.v_jump_phase,
            "v_jump_width": ref.v_jump_width, "clamp_phase": ref.clamp_phase}
