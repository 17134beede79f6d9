"""Experiments ``biped-passive`` (paper Fig. 11) and ``biped-walk`` (Figs. 12–14).

Each runs the three components (BipedController, KneeActuator, BipedPlant) of
:func:`biped_system` under the master: as FMUs (``run_cosim``) or in-process
(``run_biped``, the monolithic run: the same master without FMI; grid h = 1 ms, Gauss–Seidel
order controller, actuator, plant, touch-downs and lift-offs located by rollback). The two
agree to the last bit. Steps, VLOs and speeds are read afterwards from the recorded plant
outputs (``orchestration.biped_analysis``); the start state is ``plant.biped_start``'s, the
reference fit ``controller.biped_reference``'s. See docs/biped_walk.md.
"""
from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np

from controller.biped_controller import HIP_DS_MODES, INPUT_NAMES, BipedControlParams, swing_posture
from controller.biped_reference import REFERENCE_HARMONICS, fit_step_reference
from controller.gait_controller import PHASE_ORIGINS
from controller.references import FourierReference, reference_record
from plant.biped_model import BipedParams
from plant.biped_start import PASSIVE_START, Start, vlo_stance, vlo_state
from plant.codes import LEGS
from plant.components import biped_parameters_for

from .biped_analysis import extract_step, footfalls, summarize
from .master import CosimError, CosimInterrupted, run
from .outputs import json_text, progress_bar, write_json, write_text
from .plots import plot_biped_figures
from .results import CosimResult, write_outputs
from .system import EventSpec, system_from_dict

PASSIVE_STOP = 8.0
STEP = 1e-3          # communication step of the biped systems (s)
WALK_STOP = 20.0
# touch-downs and lift-offs: the contact gaps' zero crossings, as the system file declares them
BIPED_EVENTS = (EventSpec("plant", "ev_touchdown", -1, hint="event_time"),
                EventSpec("plant", "ev_liftoff", 1, hint="event_time"))


# --- the two experiments ------------------------------------------------------------------
SIM_OPTIONS = {"rtol": 1e-6, "atol": 1e-8}   # checked against 1e-8/1e-9, docs/biped_walk.md
DEFAULT_CONTROL = BipedControlParams()
PASSIVE_CONTROL = BipedControlParams(stiffness_control=False)
# walk: the paper's law and gains; hip held at θ_td in DS and μ = 3e-3 (docs/biped_walk.md)
# ε = 0.2 m, not the paper's 0.1 m: with 0.1 the velocity law (18) acts for 0.13–0.19 s after
# each touch-down, drives the new stance knee to ζ = 0 and the robot falls for most initial
# pushes; with 0.2 it acts for ≈ 0.05 s and the walk converges from every push tried
# (docs/biped_walk.md, robustness table). ε = 0.1 is still a parameter (--eps).
WALK_CONTROL = BipedControlParams(stiffness_control=True, hip_in_ds="hold", mu=3e-3, eps=0.2)
# where the law's stance feet are (biped_system): the BipedPlant output prefix wired into the
# controller's ground_left/right
LAW_FEET = {"ground": "ground_", "measured": "foot_y_"}
# The paper's reference step: the passive walk's second step, the first full one (index 0,
# right stance; the run starts at left-stance VLO).
REFERENCE_STEP = 0


def run_biped(control: BipedControlParams, reference: FourierReference | None = None,
              stop_time: float = WALK_STOP, start: Start = PASSIVE_START,
              params: BipedParams | None = None, locate_events: bool = True,
              vsa: dict | None = None, fmu_dir=None, backend="local",
              progress=None, law_feet: str = "ground") -> CosimResult:
    """A biped experiment: :func:`biped_system` under the master, in-process by default
    (``backend="fmi"``: the FMUs in ``fmu_dir``); touch-downs and lift-offs located by
    rollback or logged at the grid, the controller sampled at every point; stops at a
    fall. ``progress``: the master's progress object."""
    system = biped_system(control, reference, stop_time, start=start, params=params, vsa=vsa,
                          law_feet=law_feet)
    return run(system, fmu_dir, stop_time=stop_time, locate_events=locate_events,
               backend=backend, progress=progress)


def run_passive(stop_time: float = PASSIVE_STOP, start: Start = PASSIVE_START,
                control: BipedControlParams = PASSIVE_CONTROL, **options) -> CosimResult:
    """``biped-passive`` (Fig. 11): constant knee stiffness ζ0, hip swing and retraction only."""
    return run_biped(control, None, stop_time, start, **options)


def passive_reference(passive: CosimResult, index: int = REFERENCE_STEP,
                      harmonics: int = REFERENCE_HARMONICS, angle_phase: bool = False):
    """(FourierReference, fit report) of step ``index`` of a passive run (``angle_phase``:
    on the stance-leg angle)."""
    return fit_step_reference(extract_step(passive.data, index), harmonics, angle_phase)


