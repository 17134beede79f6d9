"""The biped's gait reference fitted to one measured step (paper Sec. VII: the passive walk's
second step as Fourier series, eq. 11), with the closing of its height and the impact term of
its speed (docs/biped_walk.md, "Reference")."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .references import FourierReference, design_matrix, fit_series_with_impact, impact_shape

REFERENCE_HARMONICS = 10
IMPACT_WINDOW = 0.1   # of the step after its footfall: where the impact drop is searched
IMPACT_WIDTHS = (0.0, 0.005, 0.01, 0.015, 0.02, 0.03)   # drop widths tried (of the step)


@dataclass(frozen=True)
class StepData:
    """One measured step, footfall to footfall: samples of the phase s = x − c_last, the hip
    height y and speed ẋ; s at the touch-down, the step length and the angle of attack
    α_td there."""

    s: np.ndarray
    y: np.ndarray
    vx: np.ndarray
    s_td: float
    step_length: float
    alpha_td: float


def fit_step_reference(step: StepData, harmonics: int = REFERENCE_HARMONICS,
                       angle_phase: bool = False) -> tuple:
    """Fourier reference (eq. 11) of one (non-periodic) step in θ = (s − s_td)/L_g ∈ [0, 1),
    by least squares; with ``angle_phase`` on the stance-leg angle's phase s = Y (x − c)/y,
    Y = L0 sin α_td (``controller.references.phase_of``; equal to x − c at the touch-down),
    L_g then the phase the step spans (its end extrapolated to the next footfall). Height: closed by removing the linear trend that joins its end to its
    start, f_p(θ) = f(θ) − Δf (θ − ½), Δf = f(end) − f(start) (the mean is kept): y is
    continuous at touch-down, so the reference is periodic. Speed: ẋ drops within ≈ 7 ms of
    the footfall (the impact), which a periodic series can only smear over both sides of it;
    J·g(θ; θ_j, w) (``controller.references.impact_shape``: slope 1, a drop by 1 over the
    width w around θ_j) is fitted with the series, (θ_j, w) the sample of the step's first
    ``IMPACT_WINDOW`` and the width of ``IMPACT_WIDTHS`` that leave the least residual
    (``controller.references.fit_series_with_impact``), so ẋ* drops by J there
    (``FourierReference.v_jump``; the phase is clamped to the step). Returns (reference,
    report): the series' error against the data it fits and against the raw step."""
    # FourierReference's phase origin is s_td = −L0 cos α0: use the measured touch-down
    # (s_td = x − c = −L_td cos α_td for a measured step; L0 chosen so that it holds exactly)
    L0 = -step.s_td / math.cos(step.alpha_td)
    phase, length = step.s, step.step_length
    if angle_phase:
        phase = L0 * math.sin(step.alpha_td) * step.s / step.y
        forward = (step.s - step.s_td) / step.step_length       # 1 at the next footfall
        end = phase[-1] + (phase[-1] - phase[-2]) * (1.0 - forward[-1]) / (forward[-1] - forward[-2])
        length = float(end - step.s_td)
    theta = (phase - step.s_td) / length
    rep = {"harmonics": harmonics, "samples": len(theta), "phase_length": length}
    X = design_matrix(theta, harmonics)
    # height: end value extrapolated one sample past the last (the next footfall is at θ = 1)
    y_end = step.y[-1] + (step.y[-1] - step.y[-2]) * (1.0 - theta[-1]) / (theta[-1] - theta[-2])
    y_jump = y_end - step.y[0]
    y_closed = step.y - y_jump * (theta - 0.5)
    cy = np.linalg.lstsq(X, y_closed, rcond=None)[0]
    cv, v_jump, theta_j, width = fit_series_with_impact(X, theta, step.vx,
                                                        theta[theta < IMPACT_WINDOW], IMPACT_WIDTHS)
    saw = impact_shape(theta, theta_j, width)
    fits = {"y": (X @ cy, y_closed, step.y), "vx": (X @ cv + v_jump * saw, step.vx, step.vx)}
    for key, (fit, target, raw) in fits.items():
        rep[f"{key}_fit_error_max"] = float(np.max(np.abs(fit - target)))
        rep[f"{key}_fit_error_rms"] = float(np.sqrt(np.mean((fit - target) ** 2)))
        rep[f"{key}_raw_error_max"] = float(np.max(np.abs(fit - raw)))
        rep[f"{key}_mean"] = float(np.mean(raw))
    rep.update(y_closing_jump=float(y_jump), vx_impact_jump=v_jump, vx_impact_phase=theta_j,
               vx_impact_width=width)
    ref = FourierReference(cy, cv, length, step.alpha_td, L0,
                           rep["y_fit_error_max"], rep["vx_fit_error_max"], "biped",
                           v_jump=v_jump, v_jump_phase=theta_j, v_jump_width=width,
                           clamp_phase=True, angle_phase=angle_phase)
    rep.update(step_length=step.step_length, s_td=step.s_td,
               alpha_td_deg=math.degrees(step.alpha_td))
    return ref, rep

