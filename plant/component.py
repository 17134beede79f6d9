"""Components: the models behind the FMUs, with their variables, and nothing of FMI.

A component is what one FMU runs: a table of variables (parameters, inputs, outputs with
their units, descriptions, start values and direct-feedthrough dependencies) and a small
protocol, which the co-simulation master drives in one of two ways: through an FMU
(``fmus/base.py`` wraps any component generically with pythonfmu) or in-process
(``orchestration/local.py``), so a monolithic run and a co-simulation execute the same
objects. The protocol, in calling order::

    component = SomeComponent()             # every variable at its start value
    component.setup(start_time)             # fmi2SetupExperiment
    component.set(indices, values)          # parameters, inputs (any time)
    component.initialize()                  # validate parameters, build the model
    component.get(indices)                  # outputs (computed lazily)
    component.do_step(t, h)                 # False: the model stopped (see stop_message)
    state = component.get_state()           # a flat snapshot ...
    component.set_state(state)              # ... restorable any number of times

Variables are addressed by their index in :attr:`Component.variables` (the FMI value
reference). Values are kept in one Python list, so reading and writing them costs a list
access, and a snapshot is a tuple of that list plus the model's own flat state.

Outputs are computed only when read after a change: a host sets inputs one type at a time
and often to the values they already have, so :meth:`Component.compute_feedthrough` runs
once, when an output is read after an input really changed, and
:meth:`Component.compute_outputs` once after each step.
"""
from __future__ import annotations

import copy
import math
import numbers
import re
from operator import itemgetter
from dataclasses import dataclass
from typing import Any, Optional, Sequence

REAL, INTEGER, BOOLEAN, STRING = "Real", "Integer", "Boolean", "String"
PARAMETER, INPUT, OUTPUT = "parameter", "input", "output"
TYPES = (REAL, INTEGER, BOOLEAN, STRING)
CAUSALITIES = (PARAMETER, INPUT, OUTPUT)
_PLACEHOLDER = {REAL: 0.0, INTEGER: 0, BOOLEAN: False, STRING: ""}
_CONVERT = {REAL: float, INTEGER: int, BOOLEAN: bool, STRING: str}

# when a component's outputs must be recomputed
_FRESH, _INPUTS_CHANGED, _STEPPED = 0, 1, 2


class ComponentError(RuntimeError):
    """A component cannot go on (bad parameter, bad input, failed model): the message names
    the variable or the cause."""


class ParameterError(ComponentError, ValueError):
    """A parameter or setting outside its valid range; the message names both."""


@dataclass(frozen=True)
class Range:
    """The valid values of a number, declared once beside the parameter it belongs to and
    used by the model's own check, the CLI flag, the system loader and the FMU's min/max.

    Between ``low`` and ``high`` (None: unbounded), each end included unless
    ``open_low``/``open_high``; or, with ``choices``, one of those values (an enumeration,
    ``labels`` saying what each means). Always finite.
    """

    low: Optional[float] = None
    high: Optional[float] = None
    open_low: bool = False
    open_high: bool = False
    choices: Optional[tuple] = None
    labels: Optional[tuple[str, ...]] = None

    def contains(self, value) -> bool:
        if type(value) is not float and (isinstance(value, bool)   # floats first: the
                                         or not isinstance(value, numbers.Real)):  # ABC is slow
            return False
        if self.choices is not None:
            return value in self.choices
        try:
            if not math.isfinite(value):
                return False
        except OverflowError:     # an int beyond any float
            return False
        if self.low is not None and (value < self.low or (self.open_low and value == self.low)):
            return False
        return self.high is None or not (value > self.high
                                          or (self.open_high and value == self.high))

    @property
    def text(self) -> str:
        """The range as a message states it: ``(0, inf)``, ``[0, 1]``, ``{0 (ideal), 1}``."""
        if self.choices is not None:
            labels = self.labels or ("",) * len(self.choices)
            return "{" + ", ".join(f"{c!r} ({label})" if label else repr(c)
                                   for c, label in zip(self.choices, labels)) + "}"
        low = "-inf" if self.low is None else f"{self.low:g}"
        high = "inf" if self.high is None else f"{self.high:g}"
        return (f"{'(' if self.open_low or self.low is None else '['}{low}, "
                f"{high}{')' if self.open_high or self.high is None else ']'}")

    def check(self, name: str, value, what: str = "parameter"):
        """``value`` if it lies in the range, else ParameterError naming ``what name``, the
        value and the range."""
        if not self.contains(value):
            raise ParameterError(f"{what + ' ' if what else ''}{name} = {value!r} is outside "
                                 f"its valid range {self.text}")
        return value

    def bounds(self) -> tuple[Optional[float], Optional[float]]:
        """(min, max) as FMI declares them (inclusive; None where unbounded)."""
        if self.choices is not None:
            return min(self.choices), max(self.choices)
        return self.low, self.high


