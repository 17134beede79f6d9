"""Analysis of a recorded biped run (the master's ``plant.*``, ``controller.*`` and
``actuator.*`` columns): VLOs, footfalls and steps, the step a reference is fitted to, and the
summary of an experiment — speeds per step and stride, the errors h1, h2 (eq. 16) and inputs
u, the hip and VSA powers, the left/right asymmetry (docs/biped_walk.md)."""
from __future__ import annotations

import math

import numpy as np

from controller.biped_controller import BipedControlParams
from controller.biped_reference import StepData
from controller.stiffness_law import REGIME_OFF
from plant.biped_model import BipedParams
from plant.codes import LEFT, LEGS, PHASE_SS

from .results import CosimResult

U_BOUNDS = (-BipedControlParams().zeta0, BipedControlParams().u_max)   # the law's u range
# A run that ends with the hip this low has knelt (a knee on its stop): not a fall by the
# plant's y_fall (0.6 m), yet no walk; the walks' hips stay above 0.93 m.
KNELT_BELOW = 0.85


def vlo_times(data) -> list[tuple[float, str]]:
    """VLOs (x − c_stance changing sign in single support, the time interpolated linearly)
    on the recorded points: (time, "vlo_left" | "vlo_right")."""
    t = data["time"]
    ss = data["plant.phase"] == PHASE_SS
    st = data["plant.stance_leg"]
    cst = np.where(st == LEFT, data["plant.c_left"], data["plant.c_right"])
    d = data["plant.x"] - cst
    out = []
    for i in np.flatnonzero(ss[:-1] & ss[1:] & (st[:-1] == st[1:]) & (d[:-1] < 0) & (d[1:] >= 0)):
        te = t[i] + (t[i + 1] - t[i]) * (-d[i]) / (d[i + 1] - d[i])
        out.append((float(te), f"vlo_{LEGS[st[i]]}"))
    return out


def footfalls(data, min_air: float = 0.1):
    """Touch-downs that begin a new step: (time, leg, foot x) — a foot making contact
    after at least ``min_air`` s off the ground (a swing), so that contact flickers and
    bounces of a loaded foot are not counted. From the plant's contact outputs only; the
    other foot may be loaded (double support follows) or not (a short flight preceded)."""
    t = data["time"]
    out = []
    for leg, name in enumerate(LEGS):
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


IMPACT_WINDOW = 0.03   # s after a touch-down searched for its peak normal force


def touchdown(data, i: int, leg: int, t_next: float) -> dict:
    """The touch-down of ``leg`` at sample ``i`` (its first sample in contact): the landing
    leg's angle of attack alpha and the other (stance) leg's, in degrees (alpha: the
    hip-to-foot line to the ground ahead, docs/biped.md); the double support that follows
    (until the other foot leaves the ground, 0 if it was not on it; s), the foot's vertical
    speed just before contact (m/s) and the peak sum of the normal forces over the double
    support and the ``IMPACT_WINDOW`` after the touch-down, in body weights."""
    t = data["time"]
    land, other = LEGS[leg], LEGS[1 - leg]
    contact = data[f"plant.contact_{other}"]
    end = i
    while end < len(t) - 1 and contact[end] and t[end] < t_next:
        end += 1
    impact = (t >= t[i]) & (t <= max(t[end], t[i] + IMPACT_WINDOW))
    plant = BipedParams()   # the paper's robot (as the Froude number below)
    weight = plant.m_total * plant.g
    foot_y = data[f"plant.foot_y_{land}"]
    return {"alpha_td_deg": math.degrees(float(data[f"plant.alpha_{land}"][i])),
            "alpha_stance_td_deg": math.degrees(float(data[f"plant.alpha_{other}"][i])),
            "double_support": float(t[end] - t[i]) if contact[i] else 0.0,
            "foot_speed_td": float((foot_y[i] - foot_y[i - 1]) / (t[i] - t[i - 1])),
            "impact_peak_bw": float(np.max(data["plant.Fn_left"][impact]
                                           + data["plant.Fn_right"][impact]) / weight)}


