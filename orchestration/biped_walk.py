"""Experiments ``biped-passive`` (paper Fig. 11) and ``biped-walk`` (Figs. 12–14).

Each runs the three components (BipedController, KneeActuator, BipedPlant) of
:func:`biped_system` under the master: as FMUs (``run_cosim``) or in-process
(``run_biped``, the monolithic run: the same master without FMI; grid h = 1 ms, Gauss–Seidel
order controller, actuator, plant, touch-downs and lift-offs located by rollback). The two
agree to the last bit. Steps, VLOs and speeds are read afterwards from the recorded plant
outputs. See docs/biped_walk.md.
"""
from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from controller.biped_controller import (
    HIP_DS_MODES,
    INPUT_NAMES,
    LEFT,
    RIGHT,
    BipedControlParams,
    min_jerk,
    retraction,
)
from controller.references import FourierReference, design_matrix, impact_shape, reference_record
from controller.stiffness_law import REGIME_OFF
from plant import biped_model as bm
from plant.biped_model import BipedParams, leg_length
from plant.components import biped_parameters_for

from .master import run
from .results import CosimResult
from .system import EventSpec

PASSIVE_STOP = 8.0
WALK_STOP = 20.0


# --- initial condition --------------------------------------------------------------------
@dataclass(frozen=True)
class Start:
    """Left-stance VLO-like start: the left virtual leg vertical under the hip, moving
    forward at ``vx0``; the right (swing) leg placed on the controller's own trajectory as if
    it had lifted off at stance angle ``alpha_lo`` with swing-minus-stance hip angle
    ``theta_lo`` (so the first samples command no jump)."""

    vx0: float = 0.8
    alpha_lo: float = math.radians(76.0)
    theta_lo: float = math.radians(-28.3)
    x0: float = 0.0


def _gamma(beta, lam1, lam2):
    """Angle at the hip between the upper leg and the virtual leg (knee in front)."""
    L = leg_length(beta, lam1, lam2)
    return math.acos(max(-1.0, min(1.0, (lam1 ** 2 + L ** 2 - lam2 ** 2) / (2 * lam1 * L))))


def stance_knee_static(params: BipedParams, load: float) -> float:
    """Knee angle of a vertical leg carrying ``load`` (N) with the spring ζ0 at β0:
    ζ0 (β0 − β) = F λ1 λ2 sin β / L(β)."""
    beta = params.beta0
    for _ in range(50):
        L = leg_length(beta, params.lam1, params.lam2)
        beta = params.beta0 - load * params.lam1 * params.lam2 * math.sin(beta) / (L * params.zeta0)
    return beta


def vlo_start(params: BipedParams, cp: BipedControlParams, start: Start):
    """(state, controller) for the left-stance VLO start (see :class:`Start`)."""
    lam1, lam2 = params.lam1, params.lam2
    m = params.m_total
    load = (m - params.m_upper_right * (1 - params.upper_hip_fraction) - params.m_lower) * params.g
    beta_l = stance_knee_static(params, load)
    L_l = leg_length(beta_l, lam1, lam2)
    c = params.contact
    sink = (load / c.k) ** (1.0 / c.n)
    y = L_l - sink
    vx = start.vx0
    # ρ at VLO (α = 90°) and the swing leg on its trajectory
    rho = (math.pi / 2 - start.alpha_lo) / (cp.alpha_td - start.alpha_lo)
    drho = (vx / y) / (cp.alpha_td - start.alpha_lo)
    th, dth, _ = min_jerk(rho, start.theta_lo, cp.theta_td_rel)
    beta_r, dbeta_r = retraction(rho, cp.beta0, cp.beta_ret, cp.splits)
    s = np.zeros(bm.NS)
    s[bm.IX], s[bm.IY] = start.x0, y
    s[bm.ITH + LEFT] = _gamma(beta_l, lam1, lam2)
    s[bm.ITH + RIGHT] = s[bm.ITH + LEFT] + th
    s[bm.IBE + LEFT], s[bm.IBE + RIGHT] = beta_l, beta_r
    q = bm.NQ
    s[q + bm.IX] = vx
    s[q + bm.ITH + LEFT] = -vx / L_l
    s[q + bm.ITH + RIGHT] = -vx / L_l + dth * drho
    s[q + bm.IBE + RIGHT] = dbeta_r * drho
    return s, rho


# --- the sampled-data loop ----------------------------------------------------------------
# touch-downs and lift-offs: the contact gaps' zero crossings, as the system file declares them
BIPED_EVENTS = (EventSpec("plant", "ev_touchdown", -1), EventSpec("plant", "ev_liftoff", 1))