POSITIVE = Range(0.0, open_low=True)
NON_NEGATIVE = Range(0.0)
FINITE = Range()


def between(low: float, high: float, open_low: bool = False, open_high: bool = False) -> Range:
    return Range(low, high, open_low, open_high)


def one_of(*choices, labels: Optional[tuple[str, ...]] = None) -> Range:
    return Range(choices=tuple(choices), labels=labels)


@dataclass(frozen=True)
class Variable:
    """One variable of a component.

    ``start`` is the default of a parameter or input; an output with a ``start`` holds that
    value until it is first computed (FMI ``initial="exact"``), one without is computed at
    initialisation (``initial="calculated"``). ``depends_on`` lists the inputs an output
    depends on directly (its feedthrough); ``None`` means all inputs. ``valid`` is the
    :class:`Range` of a parameter (checked at initialisation, the FMU's min/max).
    """

    name: str
    type: str
    causality: str
    description: str
    unit: str = "1"
    start: Any = None
    depends_on: Optional[tuple[str, ...]] = ()
    valid: Optional[Range] = None

    def __post_init__(self):
        if self.type not in TYPES:
            raise ValueError(f"variable {self.name!r}: type {self.type!r} not in {TYPES}")
        if self.causality not in CAUSALITIES:
            raise ValueError(f"variable {self.name!r}: causality {self.causality!r} "
                             f"not in {CAUSALITIES}")
        if not self.description:
            raise ValueError(f"variable {self.name!r} needs a description")
        if self.causality != OUTPUT and self.start is None:
            raise ValueError(f"{self.causality} {self.name!r} needs a start value")
        if self.valid is not None and not self.valid.contains(self.start):
            raise ValueError(f"{self.name!r}: start value {self.start!r} is outside its own "
                             f"valid range {self.valid.text}")


def real(name, causality, unit, description, start=None, depends_on=(), valid=None) -> Variable:
    return Variable(name, REAL, causality, description, unit,
                    None if start is None else float(start), _deps(depends_on), valid)


def integer(name, causality, description, start=None, depends_on=(), valid=None) -> Variable:
    return Variable(name, INTEGER, causality, description, "1",
                    None if start is None else int(start), _deps(depends_on), valid)


def boolean(name, causality, description, start=None, depends_on=()) -> Variable:
    return Variable(name, BOOLEAN, causality, description, "1",
                    None if start is None else bool(start), _deps(depends_on))


def string(name, causality, description, start=None) -> Variable:
    return Variable(name, STRING, causality, description, "1", start, ())


def _deps(depends_on):
    return None if depends_on is None else tuple(depends_on)


def tuple_getter(indices: tuple[int, ...]):
    """``values -> tuple(values[i] for i in indices)`` in one C call (itemgetter of a single
    index gives the bare value, of none is an error)."""
    if not indices:
        return lambda values: ()
    if len(indices) == 1:
        return lambda values, i=indices[0]: (values[i],)
    if list(indices) == list(range(indices[0], indices[-1] + 1)):   # one slice is faster
        return lambda values, run=slice(indices[0], indices[-1] + 1): tuple(values[run])
    return itemgetter(*indices)



def consecutive_slots(component, names) -> slice:
    """The slice of ``component``'s values holding the variables ``names``, declared
    consecutively in this order (so that they are written in one slice assignment)."""
    first = component.index[names[0]]
    if [component.index[name] for name in names] != list(range(first, first + len(names))):
        raise ValueError(f"{component.__name__}: {names} are not consecutive")
    return slice(first, first + len(names))


