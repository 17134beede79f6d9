"""Cost of transport of the controlled S-SLIP and of the biped walk (``vskwalk efficiency``;
the paper's other future-work point, energy efficiency).

The robot keeps the paper's knees (ζ0 of the paper's S-SLIP, ζ̃ 0.224) and the controller
(Sec. III) makes it walk the natural gait of another knee stiffness ζ̃_ref at the same speed
(the controller's gait1 parameters; the plant starts at that gait's VLO): where ζ̃_ref is the
robot's own the gait is its natural one (yet the law is not idle: docs/efficiency.md). A case
that ends off the target gait's VLO height or speed by more than 1 % is ``other_gait``.
Cost of transport (Tucker's, dimensionless): the positive work the knee actuators put into
the springs over the last STEPS steps (the KneeActuator's E_act outputs summed per
communication step, negative work not recovered) over m g times the distance walked in
them. Runs go through the master and the FMUs on the sweep engine.

The biped (``--gait biped``): the walk of ``vskwalk biped-walk`` with the knees' base
stiffness ζ0 changed (its reference fitted on its own passive walk, as Sec. VII does), its
cost of transport from the motors' electrical energy and from the springs' work
(:func:`biped_cost_of_transport`).
"""
from __future__ import annotations

import numpy as np

from controller.references import GaitSpec
from plant.gaits import GaitNotFound
from plant.params import PAPER_SSLIP

from . import gait_switch as gs
from .master import CosimError, run
from .robustness import STEP, CaseTimeout, Deadline, Gait, gait_system
from .sweep import Sweep, fmu_folder, run_sweep

STEPS = 6            # steps measured at the end of the run: whole strides (a gait that
                     # alternates between two VLO states starts and ends its window alike)
SETTLE_STEPS = 10    # steps walked before them (the controller has converged)
KEYS = ("zeta_ref",)
FIELDS = ("outcome", "cost_of_transport", "positive_work", "net_work", "distance", "speed",
          "u_max")


def cost_of_transport(result, m: float, g: float, steps: int = STEPS) -> dict:
    """Positive knee-actuator work and distance over the last ``steps`` VLO-to-VLO steps of a
    run of the S-SLIP system; None if it made fewer. A row's E_act is the work of the
    actuator step ending at that row (an event point splits a step in two rows), so the rows
    after the first VLO up to the last cover the window exactly."""
    vlo = gs.vlo_rows(result)
    if len(vlo) < steps + 1:
        return None
    t0, t1 = vlo["time"][-steps - 1], vlo["time"][-1]
    d = result.data
    inside = (d["time"] > t0) & (d["time"] <= t1)
    energy = np.concatenate([d["actuator.E_act_left"][inside], d["actuator.E_act_right"][inside]])
    work = float(np.sum(np.maximum(energy, 0.0)))
    distance = float(vlo["plant.x"][-1] - vlo["plant.x"][-steps - 1])
    u = np.abs(np.concatenate([d["controller.u_left"][inside], d["controller.u_right"][inside]]))
    return {"cost_of_transport": work / (m * g * distance), "positive_work": work,
            "net_work": float(np.sum(energy)), "distance": distance,
            "speed": float(distance / (t1 - t0)), "u_max": float(np.max(u))}


def efficiency_case(case: dict, shared: dict, timeout: float) -> dict:
    """The sweep task: the robot of ``shared["gait"]``'s speed walking the natural gait of
    ζ̃_ref = ``case["zeta_ref"]`` (``shared``: ``fmus`` as bytes or ``fmu_dir``)."""
    fmu_dir = fmu_folder(shared)
    base = Gait.of(shared["gait"]).spec
    spec = GaitSpec(base.alpha0, float(case["zeta_ref"]), base.beta0, base.froude,
                    base.y0_guess, f"{base.name} at zeta {case['zeta_ref']}")
    try:
        target = Gait.on(spec, PAPER_SSLIP)
    except GaitNotFound:
        return {"outcome": "no_natural_gait"}
    system = gait_system(target)   # (its knees, law and actuator keep the robot's zeta0)
    try:
        result = run(system, fmu_dir, stop_time=(SETTLE_STEPS + STEPS + 0.5) * target.period,
                     step=STEP, progress=Deadline(timeout))
    except CosimError as error:
        if isinstance(error.__cause__, CaseTimeout):
            return {"outcome": "timeout"}
        raise
    if result.stop_reason != "stop_time":
        if result.stop_reason == "terminated" and result.failed_instance == "plant":
            return {"outcome": "fell"}
        raise RuntimeError(f"the run ended with {result.stop_reason}: "
                           f"{result.stop_description()}")
    measured = cost_of_transport(result, PAPER_SSLIP.m, PAPER_SSLIP.g)
    if measured is None:
        return {"outcome": "too_few_steps"}
    vlo = gs.vlo_rows(result)[-STEPS - 1:]
    on_gait = (np.all(np.abs(vlo["plant.y"] / target.y0 - 1.0) <= gs.TOLERANCE)
               and np.all(np.abs(vlo["plant.vx"] / target.vx0 - 1.0) <= gs.TOLERANCE))
    return {"outcome": "walked" if on_gait else "other_gait", **measured}