def vlo_times(data) -> list[tuple[float, str]]:
    """VLOs (x − c_stance changing sign in single support, the time interpolated linearly)
    on the recorded points: (time, "vlo_left" | "vlo_right")."""
    t = data["time"]
    ss = data["plant.phase"] == 1
    st = data["plant.stance_leg"]
    cst = np.where(st == 0, data["plant.c_left"], data["plant.c_right"])
    d = data["plant.x"] - cst
    out = []
    for i in np.flatnonzero(ss[:-1] & ss[1:] & (st[:-1] == st[1:]) & (d[:-1] < 0) & (d[1:] >= 0)):
        te = t[i] + (t[i + 1] - t[i]) * (-d[i]) / (d[i + 1] - d[i])
        out.append((float(te), f"vlo_{('left', 'right')[st[i]]}"))
    return out


def footfalls(data, min_air: float = 0.1):
    """Touch-downs that begin a new step: (time, leg, foot x) — a foot making contact
    after at least ``min_air`` s off the ground (a swing), so that contact flickers and
    bounces of a loaded foot are not counted. From the plant's contact outputs only; the
    other foot may be loaded (double support follows) or not (a short flight preceded)."""
    t = data["time"]
    out = []
    for leg, name in ((LEFT, "left"), (RIGHT, "right")):
        c = data[f"plant.contact_{name}"].astype(int)
        edges = np.diff(c)
        last_off = -math.inf
        for i in range(1, len(c)):
            if edges[i - 1] < 0:
                last_off = t[i]
            elif edges[i - 1] > 0 and t[i] - last_off >= min_air:
                out.append((float(t[i]), leg, float(data[f"plant.c_{name}"][i])))
    out.sort()
    return out


def step_table(data) -> list[dict]:
    """Per step (footfall to footfall): duration, length, average speed, stance leg,
    VLO height and speed, energy at the start."""
    ff = footfalls(data)
    t = data["time"]
    rows = []
    for (t0, leg, c0), (t1, _, c1) in zip(ff, ff[1:]):
        i0, i1 = np.searchsorted(t, t0), np.searchsorted(t, t1)
        seg = data[i0:i1 + 1]
        vlo = [tv for tv, _ in vlo_times(seg)]
        j = np.searchsorted(seg["time"], vlo[0]) if vlo else None
        rows.append({"t_start": t0, "t_end": t1, "stance": ("left", "right")[leg],
                     "length": c1 - c0, "duration": t1 - t0,
                     "speed_avg": float((seg["plant.x"][-1] - seg["plant.x"][0]) / (t1 - t0)),
                     "vlo_y": float(seg["plant.y"][j]) if j is not None else math.nan,
                     "vlo_vx": float(seg["plant.vx"][j]) if j is not None else math.nan,
                     "E_total_start": float(seg["plant.E_total"][0]),
                     "hip_energy": float(np.trapezoid(seg["plant.hip_power"], seg["time"]))})
    return rows


# --- the reference from one step ----------------------------------------------------------
@dataclass(frozen=True)
class StepData:
    s: np.ndarray
    y: np.ndarray
    vx: np.ndarray
    s_td: float
    step_length: float
    alpha_td: float
    L_td: float


def extract_step(data, index: int) -> StepData:
    """Samples (s, y, ẋ) of step ``index`` (0-based from the first footfall; 0 = the first
    full step, the paper's "second step" of a run started at VLO), s = x − c_last from its
    footfall to the next one."""
    ff = footfalls(data)
    (t0, leg, c0), (t1, _, c1) = ff[index], ff[index + 1]
    t = data["time"]
    i0, i1 = np.searchsorted(t, t0), np.searchsorted(t, t1)
    seg = data[i0:i1]
    s = seg["plant.x"] - c0
    y_foot = seg[f"plant.foot_y_{('left', 'right')[leg]}"][0]
    alpha = math.atan2(seg["plant.y"][0] - y_foot, c0 - seg["plant.x"][0])
    L = math.hypot(seg["plant.y"][0] - y_foot, c0 - seg["plant.x"][0])
    return StepData(s, seg["plant.y"].copy(), seg["plant.vx"].copy(), float(s[0]),
                    float(c1 - c0), alpha, L)


IMPACT_WINDOW = 0.1   # of the step after its footfall: where the impact drop is searched
IMPACT_WIDTHS = (0.0, 0.005, 0.01, 0.015, 0.02, 0.03)   # drop widths tried (of the step)


def _fit_with_jump(X, theta, f):
    """Least squares f ≈ X c + J impact_saw(θ; θ_j, w) with (θ_j, w) the sample of the impact
    window and drop width that leave the least residual. Returns (c, J, θ_j, w)."""
    best = None
    for width in IMPACT_WIDTHS:
        for theta_j in theta[theta < IMPACT_WINDOW]:
            A = np.column_stack([X, impact_shape(theta, theta_j, width)])
            sol = np.linalg.lstsq(A, f, rcond=None)[0]
            r = float(np.sum((A @ sol - f) ** 2))
            if best is None or r < best[0]:
                best = (r, sol, float(theta_j), width)
    _, sol, theta_j, width = best
    return sol[:-1], float(sol[-1]), theta_j, width