class Component:
    """Base of every vskwalk component.

    Subclasses set the class attributes ``variables`` (a tuple of :class:`Variable`),
    ``model_name``, ``description``, ``default_stop_time`` and ``default_step``, and
    implement :meth:`build`, :meth:`compute_outputs` and :meth:`advance`; they may override
    :meth:`validate`, :meth:`compute_feedthrough`, :meth:`model_state` and
    :meth:`restore_model_state`.
    """

    variables: tuple[Variable, ...] = ()
    model_name = "Component"
    description = ""
    default_stop_time = 1.0
    default_step = 1e-3
    #: True for sampled-data components: after a step the outputs hold the last sample until
    #: the inputs of the next communication point are set (even to unchanged values)
    holds_outputs = False
    #: True where :meth:`advance` writes every output itself: none is computed after a step
    publishes_in_advance = False

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        cls.index = {v.name: i for i, v in enumerate(cls.variables)}
        if len(cls.index) != len(cls.variables):
            raise ValueError(f"{cls.__name__}: duplicate variable names")
        cls._settable = {t: frozenset(i for i, v in enumerate(cls.variables)
                                      if v.type == t and v.causality != OUTPUT)
                         for t in TYPES}
        cls._gettable = {t: frozenset(i for i, v in enumerate(cls.variables) if v.type == t)
                         for t in TYPES}
        cls._ranged = tuple((i, v) for i, v in enumerate(cls.variables) if v.valid is not None)
        cls.output_indices = tuple(i for i, v in enumerate(cls.variables)
                                   if v.causality == OUTPUT)
        cls._output_values = staticmethod(tuple_getter(cls.output_indices))
        cls._real_input_indices = tuple(i for i, v in enumerate(cls.variables)
                                        if v.causality == INPUT and v.type == REAL)
        cls._real_inputs = staticmethod(tuple_getter(cls._real_input_indices))
        cls._declares_feedthrough = any(v.causality == OUTPUT and v.depends_on != ()
                                        for v in cls.variables)

    def __init__(self):
        self.values: list = [_PLACEHOLDER[v.type] if v.start is None else v.start
                             for v in self.variables]
        self.time = 0.0
        self.initialized = False
        self.stop_message = ""
        self._pending = _STEPPED
        self._awaiting_inputs = False
        self._logger = None

    @classmethod
    def range_of(cls, name: str) -> Range:
        """The declared valid Range of the parameter ``name``."""
        valid = cls.variables[cls.index[name]].valid
        if valid is None:
            raise LookupError(f"{cls.model_name}.{name} declares no valid range")
        return valid

    # ------------------------------------------------------------------ values by name
    def __getitem__(self, name: str):
        return self.values[self.index[name]]

    def __setitem__(self, name: str, value) -> None:
        self.values[self.index[name]] = value

    # ------------------------------------------------------------------ protocol
    def set_logger(self, logger) -> None:
        """``logger(message)`` receives the component's information messages."""
        self._logger = logger

    def log(self, message: str) -> None:
        if self._logger is not None:
            self._logger(message)

    def setup(self, start_time: float) -> None:
        self.time = float(start_time)

    def set(self, indices: Sequence[int], values: Sequence, fmi_type: str = REAL) -> None:
        """Set parameters or inputs of ``fmi_type``; outputs are refused."""
        if not self._settable[fmi_type].issuperset(indices):
            bad = next(i for i in indices if i not in self._settable[fmi_type])
            raise ComponentError(self._not_settable(bad, fmi_type))
        if len(indices) != len(values):
            raise ComponentError(f"{self.model_name}: {len(indices)} value references but "
                                 f"{len(values)} values")
        convert = _CONVERT[fmi_type]
        self.store_inputs(indices, [convert(value) for value in values])

    def store_inputs(self, indices: Sequence[int], values: Sequence) -> None:
        """Set parameters or inputs already checked to be settable and of their variable's
        type (what :meth:`set` checks)."""
        store = self.values
        changed = False
        for i, value in zip(indices, values):
            if store[i] != value:
                store[i] = value
                changed = True
        if (changed or self._awaiting_inputs) and self._pending == _FRESH:
            self._pending = _INPUTS_CHANGED
        self._awaiting_inputs = False

    def get(self, indices: Sequence[int], fmi_type: str = REAL) -> list:
        """Values of ``fmi_type`` at ``indices``, outputs brought up to date first."""
        if not self._gettable[fmi_type].issuperset(indices):
            bad = next(i for i in indices if i not in self._gettable[fmi_type])
            raise ComponentError(self._not_gettable(bad, fmi_type))
        if self._pending != _FRESH:
            self._refresh()
        store = self.values
        return [store[i] for i in indices]

    def current_outputs(self) -> tuple:
        """Every output's value, in :attr:`output_indices` order, brought up to date."""
        if self._pending != _FRESH:
            self._refresh()
        return self._output_values(self.values)

    def initialize(self) -> None:
        """Validate every parameter, build the model, compute the outputs. Values each in
        range can still combine into a model with no finite numbers (an overflow, a division
        by zero): that is refused naming the parameters set away from their defaults."""
        self.check_ranges()
        try:
            self.validate()
            self.build()
            self.initialized = True
            self._pending = _STEPPED
            self._refresh()
        except ArithmeticError as error:
            self.initialized = False
            raise ParameterError(f"parameters {self._changed_parameters()} give no finite "
                                 f"model ({type(error).__name__}: {error})") from None
        except ParameterError as error:
            self.initialized = False
            if not set(re.findall(r"\w+", str(error))) & set(self.index):  # a derived value
                raise ParameterError(f"{error} (derived from the parameters "
                                     f"{self._changed_parameters()})") from None
            raise

    def do_step(self, t: float, h: float) -> bool:
        """Advance over [t, t + h] with the inputs held; False if the model stopped (the
        reason in :attr:`stop_message`). ``t`` must be the component's own time to
        1e-12 max(1, |t|) (a host counting in integer nanoseconds is that close); the
        component then adopts it."""
        if not abs(t - self.time) <= 1e-12 * max(1.0, abs(t)):
            raise ComponentError(f"communication point t = {t!r} s differs from the "
                                 f"component's time {self.time!r} s")
        bad = self._first_non_finite_input()
        if bad is not None:
            raise ComponentError(f"input {bad} = {self[bad]!r} is not finite at t = {t!r} s")
        running = self.advance(t, h) is not False   # (outputs after it: no refresh before)
        self.time = t + h
        self._pending = (_FRESH if self.holds_outputs or self.publishes_in_advance
                         else _STEPPED)
        self._awaiting_inputs = self.holds_outputs
        return running

    def get_state(self) -> tuple:
        """A snapshot of everything that changes: values, time and the model's state."""
        return (tuple(self.values), self.time, self.initialized, self._pending,
                self._awaiting_inputs, self.model_state())

    def set_state(self, state: tuple) -> None:
        built = self.initialized
        values, self.time, self.initialized, self._pending, self._awaiting_inputs, model = state
        self.values[:] = values
        if self.initialized and not built:   # a fresh instance (FMI: after fmi2Reset):
            self.build()                     # the model of the restored parameters
            self.values[:] = values          # (build may write outputs), then its state
        self.restore_model_state(model)

    def start_from(self, model_state) -> None:
        """Put ``model_state`` (as :meth:`model_state` gives it) in place of the model's own,
        at the component's current time; the outputs follow it. A map that starts every
        run from a state of another (orchestration.biped_stability)."""
        self.restore_model_state(model_state)
        self._pending = _STEPPED

    def _changed_parameters(self) -> str:
        changed = [v.name for i, v in enumerate(self.variables)
                   if v.causality == PARAMETER and self.values[i] != v.start]
        return ", ".join(changed) or "(the defaults)"

    def check_ranges(self) -> None:
        """ParameterError for the first parameter outside its declared :class:`Range`."""
        for i, variable in self._ranged:
            variable.valid.check(variable.name, self.values[i])

    def has_feedthrough(self) -> bool:
        """Whether setting an input can change an output of the model as built (after
        :meth:`initialize`): by default where an output declares a direct dependency
        (``depends_on`` None or not empty); a component whose parameters turn its
        feedthrough off says so."""
        return self._declares_feedthrough

    # ------------------------------------------------------------------ hooks
    def validate(self) -> None:
        """Raise ComponentError (or ParameterError) naming a bad parameter and its range."""

    def build(self) -> None:
        """Build the model from the parameters and inputs."""
        raise NotImplementedError

    def compute_outputs(self) -> None:
        """Write every output from the model (and the inputs)."""
        raise NotImplementedError

    def compute_feedthrough(self) -> None:
        """Write the outputs that depend on inputs, after an input changed."""
        self.compute_outputs()

    def compute_initial_outputs(self) -> None:
        """Outputs before :meth:`initialize` (initialisation mode), from the parameters and
        inputs set so far; by default the start values stand."""

    def advance(self, t: float, h: float) -> Optional[bool]:
        """Advance the model over one communication step; False: it stopped."""
        raise NotImplementedError

    def model_state(self):
        """The model's mutable state as a flat value (restored by restore_model_state)."""
        return None

    def restore_model_state(self, state) -> None:
        pass

    # ------------------------------------------------------------------ internals
    def _refresh(self) -> None:
        pending, self._pending = self._pending, _FRESH
        if not self.initialized:
            self.compute_initial_outputs()
        elif pending == _STEPPED:
            self.compute_outputs()
        else:
            self.compute_feedthrough()

    def _first_non_finite_input(self) -> Optional[str]:
        if all(map(math.isfinite, self._real_inputs(self.values))):
            return None
        return next(self.variables[i].name for i in self._real_input_indices
                    if not math.isfinite(self.values[i]))

    def _not_settable(self, i: int, fmi_type: str) -> str:
        if not isinstance(i, int) or not 0 <= i < len(self.variables):
            return f"{self.model_name}: value reference {i} out of range [0, {len(self.variables) - 1}]"
        v = self.variables[i]
        return f"{self.model_name}: {v.causality} {v.name} ({v.type}) cannot be set as {fmi_type}"

    def _not_gettable(self, i: int, fmi_type: str) -> str:
        if not isinstance(i, int) or not 0 <= i < len(self.variables):
            return f"{self.model_name}: value reference {i!r} out of range [0, {len(self.variables) - 1}]"
        v = self.variables[i]
        return f"{self.model_name}: {v.name} is {v.type}, not {fmi_type}"


