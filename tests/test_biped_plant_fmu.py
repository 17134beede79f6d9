"""BipedPlant FMU alone through fmpy: agreement with the model code, rollback, bad input."""
import math

import numpy as np
import pytest

from plant.biped import BipedSimulator
from plant.biped_model import BipedParams
from tests.fmu_host import Instance

STATE = ["x", "y", "vx", "vy", "theta_left", "theta_right", "beta_left", "beta_right"]


@pytest.fixture
def biped(fmu_dir, unzipped):
    instance = Instance(fmu_dir / "BipedPlant.fmu", unzipped["BipedPlant"], name="biped")
    yield instance
    instance.close()


def hip_hold(out):
    """A PD command holding the standing hip angle (what a controller would send)."""
    return -40.0 * (out["hip_angle"] - HOLD["angle"]) - 2.0 * out["dhip_angle"]


HOLD = {"angle": BipedSimulator.standing().outputs()["hip_angle"]}


def test_fmu_matches_the_model_code(biped):
    """A 2 cm drop onto both feet, 0.12 s on a 1 ms grid with a sampled hip PD command."""
    biped.initialize(drop=0.02)
    sim = BipedSimulator.standing(drop=0.02)
    worst = 0.0
    for k in range(120):
        t = k * 1e-3
        cmd = hip_hold(sim.outputs())
        biped.set(hip_torque_cmd=cmd)
        sim.set_hip_torque(cmd)
        biped.fmu.doStep(t, 1e-3)
        sim.advance(t + 1e-3)
        out = sim.outputs()
        worst = max(worst, max(abs(a - out[n]) for a, n in zip(biped.get_reals(STATE), STATE)))
    assert worst < 1e-9
    assert biped.get("phase") == 2 and out["Fn_left"] > 0 and out["Fn_right"] > 0


def test_rollback_is_bit_identical(biped):
    biped.initialize(drop=0.01)
    for k in range(20):
        biped.fmu.doStep(k * 1e-3, 1e-3)
    state = biped.fmu.getFMUstate()

    def drive():
        rows = []
        for k in range(20, 60):
            biped.set(hip_torque_cmd=3.0 * math.sin(k * 0.1), zeta_left=196.6 + k)
            biped.fmu.doStep(k * 1e-3, 1e-3)
            rows.append(biped.get_reals(STATE + ["Fn_left", "E_total"]))
        return np.array(rows)

    first = drive()
    biped.fmu.setFMUstate(state)
    second = drive()
    biped.fmu.freeFMUstate(state)
    assert np.array_equal(first, second)


@pytest.mark.parametrize("params, name", [(dict(m_lower=-1.0), "m_lower"),
                                          (dict(contact_mu=-0.1), "mu"),
                                          (dict(gear_ratio=0.0), "gear_ratio")])
def test_bad_parameter_fails_initialisation_naming_it(fmu_dir, unzipped, params, name):
    biped = Instance(fmu_dir / "BipedPlant.fmu", unzipped["BipedPlant"], name="bad")
    with pytest.raises(Exception):
        biped.initialize(**params)
    assert name in biped.log
    biped.close()


@pytest.mark.parametrize("mode", [0, 1])
def test_biped_stands_on_its_knee_actuators_under_the_master(fmu_dir, mode):
    """BipedPlant + KneeActuator (ideal, or the vsaUT-II model) under the master: a 2 cm
    drop onto both feet; the knees hold the robot (no hip torque: it may not stay for long)."""
    from orchestration.cli import SYSTEMS_DIR
    from orchestration.master import run
    from orchestration.system import load_system
    system = load_system(SYSTEMS_DIR / "biped_drop.json")
    system.component("actuator").parameters["mode"] = mode
    result = run(system, fmu_dir, stop_time=0.25)
    assert result.stop_reason == "stop_time", result.failure_message
    touchdowns = [e.time for e in result.events if e.indicator == "ev_touchdown"]
    assert touchdowns and 0.05 < touchdowns[0] < 0.08          # a 2 cm fall takes 64 ms
    assert np.all(result["plant.y"] > 0.8)
    zeta = result["actuator.zeta_left"]
    assert np.max(np.abs(zeta - 196.6)) < (1e-9 if mode == 0 else 5.0)
    if mode == 1:
        assert np.max(np.abs(result["actuator.power_equilibrium_left"])) > 0.0


def test_parameters_for_round_trips_model_parameters():
    """BipedParams -> FMU parameter values -> the BipedParams the FMU runs."""
    from plant.components import BIPED_MODEL_PARAMETERS as MODEL_PARAMETERS, biped_params_from as params_from, biped_parameters_for as parameters_for
    from plant.contact import ContactParams
    assert parameters_for(BipedParams()) == {}
    params = BipedParams(b_knee=1.0, m_lower=0.8, contact=ContactParams(k=1e6))
    values = parameters_for(params)
    assert values == {"b_knee": 1.0, "m_lower": 0.8, "contact_k": 1e6}
    defaults = BipedParams()
    full = {name: getattr({"p": defaults, "c": defaults.contact, "m": defaults.motor}[w], k)
            for name, (w, k) in MODEL_PARAMETERS.items()}
    assert params_from({**full, **values}) == params
    with pytest.raises(ValueError, match="does not expose"):
        parameters_for(BipedParams(beta_max=3.0))