EFFICIENCY = Sweep(efficiency_case, KEYS, FIELDS)

# --- the biped walk over its knees' stiffness --------------------------------------------------
BIPED_KEYS = ("zeta0",)
BIPED_FIELDS = ("outcome", "cost_of_transport", "cost_of_transport_knees", "hip_energy",
                "vsa_energy", "knee_spring_work", "distance", "speed")
BIPED_WALK_STOP = 20.0    # s walked; the window is its last STEPS steps


def biped_cost_of_transport(result, m_total: float, g: float, steps: int = STEPS) -> dict | None:
    """Over the last ``steps`` VLO-to-VLO steps of a biped walk: the positive electrical
    energy of the hip motor and of the four vsaUT-II motors (regeneration not recovered; the
    motors' copper losses included), and the positive work the knee actuators put into the
    knee springs (E_act, the S-SLIP's measure), each over m g times the distance."""
    from .robustness import biped_vlo_states
    vlo = biped_vlo_states(result)
    if len(vlo) < steps + 1:
        return None
    t0, t1 = vlo["time"][-steps - 1], vlo["time"][-1]
    d = result.data
    dt = np.diff(d["time"], prepend=d["time"][0])    # a row's values hold over the step ending there
    inside = (d["time"] > t0) & (d["time"] <= t1)
    hip = float(np.sum(np.maximum(d["plant.hip_power_elec"], 0.0)[inside] * dt[inside]))
    vsa = sum(float(np.sum(np.maximum(d[f"actuator.power_{kind}_{leg}"], 0.0)[inside]
                           * dt[inside]))
              for kind in ("stiffness", "equilibrium") for leg in ("left", "right"))
    springs = sum(float(np.sum(np.maximum(d[f"actuator.E_act_{leg}"][inside], 0.0)))
                  for leg in ("left", "right"))
    x = np.interp([t0, t1], d["time"], d["plant.x"])
    distance = float(x[1] - x[0])
    weight = m_total * g * distance
    return {"cost_of_transport": (hip + vsa) / weight, "cost_of_transport_knees": springs / weight,
            "hip_energy": hip, "vsa_energy": vsa, "knee_spring_work": springs,
            "distance": distance, "speed": distance / float(t1 - t0)}


def biped_efficiency_case(case: dict, shared: dict, timeout: float) -> dict:
    """The sweep task: the biped with knee base stiffness ζ0 = ``case["zeta0"]`` (plant,
    controller and law alike) walks as ``vskwalk biped-walk`` does: its passive walk at that
    ζ0 first, whose first full step is the walk's reference (Sec. VII), then the controlled
    walk on the vsaUT-II knees, through the FMUs."""
    import dataclasses

    from plant.biped_model import BipedParams

    from .biped_walk import (PASSIVE_CONTROL, PASSIVE_STOP, VSA_WALK, WALK_CONTROL,
                             passive_reference, run_biped)
    fmu_dir = fmu_folder(shared)
    zeta0 = float(case["zeta0"])
    params = BipedParams(zeta0=zeta0)
    deadline = Deadline(timeout)
    try:
        passive = run_biped(dataclasses.replace(PASSIVE_CONTROL, zeta0=zeta0), None,
                            params=params, fmu_dir=fmu_dir, backend="fmi",
                            stop_time=PASSIVE_STOP, progress=deadline)
    except CosimError as error:
        if isinstance(error.__cause__, CaseTimeout):
            return {"outcome": "timeout"}
        raise
    try:
        reference, _ = passive_reference(passive)
    except (IndexError, ValueError):   # the passive walk made no full step to fit
        return {"outcome": "no_reference"}
    try:
        result = run_biped(dataclasses.replace(WALK_CONTROL, zeta0=zeta0), reference,
                           BIPED_WALK_STOP, params=params, vsa=VSA_WALK, fmu_dir=fmu_dir,
                           backend="fmi", progress=deadline)
    except CosimError as error:
        if isinstance(error.__cause__, CaseTimeout):
            return {"outcome": "timeout"}
        raise
    if result.stop_reason != "stop_time":
        return {"outcome": "fell"}
    measured = biped_cost_of_transport(result, params.m_total, params.g)
    return {"outcome": "walked", **measured} if measured else {"outcome": "too_few_steps"}


