"""``vskwalk biped-scan``: the scans behind the biped's departures from the paper (issue 13).

Each case runs the paper's chain in-process (the master, ``backend="local"``, which equals
the FMUs to the last bit, docs/biped_walk.md): the constant-stiffness walk (Fig. 11, 8 s),
the reference fitted to its second step (Sec. VII-A), and the controlled walk on that
reference (Figs. 12–14, 20 s), all with the case's parameters; one row per case holds what
the issue measures: the touch-down geometry (α of the landing leg and of the stance leg at
the landing foot's first sample in contact), the double-support share, the impact peak in
body weights, the walk's speed and errors, the motor powers, and the issue's floors it
misses (FLOORS). Most scans change one thing from the default walk (``vskwalk
biped-walk``); ``all_floors`` and the grid ``soft_feet_grid`` combine the departures; the
paper's value is marked. See docs/biped_walk.md, "Departures from the paper".
"""
from __future__ import annotations

import csv
import dataclasses
import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from plant.biped_model import BipedParams
from plant.biped_start import PASSIVE_START
from plant.component import ParameterError
from plant.contact import ContactParams

from .biped_analysis import footfalls, summarize
from .biped_walk import (PASSIVE_CONTROL, PASSIVE_STOP, VSA_WALK, WALK_CONTROL, WALK_STOP,
                         passive_reference, run_biped)
from .master import CosimError


@dataclass(frozen=True)
class Case:
    """One variant of the default walk: ``control`` fields for both runs (passive and
    controlled), ``walk`` fields for the controlled run only, ``plant`` BipedParams fields,
    ``vsa`` the walk's VsaParams overrides (None: ideal knee actuators)."""

    label: str
    plant: dict = field(default_factory=dict)
    control: dict = field(default_factory=dict)
    walk: dict = field(default_factory=dict)
    vsa: dict | None = field(default_factory=lambda: dict(VSA_WALK))
    paper: bool = False          # the paper's value of the scanned quantity
    passive_stop: float = PASSIVE_STOP
    push: float = PASSIVE_START.vx0     # the start's forward speed at VLO (m/s)
    law_feet: str = "ground"            # biped_walk.LAW_FEET: the walk's law's foot heights

    def configuration(self) -> tuple:
        """(BipedParams, the start, the passive walk's and the walk's BipedControlParams)
        of this case: the defaults with its fields."""
        return (dataclasses.replace(BipedParams(), **self.plant),
                dataclasses.replace(PASSIVE_START, vx0=self.push),
                dataclasses.replace(PASSIVE_CONTROL, **self.control),
                dataclasses.replace(WALK_CONTROL, **self.control, **self.walk))


def _deg(d):
    return math.radians(d)


SERVO_5A = {"pivot_bandwidth": 100.0, "m1_i_max": 5.0}   # the slowest 5 A pivot servo that walks


def _combined(label, eps=0.2, k=5e5, alpha=1.0, push=0.45, rate=5000.0, vsa=VSA_WALK,
              feet="measured", paper=False):
    """A case with the departures combined: the law on the measured feet, soft feet
    (k, alpha), a push, a stiffness rate limit, eps and a pivot servo."""
    return Case(label, plant={"contact": ContactParams(k=k, alpha=alpha)},
                walk={"eps": eps, "zeta_rate_max": rate}, vsa=dict(vsa), law_feet=feet,
                push=push, paper=paper)


# named variants of the default walk that ``vskwalk biped-walk --variant`` runs whole
VARIANTS = {
    "all-floors": _combined("measured, k 5e5, alpha 1, v0 0.45, limit 5000 (the plateau)"),
}

