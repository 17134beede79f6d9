"""BipedPlant FMU: the 4-link planar walker of paper Sec. V as a co-simulation slave.

A thin adapter over ``plant.biped.BipedSimulator`` (mechanics, Hunt–Crossley feet with
stick-spring friction, knee springs with hard stops, hip DC motor + gearbox; docs/biped.md).
Inputs: each knee's actual stiffness and equilibrium angle (from the KneeActuator) and the
hip torque command. The plant integrates its own ODE, so its trajectory does not depend on
the communication step.
"""
import json
import math

import numpy as np
from pythonfmu import DefaultExperiment

from fmus.base import VskwalkSlave
from plant.biped import BipedSimulator, standing_state
from plant.biped_model import BipedParams
from plant.contact import ContactParams
from plant.dc_motor import DcMotorParams

_P, _C, _M = BipedParams(), ContactParams(), DcMotorParams()
PARAMETERS = [  # (name, unit, default, description, where)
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
    ("b_hip", "N.m.s/rad", _P.b_hip, "viscous hip friction", "p"),
    ("y_fall", "m", _P.y_fall, "hip height below which the robot has fallen", "p"),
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
MODEL_PARAMETERS = {name: (where, name.removeprefix("contact_") if where == "c" else name)
                    for name, _, _, _, where in PARAMETERS if where in ("p", "c", "m")}


def params_from(values) -> BipedParams:
    """The model parameters the FMU runs for parameter ``values`` (name -> value)."""
    groups = {"p": {}, "c": {}, "m": {}}
    for name, (where, key) in MODEL_PARAMETERS.items():
        groups[where][key] = values[name]
    return BipedParams(**groups["p"], contact=ContactParams(**groups["c"]),
                       motor=DcMotorParams(**groups["m"]))


def parameters_for(params: BipedParams) -> dict:
    """FMU parameter values (those differing from the defaults) that make the FMU run
    ``params``; ValueError if ``params`` differs in something the FMU does not expose."""
    values = _parameter_values(params)
    if params_from(values) != params:
        raise ValueError("these BipedParams differ from the defaults in a field the BipedPlant "
                         f"FMU does not expose (its parameters: {sorted(MODEL_PARAMETERS)})")
    defaults = _parameter_values(BipedParams())
    return {name: float(v) for name, v in values.items() if v != defaults[name]}


def _parameter_values(params: BipedParams) -> dict:
    groups = {"p": params, "c": params.contact, "m": params.motor}
    return {name: getattr(groups[where], key) for name, (where, key) in MODEL_PARAMETERS.items()}


INPUTS = [("zeta_left", "N.m/rad", _P.zeta0, "actual left knee stiffness"),
          ("zeta_right", "N.m/rad", _P.zeta0, "actual right knee stiffness"),
          ("beta_eq_left", "rad", _P.beta0, "actual left knee spring equilibrium angle"),
          ("beta_eq_right", "rad", _P.beta0, "actual right knee spring equilibrium angle"),
          ("hip_torque_cmd", "N.m", 0.0, "hip torque command at the joint (right vs left leg)")]
UNITS = {"x": "m", "y": "m", "vx": "m/s", "vy": "m/s", "hip_angle": "rad", "dhip_angle": "rad/s",
         "c_": "m", "foot_y_": "m", "L_": "m", "Fn_": "N", "Ft_": "N", "E_": "J",
         "hip_torque": "N.m", "hip_power": "W", "hip_current": "A", "hip_voltage": "V",
         "knee_torque_": "N.m", "zeta_": "N.m/rad", "ev_": "m", "theta_": "rad",
         "beta": "rad", "alpha_": "rad", "dtheta_": "rad/s", "dbeta_": "rad/s"}
INTEGER_OUTPUTS = {"phase": "1 single support, 2 double support, 3 flight, 4 fallen",
                   "stance_leg": "stance leg (SS) / trailing leg (DS): 0 left, 1 right",
                   "leading_leg": "leading leg in DS, -1 otherwise"}


def unit_of(name: str) -> str:
    if name == "hip_torque_cmd":
        return "N.m"
    matches = [prefix for prefix in UNITS if name.startswith(prefix)]
    return UNITS[max(matches, key=len)] if matches else "1"


class BipedPlant(VskwalkSlave):
    """Planar 4-link biped with compliant feet, knee springs and a geared hip motor."""

    description = ("4-link planar biped (Roozing & Carloni Sec. V): Hunt-Crossley feet with "
                   "stick-spring friction, knee springs from the VSAs, DC-motor hip drive")
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=2.0, step_size=1e-3)
    state_attributes = ("sim",)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.sim = None
        self.start_time = 0.0
        for name, unit, value, text, _ in PARAMETERS:
            self.add_real(name, "parameter", unit=unit, start=value, description=text)
        self.add_string("state0", "parameter", start="",
                        description="initial state as a JSON list (q, dq, friction anchors; "
                                    "docs/biped.md); empty: standing, feet_apart and drop")
        for name, unit, value, text in INPUTS:
            self.add_real(name, "input", unit=unit, start=value, description=text)
        self._declare_outputs(BipedSimulator.standing().outputs())
        self._output_names = {v.name for v in self.vars.values() if v.causality.name == "output"}

    def _declare_outputs(self, sample: dict):
        feedthrough = [name for name, *_ in INPUTS]
        for name, value in sample.items():
            if name in feedthrough:
                continue  # inputs echoed by the model
            if isinstance(value, bool):
                self.add_boolean(name, "output", description=name.replace("_", " "),
                                 depends_on=[])
            elif name in INTEGER_OUTPUTS:
                self.add_integer(name, "output", description=INTEGER_OUTPUTS[name],
                                 depends_on=[])
            else:
                self.add_real(name, "output", unit=unit_of(name),
                              description=name.replace("_", " ") + " (docs/biped.md)",
                              depends_on=feedthrough if name.startswith(("E_", "hip_", "knee_"))
                              else [])

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self.start_time = float(start_time)

    def validate_parameters(self):
        self._params()

    def initialize_model(self):
        params = self._params()
        state = (np.array(json.loads(self.state0), dtype=float) if self.state0 else
                 standing_state(params, feet_apart=self.feet_apart, drop=self.drop))
        self.sim = BipedSimulator(params, state, t0=self.start_time, rtol=self.rtol,
                                  atol=self.atol)
        self._apply_inputs()
        self._publish()

    def inputs_changed(self):
        if self.sim is not None and all(math.isfinite(getattr(self, n)) for n, *_ in INPUTS):
            self._apply_inputs()
            self._publish()

    def advance(self, current_time, step_size):
        self._apply_inputs()
        self.sim.advance(current_time + step_size)
        self._publish()
        if self.phase == 4:
            self.log(f"biped fell at t = {current_time + step_size:.6f} s (hip below y_fall)")
            return False
        return True

    def _apply_inputs(self):
        self.sim.set_knee(self.zeta_left, self.zeta_right, self.beta_eq_left, self.beta_eq_right)
        self.sim.set_hip_torque(self.hip_torque_cmd)

    def _params(self) -> BipedParams:
        return params_from({name: getattr(self, name) for name in MODEL_PARAMETERS})

    def _publish(self):
        for name, value in self.sim.outputs().items():
            if name in self._output_names:
                setattr(self, name, value)
