"""The one FMI layer of every vskwalk FMU: any ``plant.component.Component`` as a pythonfmu
0.7 ``Fmi2Slave``.

An FMU script is three lines: a class deriving from :class:`ComponentSlave` whose
``component_class`` is the component it runs. Everything FMI-specific lives here:

* the variables of the component registered with their value reference = their index, so
  value access is a list access on the component (pythonfmu's own ``get_real``/``set_real``
  walk every reference with isinstance/getattr);
* units (``unit=`` on every ``<Real>``, a ``<UnitDefinitions>`` block with BaseUnits), a
  complete ``<ModelStructure>`` (output dependencies, ``<InitialUnknowns>``), start values
  written as the shortest decimal that reads back to the same double, and a reproducible
  header (GUID from the content, no build date);
* the FMU state as the component's flat snapshot, serialisable with pickle;
* failures that reach the host's logger. pythonfmu 0.7 turns a Python exception in any
  callback into fmi2Fatal and cannot return fmi2Error, so: an error the component reports
  during doStep (a non-finite input, a communication point that is not the FMU's time)
  is logged with status error and the step is refused with fmi2Discard (Terminated); a
  failure anywhere else is logged with its message and becomes fmi2Fatal.

The file is vendored into every FMU (see ``fmus/build.py``); it imports only pythonfmu,
the vendored component and the standard library.
"""
from __future__ import annotations

import pickle
import sys
import uuid
from typing import Optional
from xml.etree.ElementTree import Element, SubElement, tostring

from pythonfmu import Boolean, DefaultExperiment, Fmi2Slave, Integer, Real, String
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Status, Fmi2Variability

from plant.component import (BOOLEAN, INPUT, INTEGER, OUTPUT, PARAMETER, REAL, STRING,
                             Component, ComponentError)

# SI base-unit exponents of the units used at FMU boundaries (FMI 2.0 <BaseUnit>).
# A unit missing here is still declared, only without its <BaseUnit>.
BASE_UNITS: dict[str, dict[str, int]] = {
    "1": {},
    "s": {"s": 1},
    "1/s": {"s": -1},
    "1/s2": {"s": -2},
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "s/m": {"m": -1, "s": 1},
    "kg": {"kg": 1},
    "kg.m2": {"kg": 1, "m": 2},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N/m": {"kg": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "N.m/rad": {"kg": 1, "m": 2, "s": -2, "rad": -1},
    "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "N.m/A": {"kg": 1, "m": 2, "s": -2, "A": -1},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "rad/(kg.m)": {"rad": 1, "kg": -1, "m": -1},
    "J": {"kg": 1, "m": 2, "s": -2},
    "W": {"kg": 1, "m": 2, "s": -3},
    "A": {"A": 1},
    "V": {"kg": 1, "m": 2, "s": -3, "A": -1},
    "Ohm": {"kg": 1, "m": 2, "s": -3, "A": -2},
}

_CAUSALITY = {PARAMETER: Fmi2Causality.parameter, INPUT: Fmi2Causality.input,
              OUTPUT: Fmi2Causality.output}


class UnitReal(Real):
    """pythonfmu ``Real`` with a ``unit`` and a start value that round-trips exactly."""

    def __init__(self, name: str, unit: str, **kwargs):
        super().__init__(name, **kwargs)
        self.unit = unit

    def to_xml(self) -> Element:
        element = super().to_xml()
        real = element.find("Real")
        real.set("unit", self.unit)
        if self.start is not None:
            real.set("start", repr(float(self.start)))
        return element


_PYTHONFMU_TYPE = {REAL: UnitReal, INTEGER: Integer, BOOLEAN: Boolean, STRING: String}
VENDOR_TOOL, HOLDS_OUTPUTS = "vskwalk", "HoldsOutputs"   # read by orchestration/fmi.py
# pythonfmu 0.7's export library (PySlaveInstance.cpp, findClass) calls Py_DECREF on the slave
# script's module dict, a borrowed reference, once per instantiation, after executing the
# script again: with no reference to spare the dict is freed and the next instance crashes
# the host. Each execution of the script's class statement hands the dict one reference.
_SCRIPT_DICT_REFERENCES: list = []


