"""System descriptions for the co-simulation master: FMUs, wiring, events.

A system is stored as JSON::

    {"name": "bouncing",
     "components": [{"name": "ball", "fmu": "BouncingBall.fmu", "parameters": {"h0": 1.0}}],
     "connections": [{"from": "ball.h", "to": "gain.u"}],
     "events": [{"instance": "ball", "variable": "ev_ground", "direction": -1},
                {"instance": "ball", "variable": "bounces", "kind": "discrete"}],
     "ordering": ["ball", "gain"], "algorithm": "gauss-seidel",
     "step": 0.001, "stop_time": 10.0}

``load_system`` checks the structure; ``System.check_fmus`` checks every name,
causality and type against the FMUs' modelDescription.xml; ``export_ssp``
writes the system as an SSP 1.0 archive.
"""
from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from xml.etree import ElementTree as ET

from fmpy import read_model_description

ALGORITHMS = ("gauss-seidel", "jacobi")
EVENT_KINDS = ("indicator", "discrete")
DIRECTIONS = (-1, 0, 1)


@dataclass
class Component:
    """One FMU instance: its name, FMU file and parameter values."""

    name: str
    fmu: str
    parameters: dict = field(default_factory=dict)


@dataclass
class Connection:
    """An output ``source`` ("instance.variable") feeding an input ``target``."""

    source: str
    target: str

    @property
    def source_instance(self) -> str:
        return split_name(self.source)[0]

    @property
    def source_variable(self) -> str:
        return split_name(self.source)[1]

    @property
    def target_instance(self) -> str:
        return split_name(self.target)[0]

    @property
    def target_variable(self) -> str:
        return split_name(self.target)[1]


@dataclass
class EventSpec:
    """A watched output: a Real ``indicator`` (sign change in ``direction``:
    -1 falling, +1 rising, 0 both) or a ``discrete`` output (any change). ``hint`` names a
    Real output of the same instance holding the time of the last event the instance
    located inside its own step (NaN if none): the master tries that time first."""

    instance: str
    variable: str
    direction: int = 0
    kind: str = "indicator"
    hint: str | None = None

    @property
    def label(self) -> str:
        return f"{self.instance}.{self.variable}"


@dataclass
class System:
    """A co-simulation system; ``base_dir`` is the folder FMU paths are relative to."""

    name: str
    components: list[Component]
    connections: list[Connection] = field(default_factory=list)
    events: list[EventSpec] = field(default_factory=list)
    ordering: list[str] | None = None
    algorithm: str = "gauss-seidel"
    step: float = 1e-3
    stop_time: float = 1.0
    base_dir: Path | None = None

    def __post_init__(self):
        if self.ordering is None:
            self.ordering = [c.name for c in self.components]
        check_structure(self)

    def component(self, name: str) -> Component:
        """The component called ``name`` (ValueError if there is none)."""
        for component in self.components:
            if component.name == name:
                return component
        raise ValueError(f"system {self.name!r}: unknown instance {name!r}")

    def fmu_path(self, component: Component, fmu_dir=None) -> Path:
        """Where the component's FMU is: relative to ``fmu_dir``, else ``base_dir``."""
        folder = Path(fmu_dir) if fmu_dir is not None else (self.base_dir or Path("."))
        return folder / component.fmu

    def to_dict(self) -> dict:
        """The JSON-ready form of the system (the file format)."""
        return {
            "name": self.name,
            "components": [{"name": c.name, "fmu": c.fmu, "parameters": dict(c.parameters)}
                           for c in self.components],
            "connections": [{"from": c.source, "to": c.target} for c in self.connections],
            "events": [_event_to_dict(e) for e in self.events],
            "ordering": list(self.ordering),
            "algorithm": self.algorithm,
            "step": self.step,
            "stop_time": self.stop_time,
        }

    def to_json(self, path=None) -> str:
        """The system as JSON text; also written to ``path`` when given."""
        text = json.dumps(self.to_dict(), indent=2) + "\n"
        if path is not None:
            Path(path).write_text(text)
        return text

    def check_fmus(self, fmu_dir=None) -> dict:
        """Check names, causalities and types against the FMUs.

        Returns ``{instance: fmpy ModelDescription}``; raises ValueError naming
        the offending item otherwise.
        """
        descriptions = {c.name: _read_description(self, c, fmu_dir) for c in self.components}
        self.check_variables({name: {v.name: v for v in md.modelVariables}
                              for name, md in descriptions.items()})
        return descriptions

    def check_variables(self, variables: dict) -> None:
        """Check names, causalities and types against ``{instance: {name: variable}}``
        (anything with ``causality`` and ``type``); ValueError naming the offending item."""
        for component in self.components:
            _check_parameters(component, variables[component.name])
        for connection in self.connections:
            _check_connection(connection, variables)
        for event in self.events:
            _check_event(event, variables[event.instance])


