"""Recovery maps of the controlled S-SLIP (``vskwalk robustness``): how large a disturbance
each gait survives under the knee-stiffness controller (Sec. III), co-simulated through the
master and the FMUs: a shipped gait on the gait-switch system with its reference alone, or a
user's system file (:class:`Walk`).

Disturbances (the CSV's ``disturbance, magnitude, phase``):

* ``push``: a horizontal impulse on the hip, ``magnitude`` N s (forward positive), at
  ``phase`` ∈ [0, 1) of the step that starts at the gait's PUSH_STEP-th VLO (the SslipPlant
  parameters push_time and push_impulse; phase × the natural gait's period after that VLO);
* ``mass``: the plant's hip mass m (1 + magnitude) while the controller keeps the nominal m
  (a payload the law does not know of);
* ``stiffness``: the knees' base stiffness ζ0 (1 + magnitude) (the controller's zeta0, which
  the actuator realises; the reference stays the nominal gait's);
* ``gain``: the knee actuators realise (1 + magnitude) times the commanded stiffness (the
  KneeActuator's ``gain``: a calibration error the law does not know of, unlike
  ``stiffness``; the instance ``actuator``);
* ``step``: a step of the ground, ``magnitude`` m (up positive), before the next foothold
  after the gait's PUSH_STEP-th VLO: every later foothold is that much higher (the SslipPlant
  parameters ground_step_time and ground_step_height). The controller measures the hip's
  height above its feet (their ground heights are plant outputs), as a robot does through its
  legs; it is not told of the step before the foot lands on it.

The parameter changes act from the start; they and the step have phase NaN (the massless
legs of the S-SLIP meet the ground only where they land, so where the edge lies between the
feet does not matter). VLO heights are measured above the stance foot. Each case is labelled from the
VLO states after the disturbance (gait_switch's TOLERANCE and targets): ``recovered`` when VLO
height and speed are within 1 % of the gait's for RECOVERY_STEPS consecutive steps within
HORIZON_STEPS steps (``steps``: the step at which those begin), ``fell`` when the run ends
early (the plant's failure; ``steps``: the steps it made after the disturbance),
``other_gait`` when it walks on outside that band (``steps``: the steps made in the run,
which lasts HORIZON_STEPS nominal periods and 30 % more), ``stopped`` when it stays up but
makes no step after the disturbance (the biped can stand and rock), ``timeout`` when the case ran out
of time; a run ended by anything else is an error (the sweep writes ``error: ...``).
Beside the issue's columns, ``failure`` names how a fallen case ended (the plant's failure:
flight, leading_leg_leaves, fall, backwards).
"""
from __future__ import annotations

import hashlib
import json
import math
import time
import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np

from controller.references import GaitSpec, paper_gait
from plant.params import PAPER_SSLIP, SslipParams

from . import gait_switch as gs
from .master import CosimError, run
from .sweep import Sweep, fmu_folder, run_sweep
from .system import load_system, system_from_dict

DISTURBANCES = ("push", "mass", "stiffness", "gain", "step")
KEYS = ("disturbance", "magnitude", "phase")
FIELDS = ("outcome", "steps", "failure")
OUTCOMES = ("recovered", "other_gait", "stopped", "fell", "timeout")
_OUTCOME_COLOURS = ("tab:green", "gold", "tab:orange", "tab:red", "tab:gray")
RECOVERY_STEPS = 5
HORIZON_STEPS = 20
PUSH_STEP = 2            # the push acts in the step after the gait's 2nd VLO
STEP = 1e-3              # s, the communication step (the gait-switch system's)
HORIZON_MARGIN = 1.3     # run time over HORIZON_STEPS nominal periods: room for slower gaits
VLO_CLEARANCE = 1e-6     # s: a VLO located at the push itself (phase 0) is not a step after it
BIPED = "biped"          # the name of the biped walk among the gaits a map takes
STOP_PERIODS = 2.0       # steps without a VLO before the run's end: a walk that stopped
TIMEOUTS = {"sslip": 60.0, BIPED: 600.0}   # s per case by default (by Walk.kind): the first
                         # biped case in a fresh worker compiles the biped's kernels


