"""The master at the speed of the physics: every floor of the issue, printed in one run.

For each scenario (passive S-SLIP 10 s, gait switch 12.5 s, biped walk 20 s on vsaUT-II
knees from a passive reference), all on the 1 ms grid with events located:

* simulated time / wall time of the compiled floor (orchestration/compiled.py, S-SLIP
  only), of the master in-process (the monolithic run) and of the co-simulation (the FMUs,
  kernels compiled inside them as the CLI runs them), and co-simulation / monolithic;
* per FMU and step: a bare fmpy loop over the same FMUs (setReal/Integer/Boolean of the
  connected inputs, fmi2GetFMUstate into the state of the step before (as the master takes
  them), fmi2DoStep, fmi2Get* of every output read back as the master reads it
  (array.tolist) - what the master asks of the FMUs,
  without its exchange or event location), calling the library's functions as the master
  does (fmpy's ctypes functions; also printed: through fmpy's FMU2Slave methods, which add
  a Python status check to each call), and the master above it (co-simulation wall time
  minus the bare loop's, per FMU and step);
* event-location iterations per event (median, max) from the event log.

Warm caches: FMUs built (fmus.build.cached_fmus), kernels compiled, before any timing; each
wall time is the best of three runs (the machine is shared).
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
from orchestration import gait_switch as gs  # noqa: E402
from orchestration.cli import SYSTEMS_DIR  # noqa: E402
from orchestration.master import run  # noqa: E402
from orchestration.system import load_system  # noqa: E402

QUICK = "--quick" in sys.argv
SCALE = 0.1 if QUICK else 1.0


def bare_fmpy_loop(system, fmu_dir, stop_time: float, wrapped: bool = False) -> float:
    """Wall seconds of the least a host must do per step for ``system``'s FMUs (see the
    module docstring); inputs are fed from the outputs just read, Gauss-Seidel. The FMI
    functions are called as the master calls them (orchestration.fmi.unconverted_functions:
    ctypes objects built once, no argument conversion); ``wrapped``: through fmpy's
    FMU2Slave methods instead (each converts its arguments and checks the status in
    Python)."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave, fmi2FMUstate, fmi2ValueReference
    from orchestration.fmi import CTYPES, unconverted_functions
    number, count = (float, int) if wrapped else (ctypes.c_double, ctypes.c_size_t)
    instances = {}
    for component in system.components:
        path = str(system.fmu_path(component, fmu_dir))
        md = read_model_description(path)
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(path),
                        modelIdentifier=md.coSimulation.modelIdentifier,
                        instanceName=component.name)
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        functions = None if wrapped else unconverted_functions(fmu, [
            "fmi2GetFMUstate", "fmi2DoStep", *(f for _, g, s in CTYPES.values() for f in (g, s))])
        call = (lambda name, fmu=fmu: getattr(fmu, name)) if wrapped else functions.get
        variables = {v.name: v for v in md.modelVariables}
        for name, value in component.parameters.items():
            setter = {"Real": fmu.setReal, "Integer": fmu.setInteger,
                      "Boolean": fmu.setBoolean, "String": fmu.setString}[variables[name].type]
            setter([variables[name].valueReference],
                   [value if variables[name].type != "String" else str(value)])
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        reads = []
        for fmi_type, (element, getter, _) in CTYPES.items():
            outs = [v for v in md.modelVariables if v.causality == "output" and v.type == fmi_type]
            if outs:
                memory = array.array("d" if fmi_type == "Real" else "i",
                                     bytes(ctypes.sizeof(element) * len(outs)))
                reads.append((call(getter), (fmi2ValueReference * len(outs))(
                    *[v.valueReference for v in outs]), count(len(outs)),
                    (element * len(outs)).from_buffer(memory), memory,
                    [f"{component.name}.{v.name}" for v in outs]))
        instances[component.name] = (fmu, variables, reads, call)
    feeds = {name: [] for name in instances}
    for c in system.connections:
        feeds[c.target_instance].append(c)
    writes = {}
    for name, (fmu, variables, _, call) in instances.items():
        groups = []
        for fmi_type, (element, _, setter) in CTYPES.items():
            links = [c for c in feeds[name] if variables[c.target_variable].type == fmi_type]
            if links:
                groups.append((call(setter), (fmi2ValueReference * len(links))(
                    *[variables[c.target_variable].valueReference for c in links]),
                    count(len(links)), (element * len(links))(), [c.source for c in links]))
        writes[name] = groups
    latest = {}
    handles = {name: fmu.component if wrapped else ctypes.c_void_p(fmu.component)
               for name, (fmu, _, _, _) in instances.items()}
    for name, (fmu, _, reads, _) in instances.items():
        for getter, vrs, n, buffer, memory, names in reads:
            getter(handles[name], vrs, n, buffer)
            latest.update(zip(names, memory.tolist()))
    order = [(handles[n], writes[n], instances[n][2], fmi2FMUstate(),
              instances[n][3]("fmi2GetFMUstate"), instances[n][3]("fmi2DoStep"))
             for n in system.ordering]
    steps = round(stop_time / system.step)
    h = system.step
    start = time.perf_counter()
    for k in range(steps):
        t = k * h
        for handle, groups, reads, state, get_state, do_step in order:
            for setter, vrs, n, buffer, sources in groups:
                buffer[:] = [latest[s] for s in sources]
                setter(handle, vrs, n, buffer)
            get_state(handle, ctypes.byref(state))     # into the state of the step before
            do_step(handle, number(t), number(h), 0)
            for getter, vrs, n, buffer, memory, names in reads:
                getter(handle, vrs, n, buffer)
                latest.update(zip(names, memory.tolist()))
    elapsed = time.perf_counter() - start
    for name, (fmu, _, _, _) in instances.items():
        fmu.fmi2FreeFMUstate(fmu.component, ctypes.byref(order[system.ordering.index(name)][3]))
    for fmu, _, _, _ in instances.values():
        fmu.terminate()
        fmu.fmi2FreeInstance(fmu.component)   # the library stays loaded (see orchestration/fmi.py)
    return elapsed


