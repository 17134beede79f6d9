"""The plant-side components: S-SLIP plant, knee actuators, 4-link biped plant.

Each is what one FMU runs (``fmus/``) and what a monolithic run executes in-process
(``orchestration/local.py``): a variable table and the protocol of ``plant.component``,
over the models of this package, which know nothing of either.
"""
from __future__ import annotations

import json
import math
import re
from dataclasses import fields
from operator import itemgetter

import numpy as np

from .biped import OUTPUTS as BIPED_OUTPUTS
from .biped import SOLVER_RANGES as BIPED_SOLVER_RANGES
from .biped import STANDING_RANGES, BipedSimulator, standing_state
from .biped_model import BIPED_RANGES, NS, BipedParams
from .component import (BOOLEAN, INPUT, INTEGER, OUTPUT, PARAMETER, REAL, Component,
                        ComponentError, ParameterError, boolean, consecutive_slots, integer,
                        one_of, real, string, tuple_getter)
from .contact import CONTACT_RANGES, ContactParams
from .dc_motor import MOTOR_RANGES, DcMotorParams
from .codes import LEGS, PHASE_FALLEN
from .ideal_actuator import (IDEAL_ACTUATOR_RANGES, IdealActuatorParams, IdealKneeActuator,
                             clip_stiffness)
from .params import (ALPHA0_RANGE, PAPER_SSLIP, SLOW_GAIT_START, SSLIP_RANGES, VLO_START_RANGES,
                     GROUND_STEP_RANGE, PUSH_RANGES, SslipParams)
from .sslip import SOLVER_RANGES as SSLIP_SOLVER_RANGES
from .sslip import STANCE_LEG_RANGE, SslipSimulator
from .sslip_kernel import OUTPUT_NAMES
from .vsa import (PARAMETER_INFO, STEP_OUTPUTS as VSA_STEP_OUTPUTS, VsaKneeActuator, VsaParams,
                  lever_stiffness, pivot_for_stiffness)

EVENT_TIME_DESCRIPTION = ("time of the last event the plant located inside its latest step "
                          "(a master may step straight to it); NaN if none")


def push_parameters(what: str) -> tuple:
    """The push_time / push_impulse parameters of a plant (``what``: the body pushed)."""
    return (real("push_time", PARAMETER, "s", f"time of a horizontal push on {what} (with "
                 "push_impulse), >= 0", 0.0, valid=PUSH_RANGES["push_time"]),
            real("push_impulse", PARAMETER, "N.s", "impulse of that push, forward positive, "
                 "at push_time (at the start if push_time is the start time; never if before "
                 "it); 0: no push", 0.0, valid=PUSH_RANGES["push_impulse"]))


def timed_push(component) -> list:
    """[(time, action)] of the component's push, if its impulse is set."""
    if component["push_impulse"] == 0.0:
        return []
    return [(component["push_time"], lambda: component.sim.push(component["push_impulse"]))]


def advance_through_disturbances(sim, t_end: float, disturbances, running) -> list:
    """Advance ``sim`` to t_end, stopping at each disturbance time inside (sim.t, t_end] to
    apply it. By the simulator's own clock, which is part of its state: a rollback repeats
    a disturbance and grid round-off cannot apply one twice. Returns the events the
    simulator reports, with those a disturbance causes (none for one that returns None)."""
    events = []
    for at, disturb in disturbances:
        if sim.t < at <= t_end and running():
            events += sim.advance(at) or []
            if running():
                events += disturb() or []
    if running():
        events += sim.advance(t_end) or []
    return events


def apply_disturbances_at_start(component) -> None:
    """The disturbances timed at the start time act on the initial state."""
    for at, disturb in component._disturbances():
        if at == component.time:
            disturb()


# --- S-SLIP plant (paper Sec. II) ------------------------------------------------------------
_S = PAPER_SSLIP
SSLIP_REAL_OUTPUTS = [
    ("x", "m", "hip position, forward"), ("y", "m", "hip height"),
    ("vx", "m/s", "hip forward velocity"), ("vy", "m/s", "hip vertical velocity"),
    ("c_left", "m", "left foot position (last contact while in swing)"),
    ("c_right", "m", "right foot position (last contact while in swing)"),
    ("beta_left", "rad", "left knee angle, eq. (4); beta0 in swing"),
    ("beta_right", "rad", "right knee angle, eq. (4); beta0 in swing"),
    ("dbeta_left", "rad/s", "left knee angular rate; 0 in swing"),
    ("dbeta_right", "rad/s", "right knee angular rate; 0 in swing"),
    ("L_left", "m", "left virtual leg length, eq. (3); L0 in swing"),
    ("L_right", "m", "right virtual leg length, eq. (3); L0 in swing"),
    ("alpha0", "rad", "angle of attack latched for the next touch-down"),
    ("y_td", "m", "touch-down height L0 sin(alpha0)"),
    ("E_kin", "J", "kinetic energy"), ("E_grav", "J", "gravitational energy m g y"),
    ("E_spring", "J", "knee spring energy sum 1/2 zeta_i (beta0 - beta_i)^2"),
    ("E_total", "J", "total energy H = K + V (Sec. II-B)"),
    ("ev_touchdown", "m", "event indicator y - y_td (watch falling)"),
    ("ev_liftoff", "m", "event indicator trailing leg length - L0 (watch rising)"),
    ("ev_vlo", "m", "event indicator x - c_stance (watch rising)"),
    ("ground_left", "m", "height of the ground under the left foot (where it last stood, in "
                         "swing); 0 on flat ground"),
    ("ground_right", "m", "height of the ground under the right foot (where it last stood, "
                          "in swing); 0 on flat ground"),
]
SSLIP_INTEGER_OUTPUTS = [
    ("phase", "1 single support, 2 double support, 3 flight, 4 fallen, 5 stopped/backwards"),
    ("stance_leg", "leg 1 of eqs. (17)-(19): stance (SS) or trailing (DS) leg, 0 left 1 right"),
    ("leading_leg", "leading leg in double support, 0 left 1 right; -1 in single support"),
    ("outcome", "failure that ended the motion: 0 none, 4 flight, 5 leading leg left the "
                "ground, 6 fall, 7 backwards, 9 integrator step underflow"),
    ("steps", "number of lift-offs since the start"),
]
SSLIP_STIFFNESS_DEPENDENT = ("E_spring", "E_total")
_ZETA_INPUTS = ("zeta_left", "zeta_right")