def split_name(qualified: str) -> tuple[str, str]:
    """Split "instance.variable" at the first dot (variables may contain dots)."""
    instance, dot, variable = qualified.partition(".")
    if not dot or not instance or not variable:
        raise ValueError(f"{qualified!r} is not of the form 'instance.variable'")
    return instance, variable


def system_from_dict(data: dict, base_dir=None) -> System:
    """Build a System from the JSON form (see the module docstring)."""
    try:
        return System(
            name=data["name"],
            components=[Component(c["name"], c["fmu"], dict(c.get("parameters", {})))
                        for c in data["components"]],
            connections=[Connection(c["from"], c["to"]) for c in data.get("connections", [])],
            events=[EventSpec(e["instance"], e["variable"], e.get("direction", 0),
                              e.get("kind", "indicator"), e.get("hint"))
                    for e in data.get("events", [])],
            ordering=data.get("ordering"),
            algorithm=data.get("algorithm", "gauss-seidel"),
            step=float(data.get("step", 1e-3)),
            stop_time=float(data.get("stop_time", 1.0)),
            base_dir=Path(base_dir) if base_dir is not None else None,
        )
    except KeyError as missing:
        raise ValueError(f"system description lacks the key {missing}") from None


def load_system(path) -> System:
    """Read a system JSON file; FMU paths are relative to its folder."""
    path = Path(path)
    return system_from_dict(json.loads(path.read_text()), base_dir=path.parent)


def check_structure(system: System) -> None:
    """Checks that need no FMU: unique names, ordering, algorithm, step, events."""
    names = [c.name for c in system.components]
    duplicates = {n for n in names if names.count(n) > 1}
    if duplicates:
        raise ValueError(f"system {system.name!r}: duplicate instance names {sorted(duplicates)}")
    if any("." in n or not n for n in names):
        raise ValueError(f"system {system.name!r}: instance names must be non-empty, without '.'")
    if sorted(system.ordering) != sorted(names):
        raise ValueError(f"system {system.name!r}: ordering {system.ordering} must list "
                         f"each of {names} once")
    if system.algorithm not in ALGORITHMS:
        raise ValueError(f"system {system.name!r}: algorithm {system.algorithm!r} "
                         f"is not one of {ALGORITHMS}")
    if not system.step > 0 or not system.stop_time > 0:
        raise ValueError(f"system {system.name!r}: step and stop_time must be positive")
    targets = [c.target for c in system.connections]
    for connection in system.connections:
        for instance in (connection.source_instance, connection.target_instance):
            system.component(instance)
        if targets.count(connection.target) > 1:
            raise ValueError(f"system {system.name!r}: input {connection.target} is fed by "
                             f"more than one connection")
    for event in system.events:
        _check_event_structure(system, event)


