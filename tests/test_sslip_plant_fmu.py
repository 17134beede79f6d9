"""SslipPlant FMU alone through fmpy: one natural step, agreement with the model code,
rollback, communication-step independence, bad parameters and inputs."""
import math

import numpy as np
import pytest

from plant.components import SSLIP_REAL_OUTPUTS as REAL_OUTPUTS
from plant.sslip import SslipSimulator
from tests.conftest import vlo_state_si
from tests.fmu_host import Instance

STATE = ["x", "y", "vx", "vy"]


@pytest.fixture
def plant(fmu_dir, unzipped):
    instance = Instance(fmu_dir / "SslipPlant.fmu", unzipped["SslipPlant"], name="plant")
    yield instance
    instance.close()


def start(plant, gait, **params):
    y0, vx0, vy0 = vlo_state_si(gait)
    plant.initialize(y0=y0, vx0=vx0, vy0=vy0, alpha0_init=gait.alpha0, **params)
    plant.set(alpha0_next=gait.alpha0)


def run_until_step(plant, h=1e-3, t_max=2.0):
    """Step on the grid until the first VLO after a lift-off; return (t, outputs) there."""
    t, prev_vlo = 0.0, plant.get("ev_vlo")
    while t < t_max:
        plant.fmu.doStep(t, h)
        t += h
        vlo, steps = plant.get("ev_vlo"), plant.get("steps")
        if steps >= 1 and prev_vlo < 0 <= vlo:
            return t, vlo
        prev_vlo = vlo
    raise AssertionError("no VLO reached")


def test_natural_gait_step_returns_to_vlo(plant, slow_gait):
    """Step through a whole gait period with one doStep of exactly T: back at VLO (1e-8 n.)."""
    start(plant, slow_gait, rtol=1e-12, atol=1e-13)
    si = slow_gait.to_si()
    plant.fmu.doStep(0.0, si["period"])
    L0, v = si["L0"], math.sqrt(9.81 * si["L0"])
    y, vx, vy = plant.get_reals(["y", "vx", "vy"])
    assert abs(y - si["y0"]) / L0 < 1e-8
    assert abs(vx - si["vx0"]) / v < 1e-8 and abs(vy - si["vy0"]) / v < 1e-8
    assert plant.get("x") == pytest.approx(si["step_length"], abs=1e-8 * L0)
    assert plant.get("stance_leg") == 1 and plant.get("steps") == 1


def test_matches_the_model_code_on_the_grid(plant, slow_gait, paper_params):
    start(plant, slow_gait)
    y0, vx0, vy0 = vlo_state_si(slow_gait)
    sim = SslipSimulator(paper_params, y0, vx0, vy0, slow_gait.alpha0)
    worst = 0.0
    for k in range(1200):
        t = k * 1e-3
        plant.fmu.doStep(t, 1e-3)
        sim.advance(t + 1e-3)
        worst = max(worst, np.max(np.abs(np.subtract(plant.get_reals(STATE), sim.state_tuple()))))
    assert worst < 1e-9
    assert plant.get("phase") == sim.phase and plant.get("steps") == sim.liftoffs == 2


def test_rollback_is_bit_identical(plant, slow_gait):
    start(plant, slow_gait)
    names = [n for n, _, _ in REAL_OUTPUTS]

    def drive(steps):
        rows = []
        for k in steps:
            plant.set(zeta_left=175.0 + 30 * math.sin(k * 0.01))
            plant.fmu.doStep(k * 1e-3, 1e-3)
            rows.append(plant.get_reals(names))
        return np.array(rows)

    drive(range(150))
    state = plant.fmu.getFMUstate()
    first = drive(range(150, 600))
    plant.fmu.setFMUstate(state)
    second = drive(range(150, 600))
    plant.fmu.freeFMUstate(state)
    assert np.array_equal(first, second) and plant.get("steps") >= 1


def test_trajectory_independent_of_communication_step(fmu_dir, unzipped, slow_gait):
    results = []
    for h in (1e-3, 1e-4):
        plant = Instance(fmu_dir / "SslipPlant.fmu", unzipped["SslipPlant"], name=f"p{h}")
        start(plant, slow_gait)
        n = int(round(0.8 / h))
        for k in range(n):
            plant.fmu.doStep(k * h, h)
        results.append(plant.get_reals(STATE))
        plant.close()
    assert np.max(np.abs(np.subtract(*results))) < 1e-6


@pytest.mark.parametrize("params, name", [
    (dict(m=-1.0), "m"), (dict(lam1=0.0), "lam1"), (dict(beta0=4.0), "beta0"),
    (dict(alpha0_init=2.0), "alpha0"), (dict(y0=1.5), "y0"), (dict(rtol=0.0), "rtol"),
])
def test_bad_parameter_fails_initialisation_naming_it(fmu_dir, unzipped, params, name):
    plant = Instance(fmu_dir / "SslipPlant.fmu", unzipped["SslipPlant"], name="bad")
    with pytest.raises(Exception):
        plant.initialize(**params)
    assert name in plant.log and "failed" in plant.log
    plant.close()


def test_fall_terminates_with_a_log_line(plant, slow_gait):
    start(plant, slow_gait)
    plant.set(zeta_left=17.0, zeta_right=17.0)
    t = 0.0
    with pytest.raises(Exception):   # fmi2Discard: fmpy raises on the non-OK status
        while t < 3.0:
            plant.fmu.doStep(t, 1e-3)
            t += 1e-3
    assert plant.get("phase") == 4 and "fall" in plant.log


def test_nan_input_rejects_the_step(plant, slow_gait):
    start(plant, slow_gait)
    plant.set(zeta_right=math.nan)
    with pytest.raises(Exception):
        plant.fmu.doStep(0.0, 1e-3)
    assert "zeta_right" in plant.log
