"""FMU infrastructure (fmus/base.py, fmus/build.py), exercised through fmpy.

Build and vendoring, modelDescription (validation, units, descriptions, feedthrough),
complete FMU state, two FMUs in one process, and the failure statuses a host sees.
"""
import math
import sys
import zipfile
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

from fmus.build import (FMU_SCRIPTS, NUMBA_OPT_IN, BuildError, build_fmus, rewrite_imports,
                        vendored_package_name)

from tests.fmu_host import Instance
FMI2_STATUS_ERROR = 3   # a failure is fmi2Error with its message logged, never fmi2Fatal


@pytest.fixture
def knee_actuator(fmu_dir, unzipped):
    instance = Instance(fmu_dir / "KneeActuator.fmu", unzipped["KneeActuator"])
    yield instance
    instance.close()


def _model_description_root(fmu: Path) -> ElementTree.Element:
    with zipfile.ZipFile(fmu) as archive:
        return ElementTree.fromstring(archive.read("modelDescription.xml"))


# ---------------------------------------------------------------------- build
def test_build_is_reproducible(tmp_path):
    first = build_fmus(tmp_path / "a")
    second = build_fmus(tmp_path / "b")
    assert [p.name for p in first] == [f"{name}.fmu" for name in FMU_SCRIPTS]
    for a, b in zip(first, second):
        assert a.read_bytes() == b.read_bytes()
        with zipfile.ZipFile(a) as archive:  # not merely built within the same second
            assert {info.date_time for info in archive.infolist()} == {(1980, 1, 1, 0, 0, 0)}


def test_build_leaves_no_staged_modules_behind(fmu_dir):
    staging = "vskwalk_KneeActuator_"
    staged = [name for name, module in list(sys.modules.items())
              if staging in (getattr(module, "__file__", None) or "")]
    assert staged == []
    assert not any(staging in entry for entry in sys.path)


def test_vendored_code_is_renamed_and_numba_opt_in(fmu_dir):
    package = vendored_package_name("KneeActuator")
    with zipfile.ZipFile(fmu_dir / "KneeActuator.fmu") as archive:
        names = archive.namelist()
        script = archive.read("resources/knee_actuator.py").decode()
        jit = archive.read(f"resources/{package}/plant/_jit.py").decode()
    assert f"resources/{package}/base.py" in names
    assert f"resources/{package}/plant/ideal_actuator.py" in names
    assert not any(n.startswith(("resources/plant/", "resources/fmus/")) for n in names)
    assert f"from {package}.base import ComponentSlave" in script
    assert f"from {package}.plant.components import KneeActuatorComponent" in script
    assert f"\n{NUMBA_OPT_IN}\n" in jit and "USE_NUMBA = True" not in jit


def test_rewrite_imports_maps_project_packages():
    source = ("from plant.x import a\nimport plant.y as y\n    from controller import c\n"
              "from fmus.base import B\nfrom plantae import z\nimport numpy\n")
    assert rewrite_imports(source, "p_vsk") == (
        "from p_vsk.plant.x import a\nimport p_vsk.plant.y as y\n"
        "    from p_vsk.controller import c\nfrom p_vsk.base import B\n"
        "from plantae import z\nimport numpy\n")
    with pytest.raises(BuildError, match="import plant.x"):
        rewrite_imports("import plant.x\n", "p_vsk")


# ---------------------------------------------------------------------- model description
def test_fmpy_validate_reports_no_problems(fmu_dir):
    for fmu in sorted(fmu_dir.glob("*.fmu")):
        assert validate_fmu(str(fmu)) == [], fmu.name


def test_every_real_has_a_declared_unit(fmu_dir):
    root = _model_description_root(fmu_dir / "KneeActuator.fmu")
    declared = {unit.get("name") for unit in root.iter("Unit")}
    used = {real.get("unit") for real in root.iter("Real")}
    assert None not in used
    assert used == declared
    assert {"N.m/rad", "rad", "rad/s", "W", "J", "s"} <= declared
    base = root.find("UnitDefinitions/Unit[@name='N.m/rad']/BaseUnit").attrib
    assert base == {"kg": "1", "m": "2", "s": "-2", "rad": "-1"}


