"""The master's in-process back end: each instance a component object in this process.

The same components the FMUs run (``plant.components``, ``controller.components``), driven
through the same instance protocol (``orchestration.protocol``) by the same master, with no
FMI in between: a monolithic run. Comparing it with the FMI back end checks the FMI layer
alone; the physics is checked against references that share no stepping code
(``orchestration/compiled.py``, ``orchestration/continuous.py``, ``plant/sslip_ivp.py``).
"""
from __future__ import annotations

from pathlib import Path

from controller.components import BipedControllerComponent, StiffnessControllerComponent
from plant.component import (OUTPUT, STRING, Component, ComponentError, ParameterError,
                             tuple_getter)
from plant.components import BipedPlantComponent, KneeActuatorComponent, SslipPlantComponent

from .protocol import InstanceError, Terminated, by_source, gatherer

#: model name (= FMU file stem) -> component class
COMPONENTS: dict[str, type[Component]] = {cls.model_name: cls for cls in (
    SslipPlantComponent, KneeActuatorComponent, StiffnessControllerComponent,
    BipedPlantComponent, BipedControllerComponent)}


def check_parameters(system, model_names: dict[str, str]) -> None:
    """Initialise, in this process, every instance whose model (``model_names[instance]``)
    is a vskwalk component, before anything is instantiated: its declared Ranges,
    ``validate`` and the build of its model (a start state that is not one, a gait target
    that does not exist) refuse a bad value or combination as a ParameterError naming the
    instance and the parameter, instead of failing the FMU at initialisation."""
    for component in system.components:
        cls = COMPONENTS.get(model_names[component.name])
        if cls is None or not all(name in cls.index for name in component.parameters):
            continue    # not ours (a foreign FMU of the same name): its host checks it
        probe = cls()
        try:
            for name, value in component.parameters.items():
                probe.set((cls.index[name],), (value,), cls.variables[cls.index[name]].type)
            probe.setup(0.0)
            probe.initialize()
        except (ComponentError, ValueError, ArithmeticError) as error:
            raise ParameterError(f"{component.name}: {error}") from None


class LocalBackend:
    """Creates :class:`LocalInstance` objects; a component's ``fmu`` file name picks its
    class by model name (``SslipPlant.fmu`` -> ``SslipPlantComponent``). ``components``
    adds or replaces classes."""

    def __init__(self, components: dict[str, type[Component]] | None = None):
        self.components = {**COMPONENTS, **(components or {})}

    def descriptions(self, system) -> dict:
        """``{instance: component class}`` after checking the system against them."""
        classes = {}
        for component in system.components:
            model = Path(component.fmu).stem
            if model not in self.components:
                raise ValueError(f"instance {component.name!r}: no in-process component for "
                                 f"{component.fmu!r} (known: {sorted(self.components)})")
            classes[component.name] = self.components[model]
        system.check_variables({name: self.variables(cls) for name, cls in classes.items()})
        return classes

    @staticmethod
    def variables(component_class) -> dict:
        return {v.name: v for v in component_class.variables}

    @staticmethod
    def model_name(component_class) -> str:
        return component_class.model_name

    def instance(self, system, component, description, rollback: bool) -> "LocalInstance":
        return LocalInstance(component.name, description)


