"""Runs that fail well (issue 12): the table-driven bad-input suite.

The contract every case checks (``check_refusal``):

* ``orchestration.cli.main(argv)`` returns an int and never raises: no exception escapes it,
  argparse usage errors included (``main`` returns 2 instead of raising SystemExit), and
  neither stdout nor stderr holds a Python traceback.
* A refusal before a run returns 2 and writes exactly one line to stderr that starts with
  ``vskwalk <command>: error:`` (``vskwalk: error:`` when there is no valid command). That line
  names what is wrong: the flag as typed (``--stop-time``), the system-file field
  (``step``, ``connections[0].from``), the FMU parameter (``plant.m``, or bare ``m``), or the
  file (its path as typed). For a value out of its range the line also states the range
  in some form (a bound, "range", or a comparison); only that some such hint is left once
  the names and the bad value are taken out of the line is checked.
* Everything is checked before any simulation starts: the ``--output`` folder passed is not
  created, a regular file passed as ``--output`` is left as it was.
* Failures during a run (a biped that falls, an FMU that fails mid-run, a passive run too
  short for its reference step) are exit 3 with the results written, and are not part of
  this suite (tests/test_cli_runs.py).

Runs are kept short where the bad value is not the stop time (``--stop-time 0.02``, one-point
gait maps), so that a missing check costs a short run, not a long one. Case ids read
``<command or system>-<what is wrong>``.
"""
from __future__ import annotations

import json
import math
import os
import re
import shutil
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest

from orchestration.cli import main

REPO = Path(__file__).resolve().parents[1]
SYSTEMS_DIR = REPO / "orchestration" / "systems"
DEFAULT_REFERENCE = REPO / "controller" / "biped_default_reference.json"
NAN, INF = math.nan, math.inf


# --- the case table --------------------------------------------------------------------------
@dataclass(frozen=True)
class Case:
    """One bad input. ``argv`` may hold the placeholders of :func:`placeholders`. ``names`` is
    a tuple of groups of alternatives: the error line must mention one alternative of every
    group. ``bad``: the offending values as typed, taken out of the line before looking for a
    range hint (``range``). ``setup(tmp_path, ctx)`` writes the files the case needs."""

    id: str
    argv: tuple
    names: tuple
    range: bool = False
    bad: tuple = ()
    setup: Callable | None = None
    needs: tuple = ()            # fixtures: "fmus", "walk_system"

    @property
    def command(self) -> str | None:
        return self.argv[0] if self.argv and not self.argv[0].startswith("-") else None

    def param(self):
        return pytest.param(self, id=self.id)


def one_of(*alternatives) -> tuple:
    return tuple(alternatives)


def value_text(value) -> str:
    return value if isinstance(value, str) else repr(value)


# base command lines: short runs, everything written under tmp_path
GAIT = ("gait",)
GAIT_MAP = ("gait-map", "--n-alpha0", "1", "--n-zeta", "1", "--n-beta0", "1",
            "--froude-max", "0.3", "--no-progress", "--output", "{out}")
GAIT_SWITCH = ("gait-switch", "--monolithic", "--stop-time", "0.02", "--output", "{out}")
COSIM = ("cosim", "sslip_passive", "--stop-time", "0.02", "--fmu-dir", "{fmus}",
         "--output", "{out}")
EXPORT = ("export-ssp", "sslip_passive", "--fmu-dir", "{fmus}", "--output", "{ssp}")
WALK = ("biped-walk", "--monolithic", "--stop-time", "0.02", "--reference", "{ref}",
        "--output", "{out}")
PASSIVE = ("biped-passive", "--monolithic", "--stop-time", "0.02", "--output", "{out}")
# --fmu-dir matters without --monolithic only
GAIT_SWITCH_FMUS = tuple(a for a in GAIT_SWITCH if a != "--monolithic")
WALK_FMUS = tuple(a for a in WALK if a != "--monolithic")
BASES = {"gait": GAIT, "gait-map": GAIT_MAP, "gait-switch": GAIT_SWITCH, "cosim": COSIM,
         "export-ssp": EXPORT, "biped-walk": WALK, "biped-passive": PASSIVE}


def flag(command: str, name: str, *values: str, range: bool = False, label: str = "",
         names: tuple | None = None, needs=(), base: tuple | None = None) -> Case:
    """``command``'s short base run (or ``base``) with ``name values`` appended (argparse: the
    last one wins); the line must name the flag. A value argparse would take for an option
    ("-inf", "-1e-9") is given joined, ``--flag=-inf``, as a user has to."""
    text = " ".join(values)
    case_id = f"{command}-{name.lstrip('-')}={label or text or 'missing'}"
    base = BASES[command] if base is None else base
    needs = tuple(needs) + (("fmus",) if "{fmus}" in base else ())
    joined = len(values) == 1 and re.fullmatch(r"-[a-z].*|-\d.*e.*", values[0]) is not None
    args = (f"{name}={values[0]}",) if joined else (name, *values)
    return Case(case_id, base + args, names or (one_of(name),), range, tuple(values),
                needs=needs)


