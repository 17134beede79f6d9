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
        assert record[binary.name]["source_sha256"] == el.sha256(source)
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


@pytest.mark.slow
def test_a_long_run_of_every_call_leaks_no_python_object(fmu_dir, unzipped):
    """Set, state get/set/serialise/deserialise/free, step, get on SslipPlant: after a first
    1000 rounds (one-off growth of caches and free lists, 6-21 KB seen), 1000 more leave
    Python's allocated memory where it was (tracemalloc sees every object the library
    creates; the pending values kept per round added 230 KB per 1000 rounds)."""
    import ctypes
    import gc
    import tracemalloc

    from fmpy.fmi2 import fmi2FMUstate, fmi2Real, fmi2ValueReference

    from fmu_host import Instance
    plant = Instance(fmu_dir / "SslipPlant.fmu", unzipped["SslipPlant"], name="leak")
    plant.initialize()
    fmu, c = plant.fmu, plant.fmu.component
    variables = plant.description.modelVariables
    outputs = [v.valueReference for v in variables if v.causality == "output" and v.type == "Real"]
    inputs = [v.valueReference for v in variables if v.causality == "input" and v.type == "Real"]
    vo, bo = (fmi2ValueReference * len(outputs))(*outputs), (fmi2Real * len(outputs))()
    vi, bi = (fmi2ValueReference * len(inputs))(*inputs), (fmi2Real * len(inputs))()
    fmu.fmi2GetReal(c, vi, len(inputs), bi)
    size = ctypes.c_size_t()

    def round_of_calls(k, h=1e-3):
        assert fmu.fmi2SetReal(c, vi, len(inputs), bi) == 0
        state, copy = fmi2FMUstate(), fmi2FMUstate()
        assert fmu.fmi2GetFMUstate(c, ctypes.byref(state)) == 0
        assert fmu.fmi2DoStep(c, k * h, h, 0) == 0
        assert fmu.fmi2GetReal(c, vo, len(outputs), bo) == 0
        assert fmu.fmi2SetFMUstate(c, state) == 0
        assert fmu.fmi2DoStep(c, k * h, h, 0) == 0
        assert fmu.fmi2SerializedFMUstateSize(c, state, ctypes.byref(size)) == 0
        data = (ctypes.c_char * size.value)()
        assert fmu.fmi2SerializeFMUstate(c, state, data, size) == 0
        assert fmu.fmi2DeSerializeFMUstate(c, data, size, ctypes.byref(copy)) == 0
        assert fmu.fmi2FreeFMUstate(c, ctypes.byref(copy)) == 0
        assert fmu.fmi2FreeFMUstate(c, ctypes.byref(state)) == 0

    try:
        for k in range(200):
            round_of_calls(k)
        tracemalloc.start()
        for k in range(200, 1200):
            round_of_calls(k)
        gc.collect()
        before = tracemalloc.get_traced_memory()[0]
        for k in range(1200, 2200):
            round_of_calls(k)
        gc.collect()
        grown = tracemalloc.get_traced_memory()[0] - before
        tracemalloc.stop()
    finally:
        plant.close()
    assert grown < 10_000, f"{grown} bytes more after 1000 rounds"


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
