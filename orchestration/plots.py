"""Figures of co-simulation results (matplotlib, Agg backend)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from plant.codes import LEGS, PHASE_DS, PHASE_FALLEN, PHASE_FLIGHT, PHASE_STOPPED

from .biped_analysis import footfalls, has_vsa_power, stiffness_law_ran, vlo_times
from .outputs import atomic_file
from .results import CosimResult

PHASE_COLOURS = {PHASE_DS: ("tab:orange", "double support"), PHASE_FLIGHT: ("tab:red", "flight"),
                 PHASE_FALLEN: ("black", "fallen"), PHASE_STOPPED: ("tab:gray", "stopped")}


def save_figure(fig, path) -> None:
    """Write ``fig`` as a PNG to ``path`` atomically (orchestration.outputs.atomic_file)."""
    with atomic_file(path, "wb") as stream:
        fig.savefig(stream, format="png", dpi=120)


def _pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def inputs_errors_figure(data, h1_scale: float, h1_unit: str):
    """The three panels of the paper's Figs. 5 and 13: knee-stiffness inputs u, height error
    h1 (eq. 16, scaled to ``h1_unit``), speed error h2. Returns (figure, axes)."""
    plt = _pyplot()
    t = data["time"]
    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    axes[0].plot(t, data["controller.u_left"], lw=0.8, label="u_left")
    axes[0].plot(t, data["controller.u_right"], lw=0.8, label="u_right")
    axes[0].set_ylabel("u (N m/rad)")
    axes[1].plot(t, data["controller.h1"] * h1_scale, lw=0.8, color="tab:purple")
    axes[1].set_ylabel(f"h1 = y − y* ({h1_unit})")
    axes[2].plot(t, data["controller.h2"], lw=0.8, color="tab:brown")
    axes[2].set_ylabel("h2 = ẋ − ẋ* (m/s)")
    axes[2].set_xlabel("time (s)")
    for ax in axes:
        ax.grid(alpha=0.3)
    return fig, axes


def shade_phases(ax, time, phase):
    """Shade the intervals of each non-single-support phase."""
    labelled = set()
    change = np.flatnonzero(np.diff(phase)) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [len(phase) - 1]])
    for a, b in zip(starts, ends):
        colour, label = PHASE_COLOURS.get(int(phase[a]), (None, None))
        if colour:
            ax.axvspan(time[a], time[b], color=colour, alpha=0.15,
                       label=None if label in labelled else label, lw=0)
            labelled.add(label)


def plot_hip(data, path: Path, instance: str = "plant", title: str = ""):
    """Hip height and forward speed over time, phases shaded (cf. paper Fig. 4)."""
    plt = _pyplot()
    t = data["time"]
    fig, (ax_y, ax_v) = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
    ax_y.plot(t, data[f"{instance}.y"], lw=1.2)
    ax_y.set_ylabel("hip height y (m)")
    ax_v.plot(t, data[f"{instance}.vx"], lw=1.2, color="tab:green")
    ax_v.set_ylabel("forward speed ẋ (m/s)")
    ax_v.set_xlabel("time (s)")
    for ax in (ax_y, ax_v):
        shade_phases(ax, t, data[f"{instance}.phase"])
        ax.grid(alpha=0.3)
    ax_y.legend(loc="upper right", fontsize=8)
    fig.suptitle(title or "Hip height and forward speed")
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)


def _vlo_lines(ax, result):
    """Dashed vertical lines at the VLOs of a biped run."""
    for time, _ in vlo_times(result.data):
        ax.axvline(time, color="k", ls="--", lw=0.6)


def plot_biped_figures(result: CosimResult, out_dir, hip_figure: str, title: str,
                       reference_window=None) -> list[Path]:
    """The biped experiments' figures, named by the paper's figure numbers: hip height and
    speed with VLO lines (``hip_figure``: fig11 passive, fig12 controlled), and where the
    stiffness law ran, its inputs and errors (fig13) and the hip and VSA powers over the run
    and over its last two strides (fig14, Fig. 14's scale); a passive run's powers go to
    ``<hip_figure>_power.png``."""
    plt = _pyplot()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    d, t = result.data, result.data["time"]
    paths = [out_dir / f"{hip_figure}.png"]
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
    save_figure(fig, paths[0])
    plt.close(fig)
    controlled = stiffness_law_ran(d)
    if controlled:
        paths.append(out_dir / "fig13.png")
        fig, axes = inputs_errors_figure(d, 100.0, "cm")
        axes[0].legend(fontsize=8)
        for ax in axes:
            _vlo_lines(ax, result)
        fig.suptitle("Fig. 13 analogue: control inputs and errors")
        fig.tight_layout()
        save_figure(fig, paths[-1])
        plt.close(fig)
    paths.append(out_dir / ("fig14.png" if controlled else f"{hip_figure}_power.png"))
    ff = footfalls(d)
    zoom = (ff[-5][0], ff[-1][0]) if len(ff) >= 5 else (t[0], t[-1])   # 2 strides, 4 steps
    fig, (whole, strides) = plt.subplots(2, 1, figsize=(9, 7))
    vsa = has_vsa_power(d)
    for ax, window in ((whole, (t[0], t[-1])), (strides, zoom)):
        inside = (t >= window[0]) & (t <= window[1])
        ax.plot(t[inside], d["plant.hip_power"][inside], lw=0.8, label="hip, mechanical τω")
        ax.plot(t[inside], d["plant.hip_power_elec"][inside], lw=0.8,
                label="hip, electrical Vi")
        if vsa:
            for leg in LEGS:
                ax.plot(t[inside], d[f"actuator.power_stiffness_{leg}"][inside], lw=0.7,
                        label=f"VSA stiffness motor, {leg}")
                ax.plot(t[inside], d[f"actuator.power_equilibrium_{leg}"][inside], lw=0.7,
                        label=f"VSA equilibrium motor, {leg}")
        ax.set_xlim(*window)
        ax.set_ylabel("power (W)")
        ax.grid(alpha=0.3)
        _vlo_lines(ax, result)
    whole.set_title("the run", fontsize=9)
    strides.set_title(f"the last two strides ({zoom[0]:.2f}-{zoom[1]:.2f} s)", fontsize=9)
    strides.set_xlabel("time (s)")
    whole.legend(fontsize=7, ncol=3)
    fig.suptitle("Fig. 14 analogue: hip and VSA (electrical) power" if vsa else
                 "Fig. 14 analogue: hip power (VSA power needs the vsaUT-II model: "
                 "--actuator vsa)")
    fig.tight_layout()
    save_figure(fig, paths[-1])
    plt.close(fig)
    return paths


def plot_stability_convergence(report: dict, path: Path) -> None:
    """Moduli of the closed-loop multipliers against the perturbation δ
    (orchestration.stability.convergence, orchestration.biped_stability.convergence), with
    the continuous-time law's as lines where there is one and the biped fit's residual."""
    plt = _pyplot()
    rows = report["convergence"]
    deltas = [row["delta"] for row in rows]
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for i, colour in enumerate(("tab:blue", "tab:orange", "tab:green")):
        ax.loglog(deltas, [row["moduli"][i] for row in rows], "o-", color=colour, ms=4,
                  label=f"|λ{i + 1}| sampled-data, h = {report['step'] * 1e3:g} ms")
        continuous = report.get("continuous_moduli", [0.0] * 3)[i]
        if continuous > 0:
            ax.axhline(continuous, color=colour, ls="--", lw=0.8,
                       label=f"|λ{i + 1}| continuous-time")
    if "residual" in rows[0]:
        ax.loglog(deltas, [row["residual"] for row in rows], "s--", color="tab:gray", ms=4,
                  label="fit residual (share of the response unexplained)")
    ax.axvline(report["delta"], color="gray", lw=0.8, ls=":", label="δ reported")
    ax.set_xlabel(f"perturbation δ (units {report.get('delta_units', 'L0, √(g L0)')})")
    ax.set_ylabel("|closed-loop multiplier|")
    ax.set_title(f"{report['gait']}: closed-loop multipliers at VLO")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    save_figure(fig, path)
    plt.close(fig)