class LocalInstance:
    """One component object behind the master's instance protocol."""

    def __init__(self, name: str, component_class: type[Component]):
        self.name = name
        self.log: list[str] = []
        self.initialized = False
        self.failed_status = None
        self.values: list = []
        self.component = self._call("instantiate", component_class)
        self.holds_outputs = component_class.holds_outputs
        self.component.set_logger(lambda message: self.log.append(f"[OK] log: {message}"))
        self._variables = {v.name: (i, v) for i, v in enumerate(component_class.variables)}
        self._input_groups: list = []

    def output_table(self) -> list[tuple[str, str]]:
        return [(v.name, v.type) for v in self.component.variables
                if v.causality == OUTPUT and v.type != STRING]

    def feedthrough_outputs(self) -> set[str]:
        """Outputs that depend directly on an input (``depends_on`` None or not empty)."""
        return {v.name for v in self.component.variables
                if v.causality == OUTPUT and (v.depends_on is None or v.depends_on)}

    def select_outputs(self, names: list[str], feedthrough: list[str]) -> None:
        """:meth:`read_outputs` reads ``names`` into ``values`` in this order, in one pick
        from the component's values; :meth:`read_feedthrough` reads them again where one of
        ``feedthrough`` is among them (the others are in the component as read last)."""
        self._pick = tuple_getter(tuple(self._variables[n][0] for n in names))
        self._reads_feedthrough = any(n in feedthrough for n in names)
        self.values = [0] * len(names)

    def connect_inputs(self, links: list) -> None:
        self._input_groups = []
        for fmi_type in {self._variables[link[0]][1].type: None for link in links}:
            group = by_source([link for link in links
                               if self._variables[link[0]][1].type == fmi_type])
            indices = tuple(self._variables[n][0] for n, _, _ in group)
            if not self.component._settable[fmi_type].issuperset(indices):
                raise InstanceError(f"{self.name}: inputs {[n for n, _, _ in group]} are not "
                                    f"all settable inputs of type {fmi_type}")
            self._input_groups.append((indices,
                                       gatherer([(source, i) for _, source, i in group])))
        self._pulled = [None] * len(self._input_groups)

    @property
    def has_inputs(self) -> bool:
        return bool(self._input_groups)

    def setup(self, start_time: float, stop_time: float) -> None:
        self._call("setup", self.component.setup, start_time)

    def set_value(self, name: str, value) -> None:
        index, variable = self._variables[name]
        self._call("set", self.component.set, (index,), (value,), variable.type)

    def enter_initialization(self) -> None:
        pass

    def exit_initialization(self) -> None:
        self._call("initialize", self.component.initialize)
        self.initialized = True

    def read_outputs(self) -> None:
        self.values = self._read()

    def read_feedthrough(self) -> None:
        if self._reads_feedthrough:
            self.values = self._read()

    def _read(self) -> list:
        try:
            self.component.current_outputs()     # brings them up to date
        except Exception as error:
            raise self._failure("get", error) from error
        return list(self._pick(self.component.values))

    def pull_inputs(self, new_point: bool = True) -> bool:
        """As FmiInstance.pull_inputs."""
        set_values = self.component.store_inputs   # checked in connect_inputs; the types
        unset = new_point and self.holds_outputs   # are the sources' (system.check_variables)
        changed = False
        try:
            for k, (indices, gather) in enumerate(self._input_groups):
                values = gather()
                if values != self._pulled[k] or (unset and k == len(self._input_groups) - 1):
                    set_values(indices, values)
                    self._pulled[k] = values
                    unset, changed = False, True
        except Exception as error:
            raise self._failure("set", error) from error
        return changed

    def step(self, time: float, step_size: float) -> None:
        if not self._call("do_step", self.component.do_step, time, step_size):
            message = self.component.stop_message or "the model stopped"
            self.log.append(f"[WARNING] log: {message}")
            raise Terminated(f"{self.name} terminated the simulation: {message}")

    def get_state(self, previous=None):
        return self.component.get_state(), self.values, list(self._pulled)

    def set_state(self, snapshot) -> None:
        state, self.values, pulled = snapshot
        self._pulled[:] = pulled
        self._call("set_state", self.component.set_state, state)

    def free_state(self, snapshot) -> None:
        pass

    def close(self) -> None:
        pass

    def _call(self, what: str, function, *args):
        try:
            return function(*args)
        except Exception as error:
            raise self._failure(what, error) from error

    def _failure(self, what: str, error: Exception) -> InstanceError:
        message = f"{what} failed: {type(error).__name__}: {error}"
        self.log.append(f"[ERROR] log: {message}")
        self.failed_status = 3
        return InstanceError(f"{self.name}: {message}")
