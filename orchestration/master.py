"""The co-simulation master: one stepping, exchange and event-location algorithm.

It knows nothing of walking, nor of FMI: it steps the instances of a :class:`System` on the
fixed grid t_k = k h (Gauss-Seidel or Jacobi), exchanges outputs to inputs, watches the
declared event indicators and discrete outputs, locates every event by rollback (get/set
state) and Illinois / bisection to ``event_tol`` (stepping straight to an event time an
instance reports, where the system declares one), and stops cleanly on termination or
failure. The instances come from a back end (``orchestration/protocol.py``): FMUs through
fmpy (``backend="fmi"``, the default) or the same components in-process
(``backend="local"``, the monolithic run). See docs/master.md.
"""
from __future__ import annotations

import contextlib
import math
import signal
import threading


from .events import EVENT_TOL_RANGE, Bracket, Watch
from .fmi import FmiBackend
from .local import LocalBackend, check_parameters
from .protocol import InstanceError, Terminated
from .results import COMPLETED, CosimResult, EventRecord, build_data
from .system import STEP_RANGE, STOP_TIME_RANGE, System, check_step_fits, split_name

FATAL = 4


class CosimInterrupted(KeyboardInterrupt):
    """Ctrl-C during a run; ``result`` holds everything recorded so far."""

    def __init__(self, result: CosimResult):
        super().__init__("co-simulation interrupted")
        self.result = result


class CosimError(RuntimeError):
    """An unexpected (non-instance) error during a run; ``result`` holds the partial result."""

    def __init__(self, message: str, result: CosimResult):
        super().__init__(message)
        self.result = result


def make_backend(backend="fmi", fmu_dir=None):
    """``"fmi"`` (FMUs in ``fmu_dir``), ``"local"`` (components in-process) or a back-end
    object (anything with ``descriptions(system)``, ``variables(description)``,
    ``model_name(description)`` and ``instance(...)``)."""
    if backend == "fmi":
        return FmiBackend(fmu_dir)
    if backend == "local":
        return LocalBackend()
    if isinstance(backend, str):
        raise ValueError(f"backend must be 'fmi' or 'local', got {backend!r}")
    return backend


def check_run(system: System, fmu_dir=None, stop_time=None, step=None, event_tol=1e-9,
              backend="fmi"):
    """Every check :func:`run` makes before it instantiates anything: the settings against
    their ranges, the system against its FMUs (names, causalities, types, min/max) and the
    parameters against the components' own checks. Raises ParameterError (a ValueError)
    naming what is wrong; returns the back end's descriptions."""
    stop_time = system.stop_time if stop_time is None else stop_time
    step = system.step if step is None else step
    for name, value, valid in (("stop_time", stop_time, STOP_TIME_RANGE),
                               ("step", step, STEP_RANGE),
                               ("event_tol", event_tol, EVENT_TOL_RANGE)):
        valid.check(name, value, what="")
    check_step_fits(step, stop_time)
    backend = make_backend(backend, fmu_dir)
    descriptions = backend.descriptions(system)
    check_parameters(system, {name: backend.model_name(d) for name, d in descriptions.items()})
    return descriptions


def run(system: System, fmu_dir=None, stop_time=None, step=None, event_tol=1e-9,
        locate_events=True, record=None, input_overrides=None, backend="fmi",
        progress=None, until=None) -> CosimResult:
    """Co-simulate ``system`` from 0 to ``stop_time`` on the grid k * ``step``.

    ``fmu_dir`` is where FMU files are (default: the system file's folder); ``backend``
    ``"local"`` runs the same components in this process instead (no FMI);
    ``stop_time``/``step`` override the system's; ``record`` lists the
    "instance.variable" outputs to keep (default all outputs); ``input_overrides``
    maps "instance.variable" inputs to constant values that replace their
    connections. With ``locate_events`` every declared event is located to
    ``event_tol`` seconds; without it events are only logged at grid times.

    ``progress`` is a tqdm-like bar (``update(seconds)``, ``close()``) advanced in simulated
    seconds about 200 times per run, and closed at the end.

    ``until`` is a function of an :class:`EventRecord` called for each event as it is
    logged; where it returns True the run ends at that event's communication point
    (stop_reason "event"), the instances stepped to it and nothing after it.

    Every setting and parameter is checked before anything is instantiated (ParameterError
    naming it and its range). Instance failures and terminations end the run cleanly and are
    reported in the result; Ctrl-C raises :class:`CosimInterrupted` carrying the partial
    result.
    """
    master = _Master(system, make_backend(backend, fmu_dir),
                     system.stop_time if stop_time is None else stop_time,
                     system.step if step is None else step, event_tol, locate_events, record,
                     input_overrides or {})
    master.progress, master.until = progress, until
    try:
        return master.execute()
    finally:
        if progress is not None:
            progress.close()


