"""Monolithic reference runs: the same plant and controller code as the co-simulation, one
process, no FMI.

It copies the master's choices (DESIGN "Master semantics") so that the two agree to
round-off: communication points on the grid k·h; the same declared events, detected and
located by the same code (``orchestration.events``) on the same values, each adding a point
at the right end of its final bracket; the controller sampled at every point and its u held
over the step; the plant advanced exactly as the SslipPlant FMU advances it.
"""
from __future__ import annotations

import copy
import math
from typing import Optional

import numpy as np

from controller.gait_controller import StiffnessController
from fmus.biped_controller import published_outputs
from plant.ideal_actuator import clipped_stiffness
from plant.sslip import SslipSimulator

from .events import Bracket, Watch
from .results import CosimResult, build_data, fmi_type_of
from .system import EventSpec

PLANT_EVENTS = (EventSpec("plant", "ev_touchdown", -1), EventSpec("plant", "ev_liftoff", 1),
                EventSpec("plant", "ev_vlo", 1), EventSpec("plant", "phase", kind="discrete"))
CONTROLLER_EVENTS = (EventSpec("controller", "ev_eps", 0),)
# controller column name -> ControlOutput field
CONTROLLER_COLUMNS = {"u_left": "u_left", "u_right": "u_right", "zeta_cmd_left": "zeta_left",
                      "zeta_cmd_right": "zeta_right", "alpha0_next": "alpha0_next",
                      "h1": "h1", "h2": "h2", "ev_eps": "ev_eps",
                      "blend_weight": "blend_weight", "regime": "regime", "segment": "segment"}


class SampledLoop:
    """Plant + optional sampled-data controller + ideal actuator, advanced like the FMUs."""

    def __init__(self, sim: SslipSimulator, controller: Optional[StiffnessController],
                 zeta_bounds: tuple[float, float]):
        self.sim, self.controller, self.zeta_bounds = sim, controller, zeta_bounds
        self._point = None

    @property
    def running(self) -> bool:
        return self.sim.running

    @property
    def time(self) -> float:
        return self.sim.t

    def _plant_state(self):
        s = self.sim
        return s.x, s.y, s.vx, s.vy, s.phase, s.stance_leg, [c for _, c in s.loaded_feet()]

    def point(self) -> dict:
        """Outputs at the current communication point, after the exchange there: the
        controller's computed on a copy of its state (as the FMU does before its doStep
        commits it) and the plant's with the stiffness that exchange sets."""
        if self._point is None:
            values = {}
            if self.controller is not None:
                control = copy.copy(self.controller).update(*self._plant_state())
                self._apply(control)
                values = {f"controller.{col}": getattr(control, f)
                          for col, f in CONTROLLER_COLUMNS.items()}
            self._point = {**{f"plant.{k}": v for k, v in self.sim.outputs().items()}, **values}
        return self._point

    def step(self, time: float, step_size: float):
        """One co-simulation step: sample and hold u, then advance the plant."""
        self._point = None
        if self.controller is not None:
            self._apply(self.controller.update(*self._plant_state()))
        if self.sim.running:
            self.sim.advance(time + step_size)

    def _apply(self, control):
        """The ideal actuator (clip to its bounds) and the plant's inputs."""
        if self.sim.running:
            zeta = clipped_stiffness(np.array([control.zeta_left, control.zeta_right]),
                                     *self.zeta_bounds)
            self.sim.set_knee_stiffness(*zeta)
            self.sim.set_alpha0_next(control.alpha0_next)

    def snapshot(self):
        return self.sim.snapshot(), copy.deepcopy(self.controller)

    def restore(self, snap):
        self.sim.restore(snap[0])
        self.controller = copy.deepcopy(snap[1])
        self._point = None


class BipedLoop:
    """BipedPlant + KneeActuator + BipedController advanced as the master advances the
    three FMUs of ``biped_walk.biped_system`` (Gauss–Seidel in the order controller,
    actuator, plant): the controller samples the plant at the step start and holds its
    commands; the actuator steps with the knee state at the step start and the plant takes
    the actuator's outputs at the step end (the commands themselves for the ideal actuator,
    which feeds them through; the pivot and equilibrium state for the vsaUT-II model). The
    controller's columns are the FMU's (``published_outputs``)."""

    ACTUATOR_COLUMNS = ("zeta", "beta_eq", "power_stiffness", "power_equilibrium")

    def __init__(self, sim, controller, actuator):
        self.sim, self.controller, self.actuator = sim, controller, actuator
        self._point = None
        self._sample = None      # (controller after the sample, its output, plant outputs)
        self._h = None

    @property
    def running(self) -> bool:
        return self.point()["plant.phase"] != 4     # the plant FMU terminates on a fall

    @property
    def time(self) -> float:
        return self.sim.t

    @staticmethod
    def _commands(control):
        return ((control.zeta_left, control.zeta_right),
                (control.beta_eq_left, control.beta_eq_right))

    def _apply(self, zeta, beta_eq, hip_torque):
        self.sim.set_knee(zeta[0], zeta[1], beta_eq[0], beta_eq[1])
        self.sim.set_hip_torque(hip_torque)

    def point(self) -> dict:
        """Outputs at the current point after the exchange there (the controller's on a copy
        of its state, which the next step adopts, as the FMU does with its tentative sample)."""
        if self._point is None:
            out = self.sim.outputs()
            sampled = copy.copy(self.controller)
            control = sampled.update(out)
            self._sample = (sampled, control, out)
            zeta, beta_eq = self.actuator.outputs(*self._commands(control))
            self._apply(zeta, beta_eq, control.hip_torque)
            powers = (self.actuator.mean_powers(self._h) if self._h and
                      hasattr(self.actuator, "mean_powers") else {})
            actuator = {"zeta": zeta, "beta_eq": beta_eq,
                        "power_stiffness": powers.get("el1", np.zeros(2)),
                        "power_equilibrium": powers.get("el2", np.zeros(2))}
            values = {f"plant.{k}": v for k, v in self.sim.outputs().items()}
            values.update({f"actuator.{name}_{leg}": float(actuator[name][i])
                           for name in self.ACTUATOR_COLUMNS
                           for i, leg in enumerate(("left", "right"))})
            values.update({f"controller.{n}": v for n, v in published_outputs(control).items()})
            self._point = values
        return self._point

    def step(self, time: float, step_size: float):
        self.point()
        self.controller, control, out = self._sample
        self._point, self._sample, self._h = None, None, step_size
        commands = self._commands(control)
        self.actuator.step(step_size, *commands, (out["beta_left"], out["beta_right"]),
                           (out["dbeta_left"], out["dbeta_right"]))
        self._apply(*self.actuator.outputs(*commands), control.hip_torque)
        self.sim.advance(time + step_size)

    def snapshot(self):
        return (self.sim.snapshot(), copy.copy(self.controller),
                copy.deepcopy(self.actuator), self._h)

    def restore(self, snap):
        self.sim.restore(snap[0])
        self.controller, self.actuator = copy.copy(snap[1]), copy.deepcopy(snap[2])
        self._h, self._point, self._sample = snap[3], None, None