# the scans: name -> (what is scanned, cases); the first case of each is the default walk's
SCANS = {
    "hip_swing": ("swing-leg angle of attack alpha0 (theta_td = alpha_td - alpha0, eq. 22)", [
        Case("alpha0 70 deg (paper)", paper=True),
        Case("alpha0 73.4 deg", control={"alpha0": _deg(73.4)}),
        Case("alpha0 76 deg", control={"alpha0": _deg(76.0)}),
        Case("alpha0 78.6 deg", control={"alpha0": _deg(78.6)}),
        Case("alpha0 82 deg", control={"alpha0": _deg(82.0)})]),
    "knee_stiffness": ("nominal knee stiffness zeta0 (Table I)", [
        Case("zeta0 196.6 (paper)", paper=True),
        Case("zeta0 150", plant={"zeta0": 150.0}, control={"zeta0": 150.0}),
        Case("zeta0 120", plant={"zeta0": 120.0}, control={"zeta0": 120.0}),
        Case("zeta0 100", plant={"zeta0": 100.0}, control={"zeta0": 100.0})]),
    "contact": ("Hunt-Crossley contact stiffness k (N/m^1.5) and damping alpha (s/m)", [
        Case("k 5e6, alpha 2 (ours)"),
        Case("k 1e6, alpha 1", plant={"contact": ContactParams(k=1e6, alpha=1.0)}),
        Case("k 5e5, alpha 1", plant={"contact": ContactParams(k=5e5, alpha=1.0)}),
        Case("k 3e5, alpha 0.5", plant={"contact": ContactParams(k=3e5, alpha=0.5)}),
        Case("k 2e5, alpha 0.5", plant={"contact": ContactParams(k=2e5, alpha=0.5)}),
        Case("k 1e5, alpha 0.5", plant={"contact": ContactParams(k=1e5, alpha=0.5)})]),
    "eps": ("height-control half-width eps (eq. 17)", [
        Case("eps 0.2 (ours)"),
        Case("eps 0.15", walk={"eps": 0.15}),
        Case("eps 0.1 (paper)", walk={"eps": 0.1}, paper=True),
        Case("eps 0.1 (paper), ideal knees", walk={"eps": 0.1}, vsa=None, paper=True)]),
    "stiffness_servo": ("vsaUT-II pivot servo: bandwidth (rad/s) and motor-1 current limit (A)", [
        Case("150 rad/s, 20 A (ours)"),
        Case("30 rad/s, 5 A (the model's)", vsa={"pivot_bandwidth": 30.0, "m1_i_max": 5.0}),
        Case("60 rad/s, 5 A", vsa={"pivot_bandwidth": 60.0, "m1_i_max": 5.0}),
        Case("100 rad/s, 5 A", vsa={"pivot_bandwidth": 100.0, "m1_i_max": 5.0}),
        Case("150 rad/s, 5 A", vsa={"pivot_bandwidth": 150.0, "m1_i_max": 5.0}),
        Case("100 rad/s, 10 A", vsa={"pivot_bandwidth": 100.0, "m1_i_max": 10.0}),
        Case("150 rad/s, 10 A", vsa={"pivot_bandwidth": 150.0, "m1_i_max": 10.0})]),
    "zeta_rate": ("rate limit of the stiffness commands zeta_rate_max (N m/rad/s; beyond the "
                  "paper) with the pivot servo (rad/s, A)", [
        Case("no limit, 150 rad/s, 20 A (ours)"),
        Case("1000, 30 rad/s, 5 A", walk={"zeta_rate_max": 1000.0},
             vsa={"pivot_bandwidth": 30.0, "m1_i_max": 5.0}),
        Case("2000, 30 rad/s, 5 A", walk={"zeta_rate_max": 2000.0},
             vsa={"pivot_bandwidth": 30.0, "m1_i_max": 5.0}),
        Case("3000, 30 rad/s, 5 A", walk={"zeta_rate_max": 3000.0},
             vsa={"pivot_bandwidth": 30.0, "m1_i_max": 5.0}),
        Case("2000, 150 rad/s, 20 A", walk={"zeta_rate_max": 2000.0}),
        Case("5000, 150 rad/s, 20 A", walk={"zeta_rate_max": 5000.0}),
        Case("2000, eps 0.1 (paper), 30 rad/s, 5 A", walk={"zeta_rate_max": 2000.0, "eps": 0.1},
             vsa={"pivot_bandwidth": 30.0, "m1_i_max": 5.0})]),
    "law_feet": ("the law's stance-foot heights: the ground (ours) or the measured foot "
                 "(a lead: docs/biped_walk.md), with soft feet and smaller pushes v0 (m/s)", [
        Case(label, plant={} if k is None else {"contact": ContactParams(k=k, alpha=alpha)},
             law_feet=feet, push=push)
        for label, feet, k, alpha, push in (
            ("ground, k 5e6, alpha 2, v0 0.6 (ours)", "ground", None, None, 0.6),
            ("measured, k 5e6, alpha 2, v0 0.6", "measured", None, None, 0.6),
            ("measured, k 5e5, alpha 1, v0 0.6", "measured", 5e5, 1.0, 0.6),
            ("measured, k 5e5, alpha 1, v0 0.45", "measured", 5e5, 1.0, 0.45),
            ("measured, k 4.5e5, alpha 1.5, v0 0.5", "measured", 4.5e5, 1.5, 0.5),
            ("measured, k 4e5, alpha 2, v0 0.5", "measured", 4e5, 2.0, 0.5),
            ("measured, k 4e5, alpha 1.5, v0 0.55", "measured", 4e5, 1.5, 0.55),
            ("ground, k 4e5, alpha 2, v0 0.5", "ground", 4e5, 2.0, 0.5))]),
    "all_floors": ("the departures combined (law on the measured feet, soft feet k, alpha, "
                   "push v0, stiffness rate limit, eps, pivot servo) around the one plateau "
                   "that meets the floors but the touch-down's, at their edges", [
        Case("ground, k 5e6, alpha 2, v0 0.6, no limit (ours)"),
        VARIANTS["all-floors"],
        _combined("limit 3000", rate=3000.0),
        _combined("limit 8000", rate=8000.0),
        _combined("no limit", rate=0.0),
        _combined("servo 100 rad/s, 5 A", vsa=SERVO_5A),
        _combined("k 4e5", k=4e5),
        _combined("k 6e5", k=6e5),
        _combined("alpha 0.5", alpha=0.5),
        _combined("alpha 1.5", alpha=1.5),
        _combined("v0 0.5", push=0.5),
        _combined("eps 0.15", eps=0.15),
        _combined("eps 0.1 (paper)", eps=0.1, paper=True),
        _combined("ground feet", feet="ground"),
        *(dataclasses.replace(_combined(label, push=push), passive_stop=60.0,
                              plant={"contact": ContactParams(k=5e5, alpha=1.0), **friction})
          for label, friction, push in (
              ("c_knee 1, passive 60 s", {"c_knee": 1.0}, 0.45),
              ("c_knee 2, passive 60 s", {"c_knee": 2.0}, 0.45),
              ("c_knee 2, v0 0.55, passive 60 s", {"c_knee": 2.0}, 0.55),
              ("b_knee 3.5, passive 60 s", {"b_knee": 3.5}, 0.45)))]),
    "soft_feet_grid": ("the combined departures on a grid: eps x k x alpha x v0 x rate limit "
                       "x pivot servo (216 cases, about 9 min; not in the default run)", [
        _combined(f"eps {eps}, k {k:.0e}, alpha {alpha}, v0 {push}, limit {rate:.0f}, "
                  f"{servo}", eps=eps, k=k, alpha=alpha, push=push, rate=rate, vsa=vsa,
                  paper=eps == 0.1)
        for eps, k, alpha, push, rate, (servo, vsa) in itertools.product(
            (0.1, 0.15, 0.2), (4e5, 5e5, 6e5), (0.5, 1.0, 1.5), (0.45, 0.5),
            (3000.0, 5000.0), (("150 rad/s 20 A", VSA_WALK), ("100 rad/s 5 A", SERVO_5A)))]),
    "knee_friction": ("knee friction: viscous b_knee (N m s/rad), Coulomb c_knee (N m); the "
                      "passive walk over 60 s", [
        Case(label, plant=plant, passive_stop=60.0) for label, plant in (
            ("b_knee 2.5 (ours)", {}),
            ("b_knee 0.05 (research notes)", {"b_knee": 0.05}),
            ("b_knee 0.5", {"b_knee": 0.5}),
            ("b_knee 1.5", {"b_knee": 1.5}),
            ("b_knee 3.5", {"b_knee": 3.5}),
            ("b_knee 0.05, c_knee 0.5", {"b_knee": 0.05, "c_knee": 0.5}),
            ("b_knee 0.05, c_knee 1.5", {"b_knee": 0.05, "c_knee": 1.5}),
            ("b_knee 0.05, c_knee 3", {"b_knee": 0.05, "c_knee": 3.0}),
            ("b_knee 2.5, c_knee 1", {"c_knee": 1.0}))]),
}