RUNS = 3   # each wall time is the best of RUNS runs: the machine is shared (±20 % run to run)


def best(fn):
    """(best wall seconds of RUNS runs, the result of the last)."""
    times = []
    for _ in range(RUNS):
        elapsed, out = timed(fn)
        times.append(elapsed)
    return min(times), out


def iterations(result) -> str:
    counts = [e.iterations for e in result.events]
    if not counts:
        return "no events"
    return f"{len(counts)} events, iterations median {np.median(counts):g}, max {max(counts)}"


def report(name, stop_time, system, fmu_dir, t_local, local, t_cosim, cosim, t_floor=None):
    n_fmus = len(system.components)
    steps = round(stop_time / system.step)
    t_bare = min(bare_fmpy_loop(system, fmu_dir, stop_time) for _ in range(RUNS))
    t_wrapped = min(bare_fmpy_loop(system, fmu_dir, stop_time, wrapped=True)
                    for _ in range(RUNS))
    print(f"\n{name} ({stop_time:g} s simulated, {n_fmus} FMUs, h = {system.step * 1e3:g} ms)")
    if t_floor is not None:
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
    stop = 10.0 * SCALE
    arguments = compiled.passive_arguments()
    compiled.run_compiled(**{**arguments, "stop_time": 0.05})
    run(passive, fmu_dir, stop_time=0.05)
    run(passive, stop_time=0.05, backend="local")
    t_floor, _ = best(lambda: compiled.run_compiled(**{**arguments, "stop_time": stop}))
    t_local, local = best(lambda: run(passive, stop_time=stop, backend="local"))
    t_cosim, cosim = best(lambda: run(passive, fmu_dir, stop_time=stop))
    report("passive S-SLIP (sslip_passive)", stop, passive, fmu_dir, t_local, local, t_cosim,
           cosim, t_floor)

    scenario = gs.Scenario(stop_time=12.5 * SCALE)
    arguments = compiled.gait_switch_arguments(scenario)
    compiled.run_compiled(**{**arguments, "stop_time": 0.05})
    gs.run_cosim(gs.Scenario(stop_time=0.05), fmu_dir)
    gs.run_monolithic(gs.Scenario(stop_time=0.05))
    t_floor, _ = best(lambda: compiled.run_compiled(**arguments))
    t_local, local = best(lambda: gs.run_monolithic(scenario))
    t_cosim, cosim = best(lambda: gs.run_cosim(scenario, fmu_dir))
    report("gait switch (sslip_gait_switch)", scenario.stop_time, gs.scenario_system(scenario),
           fmu_dir, t_local, local, t_cosim, cosim, t_floor)


def biped_walk(fmu_dir):
    reference, _ = bw.passive_reference(bw.run_passive())      # the --reference FILE, untimed
    stop = bw.WALK_STOP * SCALE
    vsa = bw.KNEE_ACTUATORS["vsa"]
    bw.run_cosim(fmu_dir, bw.WALK_CONTROL, reference, stop_time=0.05, vsa=vsa)
    bw.run_walk(reference, 0.05, vsa=vsa)
    t_local, local = best(lambda: bw.run_walk(reference, stop, vsa=vsa))
    t_cosim, cosim = best(lambda: bw.run_cosim(fmu_dir, bw.WALK_CONTROL, reference, stop,
                                                vsa=vsa))
    system = bw.biped_system(bw.WALK_CONTROL, reference, stop, vsa=vsa)
    report("biped walk (vsaUT-II knees, --reference)", stop, system, fmu_dir, t_local, local,
           t_cosim, cosim)


def main():
    fmu_dir = cached_fmus()
    print(json.dumps({"fmu_dir": str(fmu_dir), "quick": QUICK}))
    sslip_scenarios(fmu_dir)
    biped_walk(fmu_dir)


if __name__ == "__main__":
    main()
    sys.stdout.flush()
    os._exit(0)   # pythonfmu's library must not be finalised (docs/fmus.md)