class SslipPlantComponent(Component):
    """S-SLIP plant (Roozing & Carloni Sec. II) with integrator-located phase switching.

    A thin adapter over :class:`plant.sslip.SslipSimulator`, which integrates its own hybrid
    ODE with exact internal event location, so the trajectory does not depend on the
    communication step. Inputs: actual knee stiffness per knee (ζ_i = ζ0 + u_i, Sec. III)
    and the angle of attack for the next touch-down (latched at each lift-off).
    """

    model_name = "SslipPlant"
    description = ("S-SLIP: hip point mass on two massless segmented legs with torsional "
                   "knee springs (Roozing & Carloni, Sec. II)")
    default_stop_time = 5.0
    variables = (
        real("m", PARAMETER, "kg", "hip mass, > 0", _S.m, valid=SSLIP_RANGES["m"]),
        real("lam1", PARAMETER, "m", "upper leg segment length lambda1, > 0", _S.lam1,
             valid=SSLIP_RANGES["lam1"]),
        real("lam2", PARAMETER, "m", "lower leg segment length lambda2, > 0", _S.lam2,
             valid=SSLIP_RANGES["lam2"]),
        real("beta0", PARAMETER, "rad", "knee rest angle beta0 in (0, pi); sets L0 by eq. (1)",
             _S.beta0, valid=SSLIP_RANGES["beta0"]),
        real("g", PARAMETER, "m/s2", "gravitational acceleration, > 0", _S.g,
             valid=SSLIP_RANGES["g"]),
        real("beta_fall", PARAMETER, "rad", "knee angle of a loaded leg counted as a fall, "
             "in (0, beta0)", _S.beta_fall, valid=SSLIP_RANGES["beta_fall"]),
        real("x0", PARAMETER, "m", "initial hip position at VLO (stance foot under the hip)", 0.0,
             valid=VLO_START_RANGES["x0"]),
        real("y0", PARAMETER, "m", "initial hip height at VLO, in (0, L0]", SLOW_GAIT_START.y0,
             valid=VLO_START_RANGES["y0"]),
        real("vx0", PARAMETER, "m/s", "initial forward velocity at VLO", SLOW_GAIT_START.vx0,
             valid=VLO_START_RANGES["vx0"]),
        real("vy0", PARAMETER, "m/s", "initial vertical velocity at VLO", SLOW_GAIT_START.vy0,
             valid=VLO_START_RANGES["vy0"]),
        real("alpha0_init", PARAMETER, "rad",
             "angle of attack of the first touch-down, (0, pi/2)", SLOW_GAIT_START.alpha0,
             valid=ALPHA0_RANGE),
        real("rtol", PARAMETER, "1", "relative tolerance of the internal DOP853 integrator, in (0, 1)",
             1e-10, valid=SSLIP_SOLVER_RANGES["rtol"]),
        real("atol", PARAMETER, "1", "absolute tolerance of the internal DOP853 integrator, > 0",
             1e-12, valid=SSLIP_SOLVER_RANGES["atol"]),
        integer("stance_leg0", PARAMETER, "initial stance leg: 0 left, 1 right", 0,
                valid=STANCE_LEG_RANGE),
        *push_parameters("the hip (its speed jumps by push_impulse / m)"),
        real("ground_step_time", PARAMETER, "s", "time from which the ground ahead is "
             "ground_step_height higher, >= 0", 0.0, valid=PUSH_RANGES["push_time"]),
        real("ground_step_height", PARAMETER, "m", "height of the ground under every "
             "touch-down after ground_step_time (a step up > 0 or down < 0 before the next "
             "foothold; the feet on the ground stay); 0: flat ground", 0.0,
             valid=GROUND_STEP_RANGE),
        *(real(f"zeta_{leg}", INPUT, "N.m/rad",
               f"actual {leg} knee stiffness zeta0 + u, > 0 (Sec. III)", _S.zeta0)
          for leg in LEGS),
        real("alpha0_next", INPUT, "rad", "angle of attack for the next touch-down, latched at "
             "each lift-off, (0, pi/2)", SLOW_GAIT_START.alpha0),
        *(real(name, OUTPUT, unit, text,
               depends_on=_ZETA_INPUTS if name in SSLIP_STIFFNESS_DEPENDENT else ())
          for name, unit, text in SSLIP_REAL_OUTPUTS),
        real("event_time", OUTPUT, "s", EVENT_TIME_DESCRIPTION),
        *(integer(name, OUTPUT, text) for name, text in SSLIP_INTEGER_OUTPUTS),
        *(boolean(f"contact_{leg}", OUTPUT, f"{leg} foot on the ground") for leg in LEGS),
    )

    def __init__(self):
        super().__init__()
        self.sim = None

    def validate(self):
        """The cross-parameter checks (each parameter's own Range is checked before)."""
        self._params()

    def build(self):
        self.sim = SslipSimulator(self._params(), self["y0"], self["vx0"], self["vy0"],
                                  self["alpha0_init"], x0=self["x0"], t0=self.time,
                                  stance_leg=self["stance_leg0"],
                                  zeta=(self["zeta_left"], self["zeta_right"]),
                                  rtol=self["rtol"], atol=self["atol"])
        self.sim.set_alpha0_next(self["alpha0_next"])
        self["event_time"] = math.nan
        apply_disturbances_at_start(self)

    def compute_outputs(self):
        _SSLIP_OUTPUTS.publish(self.values, self.sim.output_array())

    def compute_feedthrough(self):
        v = self.values
        zeta_left, zeta_right = v[_SSLIP_ZETA_L], v[_SSLIP_ZETA_R]
        if ((zeta_left, zeta_right) != self.sim.knee_stiffness()
                and 0.0 < zeta_left < math.inf and 0.0 < zeta_right < math.inf):
            self.sim.set_knee_stiffness(zeta_left, zeta_right)
            _SSLIP_FEEDTHROUGH.publish(v, self.sim.output_array())

    def advance(self, t, h):
        sim = self.sim
        if not sim.running:
            return self._stopped()
        v = self.values
        sim.set_inputs(v[_SSLIP_ZETA_L], v[_SSLIP_ZETA_R], v[_SSLIP_ALPHA0_NEXT])
        if v[_SSLIP_PUSH_IMPULSE] != 0.0 or v[_SSLIP_GROUND_STEP_HEIGHT] != 0.0:
            events = advance_through_disturbances(sim, t + h, self._disturbances(),
                                                  lambda: sim.running)
        else:
            events = sim.advance(t + h)
        v[_SSLIP_EVENT_TIME] = events[-1].time if events else math.nan
        return True if sim.running else self._stopped()

    def _disturbances(self) -> list:
        """(time, action) of the push and the ground step that are set, in time order."""
        out = timed_push(self)
        if self["ground_step_height"] != 0.0:
            out.append((self["ground_step_time"],
                        lambda: self.sim.set_ground(self["ground_step_height"])))
        return sorted(out, key=lambda item: item[0])

    def _stopped(self) -> bool:
        self.stop_message = f"S-SLIP motion ended at t = {self.sim.t:.9f} s: {self.sim.outcome}"
        return False

    def model_state(self):
        return self.sim.snapshot()

    def restore_model_state(self, state):
        self.sim.restore(state)

    def _params(self) -> SslipParams:
        return SslipParams(m=self["m"], lam1=self["lam1"], lam2=self["lam2"],
                           beta0=self["beta0"], g=self["g"], zeta0=_S.zeta0,
                           beta_fall=self["beta_fall"])


