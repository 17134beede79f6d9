"""The ideal knee actuator of Sec. III: the model alone (plant/ideal_actuator.py) and the
KneeActuator FMU through fmpy (fmus/knee_actuator.py)."""
import math

import numpy as np
import pytest

from tests.fmu_host import release
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from scipy.integrate import quad

from fmus.build import build_fmus
from plant.ideal_actuator import IdealActuatorParams, IdealKneeActuator, spring_energy
from plant.params import ParameterError

BETA0 = math.radians(170.0)


def actuator(tau=0.0, zeta_cmd=(175.0, 175.0), beta_eq_cmd=(BETA0, BETA0), **params):
    return IdealKneeActuator(IdealActuatorParams(tau=tau, **params), zeta_cmd, beta_eq_cmd)


# ---------------------------------------------------------------------- model alone
@pytest.mark.parametrize("tau", [0.0, 0.02])
def test_a_gain_error_scales_the_command_before_the_clip(tau):
    """gain 1.2: 1.2 ζ_cmd realised (then clipped), with and without lag; the FMU's
    component feeds it through alike."""
    model = actuator(tau=tau, gain=1.2, zeta_min=10.0, zeta_max=900.0,
                     zeta_cmd=(200.0, 800.0))
    assert model.zeta.tolist() == pytest.approx([240.0, 900.0])
    for _ in range(200):
        model.step(1e-3, (300.0, 5.0), BETA0, BETA0, 0.0)
    decay = math.exp(-0.2 / tau) if tau else 0.0      # the exact lag toward the target
    assert model.zeta.tolist() == pytest.approx([360.0 + (240.0 - 360.0) * decay,
                                                 10.0 + (900.0 - 10.0) * decay], rel=1e-9)
    from plant.components import KneeActuatorComponent as K
    component = K()
    component.set([K.index["gain"], K.index["zeta_cmd_left"]], [0.5, 400.0])
    component.setup(0.0)
    component.initialize()
    assert component.get([K.index["zeta_left"]]) == [pytest.approx(200.0)]
    with pytest.raises(ParameterError, match="gain"):
        IdealActuatorParams(gain=0.0)

def test_default_bounds_follow_design():
    params = IdealActuatorParams()
    assert params.zeta_min == pytest.approx(0.01 * params.zeta0)
    assert params.zeta_max == pytest.approx(params.zeta0 + 1000.0)


@pytest.mark.parametrize("params, name", [
    ({"zeta_min": 2000.0}, "zeta_min"), ({"tau": -0.1}, "tau"), ({"zeta0": 0.0}, "zeta0"),
    ({"zeta_max": math.inf}, "zeta_max"), ({"tau": math.nan}, "tau"),
])
def test_invalid_parameters_are_named(params, name):
    with pytest.raises(ParameterError, match=f"parameter {name} = .* valid range"):
        IdealActuatorParams(**params)


def test_stiffness_is_clipped_and_fed_through_without_lag():
    model = actuator(zeta_min=10.0, zeta_max=900.0)
    zeta, beta_eq = model.outputs([-50.0, 5000.0], [1.0, 2.0])
    assert zeta.tolist() == [10.0, 900.0]
    assert beta_eq.tolist() == [1.0, 2.0]
    assert model.outputs([300.0, 400.0], [1.0, 2.0])[0].tolist() == [300.0, 400.0]


def test_lag_is_exact_and_independent_of_the_step():
    one, ten = actuator(tau=0.05), actuator(tau=0.05)
    command = ([600.0, 20.0], [2.5, 3.0])
    one.step(0.01, *command, beta=[2.9, 2.9], dbeta=[0.0, 0.0])
    for _ in range(10):
        ten.step(0.001, *command, beta=[2.9, 2.9], dbeta=[0.0, 0.0])
    decay = math.exp(-0.01 / 0.05)
    assert one.zeta[0] == pytest.approx(600.0 + (175.0 - 600.0) * decay, rel=1e-14)
    np.testing.assert_allclose(ten.zeta, one.zeta, rtol=1e-12, atol=0)
    np.testing.assert_allclose(ten.beta_eq, one.beta_eq, rtol=1e-12, atol=0)


def test_lag_holds_its_state_against_a_changed_command():
    model = actuator(tau=0.05)
    assert model.outputs([900.0, 900.0], [BETA0, BETA0])[0].tolist() == [175.0, 175.0]


def test_stiffness_jump_is_an_energy_impulse():
    model = actuator()
    beta = [BETA0 - 0.2, BETA0 + 0.1]
    model.step(0.002, [500.0, 100.0], [BETA0, BETA0], beta, dbeta=[3.0, -1.0])
    expected = 0.5 * np.array([500.0 - 175.0, 100.0 - 175.0]) * np.array([0.2, 0.1]) ** 2
    np.testing.assert_allclose(model.energy, expected, rtol=1e-14)
    np.testing.assert_allclose(model.power, expected / 0.002, rtol=1e-14)


