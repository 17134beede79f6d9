"""Figures of co-simulation results (matplotlib, Agg backend)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

PHASE_COLOURS = {2: ("tab:orange", "double support"), 3: ("tab:red", "flight"),
                 4: ("black", "fallen"), 5: ("tab:gray", "stopped")}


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
    fig.savefig(path, dpi=120)
    plt.close(fig)