class CaseTimeout(Exception):
    """A case ran past its deadline (raised from the master's progress hook)."""


class Deadline:
    """A progress object for orchestration.master.run that stops a run at a deadline."""

    def __init__(self, seconds: float):
        self.end = time.monotonic() + seconds

    def update(self, _seconds) -> None:
        if time.monotonic() > self.end:
            raise CaseTimeout("the case ran out of time")

    def close(self) -> None:
        pass


@dataclass(frozen=True)
class Gait:
    """A gait's SI values on an S-SLIP: VLO start and period."""

    spec: GaitSpec
    y0: float
    vx0: float
    vy0: float
    period: float

    @classmethod
    def of(cls, name: str) -> "Gait":
        return cls.on(paper_gait(name), PAPER_SSLIP)

    @classmethod
    def on(cls, spec: GaitSpec, params: SslipParams) -> "Gait":
        """``spec``'s natural gait on the S-SLIP ``params`` (GaitNotFound if it has none)."""
        p = params
        si = spec.find(p.lam1 / p.lam2).to_si(p.m, p.lam1, p.lam2, p.g)
        return cls(spec, si["y0"], si["vx0"], si["vy0"], si["period"])


def gait_system(gait: Gait):
    """The shipped gait-switch system walking ``gait`` alone from its VLO."""
    system = load_system(gs.SYSTEM)
    spec = gait.spec
    system.component("controller").parameters.update({
        "n_switches": 0, "gait1_alpha0": spec.alpha0, "gait1_zeta": spec.zeta_n,
        "gait1_froude": spec.froude, "gait1_y0_guess": spec.y0_guess})
    system.component("plant").parameters.update({
        "y0": gait.y0, "vx0": gait.vx0, "vy0": gait.vy0, "alpha0_init": spec.alpha0,
        "alpha0_next": spec.alpha0})
    return system


BIPED_DISTURBANCES = ("push", "mass", "stiffness", "step")
BIPED_TARGET_VLOS = 10   # VLOs per leg of the undisturbed walk averaged for its targets
BIPED_SETTLE = 20.0      # s of undisturbed walk before those (it has settled by then)


