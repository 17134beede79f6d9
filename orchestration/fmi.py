"""The master's FMI back end: each instance an FMU loaded with fmpy's ``FMU2Slave``.

Values travel through preallocated ctypes buffers and the FMU library's functions are
called directly (fmpy's wrappers add a Python frame and a logging check to every call);
every status is checked here. FMU files are extracted once into a folder named by their
content hash, so compiled kernels cached inside an FMU's folder survive from one process
to the next.
"""
from __future__ import annotations

import array
import hashlib
import itertools
import os
import shutil
import tempfile
from ctypes import byref, c_double, c_int, c_size_t, c_void_p, sizeof
from pathlib import Path
from xml.etree import ElementTree

from fmpy import calloc, extract, free
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, fmi2Boolean, fmi2CallbackAllocateMemoryTYPE,
                       fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                       fmi2CallbackLoggerTYPE, fmi2Discard, fmi2Error, fmi2False, fmi2Fatal,
                       fmi2FMUstate, fmi2Integer, fmi2Real, fmi2Terminated, fmi2True,
                       fmi2ValueReference)
from fmpy.logging import addLoggerProxy

from .protocol import (InstanceError, Terminated, by_source, gatherer, store, tuple_getter,
                       value_slots)

STATUS_LABELS = ("OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING")
# FMI type -> (ctypes element, getter, setter)
CTYPES = {
    "Real": (fmi2Real, "fmi2GetReal", "fmi2SetReal"),
    "Integer": (fmi2Integer, "fmi2GetInteger", "fmi2SetInteger"),
    "Enumeration": (fmi2Integer, "fmi2GetInteger", "fmi2SetInteger"),
    "Boolean": (fmi2Boolean, "fmi2GetBoolean", "fmi2SetBoolean"),
}
_OK_STATUSES = (0, 1)  # fmi2OK, fmi2Warning
_ARRAY_CODES = {fmi2Real: "d", fmi2Integer: "i"}   # fmi2Boolean is fmi2Integer (C int)


class FmiBackend:
    """Creates :class:`FmiInstance` objects for a system's components from FMU files."""

    def __init__(self, fmu_dir=None):
        self.fmu_dir = fmu_dir

    def descriptions(self, system) -> dict:
        """``{instance: fmpy ModelDescription}`` after checking the system against them."""
        return system.check_fmus(self.fmu_dir)

    @staticmethod
    def variables(description) -> dict:
        return {v.name: v for v in description.modelVariables}

    @staticmethod
    def model_name(description) -> str:
        return description.modelName

    def instance(self, system, component, description, rollback: bool) -> "FmiInstance":
        path = str(system.fmu_path(component, self.fmu_dir))
        return FmiInstance(component.name, description, unzipped(path), rollback)


# --- FMU files ---------------------------------------------------------------------
_UNZIPPED: dict[tuple, str] = {}  # (path, mtime, size) -> folder, for the whole process


def extraction_root() -> Path:
    """Where FMUs are extracted: $VSKWALK_CACHE, else ~/.cache/vskwalk, then fmus/."""
    root = os.environ.get("VSKWALK_CACHE") or os.path.join(os.path.expanduser("~"), ".cache",
                                                            "vskwalk")
    return Path(root) / "fmus"


def unzipped(path: str) -> str:
    """Extract each FMU once into a folder named by its content hash, and reuse it.

    A stable folder keeps the files' paths and times, so numba's on-disk cache of an FMU's
    compiled kernels (VSKWALK_FMU_NUMBA=1) survives from one process to the next.
    Libraries are never unloaded (see FmiInstance.close).
    """
    stat = os.stat(path)
    key = (os.path.realpath(path), stat.st_mtime_ns, stat.st_size)
    if key not in _UNZIPPED:
        with open(path, "rb") as fh:
            digest = hashlib.sha256(fh.read()).hexdigest()[:24]
        folder = extraction_root() / f"{Path(path).stem}-{digest}"
        if not (folder / ".complete").exists():
            shutil.rmtree(folder, ignore_errors=True)   # an extraction that did not finish
            folder.parent.mkdir(parents=True, exist_ok=True)
            staging = tempfile.mkdtemp(prefix=f".{folder.name}-", dir=folder.parent)
            extract(path, unzipdir=staging)
            Path(staging, ".complete").touch()
            try:
                os.rename(staging, folder)
            except OSError:       # another process got there first: use its folder
                shutil.rmtree(staging, ignore_errors=True)
        _UNZIPPED[key] = str(folder)
    return _UNZIPPED[key]


