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

A reference may instead be fitted on the stance-leg angle (``angle_phase``; the paper's
Sec. VIII suggestion): s = L0 sin α0 · (x − c_last)/(y − g_last) = L0 sin α0 · tan φ, φ the
angle from the vertical of the leg of the last footfall. It equals x − c_last at both ends of
the step (the hip at y_td), so the same period L_g and origin −L0 cos α0 hold
(controller.stiffness_law gives the law's terms on it).
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, fields, replace
from pathlib import Path

import numpy as np
from scipy.linalg import solve_triangular

from plant._jit import COMPILED, njit
from plant.component import FINITE, NON_NEGATIVE, POSITIVE, ParameterError
from plant.gaits import GaitSystem, find_gaits
from plant.normalise import NaturalGait
from plant.params import ALPHA0_RANGE, SslipParams, check_positive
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
PAPER_GAITS = {"slow": SLOW_GAIT, "fast": FAST_GAIT}   # by the names the commands take


def paper_gait(name: str) -> GaitSpec:
    """Sec. IV's gait ``name`` ("slow" or "fast"); ValueError naming the choices."""
    if name not in PAPER_GAITS:
        raise ValueError(f"gait must be one of {list(PAPER_GAITS)}, got {name!r}")
    return PAPER_GAITS[name]


# Layout of FourierReference.kernel_data, the reference as one flat float vector for the
# per-sample kernel :func:`fourier_values`: a header, (a0 of y*, a0 of ẋ*), then per
# harmonic k = 1..K the four coefficients (a_k, b_k of y*, a_k, b_k of ẋ*).
REF_STEP_LENGTH, REF_PHASE_ORIGIN, REF_OMEGA, REF_CLAMP_PHASE = 0, 1, 2, 3
REF_V_JUMP, REF_V_JUMP_PHASE, REF_V_JUMP_WIDTH = 4, 5, 6
REF_MEANS = 7                      # a0 of y*, a0 of ẋ*
REF_HARMONICS = REF_MEANS + 2      # first of the 4 K harmonic coefficients

# Valid ranges of a FourierReference's numbers (its coefficients are finite)
REFERENCE_RANGES = {"step_length": POSITIVE, "alpha0": ALPHA0_RANGE, "L0": POSITIVE,
                    "v_jump": FINITE, "v_jump_phase": FINITE, "v_jump_width": NON_NEGATIVE}


@dataclass(frozen=True)
class FourierReference:
    """y*(s) and ẋ*(s) as Fourier series in θ = (s − s_td)/L_g (SI units), eq. (11).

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

    ``kernel_data`` is everything :func:`fourier_values` needs, flat (layout: the ``REF_*``
    indices), built once here: a read-only float64 array where the kernels are compiled, a
    tuple of floats where they run as plain Python (an FMU's default), whose indexing and
    arithmetic are several times faster there than numpy scalars' and give the same bits.
    A reference is immutable (its coefficient arrays are read-only copies), so controller
    copies share it.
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
    angle_phase: bool = False
    kernel_data: np.ndarray | tuple = field(init=False, repr=False, compare=False)
    angle_scale: float = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        y_coef, v_coef = _read_only(self.y_coef), _read_only(self.v_coef)
        if y_coef.ndim != 1 or v_coef.ndim != 1 or len(y_coef) != len(v_coef) \
                or len(y_coef) % 2 != 1:
            raise ParameterError(f"reference {self.name!r}: y_coef and v_coef must both hold "
                                 f"[a0, a1, b1, ...] (odd, equal lengths), got {len(y_coef)} "
                                 f"and {len(v_coef)}")
        what = f"reference {self.name!r}:" if self.name else "reference"
        for name, coef in (("y_coef", y_coef), ("v_coef", v_coef)):
            if not np.all(np.isfinite(coef)):
                bad = int(np.flatnonzero(~np.isfinite(coef))[0])
                raise ParameterError(f"{what} {name}[{bad}] = {float(coef[bad])!r} is not finite")
        for name, valid in REFERENCE_RANGES.items():
            valid.check(name, getattr(self, name), what=what)
        header = [self.step_length, -self.L0 * math.cos(self.alpha0),
                  2.0 * math.pi / self.step_length, float(self.clamp_phase), self.v_jump,
                  self.v_jump_phase, self.v_jump_width, y_coef[0], v_coef[0]]
        harmonics = np.column_stack([y_coef[1::2], y_coef[2::2], v_coef[1::2], v_coef[2::2]])
        data = kernel_vector(np.concatenate([header, harmonics.ravel()]))
        # Y = L0 sin α0 of a stance-leg-angle phase s = Y tan φ; 0 for the forward one
        angle_scale = self.L0 * math.sin(self.alpha0) if self.angle_phase else 0.0
        for name, value in (("y_coef", y_coef), ("v_coef", v_coef), ("kernel_data", data),
                            ("angle_scale", angle_scale)):
            object.__setattr__(self, name, value)

    def __reduce__(self):
        """Pickled and deep-copied through the constructor: the copy is read-only too, and
        ``kernel_data`` suits the unpickling process."""
        return type(self), tuple(getattr(self, f.name) for f in fields(self) if f.init)

    @property
    def harmonics(self) -> int:
        return (len(self.y_coef) - 1) // 2

    @property
    def s_td(self) -> float:
        return float(self.kernel_data[REF_PHASE_ORIGIN])

    def phase(self, x: float, y: float, c_last: float, g_last: float = 0.0) -> float:
        """s at hip (x, y), the last footfall at (c_last, g_last) (:func:`phase_of`)."""
        return phase_of(x, y, c_last, g_last, self.angle_scale)

    def evaluate(self, s: float, s_footfall: float = math.nan):
        """(y*, dy*/dx, d²y*/dx², ẋ*, dẋ*/dx) at phase s (ds/dx = 1), the last footfall at
        phase ``s_footfall``; plain floats (:func:`fourier_values`)."""
        return fourier_values(s, s_footfall, self.kernel_data)


def phase_mismatch(reference: "FourierReference", phase_origin: str) -> str:
    """Why ``reference`` cannot run under the controller phase ``phase_origin`` ("" if it
    can): the stance-leg angle needs a reference fitted on it, the other origins one on the
    forward position."""
    if reference.angle_phase == (phase_origin == "stance_angle"):
        return ""
    names = {True: "stance-leg angle", False: "forward position"}
    return (f"reference {reference.name!r} is on the {names[reference.angle_phase]}, the "
            f"controller's phase {phase_origin!r} needs one on the "
            f"{names[not reference.angle_phase]}")


def phase_of(x: float, y: float, c_last: float, g_last: float, angle_scale: float) -> float:
    """The reference phase s at hip (x, y), the last footfall at (c_last, g_last): x − c_last,
    or with ``angle_scale`` Y > 0 the stance-leg angle's Y tan φ = Y (x − c_last)/(y − g_last)."""
    if angle_scale:
        return angle_scale * (x - c_last) / (y - g_last)
    return x - c_last


def kernel_vector(values) -> np.ndarray | tuple:
    """Floats handed to the per-sample kernels as one vector: a read-only float64 array when
    they are compiled, else a tuple of Python floats (the same values)."""
    if COMPILED:
        return _read_only(values)
    return tuple(float(v) for v in values)


def _read_only(values) -> np.ndarray:
    array = np.array(values, float)
    array.setflags(write=False)
    return array


@njit(cache=True)
def fourier_values(s, s_footfall, ref):
    """(y*, dy*/dx, d²y*/dx², ẋ*, dẋ*/dx) of the reference ``ref`` (its ``kernel_data``) at
    phase s, the last footfall at phase ``s_footfall`` (NaN: none known), eq. (11).

    With the angle 2πθ = ω (s − s_td), ω = 2π/L_g: y* = a0 + Σ_k a_k cos 2πkθ + b_k sin 2πkθ,
    dy*/dx = Σ kω (b_k cos − a_k sin), d²y*/dx² = −Σ (kω)² (a_k cos + b_k sin), ẋ* alike.
    cos 2πkθ and sin 2πkθ come from one math.cos and one math.sin by the rotation
    e^{i(k+1)·2πθ} = e^{ik·2πθ} e^{i·2πθ} (as accurate here as a cos and a sin per harmonic:
    against extended precision, ≤ 7e-16 relative on y*, y*', ẋ*, 3e-15 on ẋ*' and 2e-14 on
    y*'', errors set by the sums), and the terms are summed in order of k, so that the
    compiled and the plain Python kernel give the same bits. Then the phase holding and the
    impact term (:class:`FourierReference`)."""
    step_length, omega = ref[REF_STEP_LENGTH], ref[REF_OMEGA]
    distance = s - ref[REF_PHASE_ORIGIN]           # from the touch-down phase: θ L_g
    held = ref[REF_CLAMP_PHASE] != 0.0 and not 0.0 <= distance <= step_length
    if held:
        distance = min(max(distance, 0.0), step_length)
    angle = omega * distance
    cos_1, sin_1 = math.cos(angle), math.sin(angle)
    cos_k, sin_k = 1.0, 0.0
    y, v = ref[REF_MEANS], ref[REF_MEANS + 1]
    dy = ddy = dv = 0.0
    j = REF_HARMONICS
    for k in range(1, (len(ref) - REF_HARMONICS) // 4 + 1):
        cos_k, sin_k = cos_k * cos_1 - sin_k * sin_1, sin_k * cos_1 + cos_k * sin_1
        ay, by, av, bv = ref[j], ref[j + 1], ref[j + 2], ref[j + 3]
        k_omega = k * omega
        y_k = ay * cos_k + by * sin_k
        y += y_k
        dy += k_omega * (by * cos_k - ay * sin_k)
        ddy -= k_omega * k_omega * y_k
        v += av * cos_k + bv * sin_k
        dv += k_omega * (bv * cos_k - av * sin_k)
        j += 4
    if held:
        dy = ddy = dv = 0.0
    v_jump = ref[REF_V_JUMP]
    if v_jump != 0.0:
        s_ff = s_footfall if math.isfinite(s_footfall) else ref[REF_PHASE_ORIGIN]
        value, slope = impact_saw((s - s_ff) / step_length, ref[REF_V_JUMP_PHASE],
                                  ref[REF_V_JUMP_WIDTH])
        v += v_jump * value
        dv += v_jump * slope / step_length
    return y, dy, ddy, v, dv


@njit(cache=True)
def impact_saw(phi, phi_j, width):
    """(g, dg/dφ) of g(φ) = φ − ½ − ramp((φ − φ_j)/width + ½), ramp clipped to [0, 1], φ held
    in [0, 1]: slope 1 except a drop by 1 over [φ_j − width/2, φ_j + width/2] (a jump at φ_j
    for width 0); g(0) = g(1) when the drop lies inside the step. Floats (per sample);
    :func:`impact_shape` is the same g on arrays."""
    held = min(max(phi, 0.0), 1.0)
    if width > 0.0:
        value = held - 0.5 - min(1.0, max(0.0, (held - phi_j) / width + 0.5))
    else:
        value = held - 0.5 - (1.0 if held >= phi_j else 0.0)
    if held != phi:
        return value, 0.0
    in_drop = width > 0.0 and abs(phi - phi_j) < 0.5 * width
    return value, 1.0 - (1.0 / width if in_drop else 0.0)


def impact_shape(phi: np.ndarray, phi_j: float, width: float) -> np.ndarray:
    """g(φ) = φ − ½ − ramp((φ − φ_j)/width + ½) for an array of φ in [0, 1] (a fit column):
    the ramp is 0 before the drop, 1 after it, linear across its width (a step for width 0)."""
    if width <= 0.0:
        ramp = np.greater_equal(phi, phi_j) * 1.0
    else:
        ramp = np.clip((phi - phi_j) / width + 0.5, 0.0, 1.0)
    return phi - 0.5 - ramp


def blend(a: FourierReference, b: FourierReference, w: float) -> FourierReference:
    """Linear blend of two references' coefficients, step length and α0 (w = 0 → a, 1 → b)."""
    if w <= 0.0:
        return a
    if w >= 1.0:
        return b
    impact = lambda r: (r.v_jump_phase, r.v_jump_width, r.clamp_phase, r.angle_phase)  # noqa: E731
    if impact(a) != impact(b):
        raise ValueError(f"blend: references {a.name!r} and {b.name!r} differ in the impact "
                         f"term's phase, width, clamping or phase variable: {impact(a)} vs "
                         f"{impact(b)}")
    n = max(len(a.y_coef), len(b.y_coef))
    pad = lambda c: np.pad(c, (0, n - len(c)))  # noqa: E731
    mix = lambda p, q: (1 - w) * p + w * q      # noqa: E731
    return replace(a, y_coef=mix(pad(a.y_coef), pad(b.y_coef)),
                   v_coef=mix(pad(a.v_coef), pad(b.v_coef)),
                   step_length=mix(a.step_length, b.step_length), alpha0=mix(a.alpha0, b.alpha0),
                   v_jump=mix(a.v_jump, b.v_jump),
                   name=f"{a.name}->{b.name}@{w:.3g}")


def sample_step(gait: NaturalGait, params: SslipParams, n: int = FIT_SAMPLES,
                angle_phase: bool = False):
    """(s, y, ẋ) along one step of the natural gait on the SI system ``params``; s the
    forward position from the last footfall or (``angle_phase``) L0 sin α0 · tan φ."""
    si = gait.to_si(params.m, params.lam1, params.lam2, params.g)
    # the gait's own knees (params.zeta0 may be another gait's: a controller's gait 2 is
    # fitted on the S-SLIP of its gait 1)
    sim = SslipSimulator(params, si["y0"], si["vx0"], si["vy0"], gait.alpha0,
                         zeta=(si["zeta0"], si["zeta0"]), rtol=1e-11, atol=1e-12)
    scale = params.L0 * math.sin(gait.alpha0) if angle_phase else 0.0
    rows = []
    for t in np.linspace(0.0, si["period"], n, endpoint=False):
        sim.advance(t)
        rows.append((phase_of(sim.x, sim.y, sim.loaded_feet()[-1][1], 0.0, scale), sim.y,
                     sim.vx))
    return np.array(rows).T, si


def design_matrix(theta: np.ndarray, harmonics: int) -> np.ndarray:
    """Columns [1, cos 2πθ, sin 2πθ, ..., cos 2πKθ, sin 2πKθ] (θ in periods)."""
    angles = np.multiply.outer(theta, 2 * np.pi * np.arange(1, harmonics + 1))
    X = np.empty((len(theta), 2 * harmonics + 1))
    X[:, 0] = 1.0
    X[:, 1::2] = np.cos(angles)
    X[:, 2::2] = np.sin(angles)
    return X


class NestedLeastSquares:
    """Least squares on the leading columns X[:, :p] of one design matrix, for every p, from
    one QR factorisation X = QR: X[:, :p] = Q[:, :p] R[:p, :p], so the fit on p columns is
    Q[:, :p] (Qᵀf)[:p] and its coefficients are R[:p, :p]⁻¹ (Qᵀf)[:p]. (The phase samples of
    a step are uniform in time, not in θ, so the Fourier columns are not orthogonal and the
    coefficients do change with the column count.) X must have full column rank."""

    def __init__(self, X: np.ndarray):
        self.q, self.r = np.linalg.qr(X)

    def max_errors(self, f: np.ndarray) -> np.ndarray:
        """Entry p − 1: max |fit − f| over the samples of the fit on the first p columns."""
        fitted = np.cumsum(self.q * (self.q.T @ f), axis=1)
        return np.max(np.abs(fitted - f[:, None]), axis=0)

    def coefficients(self, f: np.ndarray, columns: int) -> np.ndarray:
        """The least-squares coefficients of f on the first ``columns`` columns."""
        return solve_triangular(self.r[:columns, :columns], self.q[:, :columns].T @ f)

    def residual(self, f: np.ndarray) -> np.ndarray:
        """f minus its least-squares fit on all columns: f's part orthogonal to them (f a
        vector or one vector per column)."""
        return f - self.q @ (self.q.T @ f)


def fit_reference(gait: NaturalGait, params: SslipParams, tol_y: float = 1e-6,
                  tol_v: float = 1e-4, max_harmonics: int = MAX_HARMONICS,
                  name: str = "", angle_phase: bool = False) -> FourierReference:
    """The smallest least-squares series whose max fit errors over the sampled step are
    below tol_y·L0 (height) and tol_v·√(gL0) (speed), up to ``max_harmonics`` (which is
    kept if none is); the errors reached are recorded. One QR factorisation of the largest
    design matrix gives the fits of every harmonic count (:class:`NestedLeastSquares`)."""
    check_positive("tol_y", tol_y)
    check_positive("tol_v", tol_v)
    (s, y, v), si = sample_step(gait, params, angle_phase=angle_phase)
    L0, Lg = params.L0, si["step_length"]
    fits = NestedLeastSquares(design_matrix((s + L0 * math.cos(gait.alpha0)) / Lg,
                                            max_harmonics))
    # k = 1 ... max_harmonics harmonics: the fit on the first 2k + 1 columns
    ey = fits.max_errors(y)[2::2] / L0
    ev = fits.max_errors(v)[2::2] / math.sqrt(params.g * L0)
    good = np.flatnonzero((ey < tol_y) & (ev < tol_v))
    k = int(good[0]) + 1 if len(good) else max_harmonics
    columns = 2 * k + 1
    return FourierReference(fits.coefficients(y, columns), fits.coefficients(v, columns), Lg,
                            gait.alpha0, L0, float(ey[k - 1]), float(ev[k - 1]), name,
                            angle_phase=angle_phase)


def fit_series_with_impact(X: np.ndarray, theta: np.ndarray, f: np.ndarray, phases,
                           widths) -> tuple[np.ndarray, float, float, float]:
    """Least squares f ≈ X c + J·impact_shape(θ; θ_j, w) for every pair (w, θ_j) of
    ``widths`` × ``phases``, keeping the pair with the least residual (the first of equal
    ones, widths outermost). Returns (c, J, θ_j, w). One QR factorisation of X serves every
    pair: with f⊥ and g⊥ the parts of f and of the impact column g orthogonal to the
    columns of X, J = g⊥·f⊥ / g⊥·g⊥, the residual is f⊥ − J g⊥ and c fits f − J g on X."""
    fits = NestedLeastSquares(X)
    pairs = [(width, phase) for width in widths for phase in phases]
    impact = np.column_stack([impact_shape(theta, phase, width) for width, phase in pairs])
    impact_perp = fits.residual(impact)
    f_perp = fits.residual(f)
    jumps = (impact_perp.T @ f_perp) / np.einsum("ij,ij->j", impact_perp, impact_perp)
    rest = f_perp[:, None] - impact_perp * jumps
    best = int(np.argmin(np.einsum("ij,ij->j", rest, rest)))
    width, phase = pairs[best]
    return (fits.coefficients(f - jumps[best] * impact[:, best], X.shape[1]),
            float(jumps[best]), float(phase), width)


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
    """Inverse of :func:`reference_record`; ParameterError naming the key when ``record`` is
    not one (a key missing, a coefficient list not numbers, a value out of its range)."""
    if not isinstance(record, dict):
        raise ParameterError(f"a reference is a JSON object with keys {list(_RECORD_KEYS)}, "
                             f"got a {type(record).__name__}")
    missing = [key for key in _RECORD_KEYS if key not in record]
    if missing:
        raise ParameterError(f"the reference has no {', '.join(missing)}")
    for key in ("y_coef", "v_coef"):
        value = record[key]
        if not isinstance(value, list) or not all(
                isinstance(c, (int, float)) and not isinstance(c, bool) for c in value):
            raise ParameterError(f"reference {key} must be a list of numbers, got "
                                 f"{json.dumps(value)[:60]}")
    for key, kinds in _OPTIONAL_KEYS.items():
        value = record.get(key)
        if key in record and (not isinstance(value, kinds)
                              or isinstance(value, bool) and bool not in kinds):
            names = dict.fromkeys(_KIND_NAMES[kind] for kind in kinds)
            raise ParameterError(f"reference {key} = {json.dumps(value)[:40]} must be "
                                 f"{' or '.join(names)}")
    try:
        y_coef, v_coef = np.array(record["y_coef"], float), np.array(record["v_coef"], float)
    except OverflowError:
        raise ParameterError("reference y_coef/v_coef hold a number too large for a "
                             "float") from None
    return FourierReference(y_coef, v_coef,
                            record["step_length"], record["alpha0"], record["L0"],
                            _or_nan(record.get("y_fit_error")),
                            _or_nan(record.get("v_fit_error")), record.get("name", ""),
                            record.get("v_jump", 0.0), record.get("v_jump_phase", 0.0),
                            record.get("v_jump_width", 0.0), record.get("clamp_phase", False),
                            record.get("angle_phase", False))


_RECORD_KEYS = ("y_coef", "v_coef", "step_length", "alpha0", "L0")   # the required ones
# the optional ones and the JSON types they may take
_OPTIONAL_KEYS = {"name": (str,), "clamp_phase": (bool,), "angle_phase": (bool,), "y_fit_error": (int, float, type(None)),
                  "v_fit_error": (int, float, type(None)), "v_jump": (int, float),
                  "v_jump_phase": (int, float), "v_jump_width": (int, float)}
_KIND_NAMES = {str: "a string", bool: "true or false", int: "a number", float: "a number",
               type(None): "null"}


def _or_nan(value) -> float:
    """A fit error as strict JSON stores it: null (or absent) for none."""
    return math.nan if value is None else value


def reference_from_json(text: str) -> FourierReference:
    """A reference from the JSON text of :func:`reference_record` (ParameterError if it is
    not valid JSON or not a reference)."""
    try:
        record = json.loads(text)
    except ValueError as error:
        raise ParameterError(f"not valid JSON: {error}") from None
    return reference_from_record(record)


def read_reference_file(path) -> FourierReference:
    """The reference a reference.json holds (``vskwalk biped-passive`` writes one);
    ParameterError saying why it cannot be read or is not a reference."""
    path = Path(path)
    if path.is_dir():
        raise ParameterError("is a folder, not a reference file")
    try:
        text = path.read_text()
    except OSError as error:
        raise ParameterError(f"cannot be read: {error.strerror or error}") from None
    except UnicodeDecodeError:
        raise ParameterError("is not a text file") from None
    return reference_from_json(text)


def reference_record(ref: FourierReference) -> dict:
    """A reference as plain JSON-able data (coefficients, step length, α0, L0, fit errors);
    ``angle_phase`` only where set (records of the forward phase stay as they were)."""
    return {"y_coef": ref.y_coef.tolist(), "v_coef": ref.v_coef.tolist(),
            "step_length": ref.step_length, "alpha0": ref.alpha0, "L0": ref.L0,
            "y_fit_error": ref.y_fit_error, "v_fit_error": ref.v_fit_error, "name": ref.name,
            "v_jump": ref.v_jump, "v_jump_phase": ref.v_jump_phase,
            "v_jump_width": ref.v_jump_width, "clamp_phase": ref.clamp_phase,
            **({"angle_phase": True} if ref.angle_phase else {})}
