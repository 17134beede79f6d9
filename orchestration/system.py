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

from plant.component import POSITIVE, ParameterError, Range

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
        raise ParameterError(f"system {self.name!r}: unknown instance {name!r}")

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
        text = json.dumps(self.to_dict(), indent=2, allow_nan=False) + "\n"
        if path is not None:
            from .outputs import write_text
            write_text(path, text)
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
        raise ParameterError(f"{qualified!r} is not of the form 'instance.variable'")
    return instance, variable


SYSTEM_KEYS = ("name", "description", "components", "connections", "events", "ordering",
               "algorithm", "step", "stop_time")
#: the fields of each kind of entry, for refusing a misspelt one
ENTRY_KEYS = {"components": ("name", "fmu", "parameters"), "connections": ("from", "to"),
              "events": ("instance", "variable", "direction", "kind", "hint")}
#: valid communication step and stop time of a run (s), for system files and CLI flags: a
#: step of at least 1 ns (hosts such as libcosim count time in integer nanoseconds)
STEP_RANGE = Range(1e-9)
STOP_TIME_RANGE = POSITIVE


def check_step_fits(step: float, stop_time: float, step_name: str = "step",
                    stop_name: str = "stop_time") -> None:
    """A run takes at least one whole communication step: ``step <= stop_time`` (the names
    say where each value came from, e.g. "--step" or "the default step")."""
    if step > stop_time:
        raise ParameterError(f"{step_name} = {step:g} s is larger than {stop_name} = "
                             f"{stop_time:g} s")


class SystemFileError(ParameterError):
    """A system file that cannot be read or does not describe a system; the message names
    the file and the field."""


def system_from_dict(data, base_dir=None, source: str = "system") -> System:
    """Build a System from the JSON form (see the module docstring); every field's type is
    checked and an unknown key refused (a misspelt key would otherwise be ignored).
    ``source`` names the file in messages."""
    fields = _Fields(source)
    fields.require(isinstance(data, dict), "", f"must be a JSON object, not {_kind(data)}")
    unknown = [key for key in data if key not in SYSTEM_KEYS]
    fields.require(not unknown, unknown[0] if unknown else "",
                   f"is not a system field (fields: {', '.join(SYSTEM_KEYS)})")
    fields.require(isinstance(data.get("description", ""), str), "description",
                   f"must be a string, not {_kind(data.get('description'))}")
    components = []
    listed = fields.items(data, "components", required=True)
    fields.require(bool(listed), "components", "must list at least one instance")
    for k, c in enumerate(listed):
        where = f"components[{k}]"
        parameters = fields.mapping(c, "parameters", where)
        for key, value in parameters.items():
            fields.require(isinstance(value, (int, float, str)), f"{where}.parameters.{key}",
                           f"must be a number, boolean or string, not {_kind(value)}")
        components.append(Component(fields.text(c, "name", where), fields.text(c, "fmu", where),
                                    dict(parameters)))
    connections = [Connection(fields.text(c, "from", f"connections[{k}]"),
                              fields.text(c, "to", f"connections[{k}]"))
                   for k, c in enumerate(fields.items(data, "connections"))]
    events = []
    for k, e in enumerate(fields.items(data, "events")):
        where = f"events[{k}]"
        events.append(EventSpec(
            fields.text(e, "instance", where), fields.text(e, "variable", where),
            fields.choice(e, "direction", where, DIRECTIONS, 0),
            fields.choice(e, "kind", where, EVENT_KINDS, "indicator"),
            fields.text(e, "hint", where) if e.get("hint") is not None else None))
    ordering = None
    if data.get("ordering") is not None:
        ordering = fields.items(data, "ordering")
        for k, name in enumerate(ordering):
            fields.require(isinstance(name, str), f"ordering[{k}]",
                           f"must be an instance name, not {_kind(name)}")
    try:
        return System(name=fields.text(data, "name"), components=components,
                      connections=connections, events=events, ordering=ordering,
                      algorithm=fields.choice(data, "algorithm", "", ALGORITHMS,
                                              "gauss-seidel"),
                      step=fields.number(data, "step", STEP_RANGE, 1e-3),
                      stop_time=fields.number(data, "stop_time", STOP_TIME_RANGE, 1.0),
                      base_dir=Path(base_dir) if base_dir is not None else None)
    except SystemFileError:
        raise
    except ValueError as error:
        raise SystemFileError(f"{source}: {error}") from None


