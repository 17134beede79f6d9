"""The master at the speed of the physics: every floor of the issue, printed in one run.

For each scenario (passive S-SLIP 10 s, gait switch 12.5 s, biped walk 20 s on vsaUT-II
knees from a passive reference), all on the 1 ms grid with events located:

* simulated time / wall time of the compiled floor (orchestration/compiled.py for the
  S-SLIP, orchestration/compiled_biped.py for the biped: its kernels on the grid), of the
  master in-process (the monolithic run) and of the co-simulation (the FMUs,
  kernels compiled inside them as the CLI runs them), and co-simulation / monolithic;
* per FMU and step: a bare fmpy loop over the same FMUs making the master's FMI calls in
  the master's order (the states, the Gauss-Seidel step, the exchange with its
  feedthrough reads: :func:`bare_fmpy_loop`) without the master's own work (its
  bookkeeping, event detection and location, recording), calling the library's functions
  as the master does (also printed: through fmpy's FMU2Slave methods, which convert the
  arguments and check the status in Python), and the master above it (co-simulation wall
  time minus the bare loop's, per FMU and step);
* event-location iterations per event (median, max) from the event log.

Warm caches: FMUs built (fmus.build.cached_fmus), kernels compiled, before any timing; each
wall time is the best of five, the five measures of a scenario run in turn (interleaved),
so that a slow spell of the shared machine hits them alike.
Run: python benchmarks/bench_master.py [--quick]   (--quick: a tenth of each run)
"""
import array
import ctypes
import json
import os
import sys
import time

os.environ.setdefault("VSKWALK_FMU_NUMBA", "1")   # as the CLI runs the FMUs

import numpy as np  # noqa: E402

from _common import timed  # noqa: E402  (puts the project on sys.path)

from fmus.build import cached_fmus  # noqa: E402
from orchestration import biped_walk as bw  # noqa: E402
from orchestration import compiled  # noqa: E402
from orchestration.compiled_biped import run_compiled_biped  # noqa: E402
from orchestration import gait_switch as gs  # noqa: E402
from orchestration.cli import SYSTEMS_DIR  # noqa: E402
from orchestration.master import run  # noqa: E402
from orchestration.system import load_system  # noqa: E402

QUICK = "--quick" in sys.argv
SCALE = 0.1 if QUICK else 1.0