def fit_step_reference(step: StepData, harmonics: int = 12, name: str = "biped") -> tuple:
    """Fourier reference of one (non-periodic) step in θ = (s − s_td)/L_g ∈ [0, 1), by least
    squares. Height: closed by removing the linear trend that joins its end to its start,
    f_p(θ) = f(θ) − Δf (θ − ½), Δf = f(end) − f(start) (the mean is kept): y is continuous
    at touch-down, so the reference is periodic. Speed: ẋ drops within ≈ 7 ms of the
    footfall (the impact), which a periodic series can only smear over both sides of it;
    J·g(θ; θ_j, w) (``controller.references.impact_shape``: slope 1, a drop by 1 over the
    width w around θ_j) is fitted with the series, (θ_j, w) the sample of the step's first
    ``IMPACT_WINDOW`` and the width of ``IMPACT_WIDTHS`` that leave the least residual, so
    ẋ* drops by J there (``FourierReference.v_jump``; the phase is clamped to the step). Returns (reference,
    report): the series' error against the data it fits and against the raw step."""
    theta = (step.s - step.s_td) / step.step_length
    rep = {"harmonics": harmonics, "samples": len(theta)}
    X = design_matrix(theta, harmonics)
    # height: end value extrapolated one sample past the last (the next footfall is at θ = 1)
    y_end = step.y[-1] + (step.y[-1] - step.y[-2]) * (1.0 - theta[-1]) / (theta[-1] - theta[-2])
    y_jump = y_end - step.y[0]
    y_closed = step.y - y_jump * (theta - 0.5)
    cy = np.linalg.lstsq(X, y_closed, rcond=None)[0]
    cv, v_jump, theta_j, width = _fit_with_jump(X, theta, step.vx)
    saw = impact_shape(theta, theta_j, width)
    fits = {"y": (X @ cy, y_closed, step.y), "vx": (X @ cv + v_jump * saw, step.vx, step.vx)}
    for key, (fit, target, raw) in fits.items():
        rep[f"{key}_fit_error_max"] = float(np.max(np.abs(fit - target)))
        rep[f"{key}_fit_error_rms"] = float(np.sqrt(np.mean((fit - target) ** 2)))
        rep[f"{key}_raw_error_max"] = float(np.max(np.abs(fit - raw)))
        rep[f"{key}_mean"] = float(np.mean(raw))
    rep.update(y_closing_jump=float(y_jump), vx_impact_jump=v_jump, vx_impact_phase=theta_j,
               vx_impact_width=width)
    # FourierReference's phase origin is s_td = −L0 cos α0: use the measured touch-down
    # (s_td = x − c = −L_td cos α_td for a measured step; L0 chosen so that it holds exactly)
    L0 = -step.s_td / math.cos(step.alpha_td)
    ref = FourierReference(cy, cv, step.step_length, step.alpha_td, L0,
                           rep["y_fit_error_max"], rep["vx_fit_error_max"], name,
                           v_jump=v_jump, v_jump_phase=theta_j, v_jump_width=width,
                           clamp_phase=True)
    rep.update(step_length=step.step_length, s_td=step.s_td,
               alpha_td_deg=math.degrees(step.alpha_td))
    return ref, rep


# --- the two experiments ------------------------------------------------------------------
SIM_OPTIONS = {"rtol": 1e-6, "atol": 1e-8}   # checked against 1e-8/1e-9, docs/biped_walk.md
PASSIVE_START = Start(vx0=0.6)   # first full step at 0.70 m/s, as Fig. 11 starts
PASSIVE_CONTROL = BipedControlParams(stiffness_control=False)
# walk: the paper's law and gains; hip held at θ_td in DS and μ = 3e-3 (docs/biped_walk.md)
# ε = 0.2 m, not the paper's 0.1 m: with 0.1 the velocity law (18) acts for 0.13–0.19 s after
# each touch-down, drives the new stance knee to ζ = 0 and the robot falls for most initial
# pushes; with 0.2 it acts for ≈ 0.05 s and the walk converges from every push tried
# (docs/biped_walk.md, robustness table). ε = 0.1 is still a parameter (--eps).
WALK_CONTROL = BipedControlParams(stiffness_control=True, hip_in_ds="hold", mu=3e-3, eps=0.2)
REFERENCE_HARMONICS = 10
# The paper's reference step: the passive walk's second step, the first full one (index 0,
# right stance; the run starts at left-stance VLO).
REFERENCE_STEP = 0