# --- logging ------------------------------------------------------------------
_LOG_SINKS: dict[int, list] = {}  # componentEnvironment id -> that instance's log lines
_ENVIRONMENT_IDS = itertools.count(1)


def _dispatch_log(environment, instance_name, status, category, message):
    sink = _LOG_SINKS.get(environment or 0)
    if sink is not None:
        sink.append(_format_log_line(status, category, message))


_LOGGER = fmi2CallbackLoggerTYPE(_dispatch_log)


def _format_log_line(status, category, message) -> str:
    label = STATUS_LABELS[status] if 0 <= status < len(STATUS_LABELS) else str(status)
    text = message.decode("utf-8", "replace") if message else ""
    return f"[{label}] {category.decode('utf-8', 'replace') if category else '-'}: {text}"


def _callbacks_for(lines: list, environment: int):
    """fmi2CallbackFunctions whose logger appends to ``lines``."""
    _LOG_SINKS[environment] = lines
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = _LOGGER
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    callbacks.componentEnvironment = c_void_p(environment)
    addLoggerProxy(byref(callbacks))
    return callbacks


# --- one FMU instance -----------------------------------------------------------
class FmiInstance:
    """One FMU instance behind the master's instance protocol (``orchestration.protocol``)."""

    def __init__(self, name: str, description, unzip_dir: str, rollback: bool):
        self.name = name
        self.log: list[str] = []
        self.description = description
        self.variables = {v.name: v for v in description.modelVariables}
        self.initialized = False
        self.failed_status = None  # fmi2Error or fmi2Fatal once a call has failed
        self.values: list = []
        self._readers: list = []
        self._input_groups: list = []
        self._environment = next(_ENVIRONMENT_IDS)
        self._no_set_prior = fmi2False if rollback else fmi2True
        self.holds_outputs = holds_outputs(unzip_dir)
        try:
            self.fmu = FMU2Slave(guid=description.guid, unzipDirectory=unzip_dir,
                                 modelIdentifier=description.coSimulation.modelIdentifier,
                                 instanceName=name)
            self.fmu.instantiate(callbacks=_callbacks_for(self.log, self._environment),
                                 loggingOn=True)
        except Exception as error:
            self.fmu = None
            raise InstanceError(f"instantiating {name} failed: {error}") from error
        self.instantiated = True
        self.handle = c_void_p(self.fmu.component)
        self._raw = unconverted_functions(self.fmu, (
            "fmi2DoStep", "fmi2GetFMUstate", "fmi2SetFMUstate", "fmi2FreeFMUstate",
            *(f for _, g, s in CTYPES.values() for f in (g, s))))
        self._do_step = self._raw["fmi2DoStep"]
        self._get_fmu_state = self._raw["fmi2GetFMUstate"]
        self._set_fmu_state = self._raw["fmi2SetFMUstate"]
        self._free_fmu_state = self._raw["fmi2FreeFMUstate"]

    # .. set-up ..
    def output_table(self) -> list[tuple[str, str]]:
        """(name, FMI type) of every output that can be exchanged or recorded."""
        return [(v.name, v.type) for v in self.description.modelVariables
                if v.causality == "output" and v.type in CTYPES]

    def feedthrough_outputs(self) -> set[str]:
        """Outputs that depend directly on an input (ModelStructure; undeclared: all)."""
        return {u.variable.name for u in self.description.outputs
                if u.dependencies is None or u.dependencies}

    def select_outputs(self, names: list[str], feedthrough: list[str]) -> None:
        """:meth:`read_outputs` reads ``names`` into ``values`` in this order;
        :meth:`read_feedthrough` only the ``feedthrough`` ones among them."""
        self._readers = self._readers_for(names, names)
        self._feedthrough_readers = self._readers_for([n for n in names if n in feedthrough],
                                                      names)
        read_order = [n for fmi_type in CTYPES for n in names
                      if self.variables[n].type == fmi_type]   # the readers' order
        self._arrange = (None if read_order == names else
                         tuple_getter(tuple(read_order.index(n) for n in names)))
        self.values = [0] * len(names)

    def _readers_for(self, subset: list[str], names: list[str]) -> list:
        """Per FMI type: (function, name, value references, count, buffer, the buffer's
        memory as an array.array, positions in ``names``) for the outputs ``subset``. The
        values are read back through the array (``tolist`` in one C call: indexing a ctypes
        array builds each value in Python, 2.5 us for 22 doubles against 0.4 us)."""
        readers = []
        for fmi_type in CTYPES:
            group = [n for n in subset if self.variables[n].type == fmi_type]
            if group:
                element, getter, _ = CTYPES[fmi_type]
                vrs = (fmi2ValueReference * len(group))(
                    *[self.variables[n].valueReference for n in group])
                memory = array.array(_ARRAY_CODES[element], bytes(sizeof(element) * len(group)))
                readers.append((self._raw[getter], getter, vrs, c_size_t(len(group)),
                                (element * len(group)).from_buffer(memory), memory,
                                value_slots([names.index(n) for n in group])))
        return readers

    def connect_inputs(self, links: list) -> None:
        """Wire inputs: ``links`` are (input variable, source instance, source index)."""
        self._input_groups = []
        for fmi_type in CTYPES:
            group = by_source([link for link in links
                               if self.variables[link[0]].type == fmi_type])
            if group:
                element, _, setter = CTYPES[fmi_type]
                vrs = (fmi2ValueReference * len(group))(
                    *[self.variables[name].valueReference for name, _, _ in group])
                sources = [(source, index) for _, source, index in group]
                self._input_groups.append((self._raw[setter], setter, vrs,
                                           c_size_t(len(group)), (element * len(group))(),
                                           gatherer(sources)))
        self._pulled = [None] * len(self._input_groups)

    @property
    def has_inputs(self) -> bool:
        return bool(self._input_groups)

    def setup(self, start_time: float, stop_time: float) -> None:
        self._checked(self.fmu.setupExperiment, startTime=start_time, stopTime=stop_time)

    def set_value(self, name: str, value) -> None:
        """Set one variable by its modelDescription type (parameters, overrides)."""
        fmi_type = self.variables[name].type
        vr = [self.variables[name].valueReference]
        if fmi_type == "Real":
            self._checked(self.fmu.setReal, vr, [float(value)])
        elif fmi_type in ("Integer", "Enumeration"):
            self._checked(self.fmu.setInteger, vr, [int(value)])
        elif fmi_type == "Boolean":
            self._checked(self.fmu.setBoolean, vr, [bool(value)])
        else:
            self._checked(self.fmu.setString, vr, [str(value)])

    def enter_initialization(self) -> None:
        self._checked(self.fmu.enterInitializationMode)

    def exit_initialization(self) -> None:
        self._checked(self.fmu.exitInitializationMode)
        self.initialized = True

    # .. stepping ..
    def read_outputs(self) -> None:
        values = []
        for function, name, vrs, count, buffer, memory, _ in self._readers:
            status = function(self.handle, vrs, count, buffer)
            if status > 1:
                self._status(name, status)
            values += memory.tolist()
        self.values = values if self._arrange is None else list(self._arrange(values))

    def read_feedthrough(self) -> None:
        if self._feedthrough_readers:
            self.values = self._read(self._feedthrough_readers, list(self.values))

    def _read(self, readers, values: list) -> list:
        for function, name, vrs, count, buffer, memory, slots in readers:
            status = function(self.handle, vrs, count, buffer)
            if status > 1:
                self._status(name, status)
            if slots.__class__ is slice:
                values[slots] = memory.tolist()
            else:
                store(values, slots, memory.tolist())
        return values

    def pull_inputs(self, new_point: bool = True) -> bool:
        """Set the connected inputs whose sources' last read outputs differ from the values
        set last time; at a ``new_point`` a sampled-data FMU (``holds_outputs``) gets at
        least one group (it samples at each point, whether or not its inputs changed).
        True if anything was set."""
        unset = new_point and self.holds_outputs
        changed = False
        for k, (function, name, vrs, count, buffer, gather) in enumerate(self._input_groups):
            values = gather()
            if values != self._pulled[k] or (unset and k == len(self._input_groups) - 1):
                buffer[:] = values
                status = function(self.handle, vrs, count, buffer)
                if status > 1:
                    self._status(name, status)
                self._pulled[k] = values
                unset, changed = False, True
        return changed

    def step(self, time: float, step_size: float) -> None:
        """fmi2DoStep; fmi2Discard with Terminated becomes :class:`Terminated`."""
        status = self._do_step(self.handle, c_double(time), c_double(step_size),
                               self._no_set_prior)
        if status == fmi2Discard and self._terminated():
            raise Terminated(f"{self.name} terminated the simulation")
        if status > 1:
            self._status("fmi2DoStep", status)

    def _terminated(self) -> bool:
        try:
            return self.fmu.getBooleanStatus(fmi2Terminated)
        except FMICallException:
            return False

    # .. FMU states ..
    def get_state(self, previous=None):
        """A snapshot; ``previous`` (one of this instance's no longer needed) is taken into
        in place of a new one."""
        state = fmi2FMUstate() if previous is None else previous[0]
        status = self._get_fmu_state(self.handle, byref(state))
        if status > 1:
            self._status("fmi2GetFMUstate", status)
        return state, self.values, list(self._pulled)

    def set_state(self, snapshot) -> None:
        state, self.values, pulled = snapshot
        self._pulled[:] = pulled
        status = self._set_fmu_state(self.handle, state)
        if status > 1:
            self._status("fmi2SetFMUstate", status)

    def free_state(self, snapshot) -> None:
        if self.failed_status != fmi2Fatal:
            self._free_fmu_state(self.handle, byref(snapshot[0]))

    # .. statuses ..
    def _status(self, function: str, status: int) -> None:
        if status not in _OK_STATUSES:
            self.failed_status = max(status, fmi2Error)
            raise InstanceError(f"{self.name}: {function} failed with status "
                                f"{STATUS_LABELS[status] if 0 <= status < 6 else status}",
                                self.failed_status == fmi2Fatal)

    def _checked(self, call, *args, **kwargs):
        try:
            return call(*args, **kwargs)
        except FMICallException as error:
            self.failed_status = max(error.status, fmi2Error)
            raise InstanceError(f"{self.name}: {error}",
                                self.failed_status == fmi2Fatal) from None

    def close(self) -> None:
        """Terminate and free the instance as far as FMI allows; never raises.

        After fmi2Error only fmi2FreeInstance is called, after fmi2Fatal nothing
        (FMI 2.0). The shared library stays loaded: unloading it while objects it
        created may still be alive is not safe.
        """
        if self.fmu is not None:
            if self.initialized and self.failed_status is None:
                _quietly(self.fmu.terminate)
            if self.failed_status != fmi2Fatal:
                _quietly(lambda: self.fmu.fmi2FreeInstance(self.fmu.component))
        _LOG_SINKS.pop(self._environment, None)


def unconverted_functions(fmu, names) -> dict:
    """The FMU library's functions ``names``, declared with no argument types: the calls
    pass ctypes objects (the handle, value references, counts and buffers built once, the
    times as c_double) and Python ints, which ctypes hands over as they are (0.3 us a call
    here, against 0.7 us through the prototypes fmpy declares, which convert every
    argument)."""
    functions = {}
    for name in names:
        function = fmu.dll[name]      # a new function object: fmpy's keeps its prototype
        function.restype = c_int
        functions[name] = function
    return functions


def holds_outputs(unzip_dir: str) -> bool:
    """Whether the FMU declares that doStep leaves its outputs as they were (the vendor
    annotation ``<Tool name="vskwalk"><HoldsOutputs/></Tool>`` of fmus/base.py)."""
    root = ElementTree.parse(Path(unzip_dir) / "modelDescription.xml").getroot()
    return root.find("VendorAnnotations/Tool[@name='vskwalk']/HoldsOutputs") is not None


def _quietly(action) -> None:
    try:
        action()
    except Exception:  # best-effort cleanup must never raise
        pass