def run_walk(reference: FourierReference, stop_time: float = WALK_STOP,
             start: Start = PASSIVE_START, control: BipedControlParams = WALK_CONTROL,
             **options) -> CosimResult:
    """``biped-walk`` (Figs. 12–14): the S-SLIP stiffness law on with ``reference``."""
    return run_biped(control, reference, stop_time, start, **options)


# --- co-simulation: BipedController + KneeActuator + BipedPlant under the master ------------
def reference_json(reference: FourierReference | None) -> str:
    """The controller's ``reference`` parameter: the reference as JSON, "" for none."""
    return "" if reference is None else json_text(reference_record(reference), indent=None)


def biped_system(control: BipedControlParams, reference=None, stop_time=WALK_STOP,
                 step: float = STEP, start: Start = PASSIVE_START,
                 params: BipedParams | None = None, vsa: dict | None = None,
                 law_feet: str = "ground"):
    """The three-FMU system of the biped experiments (instance names of the contract), the
    plant started at :func:`start_state`; ``vsa`` (VsaParams overrides) selects the vsaUT-II
    knee actuators (KneeActuator mode 1); ``params`` other than the defaults become BipedPlant
    parameters. ``law_feet`` (a key of LAW_FEET): what the controller's ``ground_*`` inputs,
    the heights the law puts the stance feet at, are wired from: the ground under each
    foot (the default) or the foot itself, sunk into a compliant ground (docs/biped_walk.md,
    "Double support and impacts")."""
    if law_feet not in LAW_FEET:
        raise ValueError(f"law_feet must be one of {sorted(LAW_FEET)}, got {law_feet!r}")
    params = params or BipedParams()
    _check_controller_fmu_takes(control)
    state0 = start_state(params, control, start)
    zmax = control.zeta0 + control.u_max
    knees = [f"{v}_{leg}" for v in ("beta", "dbeta") for leg in LEGS]
    connections = (
        [{"from": f"controller.{c}_{leg}", "to": f"actuator.{c}_{leg}"}
         for c in ("zeta_cmd", "beta_eq_cmd") for leg in LEGS]
        + [{"from": f"actuator.{c}_{leg}", "to": f"plant.{c}_{leg}"}
           for c in ("zeta", "beta_eq") for leg in LEGS]
        + [{"from": "controller.hip_torque_cmd", "to": "plant.hip_torque_cmd"}]
        + [{"from": f"plant.{_plant_output_for(v, law_feet)}", "to": f"controller.{v}"}
           for v in INPUT_NAMES]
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
                "start_c_stance": start.x0, "reference": reference_json(reference),
                **({"phase_origin": PHASE_ORIGINS.index(control.phase_origin)}
                   if control.phase_origin != "footfall" else {}),
                **{name: getattr(control, name) for name in SET_WHEN_CHANGED
                   if getattr(control, name) != getattr(DEFAULT_CONTROL, name)}}},
            {"name": "actuator", "fmu": "KneeActuator.fmu", "parameters": {
                "zeta0": control.zeta0, "zeta_min": 0.0, "zeta_max": zmax,
                "mode": 0 if vsa is None else 1,
                "beta_eq_cmd_left": control.beta0, "beta_eq_cmd_right": control.beta0,
                **{f"vsa_{k}": v for k, v in (vsa or {}).items()}}},
            {"name": "plant", "fmu": "BipedPlant.fmu", "parameters": {
                "state0": json.dumps([float(v) for v in state0]), **biped_parameters_for(params),
                "rtol": SIM_OPTIONS["rtol"], "atol": SIM_OPTIONS["atol"]}}],
        "connections": connections,
        "events": [{"instance": e.instance, "variable": e.variable, "direction": e.direction,
                    "hint": e.hint} for e in BIPED_EVENTS],
        "ordering": ["controller", "actuator", "plant"], "algorithm": "gauss-seidel",
        "step": step, "stop_time": stop_time})


def _plant_output_for(controller_input: str, law_feet: str) -> str:
    """The BipedPlant output wired into a BipedController input (the same name, but for
    the law's foot heights, LAW_FEET)."""
    ground = LAW_FEET["ground"]
    if controller_input.startswith(ground):
        return LAW_FEET[law_feet] + controller_input[len(ground):]
    return controller_input


def start_state(params: BipedParams, control: BipedControlParams, start: Start) -> np.ndarray:
    """The plant's state at t = 0: left stance at VLO (``plant.biped_start``), the right leg on
    the controller's swing trajectory (eqs. 21–23) as if it had lifted off at
    ``start.alpha_lo`` with ``start.theta_lo`` — the latches the controller starts from
    (``start_single_support``), so its first samples command no jump."""
    stance = vlo_stance(params)
    swing = swing_posture(control, start.alpha_lo, start.theta_lo, math.pi / 2,
                          stance.alpha_rate(start.vx0))
    return vlo_state(params, stance, start, swing)