def bare_fmpy_loop(system, fmu_dir, stop_time: float, wrapped: bool = False) -> float:
    """Wall seconds of the FMI calls the master makes for ``system``'s FMUs, in its order,
    without its own work (module docstring): per step every state taken into the one of
    the step before; Gauss-Seidel in ``system.ordering``: the inputs whose sources changed
    set, fmi2DoStep, every output read (except where the FMU holds its outputs over the
    step); then the exchange at the new point: each FMU's changed inputs set and its
    direct-feedthrough outputs read again. The functions are called as the master calls
    them (orchestration.fmi.unconverted_functions: ctypes objects built once, no argument
    conversion); ``wrapped``: through fmpy's FMU2Slave methods instead (each converts its
    arguments and checks the status in Python)."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave, fmi2FMUstate
    from orchestration.fmi import CTYPES, holds_outputs, unconverted_functions
    number, count = (float, int) if wrapped else (ctypes.c_double, ctypes.c_size_t)
    fmus, readers, feedthrough_readers, holding, slots = {}, {}, {}, {}, {}
    for component in system.components:
        path = str(system.fmu_path(component, fmu_dir))
        md = read_model_description(path)
        folder = extract(path)
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=folder,
                        modelIdentifier=md.coSimulation.modelIdentifier,
                        instanceName=component.name)
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        functions = None if wrapped else unconverted_functions(fmu, [
            "fmi2GetFMUstate", "fmi2DoStep", *(f for _, g, s in CTYPES.values() for f in (g, s))])
        fmu.call = (lambda name, fmu=fmu: getattr(fmu, name)) if wrapped else functions.get
        fmu.handle = fmu.component if wrapped else ctypes.c_void_p(fmu.component)
        fmu.variables = {v.name: v for v in md.modelVariables}
        for name, value in component.parameters.items():
            v = fmu.variables[name]
            setter = {"Real": fmu.setReal, "Integer": fmu.setInteger,
                      "Boolean": fmu.setBoolean, "String": fmu.setString}[v.type]
            setter([v.valueReference], [value if v.type != "String" else str(value)])
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        feedthrough = {u.variable.name for u in md.outputs
                       if u.dependencies is None or u.dependencies}
        outputs = [v for v in md.modelVariables if v.causality == "output" and v.type in CTYPES]
        readers[component.name], feedthrough_readers[component.name] = _readers(
            fmu, component.name, outputs, feedthrough, count, slots)
        holding[component.name] = holds_outputs(folder)
        fmus[component.name] = fmu
    latest = [0] * len(slots)       # every output's last value, at its slot
    for name in system.ordering:
        _read(fmus[name].handle, readers[name], latest)
    setters = {name: _setters(fmu, [c for c in system.connections if c.target_instance == name],
                              count, slots) for name, fmu in fmus.items()}
    order = [(fmus[n].handle, setters[n], readers[n], feedthrough_readers[n], holding[n],
              fmi2FMUstate(), fmus[n].call("fmi2GetFMUstate"), fmus[n].call("fmi2DoStep"))
             for n in system.ordering]
    steps = round(stop_time / system.step)
    h = system.step
    start = time.perf_counter()
    for k in range(steps):
        t = k * h
        for handle, _, _, _, _, state, get_state, _ in order:
            get_state(handle, ctypes.byref(state))     # into the state of the step before
        for handle, groups, reads, _, holds, _, _, do_step in order:
            _set_changed(handle, groups, latest)
            do_step(handle, number(t), number(h), 0)
            if not holds:
                _read(handle, reads, latest)
        for handle, groups, _, feedthrough_reads, _, _, _, _ in order:
            if _set_changed(handle, groups, latest):
                _read(handle, feedthrough_reads, latest)
    elapsed = time.perf_counter() - start
    for (handle, *_, state, _, _), name in zip(order, system.ordering):
        fmus[name].fmi2FreeFMUstate(fmus[name].component, ctypes.byref(state))
    for fmu in fmus.values():
        fmu.terminate()
        fmu.fmi2FreeInstance(fmu.component)   # the library stays loaded (see orchestration/fmi.py)
    return elapsed


def _readers(fmu, instance: str, outputs: list, feedthrough: set, count, slots: dict) -> tuple:
    """(readers of every output, readers of the feedthrough ones): per FMI type (getter,
    value references, count, buffer, its memory, the slice of the loop's flat list of
    values it fills). Each type's feedthrough outputs come first, so that both fill one
    slice; ``slots`` gets each output's position in the flat list."""
    from fmpy.fmi2 import fmi2ValueReference
    from orchestration.fmi import CTYPES
    readers, feedthrough_readers = [], []
    for fmi_type, (element, getter, _) in CTYPES.items():
        group = sorted((v for v in outputs if v.type == fmi_type),
                       key=lambda v: v.name not in feedthrough)
        for subset, into in ((group, readers),
                             ([v for v in group if v.name in feedthrough], feedthrough_readers)):
            if subset:
                memory = array.array("d" if fmi_type == "Real" else "i",
                                     bytes(ctypes.sizeof(element) * len(subset)))
                first = slots.setdefault(f"{instance}.{subset[0].name}", len(slots))
                into.append((fmu.call(getter), (fmi2ValueReference * len(subset))(
                    *[v.valueReference for v in subset]), count(len(subset)),
                    (element * len(subset)).from_buffer(memory), memory,
                    slice(first, first + len(subset))))
                for v in subset[1:]:
                    slots.setdefault(f"{instance}.{v.name}", len(slots))
    return readers, feedthrough_readers


def _setters(fmu, connections: list, count, slots: dict) -> list:
    """Per FMI type: (setter, value references, count, buffer, picker of the sources'
    values from the flat list, last values set)."""
    from fmpy.fmi2 import fmi2ValueReference
    from orchestration.fmi import CTYPES
    from plant.component import tuple_getter
    groups = []
    for fmi_type, (element, _, setter) in CTYPES.items():
        links = [c for c in connections if fmu.variables[c.target_variable].type == fmi_type]
        if links:
            groups.append([fmu.call(setter), (fmi2ValueReference * len(links))(
                *[fmu.variables[c.target_variable].valueReference for c in links]),
                count(len(links)), (element * len(links))(),
                tuple_getter(tuple(slots[c.source] for c in links)), None])
    return groups


def _read(handle, readers, latest: list) -> None:
    for getter, vrs, n, buffer, memory, into in readers:
        getter(handle, vrs, n, buffer)
        latest[into] = memory.tolist()


def _set_changed(handle, groups, latest: list) -> bool:
    """Set each input group whose sources' latest values differ from those it was set to."""
    changed = False
    for group in groups:
        setter, vrs, n, buffer, pick, last = group
        values = pick(latest)
        if values != last:
            buffer[:] = values
            setter(handle, vrs, n, buffer)
            group[5] = values
            changed = True
    return changed


RUNS = 5   # rounds: the machine is shared and its speed drifts (±30 % over minutes)


def interleaved(runs: dict) -> dict:
    """``{name: (best wall seconds, result of the last run)}`` of the functions ``runs``,
    run in turn RUNS rounds (each round runs every one once): a slow spell of the machine
    then slows every measure of a round alike instead of one measure's runs."""
    times = {name: [] for name in runs}
    results = {}
    for _ in range(RUNS):
        for name, fn in runs.items():
            elapsed, results[name] = timed(fn)
            times[name].append(elapsed)
    return {name: (min(times[name]), results[name]) for name in runs}