class _Fields:
    """Typed access to the fields of a system's JSON form, each failure a SystemFileError
    naming the file and the field's path."""

    def __init__(self, source: str):
        self.source = source

    def require(self, condition: bool, path: str, message: str) -> None:
        if not condition:
            raise SystemFileError(f"{self.source}: {repr(path) + ' ' if path else ''}{message}")

    def _get(self, data, key: str, where: str, required: bool):
        path = f"{where}.{key}" if where else key
        self.require(isinstance(data, dict), where, f"must be a JSON object, not {_kind(data)}")
        self.require(key in data or not required, path, "is missing")
        return data.get(key), path

    def text(self, data, key: str, where: str = "") -> str:
        value, path = self._get(data, key, where, required=True)
        self.require(isinstance(value, str) and value != "", path,
                     f"must be a non-empty string, not {_kind(value)}")
        return value

    def items(self, data, key: str, required: bool = False) -> list:
        value, path = self._get(data, key, "", required)
        if value is None and not required:
            return []
        self.require(isinstance(value, list), path, f"must be a JSON list, not {_kind(value)}")
        for k, entry in enumerate(value):
            if isinstance(entry, dict) and key in ENTRY_KEYS:
                unknown = [name for name in entry if name not in ENTRY_KEYS[key]]
                self.require(not unknown, f"{key}[{k}].{unknown[0]}" if unknown else "",
                             f"is not a field of {key} entries (fields: "
                             f"{', '.join(ENTRY_KEYS[key])})")
        return value

    def mapping(self, data, key: str, where: str) -> dict:
        value, path = self._get(data, key, where, required=False)
        if value is None:
            return {}
        self.require(isinstance(value, dict), path, f"must be a JSON object, not {_kind(value)}")
        return value

    def choice(self, data, key: str, where: str, choices: tuple, default):
        value, path = self._get(data, key, where, required=False)
        if key not in data:
            return default
        self.require(not isinstance(value, bool) and value in choices, path,
                     f"= {value!r} is not one of {', '.join(map(repr, choices))}")
        return value

    def number(self, data, key: str, valid, default: float) -> float:
        value, path = self._get(data, key, "", required=False)
        if key not in data:
            return default
        try:
            return float(valid.check(repr(path), value, what=""))
        except ParameterError as error:
            raise SystemFileError(f"{self.source}: {error}") from None


def _kind(value) -> str:
    """What a JSON value is, for messages."""
    if value is None:
        return "null"
    return {bool: "a boolean", int: "a number", float: "a number", str: "a string",
            list: "a list", dict: "an object"}.get(type(value), type(value).__name__)


def load_system(path) -> System:
    """Read a system JSON file; FMU paths are relative to its folder."""
    path = Path(path)
    source = f"system file {path}"
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as error:
        raise SystemFileError(f"{source}: cannot be read "
                              f"({getattr(error, 'strerror', None) or error})") from None
    try:   # NaN and Infinity are read (as Python's json writes them) and refused by field
        data = json.loads(text)
    except ValueError as error:
        raise SystemFileError(f"{source}: not valid JSON ({error})") from None
    return system_from_dict(data, base_dir=path.parent, source=source)