@dataclass(frozen=True)
class Walk:
    """What a map disturbs: a system walking one gait (as a dict, so that it goes to
    workers as data), the gait it must keep (VLO height and speed, per stance leg: left,
    right), its period, and the plant's mass and the controller's ζ0 that the parameter
    changes scale. ``kind``: "sslip" (the stiffness controller on the S-SLIP) or "biped"
    (the Sec. VI controller on the biped, ``vskwalk biped-walk``'s system)."""

    name: str
    system: dict
    target_y: tuple
    target_vx: tuple
    period: float
    m: float
    zeta0: float
    kind: str = "sslip"

    @classmethod
    def of_gait(cls, name: str) -> "Walk":
        """A gait of Sec. IV (controller.references.PAPER_GAITS) on the gait-switch system,
        or ``"biped"``: :meth:`of_biped`."""
        if name == BIPED:
            return cls.of_biped()
        return cls.of_system(gait_system(Gait.of(name)), f"{name} gait")

    @classmethod
    def of_biped(cls, phase_origin: str = "footfall") -> "Walk":
        """``vskwalk biped-walk``'s system (the Sec. VI controller with its default
        reference, vsaUT-II knees) walking from its start; the gait to keep is its own
        settled walk (a left and a right step differ: per-leg VLO targets, the mean of
        BIPED_TARGET_VLOS VLOs each after BIPED_SETTLE s, in-process). ``phase_origin``
        (controller.gait_controller.PHASE_ORIGINS): the controller's phase; for the
        stance-leg angle the reference is fitted on it from the same passive step as the
        default one."""
        from controller.components import DEFAULT_BIPED_REFERENCE
        from controller.references import read_reference_file
        from plant.biped_model import BipedParams
        from .biped_walk import (VSA_WALK, WALK_CONTROL, biped_system, passive_reference,
                                 run_passive)
        control = dataclasses.replace(WALK_CONTROL, phase_origin=phase_origin)
        reference = (passive_reference(run_passive(), angle_phase=True)[0]
                     if phase_origin == "stance_angle"
                     else read_reference_file(DEFAULT_BIPED_REFERENCE))
        horizon = BIPED_SETTLE + 2 * BIPED_TARGET_VLOS * 0.8 + 1.0
        system = biped_system(control, reference, horizon, vsa=VSA_WALK)
        result = run(system, None, stop_time=horizon, backend="local")
        if result.stop_reason != "stop_time":
            raise RuntimeError(f"the undisturbed biped walk ended early: "
                               f"{result.stop_description()}")
        vlo = biped_vlo_states(result)
        settled = vlo[vlo["time"] > BIPED_SETTLE]
        targets = []
        for leg in (0, 1):
            mine = settled[settled["stance"] == leg][:BIPED_TARGET_VLOS]
            targets.append((float(np.mean(mine["y"])), float(np.mean(mine["vx"]))))
        name = "biped walk" + ("" if phase_origin == "footfall" else f", phase {phase_origin}")
        return cls(name, system.to_dict(), (targets[0][0], targets[1][0]),
                   (targets[0][1], targets[1][1]), float(np.mean(np.diff(settled["time"]))),
                   BipedParams().m_total, WALK_CONTROL.zeta0, kind=BIPED)

    @classmethod
    def of_system(cls, system, name: str | None = None) -> "Walk":
        """A user's system (:func:`one_gait_parts`); the gait to keep is the controller's
        gait 1 on the plant's parameters."""
        spec, params, _ = one_gait_parts(system)
        gait = Gait.on(spec, params)
        return cls(name or system.name, system.to_dict(), (gait.y0, gait.y0),
                   (gait.vx0, gait.vx0), gait.period, params.m, params.zeta0)

    def with_controller(self, **parameters) -> "Walk":
        """The same walk with controller parameters set (e.g. phase_origin)."""
        system = json.loads(json.dumps(self.system))
        for component in system["components"]:
            if component["name"] == "controller":
                component.setdefault("parameters", {}).update(parameters)
        return dataclasses.replace(self, system=system)

    def settings(self) -> dict:
        """What decides a case's result besides its keys (kept beside the CSV)."""
        digest = hashlib.sha256(json.dumps(self.system, sort_keys=True).encode()).hexdigest()
        return {"walk": self.name, "system": digest[:16]}


def one_gait_parts(system) -> tuple[GaitSpec, SslipParams, dict]:
    """(the controller's gait 1, the plant's S-SLIP with the controller's ζ0, every
    controller parameter) of a system with instances ``plant`` (SslipPlant) and
    ``controller`` (StiffnessController) walking one gait (n_switches 0); ValueError naming
    what is missing."""
    from controller.components import StiffnessControllerComponent
    from plant.components import SslipPlantComponent
    names = {c.name: c for c in system.components}
    for instance, component_class in (("plant", SslipPlantComponent),
                                      ("controller", StiffnessControllerComponent)):
        if (instance not in names
                or Path(names[instance].fmu).stem != component_class.model_name):
            raise ValueError(f"system {system.name!r}: needs an instance {instance!r} of "
                             f"{component_class.model_name}.fmu")
    plant = _parameters(SslipPlantComponent, names["plant"])
    controller = _parameters(StiffnessControllerComponent, names["controller"])
    if controller["n_switches"] != 0:
        raise ValueError(f"system {system.name!r}: the controller switches gaits (n_switches "
                         f"= {controller['n_switches']}); one gait is needed: set n_switches "
                         f"to 0")
    params = SslipParams(m=plant["m"], lam1=plant["lam1"], lam2=plant["lam2"],
                         beta0=plant["beta0"], g=plant["g"], zeta0=controller["zeta0"],
                         beta_fall=plant["beta_fall"])
    spec = GaitSpec(controller["gait1_alpha0"], controller["gait1_zeta"], params.beta0,
                    controller["gait1_froude"], controller["gait1_y0_guess"])
    return spec, params, controller


def _parameters(component_class, component) -> dict:
    """Every parameter of an instance: the system's values over the component's defaults."""
    return {**{v.name: v.start for v in component_class.variables},
            **component.parameters}