# BipedControlParams fields the BipedController FMU has parameters for
# ... of which these reach the system file only when they differ from the defaults (the
# files written before them stay the same)
SET_WHEN_CHANGED = ("alpha0", "alpha_td", "zeta_rate_max")
CONTROLLER_FMU_FIELDS = ("stiffness_control", "mu", "eps", "hip_in_ds", "kp_hip", "kd_hip", "zeta0",
                         "phase_origin", *SET_WHEN_CHANGED)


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


def _without_reference(passive, system, out: Path, fmu_dir, reference_step: int,
                       walked: int) -> dict:
    """The passive run did not walk the step a reference is fitted to: keep what it
    recorded and say why nothing more was done."""
    write_outputs(passive, out)
    system.to_json(out / "system.json")
    summary = summarize(passive)
    summary.update(stop_reason="no_reference", co_simulated=fmu_dir is not None,
                   message=f"the passive run walked {max(walked, 0)} full steps, so no "
                           f"reference could be fitted to step {reference_step} "
                           + (f"(--reference-step must be below {walked}; " if walked > 0
                              else "(") + "a longer --stop-time walks more steps)")
    write_json(out / "summary.json", summary)
    return summary


def experiment(kind: str, out_dir, fmu_dir=None, stop_time=None, reference=None,
               locate_events: bool = True, eps: float | None = None,
               reference_step: int = REFERENCE_STEP, actuator: str = "vsa",
               progress: bool = False, variant=None) -> dict:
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
    knee actuators: the vsaUT-II model as in the paper, or ideal ones. ``progress`` shows a
    bar per run on a terminal. A passive run too short for ``reference_step`` ends the
    experiment with the passive results written and ``stop_reason`` "no_reference".
    ``variant`` (a ``biped_scans.Case``, e.g. ``biped_scans.VARIANTS["all-floors"]``) runs
    both walks with its plant parameters, push, controller fields, law feet and vsaUT-II
    servo (``actuator`` "ideal" still replaces the last); ``eps`` (None: the variant's or
    WALK_CONTROL's) overrides its eps.
    """
    if actuator not in KNEE_ACTUATORS:
        raise ValueError(f"actuator must be one of {sorted(KNEE_ACTUATORS)}, got {actuator!r}")
    out = Path(out_dir)
    params, start, passive_control, walk_control = BipedParams(), PASSIVE_START, \
        PASSIVE_CONTROL, WALK_CONTROL
    walk_vsa, law_feet = KNEE_ACTUATORS[actuator], "ground"
    if variant is not None:
        params, start, passive_control, walk_control = variant.configuration()
        law_feet = variant.law_feet
        walk_vsa = variant.vsa if actuator == "vsa" else None
    if eps is not None:
        walk_control = dataclasses.replace(walk_control, eps=eps)

    def run_one(control, ref, t_end):
        """(result, the system run); an interrupted run's partial result"""
        vsa = walk_vsa if control.stiffness_control else None
        system = biped_system(control, ref, t_end, start=start, params=params, vsa=vsa,
                              law_feet=law_feet)
        label = "biped walk" if control.stiffness_control else "biped passive"
        try:
            return run(system, fmu_dir, stop_time=t_end, locate_events=locate_events,
                       backend="local" if fmu_dir is None else "fmi",
                       progress=progress_bar(label, t_end, progress)), system
        except (CosimInterrupted, CosimError) as stopped:
            return stopped.result, system

    passive_stop = (stop_time or PASSIVE_STOP) if kind == "biped-passive" else PASSIVE_STOP
    passive, system = run_one(passive_control, None, passive_stop) if (
        kind == "biped-passive" or reference is None) else (None, None)
    report = None
    if passive is not None and passive.stop_reason == "interrupted":
        kind = "biped-passive"   # no reference to walk with: report the passive part
    elif passive is not None:
        ff = footfalls(passive.data)
        walked = len(ff) - 1
        if not 0 <= reference_step < max(walked, 0):
            return _without_reference(passive, system, out, fmu_dir, reference_step, walked)
        reference, report = passive_reference(passive, reference_step)
    if kind == "biped-passive":
        result, summary = passive, summarize(passive)
        summary["reference_fit"] = report
        write_outputs(result, out)
        if report is not None:
            write_text(out / "reference.json", reference_json(reference))
            plot_biped_figures(passive, out, "fig11", "Fig. 11 analogue: constant knee "
                               "stiffness (dashed: VLO, shaded: reference step)",
                               (ff[reference_step][0], ff[reference_step + 1][0]))
    else:
        result, system = run_one(walk_control, reference, stop_time or WALK_STOP)
        summary = summarize(result, report)
        write_outputs(result, out)
        plot_biped_figures(result, out, "fig12", "Fig. 12 analogue: knee-stiffness control")
    system.to_json(out / "system.json")
    summary["co_simulated"] = fmu_dir is not None
    summary["events_logged"] = len(result.events)
    if variant is not None:
        summary["variant"] = variant.label
    write_json(out / "summary.json", summary)
    return summary