def run_biped(control: BipedControlParams, reference: FourierReference | None = None,
              stop_time: float = WALK_STOP, start: Start = PASSIVE_START,
              params: BipedParams | None = None, locate_events: bool = True,
              vsa: dict | None = None, fmu_dir=None, backend="local") -> CosimResult:
    """A biped experiment: :func:`biped_system` under the master, in-process by default
    (``backend="fmi"``: the FMUs in ``fmu_dir``); touch-downs and lift-offs located by
    rollback or logged at the grid, the controller sampled at every point; stops at a
    fall."""
    system = biped_system(control, reference, stop_time, start=start, params=params, vsa=vsa)
    return run(system, fmu_dir, stop_time=stop_time, locate_events=locate_events,
               backend=backend)


def run_passive(stop_time: float = PASSIVE_STOP, start: Start = PASSIVE_START,
                control: BipedControlParams = PASSIVE_CONTROL, **options) -> CosimResult:
    """``biped-passive`` (Fig. 11): constant knee stiffness ζ0, hip swing and retraction only."""
    return run_biped(control, None, stop_time, start, **options)


def passive_reference(passive: CosimResult, index: int = REFERENCE_STEP,
                      harmonics: int = REFERENCE_HARMONICS):
    """(FourierReference, fit report) of step ``index`` of a passive run."""
    return fit_step_reference(extract_step(passive.data, index), harmonics)


def run_walk(reference: FourierReference, stop_time: float = WALK_STOP,
             start: Start = PASSIVE_START, control: BipedControlParams = WALK_CONTROL,
             **options) -> CosimResult:
    """``biped-walk`` (Figs. 12–14): the S-SLIP stiffness law on with ``reference``."""
    return run_biped(control, reference, stop_time, start, **options)


# --- summaries ----------------------------------------------------------------------------
U_BOUNDS = (-BipedControlParams().zeta0, BipedControlParams().u_max)   # the law's u range