GRID_SCANS = ("soft_feet_grid",)        # long: run only when named (--scan)
DEFAULT_SCANS = tuple(name for name in SCANS if name not in GRID_SCANS)

# the vsaUT-II motors' ratings (docs/vsa.md): maxon RE 30 24 V (pivot), RE 40 24 V (equilibrium)
STIFFNESS_MOTOR_RATING = 60.0         # W, RE 30 nominal power
STIFFNESS_MOTOR_CONTINUOUS = 3.44     # A, RE 30 max continuous current
EQUILIBRIUM_MOTOR_CONTINUOUS = 6.0    # A, RE 40 nominal current

@dataclass(frozen=True)
class Floor:
    """One of issue 13's floors on a row's cells: each cell within [low, high] (None:
    unbounded), the upper bound strict where the issue says "below"."""

    cells: tuple
    low: tuple
    high: tuple
    below: bool = True

    def met(self, row: dict) -> bool:
        for cell, low, high in zip(self.cells, self.low, self.high):
            v = float(row[cell])
            if low is not None and v < low - 1e-9:
                return False
            if high is not None and (v >= high if self.below else v > high + 1e-9):
                return False
        return True


# The floors a 20 s row can judge (the 60 s and 70 steps are tests/test_biped_paper.py's;
# the input bounds hold by construction). The speed, errors and powers are the paper's Sec.
# VII-B (the mechanical hip power, as the paper's); double support and impact the project's.
FLOORS = {
    "speed": Floor(("walk_speed",), (0.60,), (0.70,), below=False),
    "h1": Floor(("max_abs_h1_cm",), (None,), (1.5,)),
    "h2": Floor(("max_abs_h2",), (None,), (0.1,)),
    "touch-down": Floor(("alpha_td_deg", "alpha_stance_td_deg"), (68.5, 96.8), (71.5, 99.8),
                        below=False),
    "double support": Floor(("double_support_share_min",), (0.05,), (None,)),
    "impact": Floor(("impact_peak_bw_max",), (None,), (3.0,)),
    "hip power": Floor(("hip_power_max",), (None,), (60.0,)),
    "stiffness p90": Floor(("stiffness_power_p90",), (None,), (20.0,)),
    "stiffness peak": Floor(("stiffness_power_max",), (None,), (STIFFNESS_MOTOR_RATING,),
                            below=False),
    "equilibrium peak": Floor(("equilibrium_power_max",), (None,), (150.0,), below=False),
    # the motors' thermal ratings (our reading of "inside the motor's rating")
    "stiffness current": Floor(("stiffness_current_rms",), (None,),
                               (STIFFNESS_MOTOR_CONTINUOUS,), below=False),
    "equilibrium current": Floor(("equilibrium_current_rms",), (None,),
                                 (EQUILIBRIUM_MOTOR_CONTINUOUS,), below=False),
}
MOTOR_FLOORS = ("stiffness p90", "stiffness peak", "equilibrium peak", "stiffness current",
                "equilibrium current")                                  # none: ideal knees


