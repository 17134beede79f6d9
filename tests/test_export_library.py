"""The shipped FMI export library (fmus/export_library.py): built from the committed source,
undamaged, and what a rebuild from that source gives (issue 11: users need no compiler)."""
import json
import shutil
import subprocess

import pytest

from fmus import export_library as el


def test_the_shipped_binaries_are_built_from_the_committed_sources():
    record = json.loads(el.RECORD.read_text())
    for source, binary, _, _ in el.BINARIES:
        assert record[binary.name]["source_sha256"] == el.source_sha256(source)
        assert record[binary.name]["library_sha256"] == el.sha256(binary)
    assert el.library_path() == el.LIBRARY and el.loader_path() == el.LOADER


def test_a_changed_source_or_a_damaged_library_is_refused_by_name(tmp_path, monkeypatch):
    for name in ("SOURCE", "LIBRARY", "RECORD"):
        copy = tmp_path / getattr(el, name).name
        shutil.copy(getattr(el, name), copy)
        monkeypatch.setattr(el, name, copy)
    el.SOURCE.write_text(el.SOURCE.read_text() + "\n/* changed */\n")
    with pytest.raises(el.ExportLibraryError, match="built from another vskwalk_fmi2.c"):
        el.library_path()
    el.LIBRARY.write_bytes(el.LIBRARY.read_bytes() + b"\0")
    with pytest.raises(el.ExportLibraryError, match="does not match the hash"):
        el.library_path()


def _symbols(library, undefined=False) -> set[str]:
    listing = subprocess.run(["nm", "-D", "--undefined-only" if undefined else "--defined-only",
                              str(library)], capture_output=True, text=True, check=True).stdout
    return {line.split()[-1].split("@")[0] for line in listing.splitlines()}


def test_rebuilds_from_the_sources_export_the_same_fmi_functions(tmp_path):
    if shutil.which("cc") is None and shutil.which("gcc") is None or shutil.which("nm") is None:
        pytest.skip("no C compiler or nm here")
    for source, binary, flags, python in el.BINARIES:
        rebuilt = tmp_path / binary.name
        el.compile_binary(source, rebuilt, flags, python)
        shipped = {n for n in _symbols(binary) if n.startswith("fmi2")}
        assert {n for n in _symbols(rebuilt) if n.startswith("fmi2")} == shipped
        assert len(shipped) == 34 and "fmi2DoStep" in shipped   # every FMI 2.0 CS function
    # the loader needs no Python: a C host can load it without libpython
    assert not any(n.startswith("Py") for n in _symbols(el.LOADER, undefined=True))


# Rounds of every call on one instance in a fresh interpreter (the test session's own heap
# makes the count noisy): set, get/step/get/set state/step, serialise, deserialise, free.
# Prints the growth of Python's allocated memory over a second and a third 1000 rounds.
LEAK_RUN = r"""
import ctypes, gc, sys, tracemalloc
from pathlib import Path
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave, fmi2FMUstate, fmi2Real, fmi2ValueReference
fmu_file, folder = sys.argv[1], sys.argv[2]
md = read_model_description(fmu_file)
fmu = FMU2Slave(guid=md.guid, unzipDirectory=folder,
                modelIdentifier=md.coSimulation.modelIdentifier, instanceName="leak")
fmu.instantiate()
fmu.setupExperiment(startTime=0.0)
fmu.enterInitializationMode()
fmu.exitInitializationMode()
c = fmu.component
outputs = [v.valueReference for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
inputs = [v.valueReference for v in md.modelVariables if v.causality == "input" and v.type == "Real"]
vo, bo = (fmi2ValueReference * len(outputs))(*outputs), (fmi2Real * len(outputs))()
vi, bi = (fmi2ValueReference * len(inputs))(*inputs), (fmi2Real * len(inputs))()
fmu.fmi2GetReal(c, vi, len(inputs), bi)
size = ctypes.c_size_t()
def round_of_calls(k, h=1e-3):
    statuses = [fmu.fmi2SetReal(c, vi, len(inputs), bi)]
    state, copy = fmi2FMUstate(), fmi2FMUstate()
    statuses += [fmu.fmi2GetFMUstate(c, ctypes.byref(state)), fmu.fmi2DoStep(c, k * h, h, 0),
                 fmu.fmi2GetReal(c, vo, len(outputs), bo), fmu.fmi2SetFMUstate(c, state),
                 fmu.fmi2DoStep(c, k * h, h, 0),
                 fmu.fmi2SerializedFMUstateSize(c, state, ctypes.byref(size))]
    data = (ctypes.c_char * size.value)()
    statuses += [fmu.fmi2SerializeFMUstate(c, state, data, size),
                 fmu.fmi2DeSerializeFMUstate(c, data, size, ctypes.byref(copy)),
                 fmu.fmi2FreeFMUstate(c, ctypes.byref(copy)),
                 fmu.fmi2FreeFMUstate(c, ctypes.byref(state))]
    assert statuses == [0] * len(statuses), statuses
tracemalloc.start()
growth, k = [], 0
for window in range(3):
    gc.collect()
    before = tracemalloc.get_traced_memory()[0]
    for _ in range(1000):
        round_of_calls(k)
        k += 1
    gc.collect()
    growth.append(tracemalloc.get_traced_memory()[0] - before)
print(growth[1], growth[2])
"""


