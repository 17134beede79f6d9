"""The component protocol (plant/component.py) and the FMI layer over it (fmus/base.py):
value access, lazy outputs, sampled-data semantics, the communication-point check, flat
snapshots, the FMU cache."""
import math

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave, fmi2Terminated

from fmus.build import cached_fmus
from plant.component import (INPUT, OUTPUT, PARAMETER, Component, ComponentError,
                             SampledController, integer, real)
from plant.components import SslipPlantComponent
from tests.fmu_host import Instance, release


class Counter:
    """A controller object with a clock: its output counts the samples it has taken."""

    def __init__(self):
        self.samples = 0

    def update(self, u):
        self.samples += 1
        return self.samples, 2.0 * u


class CountingController(SampledController):
    model_name = "CountingController"
    description = "test: counts its samples"
    variables = (real("gain", PARAMETER, "1", "unused", 1.0),
                 real("u", INPUT, "1", "input", 0.0),
                 integer("samples", OUTPUT, "samples taken", depends_on=None),
                 real("y", OUTPUT, "1", "2 u", depends_on=None))

    def build(self):
        self.controller = Counter()

    def controller_inputs(self):
        return self["u"]

    def compute(self, controller, inputs):
        return controller.update(inputs)

    def publish_output(self, output):
        self["samples"], self["y"] = output


def started(component_class, **parameters):
    component = component_class()
    component.setup(0.0)
    for name, value in parameters.items():
        component[name] = value
    component.initialize()
    return component


def test_a_sampled_controller_samples_at_every_point_even_with_unchanged_inputs():
    c = started(CountingController)
    samples, u = c.index["samples"], c.index["u"]
    seen = []
    for k in range(5):
        c.set([u], [3.0])                         # the same input at every point
        seen.append(c.get([samples], "Integer")[0])
        c.do_step(k * 0.1, 0.1)
        assert c.get([samples], "Integer")[0] == seen[-1]   # held over the step
    assert seen == [1, 2, 3, 4, 5]


def test_a_sampled_controller_without_a_set_samples_in_its_step():
    c = started(CountingController)
    samples = c.index["samples"]
    for k in range(3):
        c.do_step(k * 0.1, 0.1)
    assert c.get([samples], "Integer")[0] == 3


def test_a_snapshot_restores_the_sampled_state_any_number_of_times():
    c = started(CountingController)
    samples, u = c.index["samples"], c.index["u"]
    c.set([u], [1.0])
    c.do_step(0.0, 0.1)
    snapshot = c.get_state()
    runs = []
    for _ in range(2):
        c.set_state(snapshot)
        c.set([u], [2.0])
        c.do_step(0.1, 0.1)
        runs.append((c.get([samples], "Integer")[0], c.get([c.index["y"]])[0], c.time))
    assert runs[0] == runs[1] == (2, 4.0, pytest.approx(0.2))


def test_do_step_adopts_a_nearby_time_and_refuses_another():
    plant = started(SslipPlantComponent)
    plant.do_step(0.0, 1e-3)
    plant.do_step(1e-3 * (1 + 5e-13), 1e-3)            # an integer-nanosecond host
    assert plant.time == pytest.approx(2e-3, abs=1e-15)
    with pytest.raises(ComponentError, match="communication point t = 0.0025"):
        plant.do_step(2.5e-3, 1e-3)


def test_values_are_typed_and_outputs_cannot_be_set():
    plant = started(SslipPlantComponent)
    x, phase = plant.index["x"], plant.index["phase"]
    assert isinstance(plant.get([phase], "Integer")[0], int)
    with pytest.raises(ComponentError, match="phase is Integer, not Real"):
        plant.get([phase], "Real")
    with pytest.raises(ComponentError, match="output x"):
        plant.set([x], [1.0])
    with pytest.raises(ComponentError, match="out of range"):
        plant.get([10_000], "Real")