def _check_the_controller_sees_the_ground(system, name: str) -> None:
    """A step needs the plant's ground heights connected to the controller (unconnected,
    its inputs stay 0 and the law measures heights above the old ground)."""
    wired = {(c.source, c.target) for c in system.connections}
    missing = [f"plant.{v} -> controller.{v}" for v in ("ground_left", "ground_right")
               if (f"plant.{v}", f"controller.{v}") not in wired]
    if missing:
        raise ValueError(f"system {name!r}: the step disturbance needs the connections "
                         f"{', '.join(missing)}")


class NominalVlo(NamedTuple):
    """The undisturbed walk's VLO at which disturbances start: its time and hip position."""

    time: float
    x: float


BIPED_STEP_EDGE = 0.1    # m ahead of the hip at that VLO: the biped's ground step (its swing
                         # foot passes over it in mid-swing, the stance foot stays behind)


def disturbed_system(walk: Walk, disturbance: str, magnitude: float, phase: float,
                     vlo: NominalVlo):
    """``walk``'s system with one disturbance; returns (system, time it starts)."""
    push_vlo_time = vlo.time
    system = system_from_dict(walk.system, source=walk.name)
    if walk.kind == BIPED and disturbance not in BIPED_DISTURBANCES:
        raise ValueError(f"the biped walk is mapped for {list(BIPED_DISTURBANCES)}, not "
                         f"{disturbance!r}")
    if disturbance == "push":
        if not 0.0 <= phase < 1.0:
            raise ValueError(f"push phase must lie in [0, 1), got {phase!r}")
        start = push_vlo_time + phase * walk.period
        system.component("plant").parameters.update({"push_time": start,
                                                     "push_impulse": float(magnitude)})
        return system, start
    if disturbance == "step":
        _check_the_controller_sees_the_ground(system, walk.name)
    if disturbance == "step" and walk.kind == BIPED:
        system.component("plant").parameters.update({"ground_step_x": vlo.x + BIPED_STEP_EDGE,
                                                     "ground_step_height": float(magnitude)})
        return system, push_vlo_time
    if disturbance == "step":
        system.component("plant").parameters.update({"ground_step_time": push_vlo_time,
                                                     "ground_step_height": float(magnitude)})
        return system, push_vlo_time
    if not magnitude > -1.0:
        raise ValueError(f"{disturbance} change must be > -1 (a factor 1 + magnitude > 0), "
                         f"got {magnitude!r}")
    if disturbance == "mass" and walk.kind == BIPED:
        # every link heavier by the same factor (its inertia with it); the law keeps its model
        plant = system.component("plant").parameters
        from plant.biped_model import BipedParams
        nominal = BipedParams()
        for name in ("m_upper_left", "m_upper_right", "m_lower"):
            plant[name] = getattr(nominal, name) * (1.0 + magnitude)
    elif disturbance == "mass":
        system.component("plant").parameters["m"] = walk.m * (1.0 + magnitude)
    elif disturbance == "stiffness":
        system.component("controller").parameters["zeta0"] = walk.zeta0 * (1.0 + magnitude)
        if walk.kind == BIPED:    # the plant's stiffness bounds [0, zeta0 + 1000] with it
            system.component("plant").parameters["zeta0"] = walk.zeta0 * (1.0 + magnitude)
    elif disturbance == "gain":
        names = [c.name for c in system.components]
        if "actuator" not in names:
            raise ValueError(f"system {walk.name!r}: the gain disturbance needs an instance "
                             f"'actuator' (KneeActuator.fmu); the instances are {names}")
        system.component("actuator").parameters["gain"] = 1.0 + magnitude
    else:
        raise ValueError(f"disturbance must be one of {list(DISTURBANCES)}, got "
                         f"{disturbance!r}")
    return system, 0.0


