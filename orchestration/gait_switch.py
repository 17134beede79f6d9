"""Experiment ``gait-switch`` (paper Sec. IV, Figs. 4–6): slow → fast → slow.

The controlled S-SLIP starts at the slow natural gait's VLO (Fr 0.259, α0 70°), is commanded
to the fast gait (Fr 0.457, α0 65°) at x = 1.0 m and back to the slow gait at x = 5.5 m; the
three components (StiffnessController, KneeActuator, SslipPlant) run under the master
(``orchestration/systems/sslip_gait_switch.json``) as FMUs, or in-process (the monolithic
run: the same master and components without FMI).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from controller.references import FAST_GAIT, SLOW_GAIT
from plant.params import PAPER_SSLIP, SslipParams

from .master import run
from .system import load_system

SYSTEM = Path(__file__).resolve().parent / "systems" / "sslip_gait_switch.json"
TOLERANCE = 0.01  # convergence: VLO height and speed within 1 % of the new gait's


@dataclass(frozen=True)
class Scenario:
    switch_x: tuple = (1.0, 5.5)
    stop_time: float = 12.5
    step: float = 1e-3
    switch_method: str = "blend"
    blend_steps: int = 5
    blend_curve: str = "smoothstep"

    @property
    def gaits(self):
        return [SLOW_GAIT, FAST_GAIT, SLOW_GAIT]

    def controller_parameters(self) -> dict:
        return {"switch_x1": self.switch_x[0], "switch_x2": self.switch_x[1],
                "blend_steps": self.blend_steps,
                "blend_curve": ("linear", "smoothstep").index(self.blend_curve),
                "switch_method": ("blend", "abrupt").index(self.switch_method)}


PAPER_PARAMS = PAPER_SSLIP


def scenario_system(scenario: Scenario):
    """The shipped gait-switch system with the scenario's controller settings."""
    system = load_system(SYSTEM)
    system.component("controller").parameters.update(scenario.controller_parameters())
    return system


def run_cosim(scenario: Scenario, fmu_dir=None, event_tol=1e-9, locate_events=True,
              backend="fmi", progress=None):
    """The scenario on the FMUs in ``fmu_dir`` (``backend="local"``: in-process);
    ``progress`` as for :func:`orchestration.master.run`."""
    return run(scenario_system(scenario), fmu_dir, stop_time=scenario.stop_time,
               step=scenario.step, event_tol=event_tol, locate_events=locate_events,
               backend=backend, progress=progress)


def run_monolithic(scenario: Scenario, event_tol=1e-9, locate_events=True, progress=None):
    """The scenario in-process: the same master and components as :func:`run_cosim`."""
    return run_cosim(scenario, None, event_tol, locate_events, backend="local",
                     progress=progress)


# --- summary ------------------------------------------------------------------------------
def vlo_rows(result) -> np.ndarray:
    times = [e.time for e in result.events if e.indicator == "ev_vlo"]
    return result.data[np.isin(result.data["time"], times)]


def targets(params: SslipParams = PAPER_PARAMS) -> dict:
    out = {}
    for spec in (SLOW_GAIT, FAST_GAIT):
        si = spec.find().to_si(params.m, params.lam1, params.lam2, params.g)
        out[spec.name] = {"y0": si["y0"], "vx0": si["vx0"], "froude": spec.froude,
                          "energy": si["energy"]}
    return out


def summarize(result, scenario: Scenario, params: SslipParams = PAPER_PARAMS) -> dict:
    """Steps to converge, Froude number and energy per segment, input and error sizes."""
    vlo = vlo_rows(result)
    tgt = targets(params)
    froude_scale = math.sqrt(params.g * params.L0)
    starts = [0.0, *scenario.switch_x]
    segments = []
    for j, (spec, x0) in enumerate(zip(scenario.gaits, starts)):
        x1 = starts[j + 1] if j + 1 < len(starts) else math.inf
        seg = vlo[(vlo["plant.x"] >= x0) & (vlo["plant.x"] < x1)]
        segments.append(_segment(result, seg, spec.name, x0, tgt[spec.name], froude_scale,
                                 params.zeta0, switched=j > 0))
    for before, after in zip(segments, segments[1:]):
        after["energy_change_at_switch"] = after["energy_vlo_mean"] - before["energy_vlo_mean"]
    u = np.abs(np.concatenate([result["controller.u_left"], result["controller.u_right"]]))
    return {"segments": segments, "max_abs_u": float(np.max(u)),
            "stop_reason": result.stop_reason, "stop": result.stop_description(),
            "steps": int(result["plant.steps"][-1]),
            "fell": result.stop_reason != "stop_time", "zeta0": params.zeta0,
            "scenario": {"switch_x": list(scenario.switch_x), "switch_method":
                         scenario.switch_method, "blend_steps": scenario.blend_steps,
                         "blend_curve": scenario.blend_curve,
                         "step": scenario.step, "stop_time": scenario.stop_time}}