class OutputMap:
    """Where a model's output array (one float per output, in the order ``table``) goes in a
    component's values, converted to each output's declared type.

    ``slots`` holds the (value index, array index) pairs per type; :meth:`publish` picks the
    array's values in value order with one itemgetter and writes them with one slice
    assignment where they fill consecutive values."""

    def __init__(self, component: type[Component], table, feedthrough_only: bool = False):
        table = list(table)
        self.slots = {fmi_type: tuple((i, table.index(v.name))
                                      for i, v in enumerate(component.variables)
                                      if v.causality == OUTPUT and v.type == fmi_type
                                      and v.name in table
                                      and (v.depends_on is None or v.depends_on
                                           or not feedthrough_only))
                      for fmi_type in (REAL, INTEGER, BOOLEAN)}
        pairs = sorted(pair for slots in self.slots.values() for pair in slots)
        self._targets = tuple(i for i, _ in pairs)
        self._pick = tuple_getter(tuple(j for _, j in pairs))
        consecutive = list(self._targets) == list(range(pairs[0][0], pairs[-1][0] + 1))
        self._block = slice(pairs[0][0], pairs[-1][0] + 1) if consecutive else None
        # bool(v) of a float is v != 0.0
        self._conversions = tuple((i, convert) for fmi_type, convert in ((INTEGER, int),
                                                                         (BOOLEAN, bool))
                                  for i, _ in self.slots[fmi_type])

    def publish(self, store: list, array) -> None:
        picked = self._pick(array.tolist())
        if self._block is not None:
            store[self._block] = picked
        else:
            for i, value in zip(self._targets, picked):
                store[i] = value
        for i, convert in self._conversions:
            store[i] = convert(store[i])


_SSLIP_OUTPUTS = OutputMap(SslipPlantComponent, OUTPUT_NAMES)
_SSLIP_FEEDTHROUGH = OutputMap(SslipPlantComponent, OUTPUT_NAMES, feedthrough_only=True)
(_SSLIP_ZETA_L, _SSLIP_ZETA_R, _SSLIP_ALPHA0_NEXT, _SSLIP_EVENT_TIME, _SSLIP_PUSH_IMPULSE,
 _SSLIP_GROUND_STEP_HEIGHT) = (SslipPlantComponent.index[name] for name in (
     *_ZETA_INPUTS, "alpha0_next", "event_time", "push_impulse", "ground_step_height"))


# --- knee actuators (Sec. III ideal, Sec. V vsaUT-II) -----------------------------------------
MODE_IDEAL = 0
MODE_VSAUT2 = 1  # the vsaUT-II model of Sec. V (plant/vsa.py)
MODE_RANGE = one_of(MODE_IDEAL, MODE_VSAUT2, labels=("ideal", "vsaUT-II"))
VSA_PREFIX = "vsa_"  # parameter vsa_<name> <-> VsaParams.<name>
_I = IdealActuatorParams()
_V = VsaParams()


def _knee_variables(leg: str) -> tuple:
    return (
        real(f"zeta_cmd_{leg}", INPUT, "N.m/rad", f"commanded stiffness zeta0 + u of the {leg} "
             "knee", _I.zeta0),
        real(f"beta_eq_cmd_{leg}", INPUT, "rad",
             f"commanded spring equilibrium angle of the {leg} knee", _S.beta0),
        real(f"beta_{leg}", INPUT, "rad", f"knee angle of the {leg} leg, from the plant",
             _S.beta0),
        real(f"dbeta_{leg}", INPUT, "rad/s", f"knee angular rate of the {leg} leg, from the "
             "plant", 0.0),
    )