def _check_event_structure(system: System, event: EventSpec) -> None:
    system.component(event.instance)
    if event.kind not in EVENT_KINDS:
        raise ValueError(f"event {event.label}: kind {event.kind!r} is not one of {EVENT_KINDS}")
    if event.direction not in DIRECTIONS or isinstance(event.direction, bool):
        raise ValueError(f"event {event.label}: direction {event.direction!r} "
                         f"is not one of {DIRECTIONS}")


def _event_to_dict(event: EventSpec) -> dict:
    if event.kind == "discrete":
        data = {"instance": event.instance, "variable": event.variable, "kind": "discrete"}
    else:
        data = {"instance": event.instance, "variable": event.variable,
                "direction": event.direction}
    return {**data, "hint": event.hint} if event.hint else data


def _read_description(system: System, component: Component, fmu_dir):
    path = system.fmu_path(component, fmu_dir)
    if not path.is_file():
        raise ValueError(f"instance {component.name!r}: FMU file {str(path)!r} not found")
    return read_model_description(str(path))


def _lookup(variables: dict, instance: str, name: str, what: str):
    if name not in variables:
        raise ValueError(f"{what}: instance {instance!r} has no variable {name!r}")
    return variables[name]


def _check_parameters(component: Component, variables: dict) -> None:
    for name in component.parameters:
        variable = _lookup(variables, component.name, name, f"parameter {component.name}.{name}")
        if variable.causality not in ("parameter", "input"):
            raise ValueError(f"parameter {component.name}.{name}: causality is "
                             f"{variable.causality!r}, not parameter or input")


def _check_connection(connection: Connection, variables: dict) -> None:
    what = f"connection {connection.source} -> {connection.target}"
    source = _lookup(variables[connection.source_instance], connection.source_instance,
                     connection.source_variable, what)
    target = _lookup(variables[connection.target_instance], connection.target_instance,
                     connection.target_variable, what)
    if source.causality != "output":
        raise ValueError(f"{what}: {connection.source} has causality {source.causality!r}, "
                         f"not output")
    if target.causality != "input":
        raise ValueError(f"{what}: {connection.target} has causality {target.causality!r}, "
                         f"not input")
    if source.type != target.type:
        raise ValueError(f"{what}: type {source.type} does not match {target.type}")
    if source.type == "String":
        raise ValueError(f"{what}: String connections are not supported")


def _check_event(event: EventSpec, variables: dict) -> None:
    what = f"event {event.label}"
    variable = _lookup(variables, event.instance, event.variable, what)
    if variable.causality != "output":
        raise ValueError(f"{what}: causality is {variable.causality!r}, not output")
    if event.kind == "indicator" and variable.type != "Real":
        raise ValueError(f"{what}: an indicator must be Real, not {variable.type}")
    if event.kind == "discrete" and variable.type not in ("Integer", "Boolean", "Enumeration"):
        raise ValueError(f"{what}: a discrete event needs an Integer or Boolean output, "
                         f"not {variable.type}")
    if event.hint is not None:
        hint = _lookup(variables, event.instance, event.hint, f"{what} hint")
        if hint.causality != "output" or hint.type != "Real":
            raise ValueError(f"{what}: hint {event.hint!r} must be a Real output")


# --- SSP export ---------------------------------------------------------------

SSD_NS = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC_NS = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV_NS = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
MASTER_ANNOTATION = "org.vskwalk.master"
MASTER_NS = "urn:vskwalk:master"
CONNECTOR_KINDS = {"input": "input", "output": "output", "parameter": "parameter"}


def export_ssp(system: System, fmu_dir, path) -> Path:
    """Write ``system`` as an SSP 1.0 archive: SystemStructure.ssd plus resources/*.fmu.

    Parameters are bound inline (ssv ParameterSet); the master settings
    (ordering, algorithm, step, events) travel in an ssc:Annotation of type
    "org.vskwalk.master" holding the system's JSON.
    """
    descriptions = system.check_fmus(fmu_dir)
    path = Path(path)
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("SystemStructure.ssd", _ssd_bytes(system, descriptions))
        for component in _unique_fmus(system):
            archive.write(system.fmu_path(component, fmu_dir), _resource_name(component))
    return path