def check_structure(system: System) -> None:
    """Checks that need no FMU: unique names, ordering, algorithm, step, events."""
    names = [c.name for c in system.components]
    duplicates = {n for n in names if names.count(n) > 1}
    if duplicates:
        raise ParameterError(f"system {system.name!r}: duplicate instance names {sorted(duplicates)}")
    for name in names:
        if "." in name or not name:
            raise ParameterError(f"system {system.name!r}: instance name {name!r} must be "
                             f"non-empty, without '.'")
    if sorted(system.ordering) != sorted(names):
        raise ParameterError(f"system {system.name!r}: ordering {system.ordering} must list "
                         f"each of {names} once")
    if system.algorithm not in ALGORITHMS:
        raise ParameterError(f"system {system.name!r}: algorithm {system.algorithm!r} "
                         f"is not one of {ALGORITHMS}")
    STEP_RANGE.check("step", system.step, what="")
    STOP_TIME_RANGE.check("stop_time", system.stop_time, what="")
    check_step_fits(system.step, system.stop_time)
    targets = [c.target for c in system.connections]
    for connection in system.connections:
        for instance in (connection.source_instance, connection.target_instance):
            system.component(instance)
        if targets.count(connection.target) > 1:
            raise ParameterError(f"system {system.name!r}: input {connection.target} is fed by "
                             f"more than one connection")
    for event in system.events:
        _check_event_structure(system, event)