def _knee_outputs(leg: str) -> tuple:
    return (
        real(f"zeta_{leg}", OUTPUT, "N.m/rad", f"actual stiffness of the {leg} knee spring",
             depends_on=[f"zeta_cmd_{leg}"]),
        real(f"beta_eq_{leg}", OUTPUT, "rad", f"actual equilibrium angle of the {leg} knee "
             "spring", depends_on=[f"beta_eq_cmd_{leg}"]),
        real(f"power_{leg}", OUTPUT, "W", f"mean power put into the {leg} knee spring by the "
             "actuator over the last step", 0.0),
        real(f"E_act_{leg}", OUTPUT, "J", f"energy put into the {leg} knee spring by the "
             "actuator over the last step (impulse of a stiffness jump included)", 0.0),
        real(f"power_stiffness_{leg}", OUTPUT, "W", f"mode 1: mean electrical power of the "
             f"{leg} pivot (stiffness) motor over the last step, signed (negative = "
             "regeneration); 0 in mode 0", 0.0),
        real(f"power_equilibrium_{leg}", OUTPUT, "W", f"mode 1: mean electrical power of the "
             f"{leg} equilibrium motor over the last step, signed (negative = regeneration); "
             "0 in mode 0", 0.0),
        real(f"pivot_{leg}", OUTPUT, "m", f"mode 1: pivot position p of the {leg} knee's lever "
             "(distance from the output end; zeta = vsa_K0 ((vsa_lever_length - p)/p)^2); 0 in "
             "mode 0"),
        real(f"current_stiffness_{leg}", OUTPUT, "A", f"mode 1: RMS current of the {leg} pivot "
             "(stiffness) motor over the last step, sqrt(Joule heat / (vsa_m1_R h)); 0 in "
             "mode 0", 0.0),
        real(f"current_equilibrium_{leg}", OUTPUT, "A", f"mode 1: RMS current of the {leg} "
             "equilibrium motor over the last step, sqrt(Joule heat / (vsa_m2_R h)); 0 in "
             "mode 0", 0.0),
    )