def test_outputs_follow_a_feedthrough_input_lazily():
    plant = started(SslipPlantComponent)
    zl, zr, e_spring = (plant.index[n] for n in ("zeta_left", "zeta_right", "E_spring"))
    plant.do_step(0.0, 0.05)                        # the stance knee is loaded
    before = plant.get([e_spring])[0]
    plant.set([zl, zr], [2 * plant["zeta_left"], 2 * plant["zeta_right"]])
    assert plant.get([e_spring])[0] == pytest.approx(2 * before, rel=1e-12)


def test_a_component_declaration_is_checked():
    with pytest.raises(ValueError, match="needs a start"):
        real("k", PARAMETER, "1", "a parameter")
    with pytest.raises(ValueError, match="description"):
        real("y", OUTPUT, "1", "")
    with pytest.raises(ValueError, match="duplicate"):
        type("Twice", (Component,), {"variables": (real("a", INPUT, "1", "a", 0.0),) * 2})


# --- the FMI layer ------------------------------------------------------------------------
def test_fmu_refuses_a_step_from_another_time_with_a_log_line(fmu_dir, unzipped):
    plant = Instance(fmu_dir / "SslipPlant.fmu", unzipped["SslipPlant"], name="plant")
    try:
        plant.initialize()
        plant.fmu.doStep(0.0, 1e-3)
        status = plant.fmu._functions["fmi2DoStep"](plant.fmu.component, 0.5, 1e-3, 0)
        assert status == 3 and not plant.fmu.getBooleanStatus(fmi2Terminated)  # fmi2Error
        x = plant.get("x")
        assert x > 0.0                                                     # still readable
        plant.fmu.doStep(1e-3, 1e-3)                     # and the refused step changed nothing
        assert plant.get("x") > x
    finally:
        plant.close()
    assert ("fmi2DoStep failed: ComponentError: communication point t = 0.5 s differs"
            in plant.log)


def test_fmu_state_is_flat_and_restores_bit_identically(fmu_dir, unzipped):
    md = read_model_description(str(fmu_dir / "SslipPlant.fmu"))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=str(unzipped["SslipPlant"]),
                    modelIdentifier="SslipPlant", instanceName="plant")
    fmu.instantiate()
    try:
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        outputs = [v.valueReference for v in md.modelVariables
                   if v.causality == "output" and v.type == "Real"]
        fmu.doStep(0.0, 0.1)
        state = fmu.getFMUstate()
        serialized = fmu.serializeFMUstate(state)
        rows = []
        for _ in range(2):
            fmu.setFMUstate(state)
            fmu.doStep(0.1, 0.2)
            rows.append(fmu.getReal(outputs))
        fmu.setFMUstate(fmu.deSerializeFMUstate(serialized))
        fmu.doStep(0.1, 0.2)
        rows.append(fmu.getReal(outputs))
        fmu.freeFMUstate(state)
    finally:
        release(fmu)
    assert np.array_equal(rows[0], rows[1], equal_nan=True)
    assert np.array_equal(rows[0], rows[2], equal_nan=True)


def test_start_values_round_trip_exactly(fmu_dir):
    md = read_model_description(str(fmu_dir / "SslipPlant.fmu"))
    start = {v.name: v.start for v in md.modelVariables}
    assert float(start["y0"]) == SslipPlantComponent.variables[
        SslipPlantComponent.index["y0"]].start
    assert float(start["zeta_left"]) == SslipPlantComponent.variables[
        SslipPlantComponent.index["zeta_left"]].start


def test_built_fmus_are_cached_by_their_sources(tmp_path, monkeypatch):
    monkeypatch.setenv("VSKWALK_CACHE", str(tmp_path))
    first = cached_fmus(["KneeActuator"])
    fmu = first / "KneeActuator.fmu"
    mtime = fmu.stat().st_mtime_ns
    assert cached_fmus(["KneeActuator"]) == first and fmu.stat().st_mtime_ns == mtime
    assert first.parent == tmp_path / "built"
    assert not [p for p in first.iterdir() if p.name.startswith(".KneeActuator-")]


def test_math_isfinite_guard_names_the_input():
    plant = started(SslipPlantComponent)
    plant.set([plant.index["zeta_left"]], [math.nan])
    with pytest.raises(ComponentError, match="input zeta_left = nan is not finite"):
        plant.do_step(0.0, 1e-3)