# --- 1. CLI flags ----------------------------------------------------------------------------
CLI_CASES = [
    # gait: --alpha0 in (0, 90) deg, --beta0 in (0, 180) deg, the rest > 0, --y0-guess in (0, 1]
    flag("gait", "--alpha0", "nan"),
    flag("gait", "--alpha0", "inf"),
    flag("gait", "--alpha0", "95", range=True),
    flag("gait", "--alpha0", "0", range=True),
    flag("gait", "--alpha0", "-10", range=True),
    flag("gait", "--alpha0", "seventy", label="text"),
    flag("gait", "--beta0", "190", range=True),
    flag("gait", "--beta0", "0", range=True),
    flag("gait", "--beta0", "-inf"),
    flag("gait", "--zeta", "0", range=True),
    flag("gait", "--zeta", "-0.1", range=True),
    flag("gait", "--zeta", "nan"),
    flag("gait", "--froude", "0", range=True),
    flag("gait", "--froude", "-0.2", range=True),
    flag("gait", "--froude", "nan"),
    flag("gait", "--froude", "inf"),
    flag("gait", "--y0-guess", "1.5", range=True),
    flag("gait", "--y0-guess", "0", range=True),
    flag("gait", "--y0-guess", "nan"),
    flag("gait", "--m", "-80", range=True),
    flag("gait", "--m", "nan"),
    flag("gait", "--lam1", "0", range=True),
    flag("gait", "--lam2", "inf"),
    flag("gait", "--g", "-9.81", range=True),
    flag("gait", "--bogus", "1", label="unknown-flag"),
    flag("gait", "--alpha0"),
    # gait-map: resolutions >= 1, ranges finite with MIN <= MAX, --froude-max > 0, --workers >= 1
    flag("gait-map", "--froude-max", "nan"),
    flag("gait-map", "--froude-max", "inf"),
    flag("gait-map", "--froude-max", "0", range=True),
    flag("gait-map", "--froude-max", "-1", range=True),
    flag("gait-map", "--n-alpha0", "0", range=True),
    flag("gait-map", "--n-zeta", "-1", range=True),
    flag("gait-map", "--n-beta0", "0", range=True),
    flag("gait-map", "--n-alpha0", "1.5", label="not-int"),
    flag("gait-map", "--workers", "0", range=True),
    flag("gait-map", "--workers", "-2", range=True),
    flag("gait-map", "--alpha0", "80", "60", label="min>max"),
    flag("gait-map", "--zeta", "0.4", "0.1", label="min>max"),
    flag("gait-map", "--beta0", "176", "150", label="min>max"),
    flag("gait-map", "--alpha0", "60", "95", range=True),
    flag("gait-map", "--zeta", "0", "0.4", range=True),
    flag("gait-map", "--beta0", "150", "nan"),
    flag("gait-map", "--alpha0", "60", "--no-progress", label="one-value"),
    # gait-switch: times > 0, step <= stop time, switches finite and in order, blend steps >= 1
    flag("gait-switch", "--stop-time", "0", range=True),
    flag("gait-switch", "--stop-time", "-1", range=True),
    flag("gait-switch", "--stop-time", "nan"),
    flag("gait-switch", "--stop-time", "inf"),
    flag("gait-switch", "--stop-time", "abc", label="text"),
    flag("gait-switch", "--step", "0", range=True),
    flag("gait-switch", "--step", "nan"),
    flag("gait-switch", "--step", "0.05", label="longer-than-stop-time"),
    flag("gait-switch", "--switch-x", "5", "1", label="out-of-order"),
    flag("gait-switch", "--switch-x", "nan", "2"),
    flag("gait-switch", "--switch-x", "1", "inf"),
    flag("gait-switch", "--blend-steps", "0", range=True),
    flag("gait-switch", "--blend-steps", "-3", range=True),
    flag("gait-switch", "--blend-steps", "2.5", label="not-int"),
    flag("gait-switch", "--switch-method", "foo"),
    flag("gait-switch", "--blend-curve", "cubic"),
    # cosim: --stop-time, --step, --event-tol finite and > 0, --step <= --stop-time
    flag("cosim", "--stop-time", "0", range=True),
    flag("cosim", "--stop-time", "-0.5", range=True),
    flag("cosim", "--stop-time", "nan"),
    flag("cosim", "--step", "0", range=True),
    flag("cosim", "--step", "inf"),
    flag("cosim", "--step", "0.05", label="longer-than-stop-time"),
    flag("cosim", "--event-tol", "0", range=True),
    flag("cosim", "--event-tol", "-1e-9", range=True),
    flag("cosim", "--event-tol", "nan"),
    # biped-walk / biped-passive
    flag("biped-walk", "--eps", "-1", range=True),
    flag("biped-walk", "--eps", "nan"),
    flag("biped-walk", "--eps", "inf"),
    flag("biped-walk", "--stop-time", "0", range=True),
    flag("biped-walk", "--stop-time", "nan"),
    flag("biped-walk", "--stop-time", "-1", range=True),
    flag("biped-walk", "--actuator", "hydraulic"),
    flag("biped-walk", "--reference-step", "1.5", label="not-int"),
    flag("biped-passive", "--reference-step", "-1", range=True),
    flag("biped-passive", "--stop-time", "inf"),
    flag("biped-passive", "--stop-time", "-2", range=True),
    # --reference is read by biped-walk only: biped-passive would ignore it silently
    flag("biped-passive", "--reference", "{ref}", label="walk-only-flag"),
    # (a passive run too short for its reference step is a run outcome, not a refusal:
    #  tests/test_cli_runs.py checks it ends with exit 3 and its results written)
    # files and folders given as flags
    flag("gait-switch", "--output", "{file}", label="regular-file", names=(one_of("--output"),)),
    flag("gait-map", "--output", "{file}/sub", label="parent-is-a-file",
         names=(one_of("--output"),)),
    flag("cosim", "--output", "{file}/sub", label="parent-is-a-file"),
    flag("biped-walk", "--output", "{file}", label="regular-file"),
    flag("gait-switch", "--fmu-dir", "{tmp}/no-such-dir", label="missing",
         names=(one_of("--fmu-dir", "{tmp}/no-such-dir"),), base=GAIT_SWITCH_FMUS),
    flag("cosim", "--fmu-dir", "{tmp}/no-such-dir", label="missing",
         names=(one_of("--fmu-dir", "{tmp}/no-such-dir"),)),
    flag("cosim", "--fmu-dir", "{dir}", label="no-fmus", names=(one_of("--fmu-dir", "{dir}"),)),
    flag("biped-walk", "--fmu-dir", "{dir}", label="no-fmus",
         names=(one_of("--fmu-dir", "{dir}"),), base=WALK_FMUS),
    flag("export-ssp", "--fmu-dir", "{dir}", label="no-fmus",
         names=(one_of("--fmu-dir", "{dir}"),)),
    flag("export-ssp", "--output", "{dir}", label="a-folder"),
    flag("export-ssp", "--output", "{file}/x.ssp", label="parent-is-a-file"),
    Case("export-ssp-output=missing", ("export-ssp", "sslip_passive", "--fmu-dir", "{fmus}"),
         (one_of("--output"),), needs=("fmus",)),
    Case("cosim-system=missing", ("cosim",), (one_of("system", "SYSTEM"),)),
    Case("cosim-system=unknown-name",
         ("cosim", "no_such_system", "--stop-time", "0.02", "--output", "{out}"),
         (one_of("no_such_system"),)),
    Case("cosim-system=a-folder",
         ("cosim", "{dir}", "--stop-time", "0.02", "--output", "{out}"), (one_of("{dir}"),)),
    Case("cosim-system=missing-file",
         ("cosim", "{tmp}/missing.json", "--stop-time", "0.02", "--output", "{out}"),
         (one_of("{tmp}/missing.json"),)),
    Case("export-ssp-system=unknown-name",
         ("export-ssp", "no_such_system", "--output", "{ssp}"),
         (one_of("no_such_system"),)),
    Case("build-fmus-name=unknown", ("build-fmus", "--dest", "{out}", "NoSuchFmu"),
         (one_of("NoSuchFmu"),)),
    Case("build-fmus-dest=regular-file", ("build-fmus", "--dest", "{file}", "SslipPlant"),
         (one_of("--dest", "{file}"),)),
    flag("cosim", "--step", "1e-320", range=True, label="below-a-nanosecond"),
    flag("biped-passive", "--actuator", "ideal", label="walk-only-flag"),
    flag("biped-passive", "--stop-time", "0.0005", label="below-one-step"),
    Case("biped-walk-reference-step=with-reference",
         ("biped-walk", "--monolithic", "--stop-time", "0.02", "--reference", "{ref}",
          "--reference-step", "2", "--output", "{out}"), (one_of("--reference-step"),)),
    Case("gait-switch-fmu-dir=with-monolithic",
         ("gait-switch", "--monolithic", "--stop-time", "0.02", "--fmu-dir", "{dir}",
          "--output", "{out}"), (one_of("--fmu-dir"),)),
    Case("command=unknown", ("walk-fast", "--output", "{out}"), (one_of("walk-fast"),)),
    Case("command=missing", (), (one_of("command"),)),
]