class KneeActuatorComponent(Component):
    """The knee actuators of both knees: ideal (``mode = 0``, Sec. III, commanded stiffness
    clipped to [zeta_min, zeta_max], optional first-order lag ``tau``) or the vsaUT-II
    lumped model (``mode = 1``, Sec. V, :mod:`plant.vsa`). It turns the commanded knee
    stiffness ζ_cmd = ζ0 + u and equilibrium angle into the actual ones the plant's knee
    springs use, and reports the power put into the springs; in mode 1 also the electrical
    powers of the stiffness (pivot) and equilibrium motors and the pivot positions."""

    model_name = "KneeActuator"
    description = ("Knee actuators (Roozing & Carloni): mode 0 ideal (Sec. III, commanded "
                   "stiffness clipped to [zeta_min, zeta_max], optional first-order lag "
                   "tau); mode 1 vsaUT-II lumped model (Sec. V, pivot and equilibrium "
                   "motors, parameters vsa_*)")
    default_stop_time = 10.0
    publishes_in_advance = True
    variables = (
        real("zeta0", PARAMETER, "N.m/rad", "nominal knee stiffness zeta0 (zeta_i = zeta0 + u_i)",
             _I.zeta0, valid=IDEAL_ACTUATOR_RANGES["zeta0"]),
        real("zeta_min", PARAMETER, "N.m/rad",
             "lowest realisable stiffness, 0 <= zeta_min <= zeta_max", _I.zeta_min,
             valid=IDEAL_ACTUATOR_RANGES["zeta_min"]),
        real("zeta_max", PARAMETER, "N.m/rad", "highest realisable stiffness, finite",
             _I.zeta_max, valid=IDEAL_ACTUATOR_RANGES["zeta_max"]),
        real("tau", PARAMETER, "s", "time constant of the first-order lag; 0 = ideal (direct "
             "feedthrough)", _I.tau, valid=IDEAL_ACTUATOR_RANGES["tau"]),
        real("gain", PARAMETER, "1", "realised over commanded stiffness, > 0 (the command is "
             "scaled before the clip: a calibration error the controller does not know of); "
             "1: exact", _I.gain, valid=IDEAL_ACTUATOR_RANGES["gain"]),
        integer("mode", PARAMETER, "actuator model: 0 ideal (Sec. III); 1 vsaUT-II lumped model "
                "(Sec. V; zeta0, zeta_min, zeta_max, tau and gain unused, parameters vsa_* "
                "used)",
                MODE_IDEAL, valid=MODE_RANGE),
        *(real(VSA_PREFIX + f.name, PARAMETER, PARAMETER_INFO[f.name].unit,
               f"mode 1 (vsaUT-II): {PARAMETER_INFO[f.name].description}", getattr(_V, f.name),
               valid=PARAMETER_INFO[f.name].valid)
          for f in fields(VsaParams)),
        *(v for leg in LEGS for v in _knee_variables(leg)),
        *(v for leg in LEGS for v in _knee_outputs(leg)),
    )

    def __init__(self):
        super().__init__()
        self.actuator = None

    def validate(self):
        """The cross-parameter checks of the mode's model (each parameter's own Range is
        checked before)."""
        if self["mode"] == MODE_IDEAL:
            self._params()
        else:
            self._vsa_params()

    def build(self):
        self._step_outputs = np.empty(len(LEGS) * len(VSA_STEP_OUTPUTS))
        model = IdealKneeActuator if self["mode"] == MODE_IDEAL else VsaKneeActuator
        params = self._params() if self["mode"] == MODE_IDEAL else self._vsa_params()
        self.actuator = model(params, self._knees("zeta_cmd"), self._knees("beta_eq_cmd"))

    def compute_initial_outputs(self):
        """The commands' steady state, if the parameters set so far are valid."""
        try:
            if self["mode"] == MODE_VSAUT2:
                params = self._vsa_params()
                pivot = pivot_for_stiffness(params, np.array(self._knees("zeta_cmd")))
                self._publish("zeta", lever_stiffness(params, pivot).tolist())
                self._publish("pivot", pivot.tolist())
            else:
                self._publish("zeta", self._clipped(self._knees("zeta_cmd")))
                self._publish("pivot", (0.0, 0.0))
        except ComponentError:
            return
        self._publish("beta_eq", self._knees("beta_eq_cmd"))

    def compute_outputs(self):
        v = self.values
        if v[_MODE] == MODE_VSAUT2:
            (v[_ZETA_L], v[_ZETA_R], v[_BETA_EQ_L], v[_BETA_EQ_R], v[_PIVOT_L],
             v[_PIVOT_R]) = self.actuator.knee_values()
        elif self.actuator.params.tau == 0.0:     # direct feedthrough of the commands
            self._feed_commands_through(v)
        else:
            self._publish("zeta", self.actuator.zeta.tolist())
            self._publish("beta_eq", self.actuator.beta_eq.tolist())

    def has_feedthrough(self) -> bool:
        """Only the ideal actuator without lag feeds its commands through: otherwise every
        output is a function of the actuator's state, which the inputs do not change."""
        return self.values[_MODE] == MODE_IDEAL and self.actuator.params.tau == 0.0

    def compute_feedthrough(self):
        """The commands through where :meth:`has_feedthrough`; otherwise the values
        computed since the last step (or restored with them) stand."""
        if self.has_feedthrough():
            self._feed_commands_through(self.values)

    def advance(self, t, h):
        v = self.values
        if v[_MODE] == MODE_IDEAL:
            v[_E_ACT_L], v[_E_ACT_R], v[_POWER_L], v[_POWER_R] = \
                self.actuator.step_knees(h, *_KNEE_INPUTS(v))
            self.compute_outputs()
        else:
            v[_VSA_STEP_OUTPUTS] = self.actuator.step_outputs(self._step_outputs, h,
                                                              *_KNEE_INPUTS(v)).tolist()
        return True

    def model_state(self):
        return self.actuator.snapshot()

    def restore_model_state(self, state):
        self.actuator.restore(state)

    def _clipped(self, zeta_cmd) -> tuple[float, float]:
        low, high, gain = self["zeta_min"], self["zeta_max"], self["gain"]
        return tuple(clip_stiffness(z, low, high, gain) for z in zeta_cmd)

    @staticmethod
    def _feed_commands_through(v: list) -> None:
        """The ideal actuator without lag (Sec. III): the commanded stiffness clipped to
        [zeta_min, zeta_max] (after the gain) and the commanded equilibrium angle, into the
        outputs."""
        low, high, gain = v[_ZETA_MIN], v[_ZETA_MAX], v[_GAIN]
        v[_ZETA_L] = clip_stiffness(v[_ZETA_CMD_L], low, high, gain)
        v[_ZETA_R] = clip_stiffness(v[_ZETA_CMD_R], low, high, gain)
        v[_BETA_EQ_L], v[_BETA_EQ_R] = v[_BETA_EQ_CMD_L], v[_BETA_EQ_CMD_R]

    def _params(self) -> IdealActuatorParams:
        return IdealActuatorParams(zeta0=self["zeta0"], zeta_min=self["zeta_min"],
                                   zeta_max=self["zeta_max"], tau=self["tau"],
                                   gain=self["gain"])

    def _vsa_params(self) -> VsaParams:
        """The vsaUT-II parameters; a bad one raises naming its variable vsa_<name>."""
        values = {f.name: self[VSA_PREFIX + f.name] for f in fields(VsaParams)}
        try:
            return VsaParams(**values)
        except ParameterError as error:
            raise ParameterError(_VSA_NAMES.sub(VSA_PREFIX + r"\1", str(error))) from None

    def _knees(self, prefix: str) -> tuple[float, float]:
        left, right = _KNEE_SLOTS[prefix]
        return self.values[left], self.values[right]

    def _publish(self, prefix: str, values) -> None:
        left, right = _KNEE_SLOTS[prefix]
        self.values[left], self.values[right] = values


# the VsaParams fields named in a message (not inside a longer name)
_VSA_NAMES = re.compile(r"(?<![\w.])(" + "|".join(f.name for f in fields(VsaParams)) + r")(?!\w)")
_KNEE_SLOTS = {prefix: tuple(KneeActuatorComponent.index[f"{prefix}_{leg}"] for leg in LEGS)
               for prefix in ("zeta_cmd", "beta_eq_cmd", "beta", "dbeta", "zeta", "beta_eq",
                              "power", "E_act", "power_stiffness", "power_equilibrium", "pivot")}
# the value slots of the per-step work, by name
_MODE, _ZETA_MIN, _ZETA_MAX, _GAIN = (KneeActuatorComponent.index[name]
                                      for name in ("mode", "zeta_min", "zeta_max", "gain"))
(_ZETA_CMD_L, _ZETA_CMD_R), (_BETA_EQ_CMD_L, _BETA_EQ_CMD_R) = (_KNEE_SLOTS["zeta_cmd"],
                                                                _KNEE_SLOTS["beta_eq_cmd"])