BIPED_EFFICIENCY = Sweep(biped_efficiency_case, BIPED_KEYS, BIPED_FIELDS)


def biped_efficiency_map(zeta0s, csv_path, shared: dict, scheduler: str = "processes",
                         workers=None, timeout: float | None = None,
                         progress: bool = False) -> list[dict]:
    timeout = TIMEOUTS["biped"] if timeout is None else timeout
    cases = [{"zeta0": float(z)} for z in zeta0s]
    return run_sweep(BIPED_EFFICIENCY, cases, csv_path, shared, scheduler=scheduler,
                     workers=workers, timeout=timeout, progress=progress,
                     settings={"sweep": "efficiency", "gait": "biped"})


def plot_biped_efficiency(rows: list[dict], path) -> None:
    from .plots import _pyplot, save_figure
    plt = _pyplot()
    walked = [r for r in rows if r["outcome"] == "walked"]
    fig, ax = plt.subplots(figsize=(7, 4.2))
    z = [float(r["zeta0"]) for r in walked]
    ax.plot(z, [float(r["cost_of_transport"]) for r in walked], "o-",
            label="electrical: hip and VSA motors")
    ax.plot(z, [float(r["cost_of_transport_knees"]) for r in walked], "s--",
            label="mechanical: into the knee springs")
    ax.axvline(196.6, color="gray", ls=":", label="Table I's ζ0 = 196.6 N m/rad")
    ax.set_xlabel("knee base stiffness ζ0 (N m/rad)")
    ax.set_ylabel("cost of transport")
    ax.set_title("biped walk (vsaUT-II knees): cost of transport over ζ0")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    save_figure(fig, path)
    plt.close(fig)


TIMEOUTS = {"sslip": 120.0, "biped": 600.0}   # s per case by default (the first biped case
                                              # in a fresh worker compiles its kernels)


def efficiency_map(gait: str, zetas, csv_path, shared: dict, scheduler: str = "processes",
                   workers=None, timeout: float | None = None,
                   progress: bool = False) -> list[dict]:
    Gait.of(gait)     # a gait of Sec. IV, or a ValueError naming them
    timeout = TIMEOUTS["sslip"] if timeout is None else timeout
    cases = [{"zeta_ref": float(z)} for z in zetas]
    return run_sweep(EFFICIENCY, cases, csv_path, {**shared, "gait": gait},
                     scheduler=scheduler, workers=workers, timeout=timeout, progress=progress,
                     settings={"sweep": "efficiency", "gait": gait})


def plot_efficiency(rows: list[dict], path, gait: str) -> None:
    from .plots import _pyplot, save_figure
    plt = _pyplot()
    walked = [r for r in rows if r["outcome"] == "walked"]
    fig, ax = plt.subplots(figsize=(7, 4.2))
    ax.plot([float(r["zeta_ref"]) for r in walked],
            [float(r["cost_of_transport"]) for r in walked], "o-")
    robot = robot_zeta_n()
    ax.axvline(robot, color="gray", ls=":", label=f"the robot's own ζ̃ = {robot:.3f}")
    ax.set_xlabel("ζ̃ of the reference gait (same speed)")
    ax.set_ylabel("cost of transport, knee actuators")
    ax.set_title(f"{gait} gait's speed: energy to walk another stiffness's natural gait")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    save_figure(fig, path)
    plt.close(fig)


def robot_zeta_n() -> float:
    """The robot's own normalised knee stiffness ζ̃ = ζ0 / (m g L0), eq. (7)."""
    p = PAPER_SSLIP
    return p.zeta0 / (p.m * p.g * p.L0)