def floors_missed(row: dict) -> str:
    """The FLOORS a walked row misses, "; "-joined ("none": it meets them all); "" for a
    run that did not walk to its end (it misses every one; ``walk`` says how it ended).
    An empty cell misses its floor; ideal knees (no motor powers) are not judged on the
    motor floors."""
    if row["walk"] != "walked":
        return ""
    motors = row["stiffness_power_max"] != ""
    missed = [name for name, floor in FLOORS.items()
              if (motors or name not in MOTOR_FLOORS)
              and (any(row[c] == "" for c in floor.cells) or not floor.met(row))]
    return "; ".join(missed) or "none"


COLUMNS = ("scan", "case", "paper", "passive_steps", "passive_first_speed",
           "passive_last_stride_speed",
           "walk", "walk_steps", "walk_speed", "max_abs_h1_cm", "max_abs_h2",
           "alpha_td_deg", "alpha_stance_td_deg", "double_support_share_min",
           "impact_peak_bw_max", "foot_speed_td", "hip_power_max", "stiffness_power_max",
           "stiffness_power_p90", "equilibrium_power_max", "stiffness_current_rms",
           "equilibrium_current_rms", "floors_missed")


def run_case(scan: str, case: Case, walk_stop: float = WALK_STOP) -> dict:
    """The row of one case (a fall or an unfinished chain leaves the later cells empty)."""
    params, start, passive_control, walk_control = case.configuration()
    row = dict.fromkeys(COLUMNS, "")
    row.update(scan=scan, case=case.label, paper=int(case.paper))
    try:
        passive = run_biped(passive_control, None, case.passive_stop, params=params,
                            start=start)
    except CosimError as stopped:
        passive = stopped.result
    passive_summary = summarize(passive, skip_steps=1)
    speeds, strides = passive_summary["step_speeds"], passive_summary["stride_speeds"]
    row.update(passive_steps=len(speeds))
    if speeds:
        row.update(passive_first_speed=speeds[0])
    if strides:
        row.update(passive_last_stride_speed=strides[-1])
    try:       # the chain ends where the passive walk gives no step to fit a reference to
        if len(footfalls(passive.data)) < 2:
            raise ParameterError("no full step")
        reference, _ = passive_reference(passive)
    except ParameterError:
        row["walk"] = "no reference"
        return row
    try:
        walk = run_biped(walk_control, reference, walk_stop, start=start, params=params,
                         vsa=case.vsa, law_feet=case.law_feet)
    except CosimError as stopped:
        walk = stopped.result
    s = summarize(walk)
    row.update(walk="fell" if not walk.completed else ("knelt" if s["knelt"] else "walked"),
               walk_steps=s["steps"],
               hip_power_max=s.get("max_abs_hip_power_converged", ""))
    if "touchdown_alpha_deg" in s:
        row.update(alpha_td_deg=float(np.mean(s["touchdown_alpha_deg"])),
                   alpha_stance_td_deg=float(np.mean(s["touchdown_stance_alpha_deg"])),
                   double_support_share_min=s["double_support_share_min"],
                   impact_peak_bw_max=s["impact_peak_bw_max"],
                   foot_speed_td=abs(s["foot_speed_td_mean"]),
                   walk_speed=s.get("last10_speed_mean", s.get("speed_mean_after_skip", "")))
    if "max_abs_h1" in s:
        row.update(max_abs_h1_cm=100.0 * s["max_abs_h1"], max_abs_h2=s["max_abs_h2"])
    if "vsa_stiffness_power_max" in s:
        row.update(stiffness_power_max=s["vsa_stiffness_power_max"],
                   stiffness_power_p90=s["vsa_stiffness_power_p90"],
                   equilibrium_power_max=s["vsa_equilibrium_power_max"],
                   stiffness_current_rms=s.get("vsa_stiffness_current_rms", ""),
                   equilibrium_current_rms=s.get("vsa_equilibrium_current_rms", ""))
    row["floors_missed"] = floors_missed(row)
    return row