def classify(vlo_y, vlo_vx, target_y, target_vx, fell: bool) -> tuple[str, int]:
    """(outcome, steps) from the VLO states after a disturbance (module docstring); the
    targets one value, or one per VLO (the biped's per stance leg)."""
    n = len(vlo_y)
    target_y, target_vx = np.broadcast_to(target_y, n), np.broadcast_to(target_vx, n)
    within = [abs(y / ty - 1.0) <= gs.TOLERANCE and abs(vx / tv - 1.0) <= gs.TOLERANCE
              for y, vx, ty, tv in zip(vlo_y, vlo_vx, target_y, target_vx)][:HORIZON_STEPS]
    for first in range(len(within) - RECOVERY_STEPS + 1):
        if all(within[first:first + RECOVERY_STEPS]):
            return "recovered", first + 1
    if fell:
        return "fell", len(within)
    return ("other_gait" if within else "stopped"), len(within)


_NOMINAL: dict = {}


def vlo_states(walk: Walk, result) -> np.ndarray:
    """The VLOs of a run: time, stance leg, hip height above the stance foot, speed."""
    if walk.kind == BIPED:
        return biped_vlo_states(result)
    rows = gs.vlo_rows(result)
    out = np.empty(len(rows), dtype=VLO_DTYPE)
    out["time"], out["stance"] = rows["time"], rows["plant.stance_leg"]
    out["y"], out["vx"] = height_above_stance_foot(rows), rows["plant.vx"]
    return out


VLO_DTYPE = [("time", float), ("stance", int), ("y", float), ("vx", float)]


def biped_vlo_states(result) -> np.ndarray:
    """:func:`vlo_states` of a biped run: the VLOs of orchestration.biped_analysis (the hip
    over the stance foot in single support, on the recorded points), y above the stance
    foot's ground and ẋ interpolated there."""
    from plant.codes import LEGS

    from .biped_analysis import vlo_times
    data = result.data
    times = vlo_times(data)
    out = np.empty(len(times), dtype=VLO_DTYPE)
    out["time"] = [t for t, _ in times]
    out["stance"] = [LEGS.index(label.removeprefix("vlo_")) for _, label in times]
    out["y"] = np.interp(out["time"], data["time"], height_above_stance_foot(data))
    out["vx"] = np.interp(out["time"], data["time"], data["plant.vx"])
    return out


def nominal_vlo(walk: Walk, fmu_dir) -> NominalVlo:
    """The undisturbed walk's PUSH_STEP-th VLO (computed once per process)."""
    key = (json.dumps(walk.system, sort_keys=True), str(fmu_dir))
    if key not in _NOMINAL:
        result = run(system_from_dict(walk.system, source=walk.name), fmu_dir,
                     stop_time=(PUSH_STEP + 0.5) * walk.period, step=STEP)
        times = vlo_states(walk, result)["time"].tolist()
        if len(times) < PUSH_STEP:
            raise RuntimeError(f"the undisturbed walk {walk.name!r} made {len(times)} VLOs "
                               f"in {PUSH_STEP + 0.5} periods ({result.stop_description()})")
        t = times[PUSH_STEP - 1]
        _NOMINAL[key] = NominalVlo(t, float(np.interp(t, result.data["time"],
                                                      result.data["plant.x"])))
    return _NOMINAL[key]


def robustness_case(case: dict, shared: dict, timeout: float) -> dict:
    """The sweep task: one disturbance of ``shared["walk"]`` through the FMUs (``shared``:
    ``fmus`` as bytes, or ``fmu_dir``), labelled by :func:`classify`."""
    started = time.monotonic()
    fmu_dir = fmu_folder(shared)
    walk = shared["walk"]
    system, start = disturbed_system(walk, case["disturbance"], float(case["magnitude"]),
                                     float(case["phase"]), nominal_vlo(walk, fmu_dir))
    stop_time = start + (HORIZON_STEPS + 1.5) * walk.period * HORIZON_MARGIN
    remaining = timeout - (time.monotonic() - started)
    try:
        result = run(system, fmu_dir, stop_time=stop_time, step=STEP,
                     progress=Deadline(remaining))
    except CosimError as error:
        if isinstance(error.__cause__, CaseTimeout):
            return {"outcome": "timeout", "steps": "", "failure": ""}
        raise
    fell = result.stop_reason == "terminated" and result.failed_instance == "plant"
    if result.stop_reason != "stop_time" and not fell:
        raise RuntimeError(f"the run ended with {result.stop_reason}: "
                           f"{result.stop_description()}")
    vlo = vlo_states(walk, result)
    vlo = vlo[vlo["time"] > start + VLO_CLEARANCE]
    outcome, steps = classify(vlo["y"], vlo["vx"], np.take(walk.target_y, vlo["stance"]),
                              np.take(walk.target_vx, vlo["stance"]), fell)
    if outcome == "other_gait" and stopped_stepping(vlo["time"], result.data["time"][-1],
                                                    walk.period):
        outcome = "stopped"      # it stepped a little, then stood
    # the plant's stop message ends with the failure (plant.sslip_kernel.EVENT_NAMES)
    failure = ("fall" if walk.kind == BIPED else
               result.stop_description().rsplit(": ", 1)[-1]) if fell else ""
    return {"outcome": outcome, "steps": steps, "failure": failure}