@pytest.mark.slow
def test_a_long_run_of_every_call_leaks_no_python_object(fmu_dir, unzipped):
    """Every call, over and over on SslipPlant, in a fresh interpreter: after a first 1000
    rounds (one-off growth of caches and free lists), each further 1000 rounds leave
    Python's allocated memory where it was (tracemalloc sees every object the library
    creates; one object kept per round would add 16 KB or more, the pending values once
    kept added 200 KB)."""
    import sys
    done = subprocess.run([sys.executable, "-c", LEAK_RUN, str(fmu_dir / "SslipPlant.fmu"),
                           str(unzipped["SslipPlant"])], capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    second, third = map(int, done.stdout.split())
    assert second < 8000 and third < 8000, (second, third)


def test_reset_returns_the_instance_to_its_defaults(fmu_dir, unzipped):
    """fmi2Reset: the parameters set before are gone, and a run after it is the run of a
    fresh instance, bit for bit."""
    from fmu_host import Instance

    def run(instance, **parameters):
        instance.initialize(**parameters)
        for k in range(50):
            instance.fmu.doStep(k * 1e-3, 1e-3)
        return instance.get_reals(["x", "y", "vx", "vy"])

    fresh = Instance(fmu_dir / "SslipPlant.fmu", unzipped["SslipPlant"], name="fresh")
    reused = Instance(fmu_dir / "SslipPlant.fmu", unzipped["SslipPlant"], name="reused")
    try:
        expected = run(fresh)
        changed = run(reused, vx0=0.9)
        assert changed != expected
        reused.fmu.reset()
        assert run(reused) == expected
    finally:
        fresh.close()
        reused.close()


def test_strings_pass_through_the_library(fmu_dir, unzipped):
    """fmi2SetString / fmi2GetString (they always go to Python): a value set is read back,
    and the texts stay valid until the next call."""
    from fmu_host import Instance
    plant = Instance(fmu_dir / "BipedPlant.fmu", unzipped["BipedPlant"], name="strings")
    try:
        assert plant.get_string("state0") == ""
        plant.set(state0="[1, 2]")
        assert plant.get_string("state0") == "[1, 2]"
    finally:
        plant.close()


def test_a_parameter_is_fixed_after_initialisation(fmu_dir, unzipped):
    """FMI 2.0: a fixed parameter may be set until fmi2ExitInitializationMode; after it the
    set is refused with fmi2Error naming the parameter, and the model keeps its value."""
    from fmpy.fmi1 import FMICallException

    from fmu_host import Instance
    plant = Instance(fmu_dir / "SslipPlant.fmu", unzipped["SslipPlant"], name="fixed")
    try:
        plant.initialize(vx0=0.9)
        with pytest.raises(FMICallException) as failure:
            plant.set(vx0=1.2)
        assert failure.value.status == 3
        assert plant.get_reals(["vx0"]) == [0.9]
        plant.set(zeta_left=180.0)                 # inputs still can be set
    finally:
        plant.close()
    assert "parameter vx0 is fixed after initialisation" in plant.log


def test_a_state_before_initialisation_fails_at_once_and_a_state_keeps_initialisation(
        fmu_dir, unzipped):
    """fmi2GetFMUstate before fmi2ExitInitializationMode takes its snapshot at once (the
    model does not exist yet: fmi2Error there, and initialisation still works after it);
    a state restored after fmi2Reset brings back an initialised instance, whose
    parameters are fixed again."""
    from fmpy.fmi1 import FMICallException

    from fmu_host import Instance
    actuator = Instance(fmu_dir / "KneeActuator.fmu", unzipped["KneeActuator"], name="early")
    try:
        actuator.fmu.setupExperiment(startTime=0.0)
        actuator.fmu.enterInitializationMode()
        with pytest.raises(FMICallException) as failure:
            actuator.fmu.getFMUstate()
        assert failure.value.status == 3
        actuator.fmu.exitInitializationMode()       # not blocked by the failed state
        actuator.fmu.doStep(0.0, 1e-3)
        state = actuator.fmu.getFMUstate()
        actuator.fmu.reset()
        actuator.fmu.setFMUstate(state)
        with pytest.raises(FMICallException):
            actuator.set(tau=0.5)                   # fixed: the state is initialised
        actuator.fmu.doStep(1e-3, 1e-3)
        actuator.fmu.freeFMUstate(state)
    finally:
        actuator.close()
    assert "fmi2GetFMUstate failed" in actuator.log
    assert "parameter tau is fixed after initialisation" in actuator.log