def _unique_fmus(system: System) -> list[Component]:
    seen, unique = set(), []
    for component in system.components:
        if component.fmu not in seen:
            seen.add(component.fmu)
            unique.append(component)
    return unique


def _resource_name(component: Component) -> str:
    return "resources/" + Path(component.fmu).name


def _ssd_bytes(system: System, descriptions: dict) -> bytes:
    ET.register_namespace("ssd", SSD_NS)
    ET.register_namespace("ssc", SSC_NS)
    ET.register_namespace("ssv", SSV_NS)
    ET.register_namespace("vsk", MASTER_NS)
    root = ET.Element(f"{{{SSD_NS}}}SystemStructureDescription", version="1.0", name=system.name)
    ssd_system = ET.SubElement(root, f"{{{SSD_NS}}}System", name=system.name)
    elements = ET.SubElement(ssd_system, f"{{{SSD_NS}}}Elements")
    for component in system.components:
        _add_component(elements, component, descriptions[component.name])
    if system.connections:
        connections = ET.SubElement(ssd_system, f"{{{SSD_NS}}}Connections")
        for c in system.connections:
            ET.SubElement(connections, f"{{{SSD_NS}}}Connection",
                          startElement=c.source_instance, startConnector=c.source_variable,
                          endElement=c.target_instance, endConnector=c.target_variable)
    ET.SubElement(root, f"{{{SSD_NS}}}DefaultExperiment", startTime="0.0",
                  stopTime=repr(system.stop_time))
    _add_master_annotation(root, system)
    return ET.tostring(root, encoding="utf-8", xml_declaration=True)


def _add_component(elements, component: Component, description) -> None:
    node = ET.SubElement(elements, f"{{{SSD_NS}}}Component", name=component.name,
                         type="application/x-fmu-sharedlibrary",
                         source=_resource_name(component))
    connectors = ET.SubElement(node, f"{{{SSD_NS}}}Connectors")
    for variable in description.modelVariables:
        if variable.causality in CONNECTOR_KINDS and variable.type != "Enumeration":
            connector = ET.SubElement(connectors, f"{{{SSD_NS}}}Connector", name=variable.name,
                                      kind=CONNECTOR_KINDS[variable.causality])
            ET.SubElement(connector, f"{{{SSC_NS}}}{variable.type}")
    if component.parameters:
        _add_parameter_binding(node, component, description)


def _add_parameter_binding(node, component: Component, description) -> None:
    types = {v.name: v.type for v in description.modelVariables}
    bindings = ET.SubElement(node, f"{{{SSD_NS}}}ParameterBindings")
    binding = ET.SubElement(bindings, f"{{{SSD_NS}}}ParameterBinding")
    values = ET.SubElement(binding, f"{{{SSD_NS}}}ParameterValues")
    parameter_set = ET.SubElement(values, f"{{{SSV_NS}}}ParameterSet", version="1.0",
                                  name=component.name)
    parameters = ET.SubElement(parameter_set, f"{{{SSV_NS}}}Parameters")
    for name, value in component.parameters.items():
        parameter = ET.SubElement(parameters, f"{{{SSV_NS}}}Parameter", name=name)
        ET.SubElement(parameter, f"{{{SSV_NS}}}{types[name]}", value=_ssv_value(value))


def _ssv_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(value) if isinstance(value, float) else str(value)


def _add_master_annotation(root, system: System) -> None:
    annotations = ET.SubElement(root, f"{{{SSD_NS}}}Annotations")
    annotation = ET.SubElement(annotations, f"{{{SSC_NS}}}Annotation", type=MASTER_ANNOTATION)
    ET.SubElement(annotation, f"{{{MASTER_NS}}}System").text = system.to_json()