def height_above_stance_foot(rows) -> np.ndarray:
    """plant.y minus the ground height under the stance foot, per recorded row."""
    ground = np.where(rows["plant.stance_leg"] == 0, rows["plant.ground_left"],
                      rows["plant.ground_right"])
    return rows["plant.y"] - ground


def stopped_stepping(vlo_times, end: float, period: float) -> bool:
    """No VLO over the run's last STOP_PERIODS steps, a step being the longer of the nominal
    period and the walk's own last VLO-to-VLO time (a much slower gait is still walking)."""
    if len(vlo_times) >= 2:
        period = max(period, float(vlo_times[-1] - vlo_times[-2]))
    return end - float(vlo_times[-1]) > STOP_PERIODS * period


ROBUSTNESS = Sweep(robustness_case, KEYS, FIELDS)


def cases(disturbances, push_magnitudes, phases, changes, steps=()) -> list[dict]:
    """The grid: every push magnitude at every phase, every change of mass, stiffness and
    actuator gain, every ground step height (m)."""
    out = []
    for disturbance in disturbances:
        if disturbance == "push":
            out += [{"disturbance": "push", "magnitude": float(m), "phase": float(p)}
                    for m in push_magnitudes for p in phases]
        else:
            values = steps if disturbance == "step" else changes
            out += [{"disturbance": disturbance, "magnitude": float(c), "phase": math.nan}
                    for c in values]
    return out


def robustness_map(walk: Walk, cases_: list[dict], csv_path, shared: dict,
                   scheduler: str = "processes", workers=None, timeout: float | None = None,
                   progress: bool = False) -> list[dict]:
    """Run ``cases_`` for ``walk`` (see :func:`robustness_case`) into ``csv_path``; each
    case gets ``timeout`` s (default TIMEOUTS of the walk's kind)."""
    timeout = TIMEOUTS[walk.kind] if timeout is None else timeout
    return run_sweep(ROBUSTNESS, cases_, csv_path, {**shared, "walk": walk},
                     scheduler=scheduler, workers=workers, timeout=timeout,
                     progress=progress, settings={"sweep": "robustness", **walk.settings()})


def largest_tolerated(rows: list[dict]) -> dict:
    """Per disturbance and sign: the largest |magnitude| up to which every case (every
    phase of a push) recovered, counting out from zero (0.0: the smallest already failed;
    None: no case of that sign)."""
    summary = {}
    for disturbance in sorted({r["disturbance"] for r in rows}):
        mine = [r for r in rows if r["disturbance"] == disturbance]
        for sign, name in ((1.0, "positive"), (-1.0, "negative")):
            magnitudes = sorted({float(r["magnitude"]) for r in mine
                                 if float(r["magnitude"]) * sign > 0.0}, key=abs)
            if not magnitudes:
                summary[f"{disturbance}_{name}"] = None
                continue
            tolerated = 0.0
            for m in magnitudes:
                if all(r["outcome"] == "recovered" for r in mine if float(r["magnitude"]) == m):
                    tolerated = m
                else:
                    break
            summary[f"{disturbance}_{name}"] = tolerated
    return summary