(_ZETA_L, _ZETA_R), (_BETA_EQ_L, _BETA_EQ_R) = _KNEE_SLOTS["zeta"], _KNEE_SLOTS["beta_eq"]
(_PIVOT_L, _PIVOT_R), (_POWER_L, _POWER_R) = _KNEE_SLOTS["pivot"], _KNEE_SLOTS["power"]
_E_ACT_L, _E_ACT_R = _KNEE_SLOTS["E_act"]
# the outputs of a vsaUT-II step, in the order the model writes them (both knees' in one run)
_VSA_STEP_OUTPUTS = consecutive_slots(KneeActuatorComponent,
                                      [f"{name}_{leg}" for leg in LEGS for name in VSA_STEP_OUTPUTS])
# the inputs in the order of the actuators' step_knees, read in one call
_KNEE_INPUTS = itemgetter(*(slot for prefix in ("zeta_cmd", "beta_eq_cmd", "beta", "dbeta")
                            for slot in _KNEE_SLOTS[prefix]))


# --- 4-link biped plant (Sec. V) ---------------------------------------------------------------
_P, _C, _M = BipedParams(), ContactParams(), DcMotorParams()
BIPED_PARAMETERS = [  # (name, unit, default, description, where)
    ("m_upper_left", "kg", _P.m_upper_left, "left upper-leg body incl. its hip share (Table I)", "p"),
    ("m_upper_right", "kg", _P.m_upper_right, "right upper-leg body incl. its hip share (Table I)", "p"),
    ("m_lower", "kg", _P.m_lower, "each lower-leg body (Table I)", "p"),
    ("lam1", "m", _P.lam1, "upper segment length (Table I)", "p"),
    ("lam2", "m", _P.lam2, "lower segment length (Table I)", "p"),
    ("g", "m/s2", _P.g, "gravitational acceleration", "p"),
    ("upper_hip_fraction", "1", _P.upper_hip_fraction,
     "share of the upper-leg mass lumped at the hip, [0, 1)", "p"),
    ("zeta0", "N.m/rad", _P.zeta0, "nominal knee stiffness (Table I)", "p"),
    ("beta0", "rad", _P.beta0, "knee rest angle (Table I)", "p"),
    ("beta_min", "rad", _P.beta_min, "knee hard stop, flexed", "p"),
    ("k_stop", "N.m/rad", _P.k_stop, "stiffness of the knee hard stops", "p"),
    ("b_knee", "N.m.s/rad", _P.b_knee, "viscous knee friction", "p"),
    ("c_knee", "N.m", _P.c_knee, f"Coulomb knee friction, c_knee tanh(dbeta / "
     f"{_P.omega_knee:g} rad/s)", "p"),
    ("b_hip", "N.m.s/rad", _P.b_hip, "viscous hip friction", "p"),
    ("y_fall", "m", _P.y_fall, "hip height below which the robot has fallen", "p"),
    ("ground_step_x", "m", _P.ground_step_x, "where the ground steps (with ground_step_height)",
     "p"),
    ("ground_step_height", "m", _P.ground_step_height, "height of the ground from "
     "ground_step_x on, up > 0 or down < 0 (a height map under the feet, no riser); 0: flat",
     "p"),
    ("contact_k", "1", _C.k, "Hunt-Crossley stiffness k (N/m^n)", "c"),
    ("contact_n", "1", _C.n, "Hunt-Crossley exponent n", "c"),
    ("contact_alpha", "s/m", _C.alpha, "Hunt-Crossley damping, lambda = 1.5 alpha k", "c"),
    ("contact_mu", "1", _C.mu, "Coulomb friction coefficient", "c"),
    ("gear_ratio", "1", _M.gear_ratio, "hip gearbox ratio", "m"),
    ("tau_gear_max", "N.m", _M.tau_gear_max, "hip torque limit at the joint", "m"),
    ("V_max", "V", _M.V_max, "hip motor supply voltage", "m"),
    ("feet_apart", "m", 0.3, "initial standing stance width (right foot ahead)", "s"),
    ("drop", "m", 0.0, "initial height above the standing pose", "s"),
    ("rtol", "1", 1e-8, "relative tolerance of the internal integrator", "s"),
    ("atol", "1", 1e-9, "absolute tolerance of the internal integrator", "s"),
]
# model parameters (not start/solver settings) -> (group, field of BipedParams / ContactParams /
# DcMotorParams)
BIPED_MODEL_PARAMETERS = {name: (where, name.removeprefix("contact_") if where == "c" else name)
                          for name, _, _, _, where in BIPED_PARAMETERS if where in ("p", "c", "m")}
BIPED_INPUTS = [("zeta_left", "N.m/rad", _P.zeta0, "actual left knee stiffness"),
                ("zeta_right", "N.m/rad", _P.zeta0, "actual right knee stiffness"),
                ("beta_eq_left", "rad", _P.beta0, "actual left knee spring equilibrium angle"),
                ("beta_eq_right", "rad", _P.beta0, "actual right knee spring equilibrium angle"),
                ("hip_torque_cmd", "N.m", 0.0, "hip torque command at the joint (right vs left "
                 "leg)")]


def _biped_range(name: str, where: str):
    """The declared Range of the BipedPlant parameter ``name`` (group ``where``)."""
    if where == "p":
        return BIPED_RANGES[name]
    if where == "c":
        return CONTACT_RANGES[name.removeprefix("contact_")]
    if where == "m":
        return MOTOR_RANGES[name]
    return {**STANDING_RANGES, **BIPED_SOLVER_RANGES}[name]


def biped_params_from(values) -> BipedParams:
    """The model parameters the BipedPlant runs for parameter ``values`` (name -> value)."""
    groups = {"p": {}, "c": {}, "m": {}}
    for name, (where, key) in BIPED_MODEL_PARAMETERS.items():
        groups[where][key] = values[name]
    return BipedParams(**groups["p"], contact=ContactParams(**groups["c"]),
                       motor=DcMotorParams(**groups["m"]))