class SampledController(Component):
    """Base of the controller components: sampled data, direct feedthrough.

    At each communication point the outputs are computed from the inputs and held over the
    step. The controller object's state (footfall counts, latches) is committed only in
    :meth:`advance`, where all inputs belong to the same point: until then the update runs
    on a copy, which the step adopts when the inputs are unchanged. The controller updates
    at every sample, whether or not its inputs changed. Subclasses set ``self.controller``
    in :meth:`build` and implement :meth:`controller_inputs`, :meth:`compute` and
    :meth:`publish_output`. A committed controller object is never changed in place (each
    sample updates a copy), so snapshots share them without copying.
    """

    holds_outputs = True

    def __init__(self):
        super().__init__()
        self.controller = None
        self._tentative = self._tentative_inputs = None

    def controller_inputs(self):
        raise NotImplementedError

    def compute(self, controller, inputs):
        raise NotImplementedError

    def publish_output(self, output) -> None:
        raise NotImplementedError

    def compute_outputs(self) -> None:
        self._tentative = copy.copy(self.controller)
        self._tentative_inputs = self.controller_inputs()
        self.publish_output(self.compute(self._tentative, self._tentative_inputs))

    def advance(self, t, h):
        if self._tentative is None or self._tentative_inputs != self.controller_inputs():
            self.compute_outputs()   # no sample yet at this point, or one of other inputs
        self.controller = self._tentative
        self._tentative = self._tentative_inputs = None
        return True

    def model_state(self):
        return self.controller, self._tentative, self._tentative_inputs

    def restore_model_state(self, state) -> None:
        self.controller, self._tentative, self._tentative_inputs = state