# --- 2. system files -------------------------------------------------------------------------
def shipped(name: str) -> dict:
    return json.loads((SYSTEMS_DIR / f"{name}.json").read_text())


def cosim_file(*extra) -> tuple:
    return ("cosim", "{sys}", "--stop-time", "0.02", "--fmu-dir", "{fmus}", "--output", "{out}",
            *extra)


def write_text(text: str) -> Callable:
    def setup(tmp_path, ctx):
        Path(ctx["sys"]).write_text(text)
    return setup


def mutated(base: str, mutate: Callable[[dict], object]) -> Callable:
    """Setup: ``base`` (a shipped system, or "biped_walk": the system biped-walk runs) with
    one thing changed by ``mutate(data)`` (in place)."""
    def setup(tmp_path, ctx):
        data = ctx["walk_system"]() if base == "biped_walk" else shipped(base)
        data = json.loads(json.dumps(data))
        mutate(data)
        Path(ctx["sys"]).write_text(json.dumps(data, indent=1))   # NaN, Infinity as Python does
    return setup


def system_case(case_id: str, mutate, names, range=False, bad=(), base="sslip_passive",
                argv=None) -> Case:
    needs = ("fmus", "walk_system") if base == "biped_walk" else ("fmus",)
    return Case(f"system-{case_id}", argv or cosim_file(), names, range, tuple(bad),
                mutated(base, mutate), needs)


def raw_case(case_id: str, text: str) -> Case:
    return Case(f"system-{case_id}", cosim_file(), (one_of("{sys}"),), setup=write_text(text),
                needs=("fmus",))


def setitem(path: tuple, value):
    """mutate: data[path...] = value."""
    def mutate(data):
        target = data
        for key in path[:-1]:
            target = target[key]
        target[path[-1]] = value
    return mutate


def delitem(path: tuple):
    def mutate(data):
        target = data
        for key in path[:-1]:
            target = target[key]
        del target[path[-1]]
    return mutate


def quoted(name: str) -> tuple:
    return (f"'{name}'", f'"{name}"', f"`{name}`")