def biped_parameters_for(params: BipedParams) -> dict:
    """BipedPlant parameter values (those differing from the defaults) that make it run
    ``params``; ValueError if ``params`` differs in something the component does not expose."""
    values = _biped_parameter_values(params)
    if biped_params_from(values) != params:
        raise ValueError("these BipedParams differ from the defaults in a field the BipedPlant "
                         f"does not expose (its parameters: {sorted(BIPED_MODEL_PARAMETERS)})")
    defaults = _biped_parameter_values(BipedParams())
    return {name: float(v) for name, v in values.items() if v != defaults[name]}


def _biped_parameter_values(params: BipedParams) -> dict:
    groups = {"p": params, "c": params.contact, "m": params.motor}
    return {name: getattr(groups[where], key)
            for name, (where, key) in BIPED_MODEL_PARAMETERS.items()}


BIPED_UNITS = {"x": "m", "y": "m", "vx": "m/s", "vy": "m/s", "hip_angle": "rad",
               "dhip_angle": "rad/s", "c_": "m", "foot_y_": "m", "L_": "m", "Fn_": "N",
               "Ft_": "N", "E_": "J", "hip_torque": "N.m", "hip_power": "W", "ground_": "m",
               "hip_current": "A", "hip_voltage": "V", "knee_torque_": "N.m",
               "zeta_": "N.m/rad", "ev_": "m", "theta_": "rad", "beta": "rad",
               "alpha_": "rad", "dtheta_": "rad/s", "dbeta_": "rad/s", "event_time": "s"}
BIPED_INTEGER_OUTPUTS = {"phase": "1 single support, 2 double support, 3 flight, 4 fallen",
                         "stance_leg": "stance leg (SS) / trailing leg (DS): 0 left, 1 right",
                         "leading_leg": "leading leg in DS, -1 otherwise"}
BIPED_BOOLEAN_OUTPUTS = ("contact_left", "contact_right", "stick_left", "stick_right")
# the outputs that follow inputs within a step, and those inputs (the rest are functions of
# the state): the knee springs' energy (eq. (14)) and torques, and the hip motor's outputs
_KNEE_SPRING_INPUTS = ("zeta_left", "zeta_right", "beta_eq_left", "beta_eq_right")
BIPED_FEEDTHROUGH = {
    "E_spring": _KNEE_SPRING_INPUTS, "E_total": _KNEE_SPRING_INPUTS,
    **{f"knee_torque_{leg}": (f"zeta_{leg}", f"beta_eq_{leg}") for leg in LEGS},
    **{name: ("hip_torque_cmd",) for name in ("hip_torque", "hip_power", "hip_current",
                                              "hip_voltage", "hip_power_elec")}}


# what each output is (docs/biped.md); "{leg}" in a per-leg output's text names its leg
BIPED_DESCRIPTIONS = {
    "x": "hip joint position, forward", "y": "hip joint height above the ground",
    "vx": "hip forward velocity", "vy": "hip vertical velocity",
    "theta": "absolute angle of the {leg} upper leg from the downward vertical, positive "
             "with its knee ahead of the hip",
    "beta": "interior angle of the {leg} knee (pi: straight)",
    "dtheta": "rate of theta_{leg}", "dbeta": "rate of beta_{leg}",
    "hip_angle": "hip angle theta_right - theta_left, driven by the hip motor",
    "dhip_angle": "rate of the hip angle",
    "alpha": "angle of attack of the {leg} virtual leg, atan2(y - foot_y_{leg}, c_{leg} - x) "
             "(S-SLIP convention)",
    "L": "length of the {leg} virtual leg, hip to foot (eq. (3))",
    "c": "forward position of the {leg} foot", "foot_y": "height of the {leg} foot",
    "ground": "height of the ground under the {leg} foot (0 on flat ground)",
    "contact": "the {leg} foot is in contact (its contact function <= 0)",
    "Fn": "normal (Hunt-Crossley) contact force on the {leg} foot",
    "Ft": "tangential (friction) contact force on the {leg} foot",
    "stick": "the {leg} foot sticks (friction inside the cone)",
    "E_kin": "kinetic energy", "E_grav": "gravitational potential energy",
    "E_spring": "energy in both knee springs, sum of 1/2 zeta (beta_eq - beta)^2 (eq. (14))",
    "E_contact": "energy in the contact springs (normal and stick)",
    "E_total": "E_kin + E_grav + E_spring + E_contact",
    "hip_torque": "hip motor torque at the joint (the command as the motor limits it)",
    "hip_power": "mechanical hip power, hip_torque * dhip_angle",
    "hip_current": "hip motor current", "hip_voltage": "hip motor terminal voltage",
    "hip_power_elec": "electrical power of the hip motor",
    "knee_torque": "torque on the {leg} knee: spring, viscous friction and end stops",
    "ev_touchdown": "event indicator: the larger of the feet's contact functions; falls "
                    "through 0 at a touch-down that starts double support",
    "ev_liftoff": "event indicator: the larger of the feet's contact functions; rises "
                  "through 0 at a lift-off that ends double support",
    "event_time": "time of the last contact change located inside the last step (NaN: none)",
    "ev_vlo": "event indicator: x - c of the front loaded foot (of the stance foot in "
              "flight); rises continuously through 0 at a VLO, the hip over its stance "
              "foot (a jump up, far from 0, where a leading foot bounces off)",
}


def _biped_description(name: str) -> str:
    for leg in LEGS:
        base = name.removesuffix(f"_{leg}")
        if base != name and base in BIPED_DESCRIPTIONS:
            return BIPED_DESCRIPTIONS[base].format(leg=leg)
    return BIPED_DESCRIPTIONS[name]