class _Watch(Watch):
    """A Watch bound to the instance whose output it reads (and, with a hint, to that
    instance's output holding the time of the event it located itself)."""

    def __init__(self, spec, instance, index: int, hint_index: int | None):
        super().__init__(spec)
        self.instance, self.index, self.hint_index = instance, index, hint_index


class _Stop(Exception):
    """Internal: an instance ended the run (terminated) or could not be created."""

    def __init__(self, reason: str, message: str):
        super().__init__(message)
        self.reason = reason


class _Master:
    """State of one run: instances, recorded rows, event log."""

    def __init__(self, system, backend, stop_time, step, event_tol, locate_events, record,
                 input_overrides):
        self.system, self.backend = system, backend
        self.descriptions = check_run(system, None, stop_time, step, event_tol, backend)
        self.stop_time, self.step, self.event_tol = float(stop_time), float(step), event_tol
        self.locate_events = locate_events
        self._step_states = []    # the states of the last step's start, taken into again
        self.progress = self.until = None
        self.overrides = input_overrides
        _check_overrides(input_overrides, system,
                         {name: backend.variables(d) for name, d in self.descriptions.items()})
        self.record = record
        self.instances: list = []
        self.step_order: list = []
        self.watches: list[_Watch] = []
        self.rows: list[tuple] = []
        self.events: list[EventRecord] = []
        self.columns: list[str] = []
        self.column_types: list[str] = []
        self.time = 0.0
        self.active = None
        self._select = tuple
        self._co_step = (self._gauss_seidel_step if system.algorithm == "gauss-seidel"
                         else self._jacobi_step)

    # .. run and stop ..
    def execute(self) -> CosimResult:
        with _interrupt_between_steps() as requested:
            self._interrupt_requested = requested
            return self._execute()

    def _execute(self) -> CosimResult:
        try:
            self._start()
            self._simulate()
            return self._finish("stop_time")
        except _Stop as stop:
            return self._finish(stop.reason, None if stop.reason == "event" else str(stop))
        except Terminated as stop:
            return self._finish("terminated", str(stop))
        except InstanceError as error:
            return self._finish("error", str(error))
        except KeyboardInterrupt:
            raise CosimInterrupted(self._finish("interrupted", "KeyboardInterrupt")) from None
        except Exception as error:
            raise CosimError(f"co-simulation failed: {error!r}",
                             self._finish("error", repr(error))) from error

    def _finish(self, reason: str, message: str | None = None) -> CosimResult:
        """Free everything (never raises) and package what was recorded."""
        self._free_states(self._step_states)
        self._step_states = []
        for instance in self.instances:
            instance.close()
        failed = self.active if reason not in COMPLETED else None
        return CosimResult(
            data=build_data(self.columns, self.column_types, self.rows),
            events=self.events, stop_reason=reason,
            failed_instance=failed.name if failed else None,
            failure_time=self.time if reason not in COMPLETED else None,
            failure_log=list(failed.log) if failed else [],
            failure_message=message,
            logs={i.name: i.log for i in self.instances})

    # .. set-up ..
    def _start(self) -> None:
        self._instantiate_all()
        self.step_order = [self._by_name(name) for name in self.system.ordering]
        self._select_outputs()
        self._wire_connections()
        for instance in self.instances:
            self.active = instance
            instance.setup(0.0, self.stop_time)
            self._apply_start_values(instance)
        for instance in self.instances:
            self.active = instance
            instance.enter_initialization()
        self._settle_inputs()
        for instance in self.instances:
            self.active = instance
            instance.exit_initialization()
        self._settle_inputs()
        self.active = None

    def _instantiate_all(self) -> None:
        for component in self.system.components:
            try:
                instance = self.backend.instance(self.system, component,
                                                 self.descriptions[component.name],
                                                 rollback=self.locate_events)
            except InstanceError as error:
                raise _Stop("error", str(error)) from error
            self.instances.append(instance)

    def _by_name(self, name: str):
        return next(i for i in self.instances if i.name == name)

    def _select_outputs(self) -> None:
        """Each instance reads only the outputs that are connected, watched or recorded;
        the recorded columns and the watches index into those reads."""
        tables = {i.name: i.output_table() for i in self.instances}
        all_columns = [f"{name}.{variable}" for name, table in tables.items()
                       for variable, _ in table]
        types = {f"{name}.{variable}": fmi_type for name, table in tables.items()
                 for variable, fmi_type in table}
        if self.record is None:
            recorded = all_columns
        else:
            unknown = [name for name in self.record if name not in types]
            if unknown:
                raise ValueError(f"record: {unknown} are not outputs of the system's instances")
            recorded = list(self.record)
        needed = {name: [] for name in tables}
        wanted = (recorded
                  + [c.source for c in self.system.connections if c.target not in self.overrides]
                  + [e.label for e in self.system.events]
                  + [f"{e.instance}.{e.hint}" for e in self.system.events if e.hint])
        for qualified in dict.fromkeys(wanted):
            instance, variable = split_name(qualified)
            needed[instance].append(variable)
        for instance in self.instances:
            instance.select_outputs(needed[instance.name], instance.feedthrough_outputs())
        position = {}
        for k, instance in enumerate(self.instances):
            for j, variable in enumerate(needed[instance.name]):
                position[f"{instance.name}.{variable}"] = (k, j)
        self.columns, self.column_types = recorded, [types[c] for c in recorded]
        self._recorded_at = [position[c] for c in recorded]
        self._select = _row_picker(self.instances, self._recorded_at)
        self.watches = []
        for spec in self.system.events:
            k, j = position[spec.label]
            hint = position[f"{spec.instance}.{spec.hint}"][1] if spec.hint else None
            self.watches.append(_Watch(spec, self.instances[k], j, hint))
        self._position = position

    def _apply_start_values(self, instance) -> None:
        component = self.system.component(instance.name)
        for name, value in component.parameters.items():
            instance.set_value(name, value)
        for qualified, value in self.overrides.items():
            target, variable = split_name(qualified)
            if target == instance.name:
                instance.set_value(variable, value)

    def _wire_connections(self) -> None:
        links = {instance.name: [] for instance in self.instances}
        for connection in self.system.connections:
            if connection.target in self.overrides:
                continue
            k, j = self._position[connection.source]
            links[connection.target_instance].append(
                (connection.target_variable, self.instances[k], j))
        for instance in self.instances:
            instance.connect_inputs(links[instance.name])

    def _settle_inputs(self) -> None:
        """Exchange outputs to inputs in ordering until nothing changes (feedthrough chains)."""
        for instance in self.instances:
            self.active = instance
            instance.read_outputs()
        for _ in range(len(self.instances)):
            previous = [instance.values for instance in self.instances]
            for instance in self.step_order:
                self.active = instance
                instance.pull_inputs()
                instance.read_outputs()
            if previous == [instance.values for instance in self.instances]:
                break

    # .. stepping ..
    def _simulate(self) -> None:
        steps = max(1, math.ceil(self.stop_time / self.step - 1e-9))
        time = shown = 0.0
        report_every = max(1, steps // 200)
        self._record(time)
        for k in range(1, steps + 1):
            grid_time = self.stop_time if k == steps else k * self.step
            while time < grid_time:
                logged = len(self.events)
                time = self._advance_to(time, grid_time)
                self._record(time)
                if self.until is not None and any(map(self.until, self.events[logged:])):
                    raise _Stop("event", f"the run ends at the event at t = {time!r} s")
            if self._interrupt_requested:
                raise KeyboardInterrupt
            if self.progress is not None and (k % report_every == 0 or k == steps):
                self.progress.update(time - shown)
                shown = time

    def _record(self, time: float) -> None:
        self.rows.append(self._select(time))

    def _gauss_seidel_step(self, time: float, step_size: float) -> None:
        self.time = time
        for instance in self.step_order:
            self.active = instance
            instance.pull_inputs(new_point=False)   # the exchange at this point set them
            instance.step(time, step_size)
            if not instance.holds_outputs:
                instance.read_outputs()
        self._exchange()

    def _exchange(self) -> None:
        """Exchange values at the new communication point without stepping: inputs take the
        outputs just computed and direct-feedthrough outputs follow them (only those are read
        again, and only where an input was set), so indicators and recorded values computed
        from other instances' outputs (e.g. a controller's switching surface) belong to this
        point, not to the step's start."""
        for instance in self.step_order:
            if instance.has_inputs:
                self.active = instance
                if instance.pull_inputs():
                    instance.read_feedthrough()

    def _jacobi_step(self, time: float, step_size: float) -> None:
        self.time = time
        for instance in self.step_order:
            self.active = instance
            instance.pull_inputs(new_point=False)
        for instance in self.step_order:
            self.active = instance
            instance.step(time, step_size)
        for instance in self.step_order:
            if not instance.holds_outputs:
                self.active = instance
                instance.read_outputs()
        self._exchange()

    def _watched(self) -> list:
        return [w.instance.values[w.index] for w in self.watches]

    def _advance_to(self, time: float, end: float) -> float:
        """One co-simulation step towards ``end``; returns the time reached
        (``end``, or the located event time)."""
        if not self.watches:
            self._co_step(time, end - time)
            return end
        if not self.locate_events:
            return self._step_logging_at_grid(time, end)
        snapshot = self._save_states()
        before = self._watched()
        self._co_step(time, end - time)
        after = self._watched()
        if not any(w.fired(b, a) for w, b, a in zip(self.watches, before, after)):
            return end
        return self._locate(time, end, snapshot, before, after)

    def _step_logging_at_grid(self, time: float, end: float) -> float:
        before = self._watched()
        self._co_step(time, end - time)
        bracket = Bracket(time, end, before, self._watched(), self.watches, self.event_tol)
        self.events += bracket.events(iterations=0, rollbacks=0)
        return end

    def _hints(self, before, after) -> list[float]:
        """Event times the instances of the fired watches located inside the step."""
        return [w.instance.values[w.hint_index] for w, b, a in zip(self.watches, before, after)
                if w.hint_index is not None and w.fired(b, a)]

    def _locate(self, time, end, snapshot, before, after) -> float:
        """Find the earliest event in (time, end], leave every instance just after it."""
        bracket = Bracket(time, end, before, after, self.watches, self.event_tol,
                          self._hints(before, after))
        iterations = rollbacks = 0
        at_right_end = True
        while not bracket.converged:
            trial = bracket.next_trial()
            self._restore_states(snapshot)
            self._co_step(time, trial - time)
            iterations, rollbacks = iterations + 1, rollbacks + 1
            at_right_end = bracket.update(trial, self._watched())
        if not at_right_end:
            self._restore_states(snapshot)
            self._co_step(time, bracket.b - time)
            rollbacks += 1
        self.events += bracket.events(iterations, rollbacks)
        return bracket.b

    # .. states ..
    def _save_states(self) -> list:
        """Every instance's state, each taken into the one of the step before (FMI lets a
        state be overwritten: no allocation and no free per step); freed by _finish."""
        if not self._step_states:
            self._step_states = [(instance, None) for instance in self.instances]
        for k, (instance, state) in enumerate(self._step_states):   # in place: a failure
            self.active = instance                                   # keeps the others
            self._step_states[k] = (instance, instance.get_state(state))
        return list(self._step_states)

    def _restore_states(self, snapshot) -> None:
        for instance, state in snapshot:
            self.active = instance
            instance.set_state(state)

    @staticmethod
    def _free_states(snapshot) -> None:
        for instance, state in snapshot:
            if state is not None and instance.failed_status != FATAL:
                try:
                    instance.free_state(state)
                except Exception:  # best-effort cleanup must never raise
                    pass


@contextlib.contextmanager
def _interrupt_between_steps():
    """Ctrl-C (SIGINT) during a run sets a flag the master checks at every grid point, so
    the interrupt never lands inside an instance's call (it would fail that call with
    fmi2Error); the run then ends as interrupted with everything recorded. Outside the main
    thread the default handling stays."""
    requested = []
    if threading.current_thread() is not threading.main_thread():
        yield requested
        return
    previous = signal.signal(signal.SIGINT, lambda signum, frame: requested.append(signum))
    try:
        yield requested
    finally:
        signal.signal(signal.SIGINT, previous)


def _row_picker(instances, positions):
    """A function time -> the recorded row (time first, then the recorded values)."""
    everything = [(k, j) for k, instance in enumerate(instances)
                  for j in range(len(instance.values))]
    if positions == everything:
        def whole(time):
            row = [time]
            for instance in instances:
                row += instance.values
            return tuple(row)
        return whole
    getters = [(instances[k], j) for k, j in positions]

    def pick(time):
        return (time, *[instance.values[j] for instance, j in getters])
    return pick


def _check_overrides(overrides: dict, system: System, variables: dict) -> None:
    for qualified in overrides:
        instance, variable = split_name(qualified)
        if instance not in variables:
            raise ValueError(f"input override {qualified}: unknown instance {instance!r}")
        found = variables[instance].get(variable)
        if found is None or found.causality != "input":
            raise ValueError(f"input override {qualified}: not an input of {instance!r}")