def run_scans(names, out_dir: Path, progress=print) -> tuple[list[dict], list[Path]]:
    """Run the scans ``names`` (keys of SCANS) into ``out_dir``/biped_scans.csv, a row
    written as soon as its case ends (an interrupted scan keeps them), and the figures
    biped_scans.png (the scans but the grids) and biped_floors_grid.png (the grids);
    returns the rows and the figures written."""
    out_dir.mkdir(parents=True, exist_ok=True)
    rows = []
    with open(out_dir / "biped_scans.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, COLUMNS)
        writer.writeheader()
        for name in names:
            for case in SCANS[name][1]:
                row = run_case(name, case)
                writer.writerow({k: _cell(v) for k, v in row.items()})
                f.flush()
                rows.append(row)
                if progress:
                    progress(f"{name}: {case.label}: {row['walk']}")
    lines = [r for r in rows if r["scan"] not in GRID_SCANS]
    figures = []
    if lines:
        figures.append(out_dir / "biped_scans.png")
        plot_scans(lines, figures[-1])
    if len(lines) < len(rows):
        figures.append(out_dir / "biped_floors_grid.png")
        plot_grid([r for r in rows if r["scan"] in GRID_SCANS], figures[-1])
    return rows, figures


def _cell(v):
    return f"{v:.4g}" if isinstance(v, float) else v


def markdown(rows) -> str:
    """The rows as one markdown table per scan (the form docs/biped_walk.md shows)."""
    shown = [("case", ("case",)), ("walk", ("walk",)), ("steps", ("walk_steps",)),
             ("speed m/s", ("walk_speed",)), ("max abs h1 cm", ("max_abs_h1_cm",)),
             ("max abs h2 m/s", ("max_abs_h2",)), ("alpha td deg", ("alpha_td_deg",)),
             ("stance deg", ("alpha_stance_td_deg",)),
             ("DS share min", ("double_support_share_min",)),
             ("impact BW", ("impact_peak_bw_max",)), ("foot m/s", ("foot_speed_td",)),
             ("stiffness W max / p90", ("stiffness_power_max", "stiffness_power_p90")),
             ("equilibrium W max", ("equilibrium_power_max",)),
             ("current RMS A stiffness / equilibrium",
              ("stiffness_current_rms", "equilibrium_current_rms")),
             ("passive first step / last stride m/s",
              ("passive_first_speed", "passive_last_stride_speed")),
             ("floors missed", ("floors_missed",))]
    out = []
    for name in dict.fromkeys(r["scan"] for r in rows):
        out += [f"**{name}**: {SCANS[name][0]}", "",
                "| " + " | ".join(h for h, _ in shown) + " |",
                "|" + " --- |" * len(shown)]
        for r in (r for r in rows if r["scan"] == name):
            cells = [" / ".join(str(_cell(r[key])) for key in keys) for _, keys in shown]
            out.append("| " + " | ".join(cells) + " |")
        out.append("")
    return "\n".join(out)


def plot_scans(rows, path: Path) -> None:
    """Touch-down angles, impact peak and double-support share of every walked case (rows
    as run_case makes them, or as the CSV holds them), by scan (the paper's touch-down
    angles dashed, the issue's floors dotted)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(dict.fromkeys(r["scan"] for r in rows))
    fig, axes = plt.subplots(3, len(names), figsize=(3.2 * len(names), 7.5), squeeze=False,
                             sharey="row")
    for j, name in enumerate(names):
        mine = [r for r in rows if r["scan"] == name]
        x = np.arange(len(mine))
        labels = [r["case"].replace(" (", "\n(") for r in mine]

        def values(key):
            return np.array([float(r[key]) if r[key] != "" and r["walk"] == "walked"
                             else np.nan for r in mine])
        ax = axes[0, j]
        ax.plot(x, values("alpha_td_deg"), "o-", label="landing leg")
        ax.plot(x, values("alpha_stance_td_deg"), "s-", label="stance leg")
        touch_down = FLOORS["touch-down"]
        for low, high in zip(touch_down.low, touch_down.high):
            ax.axhline(0.5 * (low + high), color="k", ls="--", lw=0.8)
        ax.set_title(name, fontsize=9)
        axes[1, j].plot(x, values("impact_peak_bw_max"), "o-", color="C3")
        axes[1, j].axhline(FLOORS["impact"].high[0], color="k", ls=":", lw=0.8)
        axes[2, j].plot(x, 100 * values("double_support_share_min"), "o-", color="C2")
        axes[2, j].axhline(100 * FLOORS["double support"].low[0], color="k", ls=":", lw=0.8)
        for i in range(3):
            axes[i, j].set_xticks(x)
            axes[i, j].set_xticklabels(labels if i == 2 else [], fontsize=6, rotation=60)
    axes[0, 0].set_ylabel("touch-down alpha (deg)")
    axes[0, 0].legend(fontsize=7)
    axes[1, 0].set_ylabel("impact (body weights)")
    axes[2, 0].set_ylabel("double support (%)")
    fig.suptitle("Biped scans (dashed: the paper's 70 and 98.3 deg; dotted: issue floors)",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_grid(rows, path: Path) -> None:
    """The grid's walked cases against the floors they are closest to: speed against impact,
    and hip-height error against the double-support share, each case coloured by how many
    FLOORS it misses besides the touch-down's (which every case misses), the floors'
    region shaded."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    walked = [r for r in rows if r["walk"] == "walked"]
    missed = np.array([len([f for f in r["floors_missed"].split("; ")
                            if f not in ("touch-down", "none")]) for r in walked])

    def values(key, scale=1.0):
        return np.array([scale * float(r[key]) for r in walked])
    fig, (left, right) = plt.subplots(1, 2, figsize=(10, 4.2))
    panels = ((left, values("walk_speed"), values("impact_peak_bw_max"),
               (FLOORS["speed"].low[0], FLOORS["speed"].high[0]), FLOORS["impact"].high[0],
               "mean speed (m/s)", "impact (body weights)"),
              (right, values("max_abs_h1_cm"), 100 * values("double_support_share_min"),
               (0.0, FLOORS["h1"].high[0]), 100 * FLOORS["double support"].low[0],
               "max |h1| (cm)", "double support (% of the least step)"))
    for ax, x, y, (x0, x1), y_floor, xlabel, ylabel in panels:
        ax.axvspan(x0, x1, color="C2", alpha=0.12, lw=0)
        ax.axhline(y_floor, color="k", ls=":", lw=0.8)
        points = ax.scatter(x, y, c=missed, cmap="viridis_r", vmin=0,
                            vmax=max(1, int(missed.max(initial=0))), s=14)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
    if walked:        # the bulk in view: a rare outlier (a walk ending at rest in DS) clipped
        right.set_xlim(0.0, max(2.0, np.percentile(values("max_abs_h1_cm"), 98) + 0.2))
        right.set_ylim(0.0, max(10.0, np.percentile(
            100 * values("double_support_share_min"), 98) + 1.0))
    fig.colorbar(points, ax=right, label="floors missed but the touch-down's")
    alone = int(np.sum(missed == 0))
    fig.suptitle(f"{len(walked)} of {len(rows)} cases walked; {alone} miss no floor but perhaps"
                 " the touch-down's (shaded: a floor's band; dotted: its bound)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
