"""Cost of transport of the controlled S-SLIP (``vskwalk efficiency``; the paper's other
future-work point, energy efficiency).

The robot keeps the paper's knees (ζ0 of the paper's S-SLIP, ζ̃ 0.224) and the controller
(Sec. III) makes it walk the natural gait of another knee stiffness ζ̃_ref at the same speed
(the controller's gait1 parameters; the plant starts at that gait's VLO): where ζ̃_ref is the
robot's own the gait is its natural one (yet the law is not idle: docs/efficiency.md). A case
that ends off the target gait's VLO height or speed by more than 1 % is ``other_gait``.
Cost of transport (Tucker's, dimensionless): the positive work the knee actuators put into
the springs over the last STEPS steps (the KneeActuator's E_act outputs summed per
communication step, negative work not recovered) over m g times the distance walked in
them. Runs go through the master and the FMUs on the sweep engine.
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


def efficiency_map(gait: str, zetas, csv_path, shared: dict, scheduler: str = "processes",
                   workers=None, timeout: float = 120.0, progress: bool = False) -> list[dict]:
    Gait.of(gait)     # a gait of Sec. IV, or a ValueError naming them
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