def iterations(result) -> str:
    counts = [e.iterations for e in result.events]
    if not counts:
        return "no events"
    return f"{len(counts)} events, iterations median {np.median(counts):g}, max {max(counts)}"


def scenario(name, stop_time, system, fmu_dir, floor, local, cosim) -> None:
    """Time the compiled ``floor``, the monolithic run ``local``, the co-simulation ``cosim``
    and the bare loops over ``system``'s FMUs (interleaved), then print the floors."""
    floor(0.05 * stop_time)
    local(0.05 * stop_time)
    cosim(0.05 * stop_time)
    bare_fmpy_loop(system, fmu_dir, 0.05 * stop_time)
    measured = interleaved({
        "floor": lambda: floor(stop_time), "local": lambda: local(stop_time),
        "cosim": lambda: cosim(stop_time),
        "bare": lambda: bare_fmpy_loop(system, fmu_dir, stop_time),
        "wrapped": lambda: bare_fmpy_loop(system, fmu_dir, stop_time, wrapped=True)})
    (t_floor, _), (t_local, local), (t_cosim, cosim), (t_bare, _), (t_wrapped, _) = (
        measured[k] for k in ("floor", "local", "cosim", "bare", "wrapped"))
    n_fmus = len(system.components)
    steps = round(stop_time / system.step)
    print(f"\n{name} ({stop_time:g} s simulated, {n_fmus} FMUs, h = {system.step * 1e3:g} ms)")
    print(f"  compiled floor      {t_floor:8.3f} s   {stop_time / t_floor:8.1f}x real time")
    print(f"  monolithic (master) {t_local:8.3f} s   {stop_time / t_local:8.1f}x real time   "
          f"({local.stop_reason})")
    print(f"  co-simulation       {t_cosim:8.3f} s   {stop_time / t_cosim:8.1f}x real time   "
          f"({cosim.stop_reason})")
    print(f"  co-simulation / monolithic {t_cosim / t_local:.2f}")
    per = 1e6 / (steps * n_fmus)
    print(f"  per FMU and step: bare fmpy loop {t_bare * per:.1f} us ({t_wrapped * per:.1f} us "
          f"through fmpy's FMU2Slave methods), master above it {(t_cosim - t_bare) * per:.1f} "
          f"us (co-simulation {t_cosim * per:.1f} us)")
    print(f"  events: co-simulation {iterations(cosim)}; monolithic {iterations(local)}")
    same = (local.data.dtype == cosim.data.dtype
            and local.data.tobytes() == cosim.data.tobytes())
    print(f"  co-simulation = monolithic bit for bit: {same}")


def sslip_scenarios(fmu_dir):
    passive = load_system(SYSTEMS_DIR / "sslip_passive.json")
    arguments = compiled.passive_arguments()
    scenario("passive S-SLIP (sslip_passive)", 10.0 * SCALE, passive, fmu_dir,
             lambda stop: compiled.run_compiled(**{**arguments, "stop_time": stop}),
             lambda stop: run(passive, stop_time=stop, backend="local"),
             lambda stop: run(passive, fmu_dir, stop_time=stop))
    stop = 12.5 * SCALE
    switch = gs.Scenario(stop_time=stop)
    arguments = compiled.gait_switch_arguments(switch)
    scenario("gait switch (sslip_gait_switch)", stop, gs.scenario_system(switch), fmu_dir,
             lambda stop: compiled.run_compiled(**{**arguments, "stop_time": stop}),
             lambda stop: gs.run_monolithic(gs.Scenario(stop_time=stop)),
             lambda stop: gs.run_cosim(gs.Scenario(stop_time=stop), fmu_dir))


def biped_walk(fmu_dir):
    reference, _ = bw.passive_reference(bw.run_passive())      # the --reference FILE, untimed
    stop = bw.WALK_STOP * SCALE
    vsa = bw.KNEE_ACTUATORS["vsa"]
    system = bw.biped_system(bw.WALK_CONTROL, reference, stop, vsa=vsa)
    scenario("biped walk (vsaUT-II knees, --reference)", stop, system, fmu_dir,
             lambda stop: run_compiled_biped(system, stop),
             lambda stop: bw.run_walk(reference, stop, vsa=vsa),
             lambda stop: bw.run_cosim(fmu_dir, bw.WALK_CONTROL, reference, stop, vsa=vsa))


def main():
    fmu_dir = cached_fmus()
    print(json.dumps({"fmu_dir": str(fmu_dir), "quick": QUICK}))
    sslip_scenarios(fmu_dir)
    biped_walk(fmu_dir)


if __name__ == "__main__":
    main()
    sys.stdout.flush()
    os._exit(0)   # pythonfmu's library must not be finalised (docs/fmus.md)
