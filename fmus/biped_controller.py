"""BipedController FMU: the biped's controller of paper Sec. VI as a co-simulation slave.

A thin adapter over ``controller.biped_controller.BipedController``: phase from the contact
sensors, ρ (21), min-jerk hip swing (22) and retraction (23), and the S-SLIP stiffness law
on the stance knee(s). Sampled data: the commands are computed at each communication point
from the plant's outputs (direct feedthrough) and held; the controller's state (phase,
latches, step count) is committed in doStep. The gait reference is a parameter: the JSON of
a fitted FourierReference (``vskwalk biped-passive`` writes one).
"""
import json
import math

from pythonfmu import DefaultExperiment

from controller.biped_controller import INPUT_NAMES, BipedControlParams
from controller.biped_controller import BipedController as ControlLaw
from controller.references import reference_from_record
from fmus.base import SampledControllerSlave

_D = BipedControlParams()
PARAMETERS = [("kp_hip", "N.m/rad", _D.kp_hip, "hip PD stiffness"),
              ("kd_hip", "N.m.s/rad", _D.kd_hip, "hip PD damping"),
              ("mu", "rad/(kg.m)", _D.mu, "Tikhonov damping of the stiffness law's inverse"),
              ("eps", "m", _D.eps, "half-width of the height-control zone around VLO, eq. (17)"),
              ("zeta0", "N.m/rad", _D.zeta0, "nominal knee stiffness (Table I)"),
              ("start_alpha_lo", "rad", math.radians(76.0),
               "start mid-swing: stance angle of attack at the swing leg's lift-off"),
              ("start_theta_lo", "rad", math.radians(-28.3),
               "start mid-swing: swing-minus-stance hip angle at that lift-off"),
              ("start_c_stance", "m", 0.0, "start: the stance foot position")]
COMMANDS = [("zeta_cmd_left", "zeta_left", "N.m/rad", "commanded left knee stiffness"),
            ("zeta_cmd_right", "zeta_right", "N.m/rad", "commanded right knee stiffness"),
            ("beta_eq_cmd_left", "beta_eq_left", "rad", "commanded left knee equilibrium"),
            ("beta_eq_cmd_right", "beta_eq_right", "rad", "commanded right knee equilibrium"),
            ("hip_torque_cmd", "hip_torque", "N.m", "hip torque command"),
            ("u_left", "u_left", "N.m/rad", "stiffness input of the left knee"),
            ("u_right", "u_right", "N.m/rad", "stiffness input of the right knee"),
            ("rho", "rho", "1", "step parameter rho, eq. (21)"),
            ("theta_ref", "theta_ref", "rad", "hip angle reference, eq. (22)"),
            ("beta_ref", "beta_ref", "rad", "swing knee reference, eq. (23)"),
            ("h1", "h1", "m", "height error, eq. (16)"), ("h2", "h2", "m/s", "speed error")]
INTEGERS = [("ctrl_phase", "phase", "phase seen by the controller: 1 SS, 2 DS, 3 flight"),
            ("ctrl_stance", "stance_leg", "stance (SS) / trailing (DS) leg, 0 left 1 right"),
            ("regime", "regime", "stiffness-law regime: 0 off, 1 height, 2 velocity, 3 DS"),
            ("steps", "steps", "touch-downs counted")]



def published_outputs(out) -> dict:
    """The FMU's outputs for a ``BipedControlOutput``: undefined values (NaN: no reference,
    no hip reference in DS) are published as 0."""
    values = {}
    for name, field, _, _ in COMMANDS:
        value = float(getattr(out, field))
        values[name] = value if math.isfinite(value) else 0.0
    for name, field, _ in INTEGERS:
        values[name] = int(getattr(out, field))
    return values


class BipedController(SampledControllerSlave):
    """Controller of the 4-link biped (Roozing & Carloni Sec. VI, Fig. 9)."""

    description = ("Biped controller (Roozing & Carloni Sec. VI): contact-sensor phase logic, "
                   "min-jerk hip swing and leg retraction, S-SLIP knee-stiffness law")
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=16.0, step_size=1e-3)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for name, unit, value, text in PARAMETERS:
            self.add_real(name, "parameter", unit=unit, start=value, description=text)
        self.add_boolean("stiffness_control", "parameter", start=True,
                         description="false: constant knee stiffness zeta0 (biped-passive)")
        self.add_integer("hip_in_ds", "parameter", start=1,
                         description="hip in double support: 0 free (no torque), 1 hold")
        self.add_string("reference", "parameter", start="",
                        description="gait reference: JSON of a FourierReference; empty: none")
        for name in INPUT_NAMES:
            if name.startswith("contact_"):
                self.add_boolean(name, "input", start=name == "contact_left",
                                 description=f"foot sensor {name}")
            else:
                self.add_real(name, "input", unit=_unit(name), start=0.0,
                              description=f"plant output {name}")
        for name, _, unit, text in COMMANDS:
            self.add_real(name, "output", unit=unit, start=_D.zeta0 if "zeta" in name else
                          (_D.beta0 if "beta" in name else 0.0), description=text)
        for name, _, text in INTEGERS:
            self.add_integer(name, "output", start=0, description=text)

    def validate_parameters(self):
        if self.hip_in_ds not in (0, 1):
            raise ValueError(f"parameter hip_in_ds must be 0 (free) or 1 (hold), got {self.hip_in_ds}")
        self._params()
        self._reference()

    def initialize_model(self):
        self.controller = ControlLaw(self._params(), self._reference())
        self.controller.start_single_support(0, self.start_alpha_lo, self.start_theta_lo,
                                             self.start_c_stance)
        self.inputs_changed()

    def controller_inputs(self) -> dict:
        return {name: getattr(self, name) for name in INPUT_NAMES}

    def publish(self, out):
        for name, value in published_outputs(out).items():
            setattr(self, name, value)

    def _params(self) -> BipedControlParams:
        return BipedControlParams(kp_hip=self.kp_hip, kd_hip=self.kd_hip, mu=self.mu, eps=self.eps,
                                  zeta0=self.zeta0, stiffness_control=self.stiffness_control,
                                  hip_in_ds=("free", "hold")[self.hip_in_ds])

    def _reference(self):
        if not self.reference:
            if self.stiffness_control:
                raise ValueError("parameter reference is empty: the stiffness law needs a "
                                 "gait reference (JSON of a FourierReference)")
            return None
        return reference_from_record(json.loads(self.reference))


def _unit(name: str) -> str:
    if name in ("vx", "vy"):
        return "m/s"
    if name.startswith("dhip"):
        return "rad/s"
    if name.startswith(("hip", "alpha")):
        return "rad"
    return "m"