def test_every_fmu_declares_a_unit_with_its_base_unit_on_every_real(fmu_dir):
    for fmu in sorted(fmu_dir.glob("*.fmu")):
        root = _model_description_root(fmu)
        units = {unit.get("name"): unit.find("BaseUnit") for unit in root.iter("Unit")}
        for real in root.iter("Real"):
            assert real.get("unit") in units, (fmu.name, real.get("unit"))
        assert all(base is not None for base in units.values()), (fmu.name, units)


def test_every_variable_has_a_description(fmu_dir):
    for fmu in sorted(fmu_dir.glob("*.fmu")):
        for variable in _model_description_root(fmu).iter("ScalarVariable"):
            assert variable.get("description"), (fmu.name, variable.get("name"))


def test_capabilities_and_default_experiment(fmu_dir):
    description = read_model_description(str(fmu_dir / "KneeActuator.fmu"))
    assert description.coSimulation.canGetAndSetFMUstate
    assert description.coSimulation.canSerializeFMUstate
    experiment = description.defaultExperiment
    assert tuple(map(float, (experiment.startTime, experiment.stopTime, experiment.stepSize))) \
        == (0.0, 10.0, 1e-3)


def test_direct_feedthrough_is_declared(fmu_dir):
    description = read_model_description(str(fmu_dir / "KneeActuator.fmu"))
    dependencies = {u.variable.name: [d.name for d in u.dependencies]
                    for u in description.outputs}
    assert dependencies["zeta_left"] == ["zeta_cmd_left"]
    assert dependencies["beta_eq_right"] == ["beta_eq_cmd_right"]
    assert dependencies["power_left"] == []


# ---------------------------------------------------------------------- state
OUTPUTS = ["zeta_left", "zeta_right", "beta_eq_left", "beta_eq_right",
           "power_left", "power_right", "E_act_left", "E_act_right"]


def _inputs(t: float) -> dict:
    return dict(zeta_cmd_left=175.0 + 400.0 * math.sin(20.0 * t),
                zeta_cmd_right=175.0 - 150.0 * math.cos(13.0 * t),
                beta_eq_cmd_left=2.9 + 0.05 * math.sin(5.0 * t),
                beta_left=2.8 + 0.1 * math.sin(7.0 * t), dbeta_left=0.7 * math.cos(7.0 * t),
                beta_right=2.7 + 0.1 * math.cos(9.0 * t), dbeta_right=-0.9 * math.sin(9.0 * t))


def _set_inputs(instance: Instance, t: float) -> None:
    instance.set(**_inputs(t))


def _drive(instance: Instance, t0: float, n_steps: int, h: float = 1e-3,
           first: int = 0) -> np.ndarray:
    """Step with time-varying inputs (steps ``first`` to ``n_steps - 1`` from t0); return the
    outputs before each step and at the end."""
    rows = []
    for k in range(first, n_steps):
        t = t0 + k * h
        _set_inputs(instance, t)
        rows.append(instance.get_reals(OUTPUTS))
        instance.fmu.doStep(t, h)
    rows.append(instance.get_reals(OUTPUTS))
    return np.array(rows)


def test_rollback_restores_everything_bit_identically(knee_actuator):
    knee_actuator.initialize(tau=0.02)
    _drive(knee_actuator, 0.0, 50)
    state = knee_actuator.fmu.getFMUstate()
    first = _drive(knee_actuator, 0.05, 80)
    knee_actuator.fmu.setFMUstate(state)
    second = _drive(knee_actuator, 0.05, 80)
    knee_actuator.fmu.setFMUstate(state)  # a snapshot can be restored more than once
    third = _drive(knee_actuator, 0.05, 80)
    assert np.ptp(first[:, 0]) > 1.0  # the lag state really moved
    assert np.array_equal(first, second) and np.array_equal(first, third)
    knee_actuator.fmu.freeFMUstate(state)