def test_two_processes_share_one_build_of_the_cache(tmp_path):
    """Concurrent runs in one cache: one builds under the lock, the other waits and reuses
    it; neither sees a partial FMU."""
    import subprocess
    import sys
    import zipfile
    script = ("from fmus.build import cached_fmus; "
              "print(cached_fmus(['KneeActuator', 'SslipPlant']))")
    env = {**__import__("os").environ, "VSKWALK_CACHE": str(tmp_path)}
    runs = [subprocess.Popen([sys.executable, "-c", script], env=env, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True) for _ in range(2)]
    outputs = [run.communicate(timeout=300) for run in runs]
    assert all(run.returncode == 0 for run in runs), [err[-500:] for _, err in outputs]
    folders = {out.strip() for out, _ in outputs}
    assert len(folders) == 1
    folder = tmp_path / "built" / next(iter(folders)).rsplit("/", 1)[-1]
    for name in ("KneeActuator", "SslipPlant"):
        with zipfile.ZipFile(folder / f"{name}.fmu") as archive:
            assert archive.testzip() is None and "modelDescription.xml" in archive.namelist()
    assert sorted(p.name for p in folder.iterdir()) == [".lock", "KneeActuator.fmu",
                                                        "SslipPlant.fmu"]


def test_a_state_restored_into_a_fresh_component_is_the_state():
    """A state set into a fresh instance (FMI: after fmi2Reset) rebuilds the model from the
    restored parameters and keeps every value of the state, outputs the build would write
    included (SslipPlant's event_time, the master's event hint)."""
    plant = SslipPlantComponent()
    plant.setup(0.0)
    plant.initialize()
    k = 0
    while math.isnan(plant["event_time"]):
        plant.do_step(k * 1e-3, 1e-3)
        plant.current_outputs()
        k += 1
    state = plant.get_state()
    fresh = SslipPlantComponent()
    fresh.set_state(state)
    assert fresh.values == plant.values and fresh.time == plant.time
    fresh.do_step(fresh.time, 1e-3)
    plant.do_step(plant.time, 1e-3)
    assert fresh.current_outputs() == plant.current_outputs()


def test_a_biped_controller_pickles_through_its_constructor():
    """The controller's kernel data are rebuilt where it is unpickled (compiled or plain
    Python there); its state travels with it and it samples as the original does."""
    import copy
    import pickle

    from controller.biped_controller import BipedControlParams, BipedController
    from controller.components import DEFAULT_BIPED_REFERENCE
    from controller.references import read_reference_file
    controller = BipedController(BipedControlParams(), read_reference_file(DEFAULT_BIPED_REFERENCE))
    controller.start_single_support(1, 1.3, -0.45, 0.2)
    inputs = (0.25, 0.97, 0.7, -0.05, 0.4, 2.0, 1.2, 1.5, 0.1, 0.2, False, True)
    twin = pickle.loads(pickle.dumps(controller))
    assert np.array_equal(twin.state, controller.state, equal_nan=True)
    assert twin._kernel_params is not controller._kernel_params
    ours, theirs = copy.copy(controller).update_from(*inputs), twin.update_from(*inputs)
    assert np.array_equal(np.array(list(vars(ours).values()), float),
                          np.array(list(vars(theirs).values()), float), equal_nan=True)


def test_a_biped_controller_refuses_a_reference_of_another_phase():
    """phase_origin 2 (the stance-leg angle) with the shipped forward-position reference:
    refused at initialisation naming both parameters; 1 (from the start) takes it."""
    from controller.components import BipedControllerComponent
    from plant.component import ParameterError
    for origin, refused in ((2, True), (1, False)):
        c = BipedControllerComponent()
        index = BipedControllerComponent.index["phase_origin"]
        c.set((index,), (origin,), "Integer")
        c.setup(0.0)
        if refused:
            with pytest.raises(ParameterError, match="reference and phase_origin"):
                c.initialize()
        else:
            c.initialize()
            assert c.controller.params.phase_origin == "start"