def _segment(result, seg, gait, start_x, target, froude_scale, zeta0, switched) -> dict:
    """``steps_to_converge`` counts steps from the switch position to the first VLO after
    which every VLO of the segment is within 1 % of the new gait's height and speed."""
    ok = (np.abs(seg["plant.y"] / target["y0"] - 1) < TOLERANCE) & \
         (np.abs(seg["plant.vx"] / target["vx0"] - 1) < TOLERANCE)
    bad = np.flatnonzero(~ok)
    converged_from = int(bad[-1] + 1) if len(bad) else 0
    conv = seg[converged_from:]
    speeds = np.diff(conv["plant.x"]) / np.diff(conv["time"]) if len(conv) > 1 else np.array([])
    last3 = _window(result, seg[-4:]) if len(seg) >= 4 else None
    record = {"gait": gait, "start_x": start_x, "vlo_count": int(len(seg)),
              "steps_to_converge": (converged_from + int(switched)
                                    if converged_from < len(seg) else None),
              "froude_avg": float(np.mean(speeds) / froude_scale) if len(speeds) else math.nan,
              "froude_target": target["froude"],
              "energy_vlo_mean": float(np.mean(conv["plant.E_total"])) if len(conv) else math.nan,
              "last3_vlo_energy_spread_rel": _spread(seg["plant.E_total"][-4:]),
              "vlo_height_error_rel": float(np.max(np.abs(conv["plant.y"] / target["y0"] - 1)))
              if len(conv) else math.nan}
    if last3 is not None:
        record.update(_last_steps(last3, zeta0))
    return record


def _spread(values) -> float:
    return float(np.ptp(values) / np.mean(values)) if len(values) > 1 else math.nan


def _window(result, vlo_last):
    t0, t1 = vlo_last["time"][0], vlo_last["time"][-1]
    d = result.data
    return d[(d["time"] >= t0) & (d["time"] <= t1)]


def _last_steps(w, zeta0) -> dict:
    """Over the last 3 steps of a segment: |u|/ζ0 on loaded legs, tracking errors."""
    loaded = np.concatenate([np.abs(w["controller.u_left"][w["plant.contact_left"]]),
                             np.abs(w["controller.u_right"][w["plant.contact_right"]])]) / zeta0
    return {"last3_median_abs_u_rel": float(np.median(loaded)),
            "last3_p90_abs_u_rel": float(np.percentile(loaded, 90)),
            "last3_max_abs_h1": float(np.max(np.abs(w["controller.h1"]))),
            "last3_max_abs_h2": float(np.max(np.abs(w["controller.h2"]))),
            "last3_median_abs_h1": float(np.median(np.abs(w["controller.h1"]))),
            "last3_median_abs_h2": float(np.median(np.abs(w["controller.h2"])))}


def format_summary(s: dict) -> str:
    lines = [f"gait-switch: {s['steps']} steps, stop: {s['stop_reason']}, "
             f"max |u| = {s['max_abs_u']:.1f} N m/rad (zeta0 = {s['zeta0']:.1f})"]
    for seg in s["segments"]:
        conv = seg["steps_to_converge"]
        converged = f"converged after {conv} steps" if conv is not None else "did not converge"
        lines.append(
            f"  {seg['gait']:>4} from x = {seg['start_x']:.1f} m: {converged}, "
            f"Fr avg {seg['froude_avg']:.4f} "
            f"(target {seg['froude_target']}), E at VLO {seg['energy_vlo_mean']:.2f} J"
            + (f", change at switch {seg['energy_change_at_switch']:+.2f} J"
               if "energy_change_at_switch" in seg else ""))
        if "last3_median_abs_u_rel" in seg:
            lines.append(f"       last 3 steps: median |u|/zeta0 {seg['last3_median_abs_u_rel']:.2e},"
                         f" max |h1| {seg['last3_max_abs_h1'] * 1e3:.3f} mm,"
                         f" max |h2| {seg['last3_max_abs_h2']:.4f} m/s,"
                         f" VLO energy spread {seg['last3_vlo_energy_spread_rel']:.1e}")
    return "\n".join(lines)


# --- figures ------------------------------------------------------------------------------
def plot_figures(result, out_dir: Path, switch_x=(1.0, 5.5)) -> list[Path]:
    """Figs. 4 (hip height, speed), 5 (inputs, errors), 6 (energies) of the paper."""
    from .plots import _pyplot, inputs_errors_figure, plot_hip, save_figure, shade_phases
    plt = _pyplot()
    out_dir = Path(out_dir)
    d, t = result.data, result.data["time"]
    paths = [out_dir / "fig4_hip.png", out_dir / "fig5_inputs_errors.png",
             out_dir / "fig6_energy.png"]
    plot_hip(d, paths[0], title="Fig. 4: hip height and forward velocity (slow → fast → slow)")
    switch_times = [t[np.argmax(d["plant.x"] >= x)] for x in switch_x if d["plant.x"][-1] >= x]
    fig, axes = inputs_errors_figure(d, 1e3, "mm")
    for ax in axes:
        shade_phases(ax, t, d["plant.phase"])
        for ts in switch_times:
            ax.axvline(ts, color="k", ls="--", lw=0.8)
    axes[0].legend(fontsize=8)
    fig.suptitle("Fig. 5: control inputs and errors (dashed: commanded switches)")
    fig.tight_layout()
    save_figure(fig, paths[1])
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(9, 4.5))
    for name in ("E_kin", "E_grav", "E_spring", "E_total"):
        ax.plot(t, d[f"plant.{name}"], lw=1.0, label=name)
    ax.set_ylabel("energy (J)")
    ax.set_xlabel("time (s)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.suptitle("Fig. 6: energy balance")
    fig.tight_layout()
    save_figure(fig, paths[2])
    plt.close(fig)
    return paths