def summarize(result: CosimResult, reference_report: dict | None = None,
              skip_steps: int = 2) -> dict:
    """Steps, speeds per step and per stride (two steps), errors and powers.
    Errors, inputs, VSA powers and ``max_abs_hip_power_converged`` are over the steps after
    the first ``skip_steps``; the other powers over the whole run."""
    d = result.data
    steps = step_table(d)
    speeds = np.array([s["speed_avg"] for s in steps])
    strides = (speeds[: len(speeds) // 2 * 2].reshape(-1, 2).mean(axis=1)
               if len(speeds) >= 2 else np.array([]))
    out = {"stop_reason": result.stop_reason, "fell": result.stop_reason != "stop_time",
           "skip_steps": skip_steps,
           "duration": float(d["time"][-1]), "steps": len(steps),
           "distance": float(d["plant.x"][-1] - d["plant.x"][0]),
           "step_speeds": [round(float(v), 4) for v in speeds],
           "step_stance": [s["stance"] for s in steps],
           "stride_speeds": [round(float(v), 4) for v in strides],
           "step_lengths": [round(s["length"], 4) for s in steps],
           "step_durations": [round(s["duration"], 4) for s in steps],
           "vlo_heights": [round(s["vlo_y"], 4) for s in steps],
           "hip_energy_per_step": [round(s["hip_energy"], 3) for s in steps],
           "energy_at_footfalls": [round(s["E_total_start"], 3) for s in steps],
           "max_abs_hip_power": float(np.max(np.abs(d["plant.hip_power"]))),
           "max_abs_hip_power_elec": float(np.max(np.abs(d["plant.hip_power_elec"]))),
           "max_abs_hip_torque": float(np.max(np.abs(d["plant.hip_torque"])))}
    if len(speeds):
        out["speed_mean"] = float(np.mean(speeds))
        out["stride_speed_variation"] = (float(np.ptp(strides) / np.mean(strides))
                                         if len(strides) > 1 else math.nan)
    if len(speeds) >= 10:   # the figures: over the last 10 steps (5 strides)
        out["last10_speed_mean"] = float(np.mean(speeds[-10:]))
        out["last10_froude"] = out["last10_speed_mean"] / math.sqrt(BipedParams().g *
                                                                    rest_leg_length())
        last = speeds[-10:].reshape(5, 2).mean(axis=1)   # the 5 strides of those 10 steps
        out["last10_stride_variation"] = float(np.ptp(last) / np.mean(last))
        # a limit cycle keeps the energy at every other footfall (same leg) the same
        e = np.array([st["E_total_start"] for st in steps[-10:]])
        out["last10_footfall_energy_drift"] = float(max(np.ptp(e[0::2]), np.ptp(e[1::2])))
    if len(steps) > skip_steps:
        t0 = steps[skip_steps]["t_start"]
        t1 = steps[-1]["t_end"]
        w = d[(d["time"] >= t0) & (d["time"] <= t1)]
        h1, h2 = w["controller.h1"], w["controller.h2"]
        if _stiffness_law_ran(w):
            out.update(max_abs_h1=float(np.nanmax(np.abs(h1))),
                       max_abs_h2=float(np.nanmax(np.abs(h2))),
                       median_abs_h1=float(np.nanmedian(np.abs(h1))),
                       median_abs_h2=float(np.nanmedian(np.abs(h2))))
            out["by_stance"] = _errors_by_stance(w, speeds[skip_steps:],
                                                 [st["stance"] for st in steps[skip_steps:]])
        out["max_abs_hip_power_converged"] = float(np.max(np.abs(w["plant.hip_power"])))
        if _has_vsa_power(w):
            out.update(_vsa_powers(w))
        u = np.concatenate([w["controller.u_left"], w["controller.u_right"]])
        out.update(max_u=float(np.max(u)), min_u=float(np.min(u)),
                   frac_u_at_bounds=float(np.mean((u >= U_BOUNDS[1] - 0.1) |
                                                  (u <= U_BOUNDS[0] + 0.1))),
                   speed_mean_after_skip=float(np.mean(speeds[skip_steps:])))
    if reference_report is not None:
        out["reference"] = reference_report
    return out


def rest_leg_length(params: BipedParams | None = None) -> float:
    """Virtual-leg length L0 at the knee rest angle β0 (≈ 0.995 m): Fr = v/√(g L0), the
    paper's convention (0.65 m/s ↔ Fr ≈ 0.21)."""
    p = params or BipedParams()
    return leg_length(p.beta0, p.lam1, p.lam2)


def _stiffness_law_ran(d) -> bool:
    """The knee-stiffness law acted (a walk, not the constant-stiffness passive run: there
    the regime is "off" throughout and h1, h2 are undefined, published as 0)."""
    return bool(np.any(d["controller.regime"] != REGIME_OFF))


def _vsa_powers(w) -> dict:
    """Electrical power of both knees' stiffness (pivot) and equilibrium motors: max, 90th
    percentile and mean of |P| over the window ``w``."""
    out = {}
    for kind in ("stiffness", "equilibrium"):
        p = np.abs(np.concatenate([w[f"actuator.power_{kind}_left"],
                                   w[f"actuator.power_{kind}_right"]]))
        out.update({f"vsa_{kind}_power_max": float(np.max(p)),
                    f"vsa_{kind}_power_p90": float(np.percentile(p, 90)),
                    f"vsa_{kind}_power_mean": float(np.mean(p))})
    return out


def _has_vsa_power(d) -> bool:
    """The vsaUT-II actuator ran (the ideal one reports zero motor powers)."""
    return "actuator.power_stiffness_left" in d.dtype.names and \
        bool(np.any(d["actuator.power_stiffness_left"] != 0))


def _errors_by_stance(w, speeds, stances) -> dict:
    """The left/right asymmetry (Fig. 13): errors and inputs in single support on each leg
    (from the plant's phase and stance leg), and the mean speed of each leg's steps."""
    out = {}
    for leg, name in ((LEFT, "left"), (RIGHT, "right")):
        k = (w["plant.phase"] == 1) & (w["plant.stance_leg"] == leg)
        if not np.any(k):
            continue
        h1, h2, u = w["controller.h1"][k], w["controller.h2"][k], w[f"controller.u_{name}"][k]
        leg_speeds = [v for v, st in zip(speeds, stances) if st == name]
        out[name] = {"max_abs_h1": float(np.nanmax(np.abs(h1))),
                     "rms_h1": float(np.sqrt(np.nanmean(h1 ** 2))),
                     "max_abs_h2": float(np.nanmax(np.abs(h2))),
                     "rms_h2": float(np.sqrt(np.nanmean(h2 ** 2))),
                     "rms_u": float(np.sqrt(np.mean(u ** 2))),
                     "step_speed_mean": float(np.mean(leg_speeds)) if leg_speeds else math.nan}
    return out


def format_summary(name: str, s: dict) -> str:
    k = s["skip_steps"]
    lines = [f"{name}: {s['steps']} steps in {s['duration']:.2f} s, stop: {s['stop_reason']}, "
             f"distance {s['distance']:.2f} m"]
    lines.append("  step speeds (m/s): " + " ".join(f"{v:.3f}" for v in s["step_speeds"]))
    lines.append("  stride speeds:     " + " ".join(f"{v:.3f}" for v in s["stride_speeds"]))
    if "max_abs_h1" in s:
        lines.append(f"  after step {k}: max |h1| {s['max_abs_h1'] * 100:.2f} cm, max |h2| "
                     f"{s['max_abs_h2']:.3f} m/s, median |h1| {s['median_abs_h1'] * 100:.2f} cm, "
                     f"median |h2| {s['median_abs_h2']:.3f} m/s, u in [{s['min_u']:.0f}, "
                     f"{s['max_u']:.0f}], {100 * s['frac_u_at_bounds']:.0f} % of samples at a bound")
    for leg, e in s.get("by_stance", {}).items():
        lines.append(f"  {leg} stance: steps at {e['step_speed_mean']:.3f} m/s, max |h1| "
                     f"{e['max_abs_h1'] * 100:.2f} cm (rms {e['rms_h1'] * 100:.2f}), max |h2| "
                     f"{e['max_abs_h2']:.3f} m/s (rms {e['rms_h2']:.3f}), rms u {e['rms_u']:.0f} N m/rad")
    if s.get("last10_speed_mean") is not None:
        lines.append(f"  last 10 steps: mean speed {s['last10_speed_mean']:.3f} m/s (Fr "
                     f"{s['last10_froude']:.3f}), stride-speed variation "
                     f"{100 * s['last10_stride_variation']:.2f} %, energy at same-leg "
                     f"footfalls within {s['last10_footfall_energy_drift']:.3f} J")
    lines.append(f"  max |hip power| {s['max_abs_hip_power']:.1f} W (electrical "
                 f"{s['max_abs_hip_power_elec']:.1f} W), max |hip torque| "
                 f"{s['max_abs_hip_torque']:.1f} N m")
    if "max_abs_hip_power_converged" in s:
        lines.append(f"  after step {k}: max |hip power| {s['max_abs_hip_power_converged']:.1f} W")
    for kind in ("stiffness", "equilibrium"):
        if f"vsa_{kind}_power_max" in s:
            lines.append(f"  after step {k}, VSA {kind} motors (electrical): mean {s[f'vsa_{kind}_power_mean']:.1f} W, "
                         f"90th percentile {s[f'vsa_{kind}_power_p90']:.1f} W, "
                         f"peak {s[f'vsa_{kind}_power_max']:.1f} W")
    if "reference" in s:
        r = s["reference"]
        lines.append(f"  reference: {r['harmonics']} harmonics, y fit error max "
                     f"{r['y_fit_error_max'] * 1e3:.2f} mm (raw {r['y_raw_error_max'] * 1e3:.2f}), "
                     f"vx fit error max {r['vx_fit_error_max']:.3f} m/s (rms "
                     f"{r['vx_fit_error_rms']:.3f}), height closing jump "
                     f"{r['y_closing_jump'] * 1e3:.2f} mm, impact jump {r['vx_impact_jump']:.3f} m/s")
    return "\n".join(lines)


# --- figures ------------------------------------------------------------------------------
def _vlo_lines(ax, result):
    for time, _ in vlo_times(result.data):
        ax.axvline(time, color="k", ls="--", lw=0.6)


def plot_figures(result: CosimResult, out_dir, prefix: str, title: str,
                 reference_window=None) -> list[Path]:
    """Hip height and speed with VLO lines (Figs. 11/12), inputs and errors (Fig. 13),
    hip power (Fig. 14)."""
    from .plots import _pyplot, inputs_errors_figure
    plt = _pyplot()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    d, t = result.data, result.data["time"]
    paths = [out_dir / f"{prefix}_hip.png"]
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
    a1.plot(t, d["plant.y"], lw=1.0)
    a1.set_ylabel("hip height y (m)")
    a2.plot(t, d["plant.vx"], lw=1.0, color="tab:green")
    a2.set_ylabel("forward speed ẋ (m/s)")
    a2.set_xlabel("time (s)")
    for ax in (a1, a2):
        _vlo_lines(ax, result)
        if reference_window is not None:
            ax.axvspan(*reference_window, color="tab:orange", alpha=0.2, lw=0)
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(paths[0], dpi=120)
    plt.close(fig)
    if _stiffness_law_ran(d):
        paths.append(out_dir / f"{prefix}_inputs_errors.png")
        fig, axes = inputs_errors_figure(d, 100.0, "cm")
        axes[0].legend(fontsize=8)
        for ax in axes:
            _vlo_lines(ax, result)
        fig.suptitle("Fig. 13 analogue: control inputs and errors")
        fig.tight_layout()
        fig.savefig(paths[-1], dpi=120)
        plt.close(fig)
    paths.append(out_dir / f"{prefix}_power.png")
    fig, ax = plt.subplots(figsize=(9, 4))
    ax.plot(t, d["plant.hip_power"], lw=0.7, label="hip, mechanical τω")
    ax.plot(t, d["plant.hip_power_elec"], lw=0.7, label="hip, electrical Vi")
    vsa = _has_vsa_power(d)
    if vsa:
        for leg in ("left", "right"):
            ax.plot(t, d[f"actuator.power_stiffness_{leg}"], lw=0.6,
                    label=f"VSA stiffness motor, {leg}")
            ax.plot(t, d[f"actuator.power_equilibrium_{leg}"], lw=0.6,
                    label=f"VSA equilibrium motor, {leg}")
    ax.set_ylabel("power (W)")
    ax.set_xlabel("time (s)")
    ax.legend(fontsize=8)
    _vlo_lines(ax, result)
    ax.grid(alpha=0.3)
    fig.suptitle("Fig. 14 analogue: hip and VSA (electrical) power" if vsa else
                 "Fig. 14 analogue: hip power (VSA power needs the vsaUT-II model: "
                 "--actuator vsa)")
    fig.tight_layout()
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)
    return paths