def bad_fmu_file(kind: str) -> Callable:
    """Setup: sslip_passive whose plant FMU is a text file or a truncated copy of the real one
    (written under tmp_path, given by absolute path)."""
    def setup(tmp_path, ctx):
        fmu = tmp_path / f"{kind}.fmu"
        if kind == "NotAZip":
            fmu.write_text("this is not an FMU\n")
        else:
            real = (Path(ctx["fmus"]) / "SslipPlant.fmu").read_bytes()
            fmu.write_bytes(real[: len(real) // 2])
        data = shipped("sslip_passive")
        data["components"][1]["fmu"] = str(fmu)
        Path(ctx["sys"]).write_text(json.dumps(data))
    return setup


def rename_actuator(new: str):
    def mutate(data):
        data["components"][0]["name"] = new
        data["ordering"] = [new, "plant"]
        for c in data["connections"]:
            c["from"] = c["from"].replace("actuator.", new + ".")
            c["to"] = c["to"].replace("actuator.", new + ".")
    return mutate


def append(path: tuple, item):
    def mutate(data):
        target = data
        for key in path:
            target = target[key]
        target.append(item)
    return mutate


def event_field(key, value, index=0):
    return setitem(("events", index, key), value)


def stop_time_file(value):
    """sslip_passive with the file's stop_time set (the flag --stop-time 0.02 still given,
    so a missing check costs a short run)."""
    return setitem(("stop_time",), value)


SYSTEM_CASES = [
    raw_case("not-json", '{"name": "sslip_passive", "components": [\n'),
    raw_case("empty-file", ""),
    raw_case("json-list", "[1, 2, 3]\n"),
    raw_case("json-string", '"sslip_passive"\n'),
    system_case("name=missing", delitem(("name",)), (quoted("name"),)),
    system_case("name=number", setitem(("name",), 42), (quoted("name") + ("name",),)),
    system_case("components=missing", delitem(("components",)), (one_of("components"),)),
    system_case("components=object", setitem(("components",), {"plant": "SslipPlant.fmu"}),
                (one_of("components"),)),
    system_case("components=empty", setitem(("components",), []), (one_of("components"),)),
    system_case("components[0]=string", setitem(("components", 0), "KneeActuator.fmu"),
                (one_of("components[0]", "components"),)),
    system_case("components[0].fmu=missing", delitem(("components", 0, "fmu")),
                (one_of("components[0].fmu", "actuator.fmu", *quoted("fmu")),)),
    system_case("components[1].name=missing", delitem(("components", 1, "name")),
                (one_of("components[1].name", *quoted("name")),)),
    system_case("fmu=unknown-file", setitem(("components", 1, "fmu"), "NoSuchPlant.fmu"),
                (one_of("NoSuchPlant.fmu"),)),
    Case("system-fmu=not-a-zip", cosim_file(), (one_of("NotAZip.fmu"),),
         setup=bad_fmu_file("NotAZip"), needs=("fmus",)),
    Case("system-fmu=truncated", cosim_file(), (one_of("Truncated.fmu"),),
         setup=bad_fmu_file("Truncated"), needs=("fmus",)),
    system_case("instance-name=duplicate", setitem(("components", 0, "name"), "plant"),
                (one_of(*quoted("plant"), "components[0].name", "components[1].name"),)),
    system_case("instance-name=with-dot", rename_actuator("knee.actuator"),
                (one_of("knee.actuator"),)),
    system_case("instance-name=empty", rename_actuator(""),
                (one_of("components[0].name", "''", '""'),)),
    system_case("ordering=missing-an-instance", setitem(("ordering",), ["plant"]),
                (one_of("ordering"),)),
    system_case("ordering=unknown-instance", setitem(("ordering",), ["actuator", "plant", "ghost"]),
                (one_of("ordering"),)),
    system_case("algorithm=unknown", setitem(("algorithm",), "runge-kutta"),
                (one_of("algorithm"),)),
    system_case("step=nan", setitem(("step",), NAN), (one_of("step"),)),
    system_case("step=0", setitem(("step",), 0.0), (one_of("step"),), True, ("0.0", "0")),
    system_case("step=negative", setitem(("step",), -0.001), (one_of("step"),), True,
                ("-0.001",)),
    system_case("step=string", setitem(("step",), "fast"), (one_of("step"),)),
    system_case("step=inf", setitem(("step",), INF), (one_of("step"),)),
    system_case("step=longer-than-stop_time",
                lambda d: d.update(step=0.5, stop_time=0.1), (one_of("step"),)),
    system_case("stop_time=nan", stop_time_file(NAN), (one_of("stop_time"),)),
    system_case("stop_time=inf", stop_time_file(INF), (one_of("stop_time"),)),
    system_case("stop_time=negative", stop_time_file(-1.0), (one_of("stop_time"),), True,
                ("-1.0", "-1")),
    system_case("stop_time=string", stop_time_file("long"), (one_of("stop_time"),)),
    system_case("connections=object", setitem(("connections",), {"from": "a.b", "to": "c.d"}),
                (one_of("connections"),)),
    system_case("connection-from=unknown-instance",
                setitem(("connections", 0, "from"), "ghost.zeta_left"),
                (one_of("ghost.zeta_left", "ghost", "connections[0].from", "connections[0]"),)),
    system_case("connection-from=unknown-variable",
                setitem(("connections", 0, "from"), "actuator.no_such_output"),
                (one_of("actuator.no_such_output", "no_such_output"),)),
    system_case("connection=output-to-output", setitem(("connections", 0, "to"), "plant.x"),
                (one_of("plant.x", "connections[0].to", "connections[0]"),)),
    system_case("connection=type-mismatch", setitem(("connections", 2, "from"), "plant.phase"),
                (one_of("plant.phase", "actuator.beta_left", "connections[2]"),)),
    system_case("connection=two-into-one-input",
                append(("connections",), {"from": "plant.beta_right", "to": "actuator.beta_left"}),
                (one_of("actuator.beta_left"),)),
    system_case("connection-from=no-dot", setitem(("connections", 0, "from"), "actuatorzeta_left"),
                (one_of("actuatorzeta_left", "connections[0].from"),)),
    system_case("connection-to=missing", delitem(("connections", 0, "to")),
                (one_of("connections[0].to", "connections[0]", *quoted("to")),)),
    system_case("event-variable=unknown", event_field("variable", "ev_nothing"),
                (one_of("ev_nothing"),)),
    system_case("event-instance=unknown", event_field("instance", "ghost"),
                (one_of("ghost", "events[0].instance"),)),
    system_case("event-direction=2", event_field("direction", 2),
                (one_of("direction", "events[0].direction"),), True, ("2",)),
    system_case("event-direction=up", event_field("direction", "up"),
                (one_of("direction", "events[0].direction"),)),
    system_case("event-direction=true", event_field("direction", True),
                (one_of("direction", "events[0].direction"),)),
    system_case("event-kind=unknown", event_field("kind", "edge"),
                (one_of("kind", "events[0].kind"),)),
    system_case("event-hint=a-parameter", event_field("hint", "m"),
                (one_of("hint", "events[0].hint"),)),
    system_case("event-hint=unknown", event_field("hint", "no_such_time"),
                (one_of("no_such_time"),)),
    system_case("event-indicator=integer", event_field("variable", "steps"),
                (one_of("plant.steps", "steps", "events[0]"),)),
    system_case("parameters=list", setitem(("components", 1, "parameters"), [80.0, 0.5]),
                (one_of("components[1].parameters", "plant", "parameters"),)),
    system_case("parameter=unknown-name", setitem(("components", 1, "parameters", "mass"), 80.0),
                (one_of("plant.mass", "mass"),)),
    system_case("parameter=an-output", setitem(("components", 1, "parameters", "x"), 1.0),
                (one_of("plant.x", "components[1].parameters.x"),)),
    system_case("parameter-real=string", setitem(("components", 1, "parameters", "m"), "eighty"),
                (one_of("plant.m", "components[1].parameters.m", "m"),)),
    system_case("parameter-real=list", setitem(("components", 1, "parameters", "m"), [80.0]),
                (one_of("plant.m", "components[1].parameters.m", "m"),)),
    system_case("parameter-real=null", setitem(("components", 1, "parameters", "m"), None),
                (one_of("plant.m", "components[1].parameters.m", "m"),)),
    system_case("parameter-boolean=2",
                setitem(("components", 0, "parameters", "enabled"), 2),
                (one_of("controller.enabled", "components[0].parameters.enabled", "enabled"),),
                base="sslip_gait_switch"),
    system_case("parameter-boolean=string",
                setitem(("components", 0, "parameters", "enabled"), "yes"),
                (one_of("controller.enabled", "components[0].parameters.enabled", "enabled"),),
                base="sslip_gait_switch"),
    system_case("parameter-integer=1.5", setitem(("components", 0, "parameters", "mode"), 1.5),
                (one_of("actuator.mode", "components[0].parameters.mode", "mode"),)),
    system_case("parameter-integer=string",
                setitem(("components", 0, "parameters", "n_switches"), "two"),
                (one_of("controller.n_switches", "components[0].parameters.n_switches",
                        "n_switches"),), base="sslip_gait_switch"),
    # misspelt fields inside entries are refused, not ignored (defaults would run silently)
    system_case("component-field=misspelt", setitem(("components", 1, "parameter"), {}),
                (one_of("components[1].parameter"),)),
    system_case("connection-field=unknown", setitem(("connections", 0, "gain"), 2),
                (one_of("connections[0].gain"),)),
    system_case("event-field=misspelt", setitem(("events", 0, "dir"), -1),
                (one_of("events[0].dir"),)),
    system_case("description=number", setitem(("description",), 5), (quoted("description"),)),
    # integers beyond any float
    system_case("step=huge-int", setitem(("step",), 10 ** 400), (quoted("step"),)),
    system_case("parameter=huge-int", setitem(("components", 1, "parameters", "m"), 10 ** 400),
                (one_of("plant.m", "m"),)),
]


# --- 3. FMU parameters through system files --------------------------------------------------
INSTANCE_INDEX = {
    "sslip_passive": {"actuator": 0, "plant": 1},
    "sslip_gait_switch": {"controller": 0, "actuator": 1, "plant": 2},
    "biped_drop": {"actuator": 0, "plant": 1},
    "biped_walk": {"controller": 0, "actuator": 1, "plant": 2},   # as biped-walk writes it
}


def fmu_param(base: str, instance: str, name: str, value, range=False, also=(),
              extra: dict | None = None, label: str = "", names_extra=()) -> Case:
    """``base`` with ``instance.name = value`` (and the ``extra`` parameters of the same
    instance); the line must name the parameter (qualified or bare)."""
    k = INSTANCE_INDEX[base][instance]

    def mutate(data):
        data["components"][k]["parameters"].update({name: value, **(extra or {})})
    names = (one_of(f"{instance}.{name}", f"components[{k}].parameters.{name}", name,
                    *names_extra),)
    names += tuple(one_of(f"{instance}.{a}", f"components[{k}].parameters.{a}", a) for a in also)
    case_id = f"{base}-{instance}.{name}={label or value_text(value)}"
    bad = (value_text(value),) if not isinstance(value, str) else (value,)
    if isinstance(value, float):
        bad += (f"{value:g}",)
    case = system_case(case_id, mutate, names, range, bad, base=base)
    return Case(case_id, case.argv, case.names, case.range, case.bad, case.setup, case.needs)

SP, GS, BD, BW = "sslip_passive", "sslip_gait_switch", "biped_drop", "biped_walk"
FMU_PARAMETER_CASES = [
    # SslipPlant: m, lam1, lam2, g > 0; beta0 in (0, pi); y0 in (0, L0]; alpha0 in (0, pi/2)
    fmu_param(SP, "plant", "m", NAN),
    fmu_param(SP, "plant", "m", -80.0, range=True),
    fmu_param(SP, "plant", "m", INF),
    fmu_param(SP, "plant", "lam1", 0.0, range=True),
    fmu_param(SP, "plant", "lam2", -0.5, range=True),
    fmu_param(SP, "plant", "beta0", 4.0, range=True),
    fmu_param(SP, "plant", "g", 0.0, range=True),
    fmu_param(SP, "plant", "y0", 2.0, range=True, label="above-L0"),
    fmu_param(SP, "plant", "y0", -0.1, range=True),
    fmu_param(SP, "plant", "vx0", NAN),
    fmu_param(SP, "plant", "alpha0_init", 2.0, range=True, label="115deg"),
    fmu_param(SP, "plant", "alpha0_init", 0.0, range=True),
    fmu_param(SP, "plant", "rtol", 0.0, range=True),
    fmu_param(SP, "plant", "atol", -1e-12, range=True),
    fmu_param(SP, "plant", "stance_leg0", 2, range=True),
    fmu_param(SP, "plant", "beta_fall", 3.0, range=True, label="above-beta0"),
    # KneeActuator: 0 <= zeta_min <= zeta_max finite, tau >= 0, mode in {0, 1}, vsa_* (docs/fmus.md)
    fmu_param(SP, "actuator", "zeta_min", 2000.0, range=True, also=(), label="above-zeta_max"),
    fmu_param(SP, "actuator", "zeta_min", -1.0, range=True),
    fmu_param(SP, "actuator", "zeta_max", INF),
    fmu_param(SP, "actuator", "zeta0", NAN),
    fmu_param(SP, "actuator", "tau", -1.0, range=True),
    fmu_param(SP, "actuator", "mode", 2, range=True),
    fmu_param(SP, "actuator", "vsa_p_min", 0.08, range=True, extra={"mode": 1},
              label="above-p_max"),
    fmu_param(SP, "actuator", "vsa_substep", 0.01, range=True, extra={"mode": 1}),
    fmu_param(SP, "actuator", "vsa_eta1", 1.5, range=True, extra={"mode": 1}),
    fmu_param(SP, "actuator", "vsa_K0", -200.0, range=True, extra={"mode": 1}),
    # StiffnessController
    fmu_param(GS, "controller", "switch_x1", 6.0, also=(), label="after-switch_x2"),
    fmu_param(GS, "controller", "switch_x2", NAN),
    # no natural gait exists at (65 deg, zeta 3, 170 deg): found out in well under a second
    fmu_param(GS, "controller", "gait2_zeta", 3.0, also=(), label="no-such-gait",
              names_extra=("gait2",)),
    fmu_param(GS, "controller", "gait1_alpha0", NAN),
    fmu_param(GS, "controller", "gait2_alpha0", 2.0, range=True, label="115deg"),
    fmu_param(GS, "controller", "gait1_zeta", 0.0, range=True),
    fmu_param(GS, "controller", "n_switches", 3, range=True),
    fmu_param(GS, "controller", "blend_steps", 0, range=True),
    fmu_param(GS, "controller", "switch_method", 2, range=True),
    fmu_param(GS, "controller", "eps", -0.1, range=True),
    fmu_param(GS, "controller", "m", -80.0, range=True),
    fmu_param(GS, "controller", "zeta_min", 500.0, range=True, label="above-zeta0"),
    fmu_param(GS, "controller", "mu", NAN),
    # BipedPlant
    fmu_param(BD, "plant", "m_lower", -1.0, range=True),
    fmu_param(BD, "plant", "lam1", NAN),
    fmu_param(BD, "plant", "g", 0.0, range=True),
    fmu_param(BD, "plant", "upper_hip_fraction", 1.0, range=True),
    fmu_param(BD, "plant", "contact_mu", -0.5, range=True),
    fmu_param(BD, "plant", "contact_k", INF),
    fmu_param(BD, "plant", "V_max", 0.0, range=True),
    fmu_param(BD, "plant", "rtol", 0.0, range=True),
    fmu_param(BD, "plant", "feet_apart", NAN),
    fmu_param(BD, "plant", "drop", -0.1, range=True, label="below-ground"),
    fmu_param(BD, "plant", "state0", "[1, 2, 3]", label="too-short"),
    fmu_param(BD, "plant", "state0", "standing", label="not-json"),
    fmu_param(BD, "actuator", "zeta_max", -5.0, range=True),
    # BipedController (the system biped-walk runs)
    fmu_param(BW, "controller", "hip_in_ds", 2, range=True),
    fmu_param(BW, "controller", "kp_hip", -1.0, range=True),
    fmu_param(BW, "controller", "kd_hip", NAN),
    fmu_param(BW, "controller", "eps", -0.1, range=True),
    fmu_param(BW, "controller", "mu", NAN),
    fmu_param(BW, "controller", "zeta0", -5.0, range=True),
    fmu_param(BW, "controller", "start_alpha_lo", NAN),
    fmu_param(BW, "controller", "reference", "not json", label="not-json"),
    fmu_param(BW, "controller", "reference", "{}", label="missing-keys"),
    fmu_param(BW, "controller", "stiffness_control", 2, range=True),
]


# --- 4. reference files ----------------------------------------------------------------------
def reference_file(change: Callable[[dict], object] | str) -> Callable:
    """Setup: {reffile} holds the default reference changed by ``change(record)`` (in place),
    or the text ``change``."""
    def setup(tmp_path, ctx):
        path = Path(ctx["reffile"])
        if isinstance(change, str):
            path.write_text(change)
            return
        record = json.loads(DEFAULT_REFERENCE.read_text())
        change(record)
        path.write_text(json.dumps(record))
    return setup


WALK_WITH = ("biped-walk", "--reference", "{reffile}", "--monolithic", "--stop-time", "0.02",
             "--output", "{out}")


def ref_case(case_id: str, change, key: str | None = None, argv=WALK_WITH,
             range=False, bad=()) -> Case:
    names = (one_of("--reference", "{reffile}"),) + ((one_of(key),) if key else ())
    return Case(f"reference-{case_id}", argv, names, range, tuple(bad),
                None if change is None else reference_file(change))


def set_key(key, value):
    return lambda record: record.__setitem__(key, value)


def drop_key(key):
    return lambda record: record.pop(key) and None


REFERENCE_CASES = [
    ref_case("missing-file", None),
    Case("reference-a-folder", WALK_WITH[:2] + ("{dir}",) + WALK_WITH[3:],
         (one_of("--reference", "{dir}"),)),
    ref_case("empty-file", ""),
    ref_case("malformed-json", '{"y_coef": [0.97, '),
    ref_case("json-list", "[0.97, 0.01, 0.02]"),
    ref_case("json-string", '"biped"'),
    ref_case("nan-coefficient", lambda r: r["y_coef"].__setitem__(3, NAN), "y_coef"),
    ref_case("inf-coefficient", lambda r: r["v_coef"].__setitem__(0, INF), "v_coef"),
    ref_case("string-coefficient", lambda r: r["y_coef"].__setitem__(1, "a"), "y_coef"),
    ref_case("missing-step_length", drop_key("step_length"), "step_length"),
    ref_case("missing-y_coef", drop_key("y_coef"), "y_coef"),
    ref_case("coefficients-unequal-length", lambda r: r["v_coef"].extend([0.0, 0.0]), None),
    ref_case("empty-coefficients", lambda r: r.update(y_coef=[], v_coef=[]), "y_coef"),
    ref_case("step_length=0", set_key("step_length", 0.0), "step_length", range=True,
             bad=("0.0", "0")),
    ref_case("step_length=negative", set_key("step_length", -0.5), "step_length", range=True,
             bad=("-0.5",)),
    ref_case("step_length=nan", set_key("step_length", NAN), "step_length"),
    ref_case("alpha0=negative", set_key("alpha0", -0.3), "alpha0", range=True, bad=("-0.3",)),
    ref_case("L0=0", set_key("L0", 0.0), "L0", range=True, bad=("0.0", "0")),
    ref_case("clamp_phase=list", set_key("clamp_phase", [1]), "clamp_phase"),
    ref_case("clamp_phase=string", set_key("clamp_phase", "yes"), "clamp_phase"),
    ref_case("coefficient=huge-int", lambda r: r["y_coef"].__setitem__(0, 10 ** 400), "y_coef"),
]


# --- fixtures and the check ------------------------------------------------------------------
@pytest.fixture(scope="module")
def fmus():
    """The cached build of the current sources' FMUs (built only if they changed)."""
    from fmus.build import cached_fmus
    return cached_fmus()


@pytest.fixture(scope="module")
def walk_system(tmp_path_factory):
    """The system file biped-walk co-simulates (ideal knee actuators), as biped-walk writes it
    in its output folder: a short monolithic walk on the shipped default reference."""
    out = tmp_path_factory.mktemp("walk") / "out"
    code = main(["biped-walk", "--monolithic", "--stop-time", "0.01", "--actuator", "ideal",
                 "--reference", str(DEFAULT_REFERENCE), "--output", str(out)])
    assert code == 0, "a valid short biped-walk must run"
    data = json.loads((out / "system.json").read_text())
    assert [c["name"] for c in data["components"]] == ["controller", "actuator", "plant"]
    return data


def placeholders(tmp_path: Path) -> dict:
    return {"tmp": tmp_path, "out": tmp_path / "out", "file": tmp_path / "a_file.txt",
            "dir": tmp_path / "empty_dir", "ref": tmp_path / "reference.json",
            "reffile": tmp_path / "bad_reference.json", "sys": tmp_path / "system.json",
            "ssp": tmp_path / "x.ssp"}


def expand(text: str, values: dict) -> str:
    return re.sub(r"\{(\w+)\}", lambda m: str(values[m.group(1)]) if m.group(1) in values
                  else m.group(0), text)


def mentions(line: str, token: str) -> bool:
    """``token`` appears in ``line`` as a whole name (not inside a longer identifier or flag:
    "step" is not found in "step_length", "--step" or "steps")."""
    return re.search(r"(?<![\w-])" + re.escape(token) + r"(?![\w-])", line) is not None


RANGE_HINT = re.compile(r"\d|range|[<>≤≥]|positive|negative|between|at least|at most|one of"
                        r"|true or false", re.IGNORECASE)


def has_range_hint(line: str, remove) -> bool:
    """Whether a range hint is left once the names and bad values (each as a whole name, so
    that removing the parameter "g" leaves "range" intact) are taken out of ``line``."""
    for text in sorted(remove, key=len, reverse=True):
        if text:
            line = re.sub(r"(?<![\w-])" + re.escape(text) + r"(?![\w-])", " ", line)
    return RANGE_HINT.search(line) is not None


def check_refusal(case: Case, tmp_path: Path, capsys, values: dict, rc: int = 2):
    """Run ``case`` through main and check the contract of the module docstring."""
    argv = [expand(a, values) for a in case.argv]
    file_before = values["file"].read_text()
    try:
        code = main(argv)
    except SystemExit as exc:
        out, err = capsys.readouterr()
        pytest.fail(f"main raised SystemExit({exc.code!r}) instead of returning\n"
                    f"stderr: {err.strip()}")
    except Exception as exc:  # noqa: BLE001 - the contract: nothing escapes main
        out, err = capsys.readouterr()
        pytest.fail(f"{type(exc).__name__} escaped main: {exc}\nstderr: {err.strip()[-2000:]}")
    out, err = capsys.readouterr()
    assert "Traceback" not in out and "Traceback" not in err, f"traceback printed:\n{err}{out}"
    assert code == rc, (f"exit code {code}, expected {rc}\nstderr: {err.strip()[-1500:]}\n"
                        f"stdout: {out.strip()[-800:]}")
    prefix = f"vskwalk {case.command}: error:" if case.command in COMMANDS else "vskwalk: error:"
    lines = [line for line in err.splitlines() if line.startswith(prefix)]
    assert len(lines) == 1, f"expected one line starting {prefix!r} on stderr, got:\n{err}"
    line = lines[0]
    groups = [tuple(expand(t, values) for t in group) for group in case.names]
    for group in groups:
        assert any(mentions(line, t) for t in group), \
            f"the error does not name any of {list(group)}:\n{line}"
    if case.range:
        removable = [prefix, str(tmp_path), *(t for g in groups for t in g), *case.bad]
        assert has_range_hint(line, removable), f"the error states no valid range:\n{line}"
    # checked before anything ran: nothing written
    for written in ("out", "ssp"):
        assert not values[written].exists(), f"{values[written]} was created before the refusal"
    assert values["file"].read_text() == file_before, f"{values['file']} was changed"
    assert not any(values["dir"].iterdir()), f"{values['dir']} was written into"
    return line


COMMANDS = ("gait", "gait-map", "build-fmus", "cosim", "export-ssp", "gait-switch",
            "biped-passive", "biped-walk")


def prepare(case: Case, tmp_path: Path, request) -> dict:
    values = placeholders(tmp_path)
    values["file"].write_text("not a folder\n")
    values["dir"].mkdir()
    shutil.copy(DEFAULT_REFERENCE, values["ref"])
    ctx = dict(values)
    if "fmus" in case.needs:
        values["fmus"] = ctx["fmus"] = request.getfixturevalue("fmus")
    if "walk_system" in case.needs:
        ctx["walk_system"] = lambda: request.getfixturevalue("walk_system")
    if case.setup is not None:
        case.setup(tmp_path, ctx)
    return values


@pytest.fixture(autouse=True)
def _in_tmp(tmp_path, monkeypatch):
    """Nothing a case does lands in the working tree (default output folders are relative)."""
    monkeypatch.chdir(tmp_path)


@pytest.mark.parametrize("case", [c.param() for c in CLI_CASES])
def test_cli_flag_is_refused(case, tmp_path, capsys, request):
    check_refusal(case, tmp_path, capsys, prepare(case, tmp_path, request))


@pytest.mark.parametrize("case", [c.param() for c in SYSTEM_CASES])
def test_system_file_is_refused(case, tmp_path, capsys, request):
    check_refusal(case, tmp_path, capsys, prepare(case, tmp_path, request))


@pytest.mark.parametrize("case", [c.param() for c in FMU_PARAMETER_CASES])
def test_fmu_parameter_is_refused(case, tmp_path, capsys, request):
    check_refusal(case, tmp_path, capsys, prepare(case, tmp_path, request))


@pytest.mark.parametrize("case", [c.param() for c in REFERENCE_CASES])
def test_reference_file_is_refused(case, tmp_path, capsys, request):
    check_refusal(case, tmp_path, capsys, prepare(case, tmp_path, request))


def test_the_tables_are_well_formed():
    cases = CLI_CASES + SYSTEM_CASES + FMU_PARAMETER_CASES + REFERENCE_CASES
    ids = [c.id for c in cases]
    assert len(ids) == len(set(ids)), sorted({i for i in ids if ids.count(i) > 1})
    assert len(cases) >= 130
    for case in cases:
        assert case.command is None or case.command in COMMANDS or case.id.startswith("command=")
        assert all(group for group in case.names), case.id


# --- 5. the real console script ----------------------------------------------------------------
def console_script() -> list[str]:
    script = shutil.which("vskwalk")
    return [script] if script else [sys.executable, "-m", "orchestration.cli"]


SUBPROCESS_CASES = [
    pytest.param(("gait", "--alpha0", "95"), "gait", ("--alpha0",),
                 id="subprocess-gait-alpha0=95"),
    pytest.param(("cosim", "{sys}", "--stop-time", "0.02", "--output", "{out}"), "cosim",
                 ("step",), id="subprocess-cosim-system-step=nan"),
    pytest.param(("biped-walk", "--reference", "{tmp}/missing.json", "--monolithic",
                  "--stop-time", "0.02", "--output", "{out}"), "biped-walk",
                 ("--reference", "{tmp}/missing.json"),
                 id="subprocess-biped-walk-reference=missing"),
    pytest.param(("cosim", "{sys_m}", "--stop-time", "0.02", "--fmu-dir", "{fmus}",
                  "--output", "{out}"), "cosim", ("plant.m", "m"),
                 id="subprocess-cosim-plant.m=-80"),
]


@pytest.mark.parametrize("argv, command, names", SUBPROCESS_CASES)
def test_console_script_refuses_with_one_line(argv, command, names, tmp_path, fmus):
    """The installed entry point (run_and_exit): the real exit status, and stderr is the one
    error line (no traceback, no usage text, no FMU log)."""
    values = placeholders(tmp_path)
    values["fmus"] = fmus
    data = shipped("sslip_passive")
    data["step"] = NAN
    values["sys"].write_text(json.dumps(data))
    data = shipped("sslip_passive")
    data["components"][1]["parameters"]["m"] = -80.0
    values["sys_m"] = tmp_path / "system_m.json"
    values["sys_m"].write_text(json.dumps(data))
    env = {**os.environ, "VSKWALK_FMU_NUMBA": "0"}
    proc = subprocess.run(console_script() + [expand(a, values) for a in argv], cwd=tmp_path,
                          capture_output=True, text=True, timeout=120, env=env, check=False)
    assert "Traceback" not in proc.stderr + proc.stdout, proc.stderr
    assert proc.returncode == 2, f"exit status {proc.returncode}\n{proc.stderr}{proc.stdout}"
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, f"stderr is not one line:\n{proc.stderr}"
    assert lines[0].startswith(f"vskwalk {command}: error:"), lines[0]
    assert any(mentions(lines[0], expand(n, values)) for n in names), lines[0]
    assert not values["out"].exists()