def _biped_unit(name: str) -> str:
    matches = [prefix for prefix in BIPED_UNITS if name.startswith(prefix)]
    return BIPED_UNITS[max(matches, key=len)] if matches else "1"


def _biped_outputs() -> tuple:
    inputs = tuple(name for name, *_ in BIPED_INPUTS)
    declared = []
    for name, _ in BIPED_OUTPUTS:
        if name in inputs:
            continue   # inputs echoed by the model
        if name in BIPED_BOOLEAN_OUTPUTS:
            declared.append(boolean(name, OUTPUT, _biped_description(name)))
        elif name in BIPED_INTEGER_OUTPUTS:
            declared.append(integer(name, OUTPUT, BIPED_INTEGER_OUTPUTS[name]))
        else:
            declared.append(real(name, OUTPUT, _biped_unit(name), _biped_description(name),
                                 depends_on=BIPED_FEEDTHROUGH.get(name, ())))
    return tuple(declared)


class BipedPlantComponent(Component):
    """Planar 4-link biped (Roozing & Carloni Sec. V): mechanics, Hunt–Crossley feet with
    stick-spring friction, knee springs with hard stops, hip DC motor + gearbox, over
    :class:`plant.biped.BipedSimulator` (docs/biped.md). Inputs: each knee's actual
    stiffness and equilibrium angle (from the knee actuator) and the hip torque command.
    The plant integrates its own ODE, so its trajectory does not depend on the
    communication step."""

    model_name = "BipedPlant"
    description = ("4-link planar biped (Roozing & Carloni Sec. V): Hunt-Crossley feet with "
                   "stick-spring friction, knee springs from the VSAs, DC-motor hip drive")
    default_stop_time = 2.0
    variables = (
        *(real(name, PARAMETER, unit, text, value, valid=_biped_range(name, where))
          for name, unit, value, text, where in BIPED_PARAMETERS),
        string("state0", PARAMETER, "initial state as a JSON list (q, dq, friction anchors; "
               "docs/biped.md); empty: standing, feet_apart and drop", ""),
        *push_parameters("the hip (the velocities jump by M(q)^-1 e_x push_impulse)"),
        *(real(name, INPUT, unit, text, value) for name, unit, value, text in BIPED_INPUTS),
        *_biped_outputs(),
    )

    def __init__(self):
        super().__init__()
        self.sim = None

    def validate(self):
        """The cross-parameter checks (each parameter's own Range is checked before) and
        the start state."""
        self._start_state(self._params())

    def build(self):
        params = self._params()
        self.sim = BipedSimulator(params, self._start_state(params), t0=self.time,
                                  rtol=self["rtol"], atol=self["atol"])
        self._apply_inputs()
        apply_disturbances_at_start(self)

    def _start_state(self, params: BipedParams) -> np.ndarray:
        """The state ``state0`` gives (ParameterError naming it if it is not a JSON list of
        NS finite numbers), or the standing one of feet_apart and drop."""
        text = self["state0"]
        if not text:
            return standing_state(params, feet_apart=self["feet_apart"], drop=self["drop"])
        shown = text if len(text) <= 60 else text[:57] + "..."
        try:
            state = np.array(json.loads(text), dtype=float)
        except (ValueError, TypeError) as error:   # not JSON, or not a list of numbers
            raise ParameterError(f"parameter state0 = {shown!r} is not a JSON list of {NS} "
                                 f"numbers: {error}") from None
        if state.shape != (NS,):
            raise ParameterError(f"parameter state0 must hold {NS} numbers (q, dq, friction "
                                 f"anchors; docs/biped.md), got shape {state.shape}")
        if not np.all(np.isfinite(state)):
            bad = int(np.flatnonzero(~np.isfinite(state))[0])
            raise ParameterError(f"parameter state0 holds a non-finite number: state0[{bad}] = "
                                 f"{float(state[bad])!r}")
        return state

    def compute_outputs(self):
        _BIPED_OUTPUTS.publish(self.values, self.sim.output_array())

    def compute_feedthrough(self):
        self._apply_inputs()
        _BIPED_FEEDTHROUGH.publish(self.values, self.sim.output_array())

    def advance(self, t, h):
        self._apply_inputs()
        if self.values[_BIPED_PUSH_IMPULSE] != 0.0:
            advance_through_disturbances(self.sim, t + h, self._disturbances(), lambda: True)
        else:
            self.sim.advance(t + h)
        if self.sim.output_array()[_BIPED_PHASE] == PHASE_FALLEN:
            self.stop_message = f"biped fell at t = {t + h:.6f} s (hip below y_fall)"
            return False
        return True

    def _disturbances(self) -> list:
        return timed_push(self)

    def model_state(self):
        return self.sim.snapshot()

    def restore_model_state(self, state):
        self.sim.restore(state)

    def _apply_inputs(self):
        self.sim.set_inputs(*_BIPED_INPUT_VALUES(self.values))

    def _params(self) -> BipedParams:
        return biped_params_from({name: self[name] for name in BIPED_MODEL_PARAMETERS})


_BIPED_NAMES = [name for name, _ in BIPED_OUTPUTS]
_BIPED_PHASE = _BIPED_NAMES.index("phase")
_BIPED_OUTPUTS = OutputMap(BipedPlantComponent, _BIPED_NAMES)
_BIPED_FEEDTHROUGH = OutputMap(BipedPlantComponent, _BIPED_NAMES, feedthrough_only=True)
_BIPED_INPUT_SLOTS = tuple(BipedPlantComponent.index[name] for name, *_ in BIPED_INPUTS)
_BIPED_INPUT_VALUES = itemgetter(*_BIPED_INPUT_SLOTS)   # in the order of set_inputs
_BIPED_PUSH_IMPULSE = BipedPlantComponent.index["push_impulse"]