def test_lag_energy_equals_the_integrated_actuator_power():
    tau, h, beta, dbeta = 0.03, 0.02, 2.6, 1.5
    zeta_t, beta_eq_t = 700.0, 2.8
    model = actuator(tau=tau)
    model.step(h, [zeta_t, zeta_t], [beta_eq_t, beta_eq_t], [beta, beta], [dbeta, dbeta])

    def power(s):  # ½ d² dζ/dt + ζ d dβ_eq/dt along the exact lag, β(s) = β + dβ s
        e = math.exp(-s / tau)
        zeta, beta_eq = zeta_t + (175.0 - zeta_t) * e, beta_eq_t + (BETA0 - beta_eq_t) * e
        d = beta_eq - (beta + dbeta * s)
        return 0.5 * d * d * (zeta_t - zeta) / tau + zeta * d * (beta_eq_t - beta_eq) / tau

    expected = quad(power, 0.0, h, epsabs=0, epsrel=1e-13)[0]
    assert model.energy[0] == pytest.approx(expected, rel=1e-10)
    assert model.power[0] == pytest.approx(expected / h, rel=1e-10)


def test_lag_energy_adds_up_over_substeps():
    one, ten = actuator(tau=0.04), actuator(tau=0.04)
    command, dbeta = ([650.0, 30.0], [2.7, 3.0]), np.array([1.2, -0.8])
    beta = np.array([2.6, 2.9])
    one.step(0.01, *command, beta, dbeta)
    total = np.zeros(2)
    for k in range(10):
        ten.step(0.001, *command, beta + dbeta * 0.001 * k, dbeta)
        total += ten.energy
    np.testing.assert_allclose(total, one.energy, rtol=1e-9)


def test_step_size_must_be_positive():
    with pytest.raises(ValueError, match="step size"):
        actuator().step(0.0, [175.0] * 2, [BETA0] * 2, [BETA0] * 2, [0.0] * 2)


def test_spring_energy_is_eq_14():
    assert spring_energy(200.0, 3.0, 2.5) == pytest.approx(0.5 * 200.0 * 0.25)


# ---------------------------------------------------------------------- the FMU
@pytest.fixture(scope="module")
def knee_fmu(tmp_path_factory):
    fmu = build_fmus(tmp_path_factory.mktemp("knee"), ["KneeActuator"])[0]
    return fmu, extract(str(fmu), unzipdir=str(tmp_path_factory.mktemp("knee_unzipped")))


@pytest.fixture
def fmu(knee_fmu):
    """An instantiated KneeActuator and its value references."""
    path, unzip_dir = knee_fmu
    description = read_model_description(str(path))
    instance = FMU2Slave(guid=description.guid, unzipDirectory=unzip_dir,
                         modelIdentifier="KneeActuator", instanceName="actuator")
    instance.instantiate()
    yield instance, {v.name: v.valueReference for v in description.modelVariables}
    release(instance)


def _initialize(instance, vr, **parameters):
    instance.setupExperiment(startTime=0.0)
    instance.enterInitializationMode()
    for name, value in parameters.items():
        instance.setReal([vr[name]], [value])
    instance.exitInitializationMode()


def test_fmu_is_direct_feedthrough_when_ideal(fmu):
    instance, vr = fmu
    _initialize(instance, vr)
    instance.setReal([vr["zeta_cmd_left"], vr["beta_eq_cmd_right"]], [5000.0, 2.5])
    assert instance.getReal([vr["zeta_left"], vr["beta_eq_right"]]) == [
        IdealActuatorParams().zeta_max, 2.5]


def test_fmu_with_lag_is_not_feedthrough(fmu):
    instance, vr = fmu
    _initialize(instance, vr, tau=0.1)
    instance.setReal([vr["zeta_cmd_left"]], [500.0])
    assert instance.getReal([vr["zeta_left"]]) == [IdealActuatorParams().zeta0]


@pytest.mark.parametrize("tau", [0.0, 0.01])
def test_fmu_reproduces_the_model_exactly(fmu, tau):
    instance, vr = fmu
    _initialize(instance, vr, tau=tau)
    model = actuator(tau=tau, zeta_cmd=[IdealActuatorParams().zeta0] * 2)   # the FMU's start
    h = 1e-3
    for k in range(40):
        t = k * h
        inputs = {"zeta_cmd": [175.0 + 500.0 * math.sin(30.0 * t), 175.0 - 100.0 * t],
                  "beta_eq_cmd": [BETA0 - 0.1 * t, BETA0],
                  "beta": [2.8 + 0.2 * math.sin(8.0 * t), 2.9], "dbeta": [1.6 * math.cos(8.0 * t), 0.0]}
        for prefix, values in inputs.items():
            instance.setReal([vr[f"{prefix}_left"], vr[f"{prefix}_right"]], values)
        instance.doStep(t, h)
        model.step(h, *inputs.values())
        outputs = instance.getReal([vr[n] for n in ("zeta_left", "zeta_right", "beta_eq_left",
                                                    "power_left", "power_right", "E_act_left")])
        zeta, beta_eq = model.outputs(inputs["zeta_cmd"], inputs["beta_eq_cmd"])
        assert outputs == [zeta[0], zeta[1], beta_eq[0], model.power[0], model.power[1],
                           model.energy[0]]