def test_serialized_state_restores_bit_identically(knee_actuator):
    knee_actuator.initialize(tau=0.02)
    _drive(knee_actuator, 0.0, 30)
    state = knee_actuator.fmu.getFMUstate()
    serialized = knee_actuator.fmu.serializeFMUstate(state)
    first = _drive(knee_actuator, 0.03, 40)
    restored = knee_actuator.fmu.deSerializeFMUstate(serialized)
    knee_actuator.fmu.setFMUstate(restored)
    assert np.array_equal(first, _drive(knee_actuator, 0.03, 40))



@pytest.mark.parametrize("parameters", [{}, {"tau": 0.02}, {"mode": 1}])
def test_a_state_is_the_instance_as_it_was_at_fmi2GetFMUstate(knee_actuator, fmu_dir, unzipped,
                                                              parameters):
    """fmi2GetFMUstate copies the library's values at once and leaves the model's snapshot
    to the next call into Python (the step itself, in a master's loop; docs/fmus.md): with
    inputs set before it, a second state taken, outputs read, a state serialised before any
    step and another freed untouched in between, each state restored continues exactly as
    a run that took none; values set after a state go to the model after its snapshot (a
    variable set again takes the snapshot first), also where a read of feedthrough outputs
    (the ideal actuator without lag) takes it."""
    straight = Instance(fmu_dir / "KneeActuator.fmu", unzipped["KneeActuator"], "straight")
    try:
        straight.initialize(**parameters)
        _drive(straight, 0.0, 30)
        expected = _drive(straight, 0.03, 20)
    finally:
        straight.close()
    fmu = knee_actuator.fmu
    knee_actuator.initialize(**parameters)
    _drive(knee_actuator, 0.0, 30)
    _set_inputs(knee_actuator, 0.03)              # pending in the library: part of the state
    first = fmu.getFMUstate()
    second = fmu.getFMUstate()                    # the first's snapshot is taken here
    serialized = fmu.serializeFMUstate(second)    # before any step
    knee_actuator.set(zeta_cmd_left=999.0)        # a value set again: the snapshot first
    _set_inputs(knee_actuator, 0.03)
    assert knee_actuator.get_reals(OUTPUTS) == list(expected[0])
    fmu.doStep(0.03, 1e-3)                        # takes the second's snapshot, then steps
    fmu.freeFMUstate(fmu.getFMUstate())           # never needed: no snapshot is taken
    third = fmu.getFMUstate()          # its snapshot: in the next step, before the sets
    ours = _drive(knee_actuator, 0.03, 20, first=1)
    assert np.ptp(expected[:, 0]) > 1.0 and np.array_equal(ours, expected[1:])
    stepped = []                       # the model's inputs are those set before the state
    for set_again in (False, True):
        fmu.setFMUstate(third)
        if set_again:
            _set_inputs(knee_actuator, 0.03)
        fmu.doStep(0.031, 1e-3)
        stepped.append(knee_actuator.get_reals(OUTPUTS))
    assert stepped[0] == stepped[1]
    fmu.setFMUstate(third)
    assert np.array_equal(_drive(knee_actuator, 0.03, 20, first=1), expected[1:])
    fmu.freeFMUstate(third)
    for state in (first, second, fmu.deSerializeFMUstate(serialized)):
        fmu.setFMUstate(state)
        assert knee_actuator.get_reals(OUTPUTS) == list(expected[0])
        fmu.doStep(0.03, 1e-3)
        assert np.array_equal(_drive(knee_actuator, 0.03, 20, first=1), expected[1:])
        fmu.freeFMUstate(state)