class ComponentSlave(Fmi2Slave):
    """An FMU running one :class:`plant.component.Component` (set ``component_class``)."""

    component_class: type[Component] = Component

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        script = sys.modules.get(cls.__module__)
        if script is not None:
            _SCRIPT_DICT_REFERENCES.append(vars(script))

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        cls = self.component_class
        self.modelName = type(self).__name__
        self.description = cls.description
        self.default_experiment = DefaultExperiment(start_time=0.0,
                                                    stop_time=cls.default_stop_time,
                                                    step_size=cls.default_step)
        self.component = cls()
        self.component.set_logger(self.log)
        for variable in cls.variables:
            self.register_variable(_fmi_variable(variable), nested=False)

    # ------------------------------------------------------------------ FMI callbacks
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self.component.setup(start_time)

    def exit_initialization_mode(self):
        self._guarded("exitInitializationMode", self.component.initialize)

    def do_step(self, current_time: float, step_size: float) -> bool:
        try:
            running = self.component.do_step(current_time, step_size)
        except ComponentError as error:
            self.log(f"doStep refused: {error}", Fmi2Status.error)
            return False
        except Exception as error:
            self.log(f"doStep failed: {type(error).__name__}: {error}", Fmi2Status.fatal)
            raise
        if not running:
            self.log(self.component.stop_message or "the model stopped", Fmi2Status.warning)
        return running

    # try/except in each accessor, not a shared wrapper: these run at every step
    def get_real(self, vrs):
        try:
            return self.component.get(vrs, REAL)
        except Exception as error:
            self._log_failure("getReal", error)
            raise

    def get_integer(self, vrs):
        try:
            return self.component.get(vrs, INTEGER)
        except Exception as error:
            self._log_failure("getInteger", error)
            raise

    def get_boolean(self, vrs):
        try:
            return self.component.get(vrs, BOOLEAN)
        except Exception as error:
            self._log_failure("getBoolean", error)
            raise

    def get_string(self, vrs):
        try:
            return self.component.get(vrs, STRING)
        except Exception as error:
            self._log_failure("getString", error)
            raise

    def set_real(self, vrs, values):
        try:
            self.component.set(vrs, values, REAL)
        except Exception as error:
            self._log_failure("setReal", error)
            raise

    def set_integer(self, vrs, values):
        try:
            self.component.set(vrs, values, INTEGER)
        except Exception as error:
            self._log_failure("setInteger", error)
            raise

    def set_boolean(self, vrs, values):
        try:
            self.component.set(vrs, values, BOOLEAN)
        except Exception as error:
            self._log_failure("setBoolean", error)
            raise

    def set_string(self, vrs, values):
        try:
            self.component.set(vrs, values, STRING)
        except Exception as error:
            self._log_failure("setString", error)
            raise

    def _guarded(self, fmi_function: str, function, *args):
        """Call ``function``; on an exception log its message and re-raise."""
        try:
            return function(*args)
        except Exception as error:
            self._log_failure(fmi_function, error)
            raise

    def _log_failure(self, fmi_function: str, error: Exception) -> None:
        """pythonfmu reports an exception only as fmi2Fatal with "unknown error": log its
        message where the C layer still flushes it."""
        self.log(f"{fmi_function} failed: {type(error).__name__}: {error}", Fmi2Status.fatal)

    # ------------------------------------------------------------------ FMU state
    def _get_fmu_state(self):
        return self.component.get_state()

    def _set_fmu_state(self, state):
        self.component.set_state(state)

    @staticmethod
    def _fmu_state_to_bytes(state) -> bytes:
        return pickle.dumps(state, protocol=pickle.HIGHEST_PROTOCOL)

    @staticmethod
    def _fmu_state_from_bytes(state: bytes):
        return pickle.loads(state)

    # ------------------------------------------------------------------ XML
    def to_xml(self, model_options: Optional[dict] = None) -> Element:
        options = {"canGetAndSetFMUstate": True, "canSerializeFMUstate": True,
                   **(model_options or {})}
        for fmi_variable, variable in zip(self.vars.values(), self.component_class.variables):
            if variable.start is not None:
                fmi_variable.start = variable.start
        described = self.component_class()   # start values, no initialisation-mode outputs
        self.component, working = described, self.component
        try:
            root = super().to_xml(options)
        finally:
            self.component = working
        self._insert_unit_definitions(root)
        self._declare_ranges(root)
        self._insert_vendor_annotations(root)
        self._complete_model_structure(root)
        _make_header_reproducible(root)
        return root

    def _insert_unit_definitions(self, root: Element):
        units = sorted({v.unit for v in self.component_class.variables if v.type == REAL})
        definitions = Element("UnitDefinitions")
        for unit in units:
            unit_element = SubElement(definitions, "Unit", name=unit)
            exponents = BASE_UNITS.get(unit)
            if exponents is not None:
                SubElement(unit_element, "BaseUnit", {k: str(e) for k, e in exponents.items()})
        position = list(root).index(root.find("CoSimulation")) + 1
        root.insert(position, definitions)

    def _declare_ranges(self, root: Element):
        """``min``/``max`` of each parameter from its declared Range (FMI bounds are
        inclusive: an open end is stated as its bound; the FMU's own check refuses it)."""
        scalars = root.find("ModelVariables").findall("ScalarVariable")
        for scalar, variable in zip(scalars, self.component_class.variables):
            if variable.valid is None or variable.type not in (REAL, INTEGER):
                continue
            element = scalar.find(variable.type)
            for attribute, bound in zip(("min", "max"), variable.valid.bounds()):
                if bound is not None:
                    element.set(attribute, repr(float(bound)) if variable.type == REAL
                                else str(int(bound)))

    def _insert_vendor_annotations(self, root: Element):
        """``<Tool name="vskwalk"><HoldsOutputs/></Tool>`` for a sampled-data component: its
        outputs do not change in doStep (they change when the inputs of the next point are
        set), so a master may skip reading them right after a step."""
        if not self.component_class.holds_outputs:
            return
        annotations = Element("VendorAnnotations")
        SubElement(SubElement(annotations, "Tool", name=VENDOR_TOOL), HOLDS_OUTPUTS)
        position = list(root).index(root.find("ModelVariables"))
        root.insert(position, annotations)

    def _complete_model_structure(self, root: Element):
        variables = self.component_class.variables
        index = {v.name: str(i + 1) for i, v in enumerate(variables)}
        structure = root.find("ModelStructure")
        outputs = structure.find("Outputs")
        for unknown in [] if outputs is None else outputs:
            variable = variables[int(unknown.get("index")) - 1]
            if variable.depends_on is not None:
                unknown.set("dependencies", " ".join(index[d] for d in variable.depends_on))
        calculated = [v for v in variables if v.causality == OUTPUT and v.start is None]
        if calculated:
            initial_unknowns = SubElement(structure, "InitialUnknowns")
            for variable in calculated:
                SubElement(initial_unknowns, "Unknown", index=index[variable.name])


def _fmi_variable(variable):
    causality = _CAUSALITY[variable.causality]
    if causality == Fmi2Causality.parameter:
        variability, initial = Fmi2Variability.fixed, Fmi2Initial.exact
    else:
        variability = (Fmi2Variability.continuous if variable.type == REAL
                       else Fmi2Variability.discrete)
        initial = None
        if causality == Fmi2Causality.output:
            initial = Fmi2Initial.calculated if variable.start is None else Fmi2Initial.exact
    extra = {"unit": variable.unit} if variable.type == REAL else {}
    return _PYTHONFMU_TYPE[variable.type](variable.name, causality=causality,
                                           description=variable.description,
                                           variability=variability, initial=initial,
                                           getter=lambda: None, setter=lambda value: None,
                                           **extra)


def _make_header_reproducible(root: Element):
    """Drop the build date and derive the GUID from the description's content."""
    root.attrib.pop("generationDateAndTime", None)
    root.set("guid", "")
    root.set("guid", str(uuid.uuid5(uuid.NAMESPACE_URL, tostring(root).decode())))
