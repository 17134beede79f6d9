"""The map of natural gaits over (α0, ζ̃, β0), paper Fig. 3.

Each grid point traces the family of natural gaits (:func:`plant.gaits.trace_family`) and
records the range of average forward speeds it spans. :func:`gait_map_case` is one point as
a task of the sweep engine (``orchestration.sweep``, which ``vskwalk gait-map`` runs it on:
process pool or Dask, rows written as they finish, resumable); :func:`grid_cases` the grid.
"""
from __future__ import annotations

import csv
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .gaits import FROUDE_MAX, GaitSystem, trace_family
from .params import ParameterError

KEYS = ("alpha0_deg", "zeta_n", "beta0_deg")
FIELDS = ("froude_min", "froude_max", "y0_n_min", "y0_n_max", "n_gaits", "outcome")
CSV_COLUMNS = (*KEYS, *FIELDS)


@dataclass(frozen=True)
class GaitMapPoint:
    alpha0_deg: float
    zeta_n: float
    beta0_deg: float
    froude_min: float
    froude_max: float
    y0_n_min: float
    y0_n_max: float
    n_gaits: int

    @property
    def exists(self) -> bool:
        return self.n_gaits > 0


def gait_map_point(alpha0_deg: float, zeta_n: float, beta0_deg: float,
                   froude_max: float = FROUDE_MAX, deadline: float | None = None) -> GaitMapPoint:
    """Speed range of the natural gaits at one (α0, ζ̃, β0); NaN where none exists. The
    family is traced until ``deadline`` (time.monotonic()) at most."""
    family = trace_family(GaitSystem.from_degrees(alpha0_deg, zeta_n, beta0_deg),
                          froude_max=froude_max, deadline=deadline)
    walking = [(z, s) for z, s in family if s.froude <= froude_max]
    if not walking:
        return GaitMapPoint(alpha0_deg, zeta_n, beta0_deg, *([math.nan] * 4), 0)
    fr = [s.froude for _, s in walking]
    ys = [z[0] for z, _ in walking]
    return GaitMapPoint(alpha0_deg, zeta_n, beta0_deg, min(fr), max(fr), min(ys), max(ys),
                        len(walking))


def gait_map_case(case: dict, shared: dict, timeout: float) -> dict:
    """One grid point as a sweep task (``shared["froude_max"]``); outcome "timeout" when
    the family was still being traced at ``timeout`` seconds (the range is then partial)."""
    deadline = time.monotonic() + timeout
    point = gait_map_point(case["alpha0_deg"], case["zeta_n"], case["beta0_deg"],
                           shared["froude_max"], deadline)
    return {"froude_min": point.froude_min, "froude_max": point.froude_max,
            "y0_n_min": point.y0_n_min, "y0_n_max": point.y0_n_max, "n_gaits": point.n_gaits,
            "outcome": "ok" if time.monotonic() <= deadline else "timeout"}


def grid_cases(alphas_deg, zetas, betas_deg) -> list[dict]:
    """The grid's points, each value checked first, in (β0, α0, ζ̃) order."""
    for a in alphas_deg:
        GaitSystem.from_degrees(a, 0.1, 170)
    for z in zetas:
        GaitSystem.from_degrees(60, z, 170)
    for b in betas_deg:
        GaitSystem.from_degrees(60, 0.1, b)
    return [{"alpha0_deg": float(a), "zeta_n": float(z), "beta0_deg": float(b)}
            for b in betas_deg for a in alphas_deg for z in zetas]


def point_from_row(row: dict) -> GaitMapPoint:
    """A GaitMapPoint from a CSV row (strings) whose outcome is "ok"."""
    return GaitMapPoint(*(float(row[c]) for c in CSV_COLUMNS[:7]), int(row["n_gaits"]))


def grid(start: float, stop: float, num: int, name: str) -> np.ndarray:
    if num < 1:
        raise ParameterError(f"{name} resolution must be >= 1, got {num}")
    if not (math.isfinite(start) and math.isfinite(stop)) or stop < start:
        raise ParameterError(f"{name} range must be finite with start <= stop, got "
                             f"{start}..{stop}")
    return np.linspace(start, stop, num)


def read_csv(path: Path) -> list[GaitMapPoint]:
    """The points of a gait_map.csv that were computed whole (outcome "ok")."""
    with open(path, newline="") as fh:
        return [point_from_row(row) for row in csv.DictReader(fh) if row["outcome"] == "ok"]


def plot(points: list[GaitMapPoint], png_path: Path, speed_scale: float | None = None):
    """Fig. 3: per β0 a panel of bars spanning the speed range at each (α0, ζ̃)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    betas = sorted({p.beta0_deg for p in points})
    zetas = sorted({p.zeta_n for p in points})
    fig, axes = plt.subplots(1, len(betas), figsize=(4.2 * len(betas), 4.2), sharey=True,
                             squeeze=False)
    cmap = plt.get_cmap("viridis")
    for ax, beta in zip(axes[0], betas):
        for p in (p for p in points if p.beta0_deg == beta and p.exists):
            i = zetas.index(p.zeta_n)
            offset = (i - (len(zetas) - 1) / 2) * 0.6
            color = cmap(i / max(1, len(zetas) - 1))
            ax.plot([p.alpha0_deg + offset] * 2, [p.froude_min, p.froude_max], color=color, lw=3,
                    solid_capstyle="butt")
        ax.set_title(f"β0 = {beta:g}°")
        ax.set_xlabel("α0 (deg)")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("average forward speed, Froude number")
    handles = [plt.Line2D([], [], color=cmap(i / max(1, len(zetas) - 1)), lw=3,
                          label=f"ζ̃ = {z:.3g}") for i, z in enumerate(zetas)]
    axes[0][-1].legend(handles=handles, fontsize=8, loc="upper right")
    if speed_scale:
        sec = axes[0][-1].secondary_yaxis("right", functions=(lambda f: f * speed_scale,
                                                               lambda v: v / speed_scale))
        sec.set_ylabel("m/s (L0 = 0.996 m)")
    fig.suptitle("Natural gaits of the S-SLIP: range of average forward speed (cf. Fig. 3)")
    fig.tight_layout()
    fig.savefig(png_path, dpi=120)
    plt.close(fig)