# --- co-simulation: BipedController + KneeActuator + BipedPlant under the master ------------
def reference_json(reference: FourierReference | None) -> str:
    return "" if reference is None else json.dumps(reference_record(reference))


def biped_system(control: BipedControlParams, reference=None, stop_time=WALK_STOP,
                 step: float = 1e-3, start: Start = PASSIVE_START,
                 params: BipedParams | None = None, vsa: dict | None = None):
    """The three-FMU system of the biped experiments (instance names of the contract), the
    plant started at ``vlo_start``; ``vsa`` (VsaParams overrides) selects the vsaUT-II knee
    actuators (KneeActuator mode 1); ``params`` other than the defaults become BipedPlant
    parameters."""
    from .system import system_from_dict
    params = params or BipedParams()
    _check_controller_fmu_takes(control)
    state0, _ = vlo_start(params, control, start)
    zmax = control.zeta0 + control.u_max
    knees = [f"{v}_{leg}" for v in ("beta", "dbeta") for leg in ("left", "right")]
    connections = (
        [{"from": f"controller.{c}_{leg}", "to": f"actuator.{c}_{leg}"}
         for c in ("zeta_cmd", "beta_eq_cmd") for leg in ("left", "right")]
        + [{"from": f"actuator.{c}_{leg}", "to": f"plant.{c}_{leg}"}
           for c in ("zeta", "beta_eq") for leg in ("left", "right")]
        + [{"from": "controller.hip_torque_cmd", "to": "plant.hip_torque_cmd"}]
        + [{"from": f"plant.{v}", "to": f"controller.{v}"} for v in INPUT_NAMES]
        + [{"from": f"plant.{v}", "to": f"actuator.{v}"} for v in knees])
    return system_from_dict({
        "name": "biped_walk" if control.stiffness_control else "biped_passive",
        "components": [
            {"name": "controller", "fmu": "BipedController.fmu", "parameters": {
                "stiffness_control": control.stiffness_control, "mu": control.mu,
                "eps": control.eps,
                "hip_in_ds": HIP_DS_MODES.index(control.hip_in_ds), "kp_hip": control.kp_hip,
                "kd_hip": control.kd_hip, "zeta0": control.zeta0,
                "start_alpha_lo": start.alpha_lo, "start_theta_lo": start.theta_lo,
                "start_c_stance": start.x0, "reference": reference_json(reference)}},
            {"name": "actuator", "fmu": "KneeActuator.fmu", "parameters": {
                "zeta0": control.zeta0, "zeta_min": 0.0, "zeta_max": zmax,
                "mode": 0 if vsa is None else 1,
                "beta_eq_cmd_left": control.beta0, "beta_eq_cmd_right": control.beta0,
                **{f"vsa_{k}": v for k, v in (vsa or {}).items()}}},
            {"name": "plant", "fmu": "BipedPlant.fmu", "parameters": {
                "state0": json.dumps([float(v) for v in state0]), **biped_parameters_for(params),
                "rtol": SIM_OPTIONS["rtol"], "atol": SIM_OPTIONS["atol"]}}],
        "connections": connections,
        "events": [{"instance": e.instance, "variable": e.variable, "direction": e.direction}
                   for e in BIPED_EVENTS],
        "ordering": ["controller", "actuator", "plant"], "algorithm": "gauss-seidel",
        "step": step, "stop_time": stop_time})