def plot_maps(rows: list[dict], folder: Path, name: str) -> list[Path]:
    """``robustness_push.png`` (outcome over phase × impulse, steps to recover written in
    the recovered cells) and ``robustness_parameters.png`` (outcome over the change)."""
    from matplotlib.colors import ListedColormap

    from .plots import _pyplot, save_figure
    plt = _pyplot()
    colours = ListedColormap(list(_OUTCOME_COLOURS))
    top = len(OUTCOMES) - 1
    written = []
    push = [r for r in rows if r["disturbance"] == "push"]
    if push:
        magnitudes = sorted({float(r["magnitude"]) for r in push})
        phases = sorted({float(r["phase"]) for r in push})
        grid = np.full((len(magnitudes), len(phases)), np.nan)
        fig, ax = plt.subplots(figsize=(8, 6))
        for r in push:
            i, j = magnitudes.index(float(r["magnitude"])), phases.index(float(r["phase"]))
            grid[i, j] = OUTCOMES.index(r["outcome"]) if r["outcome"] in OUTCOMES else top
            if r["outcome"] == "recovered" and len(phases) <= 24:
                ax.text(phases[j], magnitudes[i], r["steps"], ha="center", va="center",
                        fontsize=6)
        ax.pcolormesh(_edges(phases), _edges(magnitudes), grid, cmap=colours, vmin=-0.5,
                      vmax=top + 0.5, shading="flat")
        ax.set_xlabel("phase of the step at which the push acts (from VLO)")
        ax.set_ylabel("push impulse (N s, forward +)")
        ax.set_title(f"{name}: recovery from a push (numbers: steps to recover)")
        _legend(ax, plt, colours)
        written.append(folder / "robustness_push.png")
        save_figure(fig, written[-1])
        plt.close(fig)
    changes = [r for r in rows if r["disturbance"] != "push"]
    if changes:
        kinds = sorted({r["disturbance"] for r in changes})
        fig, axes = plt.subplots(len(kinds), 1, figsize=(8, 1.8 + 1.4 * len(kinds)),
                                 squeeze=False)
        for ax, kind in zip(axes[:, 0], kinds):
            mine = sorted((r for r in changes if r["disturbance"] == kind),
                          key=lambda r: float(r["magnitude"]))
            x = [100.0 * float(r["magnitude"]) for r in mine]
            codes = [OUTCOMES.index(r["outcome"]) if r["outcome"] in OUTCOMES else top
                     for r in mine]
            ax.pcolormesh(_edges(x), [0, 1], np.array([codes]), cmap=colours, vmin=-0.5,
                          vmax=top + 0.5, shading="flat")
            ax.set_yticks([])
            ax.set_ylabel(kind)
            ax.set_xlabel(AXIS_LABELS[kind])
        axes[0, 0].set_title(f"{name}: recovery from a parameter change or a ground step")
        _legend(axes[0, 0], plt, colours)
        fig.tight_layout()
        written.append(folder / "robustness_parameters.png")
        save_figure(fig, written[-1])
        plt.close(fig)
    return written


# x axes of the one-dimensional maps (their magnitudes × 100: % or cm)
AXIS_LABELS = {"mass": "change of hip mass (%)", "stiffness": "change of knee stiffness ζ0 (%)",
               "gain": "knee actuator gain error, realised / commanded − 1 (%)",
               "step": "ground step before the next foothold (cm, up +)"}


def _edges(centres) -> np.ndarray:
    c = np.asarray(centres, float)
    if len(c) == 1:
        return np.array([c[0] - 0.5, c[0] + 0.5])
    mid = 0.5 * (c[1:] + c[:-1])
    return np.concatenate([[c[0] - (mid[0] - c[0])], mid, [c[-1] + (c[-1] - mid[-1])]])


def _legend(ax, plt, colours) -> None:
    """The outcomes' colours; the last one also shows cases that failed (an error row)."""
    handles = [plt.Rectangle((0, 0), 1, 1, color=colours(i)) for i in range(len(OUTCOMES))]
    labels = [*OUTCOMES[:-1], f"{OUTCOMES[-1]} or error"]
    ax.legend(handles, labels, fontsize=7, loc="upper right")