def run_sslip(sim: SslipSimulator, stop_time: float, step: float,
              controller: Optional[StiffnessController] = None, events=None,
              locate_events: bool = True, event_tol: float = 1e-9,
              zeta_bounds=(0.0, math.inf)) -> CosimResult:
    """Run plant (+ controller) to ``stop_time`` on the grid k·step, as the master runs the
    shipped systems (default events: the plant's, plus the controller's ε surface)."""
    if events is None:
        events = PLANT_EVENTS + (CONTROLLER_EVENTS if controller is not None else ())
    return run_located(SampledLoop(sim, controller, zeta_bounds), stop_time, step, events,
                       locate_events, event_tol)


def run_located(loop, stop_time: float, step: float, events, locate_events: bool = True,
                event_tol: float = 1e-9) -> CosimResult:
    """The master's stepping (``orchestration.master``) on an in-process ``loop``: grid
    k·step, every declared event detected and located by rollback to ``event_tol`` with a
    point at the right end of its final bracket, or (``locate_events=False``) logged at the
    grid. ``loop`` provides ``point()`` (outputs at the current point, keyed
    ``instance.variable``), ``step(time, h)``, ``snapshot()``, ``restore(snap)``,
    ``running`` and ``time``. A step that ends the loop's run (a fall) stops it as the
    master stops at an FMU's Discard + terminated: that step is not recorded and the failure
    time is the step's start."""
    watches = [Watch(spec) for spec in events]
    keys = [f"{w.name}.{w.variable}" for w in watches]
    columns = list(loop.point())
    rows, log = [], []

    def values():
        p = loop.point()
        return [p[key] for key in keys]

    def record(t):
        p = loop.point()
        rows.append((t, *(p[c] for c in columns)))

    def co_step(time, h):
        loop.step(time, h)
        if not loop.running:
            raise _Terminated(time)

    def advance_to(time, end):
        snap = loop.snapshot()
        before = values()
        co_step(time, end - time)
        after = values()
        if not locate_events:
            log.extend(Bracket(time, end, before, after, watches, event_tol).events(0, 0))
            return end
        if not any(w.fired(b, a) for w, b, a in zip(watches, before, after)):
            return end
        bracket = Bracket(time, end, before, after, watches, event_tol)
        iterations = rollbacks = 0
        at_right_end = True
        while bracket.b - bracket.a >= event_tol:
            trial = bracket.next_trial()
            loop.restore(snap)
            co_step(time, trial - time)
            iterations, rollbacks = iterations + 1, rollbacks + 1
            at_right_end = bracket.update(trial, values())
        if not at_right_end:
            loop.restore(snap)
            co_step(time, bracket.b - time)
            rollbacks += 1
        log.extend(bracket.events(iterations, rollbacks))
        return bracket.b

    steps = max(1, math.ceil(stop_time / step - 1e-9))
    time = 0.0
    record(time)
    try:
        for k in range(1, steps + 1):
            grid_time = stop_time if k == steps else k * step
            while time < grid_time:
                time = advance_to(time, grid_time)
                record(time)
    except _Terminated as stop:
        return _result(columns, rows, log, "terminated", stop.time)
    except RuntimeError as exc:     # integration failure: keep what was recorded
        return _result(columns, rows, log, "error", time, str(exc))
    return _result(columns, rows, log, "stop_time", loop.time)


class _Terminated(Exception):
    def __init__(self, time: float):
        super().__init__(f"terminated in the step from t = {time!r} s")
        self.time = time


def _result(columns, rows, log, stop_reason, time, message=None) -> CosimResult:
    types = [fmi_type_of(v) for v in rows[0][1:]]
    failed = stop_reason != "stop_time"
    return CosimResult(build_data(columns, types, rows), log, stop_reason=stop_reason,
                       failed_instance="plant" if failed else None,
                       failure_time=time if failed else None, failure_message=message)