# BipedControlParams fields the BipedController FMU has parameters for
CONTROLLER_FMU_FIELDS = ("stiffness_control", "mu", "eps", "hip_in_ds", "kp_hip", "kd_hip", "zeta0")


def _check_controller_fmu_takes(control: BipedControlParams) -> None:
    exposed = dataclasses.replace(BipedControlParams(), **{
        f: getattr(control, f) for f in CONTROLLER_FMU_FIELDS})
    if exposed != control:
        differ = [f.name for f in dataclasses.fields(control)
                  if getattr(control, f.name) != getattr(exposed, f.name)]
        raise ValueError(f"BipedControlParams fields {differ} differ from the defaults but the "
                         f"BipedController FMU has no parameters for them (it takes "
                         f"{list(CONTROLLER_FMU_FIELDS)})")


def run_cosim(fmu_dir, control: BipedControlParams, reference=None, stop_time=WALK_STOP,
              start: Start = PASSIVE_START, params: BipedParams | None = None,
              locate_events: bool = True, vsa: dict | None = None) -> CosimResult:
    """A biped experiment on the three FMUs under the master (touch-downs and lift-offs
    located and logged)."""
    return run_biped(control, reference, stop_time, start, params, locate_events, vsa,
                     fmu_dir, backend="fmi")


