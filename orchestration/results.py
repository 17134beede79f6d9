"""Co-simulation results: the recorded trajectory, the event log, CSV output.

``results.csv`` has ``time`` first, then one ``<instance>.<variable>`` column
per recorded output; ``events.csv`` has the header
``time,instance,indicator,direction,iterations,rollbacks``.
"""
from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .outputs import atomic_file

EVENT_COLUMNS = ("time", "instance", "indicator", "direction", "iterations", "rollbacks")
#: the stop reasons of a run that ended as asked: at its stop time, or at an event its
#: ``until`` chose
COMPLETED = ("stop_time", "event")


@dataclass
class EventRecord:
    """One located event.

    ``time`` is the communication point recorded for it (values there are right
    limits); ``direction`` is +1 rising, -1 falling, 0 a discrete change;
    ``iterations`` counts the trial steps of the search and ``rollbacks`` the
    times every FMU was restored for it.
    """

    time: float
    instance: str
    indicator: str
    direction: int
    iterations: int
    rollbacks: int

    def as_row(self) -> tuple:
        return (repr(self.time), self.instance, self.indicator, self.direction,
                self.iterations, self.rollbacks)


@dataclass
class CosimResult:
    """What a run produced, complete or not.

    ``data`` is a numpy structured array (``time`` first); ``stop_reason`` is one
    of "stop_time", "event" (the event the run's ``until`` chose), "terminated", "error",
    "interrupted"; for the last three
    ``failed_instance``/``failure_time``/``failure_log`` say who stopped, when
    (the communication point the failing call started from) and what that
    instance logged. ``logs`` holds every instance's log lines.
    """

    data: np.ndarray
    events: list[EventRecord] = field(default_factory=list)
    stop_reason: str = "stop_time"
    failed_instance: str | None = None
    failure_time: float | None = None
    failure_log: list[str] = field(default_factory=list)
    failure_message: str | None = None
    logs: dict[str, list[str]] = field(default_factory=dict)

    @property
    def completed(self) -> bool:
        return self.stop_reason in COMPLETED

    def stop_description(self) -> str:
        """How the run ended, for people: when, and for a failure who and why (the
        instance's own last log line)."""
        end = float(self.data["time"][-1]) if len(self.data) else 0.0
        if self.stop_reason == "stop_time":
            return f"completed at t = {end:.9g} s"
        if self.stop_reason == "event":
            return f"ended at the chosen event at t = {end:.9g} s"
        if self.stop_reason == "interrupted":
            return f"interrupted at t = {end:.9g} s (Ctrl-C); everything recorded is written"
        when = end if self.failure_time is None else self.failure_time
        who = self.failed_instance or "the master"
        said = next((line.split(": ", 1)[-1] for line in reversed(self.failure_log)
                     if line.strip()), "")   # the message, without "[STATUS] category: "
        verb = "ended the run" if self.stop_reason == "terminated" else "failed"
        reason = said or self.failure_message or self.stop_reason
        return f"{who} {verb} at t = {when:.9g} s: {reason}"

    def __getitem__(self, name: str) -> np.ndarray:
        """A recorded column, e.g. ``result["plant.x"]``."""
        return self.data[name]


def build_data(names: list[str], types: list[str], rows: list[tuple]) -> np.ndarray:
    """Structured array from row tuples; ``types`` are FMI type names per column."""
    dtype = [("time", np.float64)] + [(n, _numpy_type(t)) for n, t in zip(names, types)]
    return np.array(rows, dtype=dtype)


def _numpy_type(fmi_type: str):
    return {"Real": np.float64, "Integer": np.int32, "Enumeration": np.int32,
            "Boolean": np.bool_}[fmi_type]


def write_results_csv(result: CosimResult, path) -> Path:
    """Write the trajectory: header ``time,<instance>.<variable>,...``, full precision."""
    path = Path(path)
    data = result.data
    formats = ["%.17g" if data.dtype[n].kind == "f" else "%d" for n in data.dtype.names]
    with atomic_file(path) as stream:
        np.savetxt(stream, data, fmt=formats, delimiter=",", header=",".join(data.dtype.names),
                   comments="")
    return path


def write_events_csv(result: CosimResult, path) -> Path:
    """Write the event log with the header ``time,instance,indicator,direction,iterations,rollbacks``."""
    path = Path(path)
    with atomic_file(path, newline="") as stream:
        writer = csv.writer(stream, lineterminator="\n")
        writer.writerow(EVENT_COLUMNS)
        writer.writerows(event.as_row() for event in result.events)
    return path


def write_outputs(result: CosimResult, out_dir) -> tuple[Path, Path]:
    """Write ``results.csv`` and ``events.csv`` into ``out_dir`` (created if needed), each
    file atomically (orchestration.outputs)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    return (write_results_csv(result, out_dir / "results.csv"),
            write_events_csv(result, out_dir / "events.csv"))