def _check_event_structure(system: System, event: EventSpec) -> None:
    system.component(event.instance)
    if event.kind not in EVENT_KINDS:
        raise ParameterError(f"event {event.label}: kind {event.kind!r} is not one of {EVENT_KINDS}")
    if event.direction not in DIRECTIONS or isinstance(event.direction, bool):
        raise ParameterError(f"event {event.label}: direction {event.direction!r} "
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
        raise ParameterError(f"instance {component.name!r}: FMU file {str(path)!r} not found")
    try:
        return read_model_description(str(path))
    except Exception as error:     # not a zip, truncated, no or a broken modelDescription
        raise ParameterError(f"instance {component.name!r}: {str(path)!r} is not a readable "
                             f"FMU ({type(error).__name__}: {error})") from None


def _lookup(variables: dict, instance: str, name: str, what: str):
    if name not in variables:
        raise ParameterError(f"{what}: instance {instance!r} has no variable {name!r}")
    return variables[name]


def _check_parameters(component: Component, variables: dict) -> None:
    for name, value in component.parameters.items():
        qualified = f"{component.name}.{name}"
        variable = _lookup(variables, component.name, name, f"parameter {qualified}")
        if variable.causality not in ("parameter", "input"):
            raise ParameterError(f"parameter {qualified}: causality is "
                                 f"{variable.causality!r}, not parameter or input")
        _check_value(qualified, variable, value)


_JSON_TYPES = {"Real": "a number", "Integer": "an integer", "Enumeration": "an integer",
               "Boolean": "true or false", "String": "a string"}


def _check_value(qualified: str, variable, value) -> None:
    """A start value of the variable's type, finite, within its declared min/max: a
    component Variable's Range, or the strings fmpy read from a modelDescription."""
    fmi_type = variable.type
    is_number = isinstance(value, (int, float)) and not isinstance(value, bool)
    whole = is_number and (isinstance(value, int) or value.is_integer())
    fits = {"Real": is_number, "Integer": whole, "Enumeration": whole,
            "Boolean": isinstance(value, bool) or value in (0, 1),
            "String": isinstance(value, str)}.get(fmi_type, True)
    if not fits:
        raise ParameterError(f"{qualified} = {value!r}: must be {_JSON_TYPES[fmi_type]} "
                             f"({fmi_type})")
    if fmi_type in ("Boolean", "String"):
        return
    valid = getattr(variable, "valid", None)
    if valid is not None:
        valid.check(qualified, value, what="")
        return
    low, high = (None if b is None else float(b) for b in (getattr(variable, "min", None),
                                                             getattr(variable, "max", None)))
    Range(low, high).check(qualified, value, what="")


def _check_connection(connection: Connection, variables: dict) -> None:
    what = f"connection {connection.source} -> {connection.target}"
    source = _lookup(variables[connection.source_instance], connection.source_instance,
                     connection.source_variable, what)
    target = _lookup(variables[connection.target_instance], connection.target_instance,
                     connection.target_variable, what)
    if source.causality != "output":
        raise ParameterError(f"{what}: {connection.source} has causality {source.causality!r}, "
                         f"not output")
    if target.causality != "input":
        raise ParameterError(f"{what}: {connection.target} has causality {target.causality!r}, "
                         f"not input")
    if source.type != target.type:
        raise ParameterError(f"{what}: type {source.type} does not match {target.type}")
    if source.type == "String":
        raise ParameterError(f"{what}: String connections are not supported")


def _check_event(event: EventSpec, variables: dict) -> None:
    what = f"event {event.label}"
    variable = _lookup(variables, event.instance, event.variable, what)
    if variable.causality != "output":
        raise ParameterError(f"{what}: causality is {variable.causality!r}, not output")
    if event.kind == "indicator" and variable.type != "Real":
        raise ParameterError(f"{what}: an indicator must be Real, not {variable.type}")
    if event.kind == "discrete" and variable.type not in ("Integer", "Boolean", "Enumeration"):
        raise ParameterError(f"{what}: a discrete event needs an Integer or Boolean output, "
                         f"not {variable.type}")
    if event.hint is not None:
        hint = _lookup(variables, event.instance, event.hint, f"{what} hint")
        if hint.causality != "output" or hint.type != "Real":
            raise ParameterError(f"{what}: hint {event.hint!r} must be a Real output")


# --- SSP export ---------------------------------------------------------------

SSD_NS = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC_NS = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV_NS = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
MASTER_ANNOTATION = "org.vskwalk.master"
OSP_ANNOTATION = "com.opensimulationplatform"
OSP_NS = "http://opensimulationplatform.com/SSP/OSPAnnotations"
MASTER_NS = "urn:vskwalk:master"
CONNECTOR_KINDS = {"input": "input", "output": "output", "parameter": "parameter"}


def export_ssp(system: System, fmu_dir, path) -> Path:
    """Write ``system`` as an SSP 1.0 archive: SystemStructure.ssd plus resources/*.fmu.

    Parameters are bound inline (ssv ParameterSet); the master settings
    (ordering, algorithm, step, events) travel in an ssc:Annotation of type
    "org.vskwalk.master" holding the system's JSON.
    """
    from .outputs import atomic_file
    descriptions = system.check_fmus(fmu_dir)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_file(path, "wb") as stream, \
            zipfile.ZipFile(stream, "w", zipfile.ZIP_DEFLATED) as archive:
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
    ET.register_namespace("osp", OSP_NS)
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
    experiment = ET.SubElement(root, f"{{{SSD_NS}}}DefaultExperiment", startTime="0.0",
                               stopTime=repr(system.stop_time))
    # libcosim reads the step from this OSP annotation (without it, and without a step
    # passed to it, libcosimpy's from_ssp_file crashes)
    osp = ET.SubElement(ET.SubElement(ET.SubElement(experiment, f"{{{SSD_NS}}}Annotations"),
                                      f"{{{SSC_NS}}}Annotation", type=OSP_ANNOTATION),
                        f"{{{OSP_NS}}}Algorithm")
    ET.SubElement(osp, f"{{{OSP_NS}}}FixedStepAlgorithm", baseStepSize=repr(system.step))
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


#: the name of every component's ParameterSet: hosts that treat set names as alternatives
#: for the whole system (ecos) then apply all of them together
PARAMETER_SET = "parameters"


def _add_parameter_binding(node, component: Component, description) -> None:
    types = {v.name: v.type for v in description.modelVariables}
    bindings = ET.SubElement(node, f"{{{SSD_NS}}}ParameterBindings")
    binding = ET.SubElement(bindings, f"{{{SSD_NS}}}ParameterBinding")
    values = ET.SubElement(binding, f"{{{SSD_NS}}}ParameterValues")
    parameter_set = ET.SubElement(values, f"{{{SSV_NS}}}ParameterSet", version="1.0",
                                  name=PARAMETER_SET)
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