@pytest.mark.parametrize("parameters", [{}, {"tau": 0.02}, {"mode": 1}])
def test_outputs_read_after_a_set_are_the_models_own(knee_actuator, parameters):
    """After an input set the library asks the model for its outputs again only where the
    model as built feeds inputs through (the ideal actuator without lag); otherwise it
    serves the outputs it holds. Either way they are the component's own, run in process."""
    from plant.components import KneeActuatorComponent
    component = KneeActuatorComponent()
    for name, value in parameters.items():
        index = component.index[name]
        component.set((index,), (value,), component.variables[index].type)
    component.setup(0.0)
    component.initialize()
    knee_actuator.initialize(**parameters)
    assert component.has_feedthrough() == (parameters == {})
    outputs = [component.index[name] for name in OUTPUTS]
    for k in range(20):
        t = k * 1e-3
        for name, value in _inputs(t).items():
            component.set((component.index[name],), (value,))
        _set_inputs(knee_actuator, t)
        assert knee_actuator.get_reals(OUTPUTS) == component.get(outputs)
        component.do_step(t, 1e-3)
        knee_actuator.fmu.doStep(t, 1e-3)

# ---------------------------------------------------------------------- two FMUs
def test_two_fmus_in_one_process_use_their_own_code(fmu_dir, unzipped):
    probe = Instance(fmu_dir / "CollisionProbe.fmu", unzipped["CollisionProbe"], "probe")
    actuator = Instance(fmu_dir / "KneeActuator.fmu", unzipped["KneeActuator"], "actuator")
    probe.initialize()
    actuator.initialize()
    probe_resources = str(unzipped["CollisionProbe"] / "resources" /
                          vendored_package_name("CollisionProbe"))
    assert probe.get_string("plant_module_file").startswith(probe_resources)
    assert probe.get_string("base_module_file").startswith(probe_resources)
    actuator_module = sys.modules[f"{vendored_package_name('KneeActuator')}.plant.ideal_actuator"]
    probe_module = sys.modules[f"{vendored_package_name('CollisionProbe')}.plant.ideal_actuator"]
    assert actuator_module is not probe_module
    assert "/resources/kneeactuator_vsk/plant/" in actuator_module.__file__
    actuator.set(zeta_cmd_left=300.0)
    actuator.fmu.doStep(0.0, 1e-3)
    probe.fmu.doStep(0.0, 1e-3)
    assert actuator.get_reals(["zeta_left"]) == [300.0]
    assert probe.get_reals(["steps"]) == [1.0]
    probe.close()
    actuator.close()


# ---------------------------------------------------------------------- failures
@pytest.mark.parametrize("parameters, expected", [
    ({"zeta_min": 2000.0}, "parameter zeta_min = 2000.0 is outside its valid range [0, zeta_max"),
    ({"tau": -1.0}, "parameter tau = -1.0 is outside its valid range [0, inf)"),
    ({"mode": 2}, "parameter mode = 2 is outside its valid range {0 (ideal), 1 (vsaUT-II)}"),
])
def test_bad_parameter_fails_initialisation_with_a_named_log_line(knee_actuator, parameters,
                                                                  expected):
    with pytest.raises(FMICallException) as failure:
        knee_actuator.initialize(**parameters)
    assert failure.value.function == "fmi2ExitInitializationMode"
    assert failure.value.status == FMI2_STATUS_ERROR
    assert expected in knee_actuator.log


def test_non_finite_input_refuses_the_step_with_a_named_log_line(knee_actuator):
    knee_actuator.initialize()
    knee_actuator.set(dbeta_right=math.inf)
    with pytest.raises(FMICallException) as failure:
        knee_actuator.fmu.doStep(0.0, 1e-3)
    assert failure.value.status == FMI2_STATUS_ERROR
    assert ("fmi2DoStep failed: ComponentError: input dbeta_right = inf is not finite at "
            "t = 0.0" in knee_actuator.log)


def test_exception_message_reaches_the_log_even_after_other_messages(fmu_dir, unzipped):
    probe = Instance(fmu_dir / "CollisionProbe.fmu", unzipped["CollisionProbe"], "failing")
    probe.fmu.setupExperiment(startTime=0.0)
    probe.fmu.enterInitializationMode()
    probe.set(fail_in_step=True)
    probe.fmu.exitInitializationMode()
    with pytest.raises(FMICallException) as failure:
        probe.fmu.doStep(0.0, 1e-3)
    assert failure.value.status == FMI2_STATUS_ERROR
    assert "fmi2DoStep failed: RuntimeError: probe failure requested" in probe.log