def step_table(data) -> list[dict]:
    """Per step (footfall to footfall): duration, length, average speed, stance leg,
    VLO height and speed, energy at the start, and its touch-down (:func:`touchdown`)."""
    ff = footfalls(data)
    t = data["time"]
    rows = []
    for (t0, leg, c0), (t1, _, c1) in zip(ff, ff[1:]):
        i0, i1 = np.searchsorted(t, t0), np.searchsorted(t, t1)
        seg = data[i0:i1 + 1]
        vlo = [tv for tv, _ in vlo_times(seg)]
        j = np.searchsorted(seg["time"], vlo[0]) if vlo else None
        rows.append({**touchdown(data, int(i0), leg, t1), "t_start": t0, "t_end": t1,
                     "stance": LEGS[leg],
                     "length": c1 - c0, "duration": t1 - t0,
                     "speed_avg": float((seg["plant.x"][-1] - seg["plant.x"][0]) / (t1 - t0)),
                     "vlo_y": float(seg["plant.y"][j]) if j is not None else math.nan,
                     "vlo_vx": float(seg["plant.vx"][j]) if j is not None else math.nan,
                     "E_total_start": float(seg["plant.E_total"][0]),
                     "hip_energy": float(np.trapezoid(seg["plant.hip_power"], seg["time"]))})
    return rows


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
    y_foot = seg[f"plant.foot_y_{LEGS[leg]}"][0]
    alpha = math.atan2(seg["plant.y"][0] - y_foot, c0 - seg["plant.x"][0])
    return StepData(s, seg["plant.y"].copy(), seg["plant.vx"].copy(), float(s[0]),
                    float(c1 - c0), alpha)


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
    out = {"stop_reason": result.stop_reason, "stop": result.stop_description(),
           "fell": result.stop_reason != "stop_time",
           "knelt": bool(result.completed and len(d) > 0
                         and d["plant.y"][-1] < KNELT_BELOW),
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
        # Fr = v/√(g L0), L0 the leg at the knee rest angle: the paper's 0.65 m/s ↔ Fr ≈ 0.21
        plant = BipedParams()
        out["last10_froude"] = out["last10_speed_mean"] / math.sqrt(plant.g * plant.L0)
        last = speeds[-10:].reshape(5, 2).mean(axis=1)   # the 5 strides of those 10 steps
        out["last10_stride_variation"] = float(np.ptp(last) / np.mean(last))
        # a limit cycle keeps the energy at every other footfall (same leg) the same
        e = np.array([st["E_total_start"] for st in steps[-10:]])
        out["last10_footfall_energy_drift"] = float(max(np.ptp(e[0::2]), np.ptp(e[1::2])))
    if len(steps) > skip_steps:
        after = steps[skip_steps:]
        out.update(   # the touch-downs after the first steps (issue 13's measures)
            touchdown_alpha_deg=[round(st["alpha_td_deg"], 2) for st in after],
            touchdown_stance_alpha_deg=[round(st["alpha_stance_td_deg"], 2) for st in after],
            double_support_share_min=float(min(st["double_support"] / st["duration"]
                                               for st in after)),
            impact_peak_bw_max=float(max(st["impact_peak_bw"] for st in after)),
            foot_speed_td_mean=float(np.mean([st["foot_speed_td"] for st in after])))
        t0 = steps[skip_steps]["t_start"]
        t1 = steps[-1]["t_end"]
        w = d[(d["time"] >= t0) & (d["time"] <= t1)]
        h1, h2 = w["controller.h1"], w["controller.h2"]
        if stiffness_law_ran(w):
            out.update(max_abs_h1=float(np.nanmax(np.abs(h1))),
                       max_abs_h2=float(np.nanmax(np.abs(h2))),
                       median_abs_h1=float(np.nanmedian(np.abs(h1))),
                       median_abs_h2=float(np.nanmedian(np.abs(h2))))
            out["by_stance"] = _errors_by_stance(w, speeds[skip_steps:],
                                                 [st["stance"] for st in steps[skip_steps:]])
        out["max_abs_hip_power_converged"] = float(np.max(np.abs(w["plant.hip_power"])))
        if has_vsa_power(w):
            out.update(_vsa_powers(w))
        u = np.concatenate([w["controller.u_left"], w["controller.u_right"]])
        out.update(max_u=float(np.max(u)), min_u=float(np.min(u)),
                   frac_u_at_bounds=float(np.mean((u >= U_BOUNDS[1] - 0.1) |
                                                  (u <= U_BOUNDS[0] + 0.1))),
                   speed_mean_after_skip=float(np.mean(speeds[skip_steps:])))
    if reference_report is not None:
        out["reference"] = reference_report
    return out


def stiffness_law_ran(d) -> bool:
    """The knee-stiffness law acted (a walk, not the constant-stiffness passive run: there
    the regime is "off" throughout and h1, h2 are undefined, published as 0)."""
    return bool(np.any(d["controller.regime"] != REGIME_OFF))


def _vsa_powers(w) -> dict:
    """Electrical power of both knees' stiffness (pivot) and equilibrium motors: max, 90th
    percentile and mean of |P| over the window ``w``; and their currents (the thermal
    rating's measure): the larger knee's RMS over the window (each step weighted by its
    length) and the largest step's RMS."""
    out = {}
    steps = np.diff(w["time"], prepend=w["time"][0])      # the step each sample ends
    for kind in ("stiffness", "equilibrium"):
        p = np.abs(np.concatenate([w[f"actuator.power_{kind}_left"],
                                   w[f"actuator.power_{kind}_right"]]))
        out.update({f"vsa_{kind}_power_max": float(np.max(p)),
                    f"vsa_{kind}_power_p90": float(np.percentile(p, 90)),
                    f"vsa_{kind}_power_mean": float(np.mean(p))})
        if f"actuator.current_{kind}_left" in w.dtype.names and np.sum(steps) > 0.0:
            i = [w[f"actuator.current_{kind}_{leg}"] for leg in ("left", "right")]
            out.update({f"vsa_{kind}_current_rms": float(max(
                            np.sqrt(np.sum(x * x * steps) / np.sum(steps)) for x in i)),
                        f"vsa_{kind}_current_max": float(max(np.max(x[steps > 0.0])
                                                             for x in i))})
    return out


def has_vsa_power(d) -> bool:
    """The vsaUT-II actuator ran (the ideal one reports zero motor powers)."""
    return "actuator.power_stiffness_left" in d.dtype.names and \
        bool(np.any(d["actuator.power_stiffness_left"] != 0))


def _errors_by_stance(w, speeds, stances) -> dict:
    """The left/right asymmetry (Fig. 13): errors and inputs in single support on each leg
    (from the plant's phase and stance leg), and the mean speed of each leg's steps."""
    out = {}
    for leg, name in enumerate(LEGS):
        k = (w["plant.phase"] == PHASE_SS) & (w["plant.stance_leg"] == leg)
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
    """The summary ``s`` of experiment ``name`` as the CLI prints it."""
    k = s["skip_steps"]
    lines = [f"{name}: {s['steps']} steps in {s['duration']:.2f} s, stop: {s['stop_reason']}, "
             f"distance {s['distance']:.2f} m"]
    if s["knelt"]:
        lines.append(f"  the robot knelt: its hip ended below {KNELT_BELOW} m (a knee on its "
                     f"stop), above the plant's y_fall, so the run was not stopped as a fall")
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
    if "touchdown_alpha_deg" in s:
        alpha, stance = s["touchdown_alpha_deg"], s["touchdown_stance_alpha_deg"]
        lines.append(f"  after step {k}, touch-downs: alpha {min(alpha):.1f}-{max(alpha):.1f} "
                     f"deg with the stance leg at {min(stance):.1f}-{max(stance):.1f} deg, "
                     f"double support >= {100 * s['double_support_share_min']:.1f} % of a step, "
                     f"peak normal force {s['impact_peak_bw_max']:.2f} body weights, foot "
                     f"speed {s['foot_speed_td_mean']:.2f} m/s")
    lines.append(f"  max |hip power| {s['max_abs_hip_power']:.1f} W (electrical "
                 f"{s['max_abs_hip_power_elec']:.1f} W), max |hip torque| "
                 f"{s['max_abs_hip_torque']:.1f} N m")
    if "max_abs_hip_power_converged" in s:
        lines.append(f"  after step {k}: max |hip power| {s['max_abs_hip_power_converged']:.1f} W")
    for kind in ("stiffness", "equilibrium"):
        if f"vsa_{kind}_power_max" in s:
            lines.append(f"  after step {k}, VSA {kind} motors (electrical): mean {s[f'vsa_{kind}_power_mean']:.1f} W, "
                         f"90th percentile {s[f'vsa_{kind}_power_p90']:.1f} W, "
                         f"peak {s[f'vsa_{kind}_power_max']:.1f} W"
                         + (f"; current RMS {s[f'vsa_{kind}_current_rms']:.2f} A, largest "
                            f"step {s[f'vsa_{kind}_current_max']:.1f} A"
                            if f"vsa_{kind}_current_rms" in s else ""))
    if "reference" in s:
        r = s["reference"]
        lines.append(f"  reference: {r['harmonics']} harmonics, y fit error max "
                     f"{r['y_fit_error_max'] * 1e3:.2f} mm (raw {r['y_raw_error_max'] * 1e3:.2f}), "
                     f"vx fit error max {r['vx_fit_error_max']:.3f} m/s (rms "
                     f"{r['vx_fit_error_rms']:.3f}), height closing jump "
                     f"{r['y_closing_jump'] * 1e3:.2f} mm, impact jump {r['vx_impact_jump']:.3f} m/s")
    return "\n".join(lines)