# --- the experiments as the CLI runs them ---------------------------------------------------
# vsaUT-II actuators for the walk: the modelled pivot servo (30 rad/s, 5 A) is too slow for
# the law's stiffness changes around touch-down and the robot falls in its first step; with
# a 150 rad/s servo allowed 20 A peaks (the RE 30's stall current is ≈ 39 A) it walks.
VSA_WALK = {"pivot_bandwidth": 150.0, "m1_i_max": 20.0}
# knee actuators of biped-walk (the passive walk has constant stiffness: always ideal)
KNEE_ACTUATORS = {"vsa": VSA_WALK, "ideal": None}


def experiment(kind: str, out_dir, fmu_dir=None, stop_time=None, reference=None,
               locate_events: bool = True, eps: float = WALK_CONTROL.eps,
               reference_step: int = REFERENCE_STEP, actuator: str = "vsa") -> dict:
    """``biped-passive`` or ``biped-walk`` on the FMUs (``fmu_dir``) or, with
    ``fmu_dir=None``, monolithic. The walk takes ``reference`` (a FourierReference) or fits
    one from a passive run of the same kind first. Writes results.csv, events.csv, figures,
    reference.json (passive), summary.json and system.json (the system co-simulated, or
    mirrored by the monolithic run: ``vskwalk cosim`` / ``export-ssp`` take it) into
    ``out_dir``; returns the summary.

    The master locates touch-downs and lift-offs (the contact gaps' zero crossings) and adds a
    communication point there, so the controller also samples at each contact onset;
    ``locate_events=False`` logs them at the 1 ms grid instead, as a fixed-rate robot
    controller would see them. ``actuator`` (a key of ``KNEE_ACTUATORS``) selects the walk's
    knee actuators: the vsaUT-II model as in the paper, or ideal ones.
    """
    from .results import write_outputs
    if actuator not in KNEE_ACTUATORS:
        raise ValueError(f"actuator must be one of {sorted(KNEE_ACTUATORS)}, got {actuator!r}")
    out = Path(out_dir)

    def run_one(control, ref, t_end):
        """(result, the system run)"""
        vsa = KNEE_ACTUATORS[actuator] if control.stiffness_control else None
        system = biped_system(control, ref, t_end, vsa=vsa)
        return run(system, fmu_dir, stop_time=t_end, locate_events=locate_events,
                   backend="local" if fmu_dir is None else "fmi"), system

    passive_stop = (stop_time or PASSIVE_STOP) if kind == "biped-passive" else PASSIVE_STOP
    passive, system = run_one(PASSIVE_CONTROL, None, passive_stop) if (
        kind == "biped-passive" or reference is None) else (None, None)
    report = None
    if passive is not None:
        walked = len(footfalls(passive.data)) - 1
        if not 0 <= reference_step < walked:
            raise ValueError(f"reference_step must lie in [0, {walked - 1}]: the passive run "
                             f"walked {walked} full steps, got {reference_step}")
        reference, report = passive_reference(passive, reference_step)
    if kind == "biped-passive":
        result, summary = passive, summarize(passive)
        summary["reference_fit"] = report
        write_outputs(result, out)
        (out / "reference.json").write_text(reference_json(reference))
        ff = footfalls(passive.data)
        plot_figures(passive, out, "fig11", "Fig. 11 analogue: constant knee stiffness "
                     "(dashed: VLO, shaded: reference step)",
                     (ff[reference_step][0], ff[reference_step + 1][0]))
    else:
        result, system = run_one(dataclasses.replace(WALK_CONTROL, eps=eps), reference,
                             stop_time or WALK_STOP)
        summary = summarize(result, report)
        write_outputs(result, out)
        plot_figures(result, out, "fig12", "Fig. 12 analogue: knee-stiffness control")
    system.to_json(out / "system.json")
    summary["co_simulated"] = fmu_dir is not None
    summary["events_logged"] = len(result.events)
    (out / "summary.json").write_text(json.dumps(summary, indent=1, default=float))
    return summary
