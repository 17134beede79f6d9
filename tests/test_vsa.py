"""The vsaUT-II knee actuator (paper Sec. V): the model alone (plant/vsa.py) and the
KneeActuator FMU in mode 1 through fmpy (fmus/knee_actuator.py); the flat state (snapshot,
restore, copies) of both knee actuator models."""
import copy
import math
import pickle

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

from plant.ideal_actuator import IdealActuatorParams, IdealKneeActuator
from plant.params import ParameterError
from plant.vsa import (E_EL1, E_EL2, E_JOULE1, E_JOULE2, E_KNEE, E_LOSS1, E_LOSS2, E_PORT1,
                       E_PORT2, E_STOP, ENERGY_NAMES, STEP_OUTPUTS, VsaKneeActuator, VsaParams,
                       lever_stiffness, lever_stiffness_derivative, pivot_for_stiffness)
from tests.fmu_host import Instance

ZETA0 = 196.6                      # N m/rad, Table I (biped)
BETA0 = math.radians(160.0)        # Table I (biped)
FMI2_STATUS_ERROR = 3


def model(zeta_cmd=ZETA0, beta_eq_cmd=BETA0, **params):
    return VsaKneeActuator(VsaParams(**params), [zeta_cmd] * 2, [beta_eq_cmd] * 2)


def run(actuator, h, n, zeta_cmd, beta_eq_cmd, beta, dbeta=(0.0, 0.0)):
    """n steps of h with held commands; the knee angle moves linearly with rate dbeta.
    Returns the stiffness and the motor-1 mean electrical power after each step."""
    beta, dbeta = np.array(beta, dtype=float), np.array(dbeta, dtype=float)
    zeta, power = [], []
    for _ in range(n):
        actuator.step(h, zeta_cmd, beta_eq_cmd, beta, dbeta)
        beta = beta + dbeta * h
        zeta.append(actuator.zeta.copy())
        power.append(actuator.step_energies[:, E_EL1] / h)
    return np.array(zeta), np.array(power), beta


# ---------------------------------------------------------------------- stiffness map
def test_stiffness_map_is_monotone_and_covers_the_paper_range():
    params = VsaParams()
    p = np.linspace(params.p_min, params.p_max, 2001)
    zeta = lever_stiffness(params, p)
    assert np.all(np.diff(zeta) < 0.0)
    assert zeta[-1] == 0.0 and params.zeta_range == (0.0, pytest.approx(1250.0))
    assert zeta[0] >= ZETA0 + 1000.0         # Sec. VII-B: u in [-zeta0, 1000]
    assert np.all((zeta >= 0.0) & (zeta <= zeta[0]))
    np.testing.assert_allclose(lever_stiffness(params, pivot_for_stiffness(params, zeta)),
                               zeta, rtol=1e-12, atol=1e-9)
    fd = (lever_stiffness(params, p[1:-1] + 1e-7) - lever_stiffness(params, p[1:-1] - 1e-7)) / 2e-7
    np.testing.assert_allclose(lever_stiffness_derivative(params, p[1:-1]), fd, rtol=1e-5, atol=1e-2)


def test_pivot_set_point_is_limited_to_the_travel():
    params = VsaParams()
    assert pivot_for_stiffness(params, [-50.0, 0.0, 1e6]).tolist() == \
        [params.p_max, params.p_max, params.p_min]


@pytest.mark.parametrize("params, name", [
    ({"p_min": 0.08}, "p_min"), ({"p_max": 0.09}, "p_max"), ({"p_min": 0.0}, "p_min"),
    ({"eta1": 1.2}, "eta1"), ({"eta2": 0.0}, "eta2"), ({"substep": 0.01}, "substep"),
    ({"K0": -1.0}, "K0"), ({"m1_R": math.nan}, "m1_R"), ({"m2_b": -1e-6}, "m2_b"),
    ({"gear2_ratio": math.inf}, "gear2_ratio"),
])
def test_invalid_parameters_are_named(params, name):
    with pytest.raises(ParameterError, match=f"parameter {name} = .* valid range"):
        VsaParams(**params)


# ---------------------------------------------------------------------- step response
def test_stiffness_step_is_followed_with_plausible_rise_time_and_power():
    """ζ0 → ζ0 + 500 N m/rad with the knee at its equilibrium (numbers in docs/vsa.md)."""
    h = 1e-3
    zeta, power, _ = run(model(), h, 500, [ZETA0 + 500.0, ZETA0], [BETA0] * 2, [BETA0] * 2)
    t = h * np.arange(1, len(zeta) + 1)
    left = zeta[:, 0]
    t10 = t[np.argmax(left >= ZETA0 + 50.0)]
    t90 = t[np.argmax(left >= ZETA0 + 450.0)]
    assert 0.08 < t90 - t10 < 0.2                       # measured 0.133 s
    assert left.max() <= ZETA0 + 500.0 + 1e-6           # no overshoot
    assert left[-1] == pytest.approx(ZETA0 + 500.0, abs=0.5)
    assert 3.0 < power[:, 0].max() < 20.0               # measured 7.4 W; paper: ≲ 20 W
    np.testing.assert_allclose(zeta[:, 1], ZETA0, rtol=1e-12)  # the other knee holds
    # With the knee deflected the pivot also works against the spring: more power
    deflected, power_d, _ = run(model(), h, 500, [ZETA0 + 500.0, ZETA0], [BETA0] * 2,
                                [BETA0 - 0.05] * 2)
    assert power[:, 0].max() < power_d[:, 0].max() < 60.0


def test_stiffness_stays_in_range_when_commanded_outside():
    h = 1e-4
    actuator = model()
    zeta_max = actuator.params.zeta_range[1]
    zeta, _, _ = run(actuator, h, 8000, [5000.0, -300.0], [BETA0] * 2, [BETA0 - 0.01] * 2)
    assert np.all((zeta >= 0.0) & (zeta <= zeta_max))
    assert zeta[-1, 0] == pytest.approx(zeta_max, rel=1e-3)
    assert zeta[-1, 1] == pytest.approx(0.0, abs=1e-3)
    assert np.all((actuator.p >= actuator.params.p_min) & (actuator.p <= actuator.params.p_max))


def test_hard_stop_catches_the_pivot_and_absorbs_its_kinetic_energy():
    actuator = model(zeta_cmd=1200.0)
    params = actuator.params
    actuator.dp[:] = [-0.3, 0.3]                         # flung towards the stiff/soft stop
    actuator.p[1] = pivot_for_stiffness(params, 0.05)
    p_at_rest = actuator.p.copy()
    beta = [BETA0 - 0.03, BETA0 + 0.03]
    before = actuator.kinetic_energy() + actuator.spring_energy(beta)
    zeta, _, _ = run(actuator, 1e-4, 3000, [5000.0, 0.05], [BETA0] * 2, beta)
    assert actuator.energies[0, E_STOP] > 0.0 and actuator.energies[1, E_STOP] > 0.0
    assert np.all(zeta <= params.zeta_range[1]) and np.all(zeta >= 0.0)
    assert zeta[-1, 0] == params.zeta_range[1]          # sits on the stiff stop
    assert np.all(actuator.p <= params.p_max)           # hit the soft stop ...
    assert actuator.p[1] == pytest.approx(p_at_rest[1], abs=1e-4)   # ... and came back
    _assert_energy_balance(actuator, before, beta, rtol=1e-6)


# ---------------------------------------------------------------------- numerics
def _commands(k):
    """Piecewise-constant commands, one value per ms."""
    t = 1e-3 * k
    return ([ZETA0 + 300.0 + 400.0 * math.sin(7.0 * t), ZETA0 + 800.0 * (t > 0.1)],
            [BETA0 - 0.4 * (math.sin(5.0 * t) > 0.0), BETA0 + 0.1 * math.sin(11.0 * t)])


@pytest.mark.parametrize("substeps_per_step", [1, 2, 5])
def test_result_does_not_depend_on_the_communication_step(substeps_per_step):
    """1 ms steps against steps of 1, 2 or 5 sub-steps of 50 µs (multiples of the sub-step)."""
    coarse, fine = model(), model()
    beta, dbeta = np.array([BETA0 - 0.05, BETA0 + 0.03]), np.array([1.5, -0.7])
    h_fine = substeps_per_step * coarse.params.substep
    n_fine = round(1e-3 / h_fine)
    for k in range(300):
        zeta_cmd, beta_eq_cmd = _commands(k)
        b0 = beta + dbeta * 1e-3 * k             # a knee angle linear in time
        coarse.step(1e-3, zeta_cmd, beta_eq_cmd, b0, dbeta)
        for j in range(n_fine):
            fine.step(h_fine, zeta_cmd, beta_eq_cmd, b0 + dbeta * h_fine * j, dbeta)
    assert coarse.time == pytest.approx(fine.time, rel=1e-12)
    for name in ("p", "dp", "beta_eq", "dbeta_eq"):
        a, b = getattr(coarse, name), getattr(fine, name)
        np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-9 * np.abs(a).max())
    np.testing.assert_allclose(coarse.zeta, fine.zeta, rtol=1e-6)
    np.testing.assert_allclose(coarse.energies, fine.energies, rtol=1e-6, atol=1e-6)


def test_float_interface_is_step_and_the_state_attributes_to_the_bit():
    """step_knees (eight floats, what the KneeActuator component has) is step on (left,
    right) pairs; knee_values is (zeta, beta_eq, p) as floats."""
    pairs, floats = model(), model()
    for k in range(120):
        zeta_cmd, beta_eq_cmd = _commands(k)
        beta, dbeta = [BETA0 - 0.05 * math.sin(0.01 * k), BETA0 + 0.02], [0.8, -0.3]
        pairs.step(1e-3, zeta_cmd, beta_eq_cmd, beta, dbeta)
        floats.step_knees(1e-3, *zeta_cmd, *beta_eq_cmd, *beta, *dbeta)
        np.testing.assert_array_equal(floats.snapshot(), pairs.snapshot())
        values = floats.knee_values()
        assert all(type(v) is float for v in values)
        assert values == (*pairs.zeta.tolist(), *pairs.beta_eq.tolist(), *pairs.p.tolist())
    with pytest.raises(ValueError, match="step size"):
        floats.step_knees(0.0, *zeta_cmd, *beta_eq_cmd, *beta, *dbeta)


def _assert_energy_balance(actuator, before, beta, rtol):
    e = actuator.energies
    supplied = e[:, E_EL1] + e[:, E_EL2]
    stored = actuator.spring_energy(beta) + actuator.kinetic_energy() - before
    spent = e[:, E_LOSS1] + e[:, E_LOSS2] + e[:, E_STOP] + e[:, E_KNEE]
    scale = np.abs(e).sum(axis=1)
    np.testing.assert_allclose(supplied, stored + spent, rtol=0, atol=rtol * scale.max())


def test_motor_work_equals_stored_energy_plus_losses():
    actuator = model()
    beta = np.array([BETA0 - 0.05, BETA0 + 0.03])
    before = actuator.kinetic_energy() + actuator.spring_energy(beta)
    spring0 = actuator.spring_energy(beta)
    h = 1e-3
    for k in range(600):
        t = k * h
        zeta_cmd, beta_eq_cmd = _commands(k)
        dbeta = np.array([2.0 * math.cos(6.0 * t), -1.5 * math.sin(9.0 * t)])
        actuator.step(h, zeta_cmd, beta_eq_cmd, beta, dbeta)
        beta = beta + dbeta * h               # continuous, piecewise-linear knee angle
    e = actuator.energies
    assert np.all(e[:, E_LOSS1] > 0.0) and np.all(e[:, E_LOSS2] > 0.0)
    # the winding's share of the drive losses: positive, below them (gear friction is too)
    assert np.all(0.0 < e[:, E_JOULE1]) and np.all(e[:, E_JOULE1] < e[:, E_LOSS1])
    assert np.all(0.0 < e[:, E_JOULE2]) and np.all(e[:, E_JOULE2] < e[:, E_LOSS2])
    assert np.abs(e[:, E_KNEE]).max() > 1.0 and np.abs(e[:, E_PORT1]).max() > 0.5
    _assert_energy_balance(actuator, before, beta, rtol=1e-7)
    np.testing.assert_allclose(e[:, E_PORT1] + e[:, E_PORT2],
                               actuator.spring_energy(beta) - spring0 + e[:, E_KNEE],
                               rtol=0, atol=1e-6)


def test_holding_a_deflected_knee_is_a_steady_state_that_costs_joule_heat():
    """At rest on the commands with the knee held deflected, both drives hold the spring
    load: nothing moves, no mechanical work is done, and each motor's electrical power is
    the Joule heat R i² of its holding current, i1 = F_p/(G1 k_t1), i2 = ζ φ/(N2 k_t2)."""
    zeta_cmd, phi = 700.0, np.array([0.05, -0.03])
    actuator = model(zeta_cmd=zeta_cmd)
    params = actuator.params
    p0, beta = actuator.p.copy(), BETA0 - phi
    h, n = 1e-3, 200
    run(actuator, h, n, [zeta_cmd] * 2, [BETA0] * 2, beta)
    np.testing.assert_allclose(actuator.p, p0, rtol=1e-12)
    np.testing.assert_allclose(actuator.beta_eq, BETA0, rtol=1e-12)
    np.testing.assert_allclose(np.abs(actuator.dp).max() + np.abs(actuator.dbeta_eq).max(), 0.0,
                               atol=1e-12)
    zeta = actuator.zeta
    force_p = -0.5 * lever_stiffness_derivative(params, p0) * phi ** 2
    i1 = force_p / (params.pivot_gain * params.m1_kt)
    i2 = zeta * phi / (params.gear2_ratio * params.m2_kt)
    assert np.all(np.abs(i2) < params.m2_i_max)     # held, not back-driven
    powers = actuator.mean_powers(h)
    np.testing.assert_allclose(powers["el1"], params.m1_R * i1 ** 2, rtol=1e-9)
    np.testing.assert_allclose(powers["el2"], params.m2_R * i2 ** 2, rtol=1e-9)
    np.testing.assert_allclose(powers["loss1"], powers["el1"], rtol=1e-9)
    np.testing.assert_allclose(powers["loss2"], powers["el2"], rtol=1e-9)
    np.testing.assert_allclose(powers["joule1"], powers["el1"], rtol=1e-9)   # no friction at rest
    np.testing.assert_allclose(powers["joule2"], powers["el2"], rtol=1e-9)
    out = actuator.step_outputs(np.empty(2 * len(STEP_OUTPUTS)), h, *[zeta_cmd] * 2,
                                *[BETA0] * 2, *beta, 0.0, 0.0).reshape(2, -1)
    np.testing.assert_allclose(out[:, STEP_OUTPUTS.index("current_stiffness")], np.abs(i1),
                               rtol=1e-9)
    np.testing.assert_allclose(out[:, STEP_OUTPUTS.index("current_equilibrium")], np.abs(i2),
                               rtol=1e-9)
    for name in ("port1", "port2", "knee", "stop"):
        np.testing.assert_allclose(actuator.energies[:, ENERGY_NAMES.index(name)], 0.0,
                                   atol=1e-9)
    assert actuator.time == pytest.approx((n + 1) * h, rel=1e-12)


def test_equilibrium_tracks_against_the_spring_load():
    actuator = model(zeta_cmd=800.0)
    beta = [BETA0 - 0.25, BETA0 + 0.05]             # spring torques -40 and +24 N m at the end
    run(actuator, 1e-3, 500, [800.0] * 2, [BETA0 - 0.2, BETA0 + 0.08], beta)
    # PD + feedforward: the loaded gear friction makes the last 1e-4 rad creep
    np.testing.assert_allclose(actuator.beta_eq, [BETA0 - 0.2, BETA0 + 0.08], atol=3e-4)
    np.testing.assert_allclose(actuator.knee_torque(beta),
                               actuator.zeta * (actuator.beta_eq - np.array(beta)), rtol=1e-15)
    assert actuator.knee_torque(beta)[0] > 0.0      # β_eq > β: the spring extends the knee


def test_spring_load_beyond_the_holding_torque_back_drives_the_equilibrium():
    actuator = model(zeta_cmd=800.0)
    params = actuator.params
    holding = params.m2_i_max * params.m2_kt * params.gear2_ratio     # N m at rest
    beta = [BETA0 - 1.5 * holding / 800.0, BETA0]
    run(actuator, 1e-3, 300, [800.0] * 2, [BETA0] * 2, beta)
    # the spring pushes β_eq towards β until its torque is what the motor can hold
    assert actuator.beta_eq[0] < BETA0 - 0.2 * holding / 800.0
    # at rest it is exactly the holding torque; while creeping the gear friction helps
    eta = params.eta2
    assert 0.99 * holding < actuator.knee_torque(beta)[0] < holding / (2.0 - 1.0 / eta)


def leg_retraction(duration=0.12, h=1e-4, t_end=0.5):
    """A minimum-jerk equilibrium command β0 → β_ret (Table I) over ``duration`` at ζ0; the
    knee drives a free lower leg, J = 0.064 kg m² about the knee (0.779 kg, Table I; COM
    0.25 m below the knee, J_COM = m λ2²/12), integrated with symplectic Euler.
    Returns the peak electrical power of motor 2 (W) and the final β_eq and β."""
    beta_ret, inertia = math.radians(137.5), 0.779 * (0.25 ** 2 + 0.495 ** 2 / 12.0)
    actuator = model()
    beta, dbeta, peak = BETA0, 0.0, 0.0
    for k in range(round(t_end / h)):
        s = min(k * h / duration, 1.0)
        command = BETA0 + (beta_ret - BETA0) * (10 * s**3 - 15 * s**4 + 6 * s**5)
        actuator.step(h, [ZETA0] * 2, [command, BETA0], [beta, BETA0], [dbeta, 0.0])
        beta_next = beta + dbeta * h
        dbeta += h * actuator.knee_torque([beta_next, BETA0])[0] / inertia
        beta = beta_next
        peak = max(peak, actuator.step_energies[0, E_EL2] / h)
    return peak, actuator.beta_eq[0], beta


def test_leg_retraction_power_is_of_the_order_of_the_paper():
    """Paper Sec. VII-B: equilibrium power peaks up to 150 W during retraction."""
    peak, beta_eq, beta = leg_retraction()
    assert 30.0 < peak < 400.0                          # measured 98 W
    assert beta_eq == pytest.approx(math.radians(137.5), abs=1e-3)


# ---------------------------------------------------------------------- state
# Both knee actuator models keep their whole state in one flat array (snapshot/restore).
ACTUATORS = {"vsa": model,
             "ideal_lag": lambda: IdealKneeActuator(IdealActuatorParams(tau=0.02),
                                                    [ZETA0] * 2, [BETA0] * 2)}


def _drive(actuator, k0, n):
    """n steps of 1 ms from step k0 on; returns the outputs and the state after each."""
    rows = []
    for k in range(k0, k0 + n):
        zeta_cmd, beta_eq_cmd = _commands(k)
        t = 1e-3 * k
        actuator.step(1e-3, zeta_cmd, beta_eq_cmd, [BETA0 - 0.1 * math.sin(8.0 * t), BETA0],
                      [0.8 * math.cos(8.0 * t), 0.2])
        rows.append(np.concatenate([*actuator.outputs(zeta_cmd, beta_eq_cmd),
                                    actuator.snapshot()]))
    return np.array(rows)


@pytest.mark.parametrize("kind", ACTUATORS)
def test_restore_puts_back_the_whole_state(kind):
    actuator = ACTUATORS[kind]()
    _drive(actuator, 0, 60)
    snap = actuator.snapshot()
    first = _drive(actuator, 60, 40)
    assert not np.array_equal(actuator.snapshot(), snap)    # the snapshot is a copy
    for _ in range(2):                                      # restorable more than once
        actuator.restore(snap)
        np.testing.assert_array_equal(_drive(actuator, 60, 40), first)
    with pytest.raises(ValueError, match="snapshot has shape"):
        actuator.restore(snap[:-1])


@pytest.mark.parametrize("kind", ACTUATORS)
def test_copies_are_independent_and_their_attributes_follow_their_own_state(kind):
    actuator = ACTUATORS[kind]()
    _drive(actuator, 0, 30)
    for clone in (copy.deepcopy(actuator), pickle.loads(pickle.dumps(actuator))):
        before = actuator.snapshot()
        np.testing.assert_array_equal(clone.snapshot(), before)
        _drive(clone, 30, 20)
        np.testing.assert_array_equal(actuator.snapshot(), before)
        clone.beta_eq = [1.0, 2.0]                          # attributes write the state,
        clone.beta_eq[1] += 0.5                             # also through the view
        assert clone.outputs([ZETA0] * 2, [BETA0] * 2)[1].tolist() == [1.0, 2.5]
        np.testing.assert_array_equal(actuator.snapshot(), before)
    if kind == "vsa":
        assert actuator.time == pytest.approx(0.03) and clone.time == pytest.approx(0.05)


# ---------------------------------------------------------------------- the FMU, mode 1
@pytest.fixture
def vsa_fmu(fmu_dir, unzipped):
    instance = Instance(fmu_dir / "KneeActuator.fmu", unzipped["KneeActuator"], "vsa")
    yield instance
    instance.close()


OUTPUTS = [f"{prefix}_{leg}" for prefix in ("zeta", "beta_eq", "pivot", "power", "E_act",
                                            "power_stiffness", "power_equilibrium",
                                            "current_stiffness", "current_equilibrium")
           for leg in ("left", "right")]


def _fmu_inputs(k, h):
    t = k * h
    zeta_cmd, beta_eq_cmd = _commands(k)
    return {"zeta_cmd": zeta_cmd, "beta_eq_cmd": beta_eq_cmd,
            "beta": [BETA0 - 0.05 + 0.1 * math.sin(8.0 * t), BETA0],
            "dbeta": [0.8 * math.cos(8.0 * t), 0.0]}


def _set_inputs(instance, inputs):
    instance.set(**{f"{prefix}_{leg}": value for prefix, values in inputs.items()
                    for leg, value in zip(("left", "right"), values)})


def test_fmu_mode_1_matches_the_model_exactly(vsa_fmu):
    vsa_fmu.initialize(mode=1, zeta_cmd_left=ZETA0, zeta_cmd_right=ZETA0,
                       beta_eq_cmd_left=BETA0, beta_eq_cmd_right=BETA0)
    reference = model()
    assert vsa_fmu.get_reals(["zeta_left", "pivot_left"]) == \
        [float(reference.zeta[0]), float(reference.p[0])]
    h = 1e-3
    for k in range(150):
        inputs = _fmu_inputs(k, h)
        _set_inputs(vsa_fmu, inputs)
        # mode 1 is not direct feedthrough: the command does not show before the step
        assert vsa_fmu.get_reals(["zeta_left"]) == [float(reference.zeta[0])]
        vsa_fmu.fmu.doStep(k * h, h)
        reference.step(h, *inputs.values())
        e = reference.step_energies
        params = reference.params
        rms = [[math.sqrt(e[leg, column] * (1.0 / resistance / h)) for leg in range(2)]
               for column, resistance in ((E_JOULE1, params.m1_R), (E_JOULE2, params.m2_R))]
        expected = np.array([reference.zeta, reference.beta_eq, reference.p,
                             (e[:, E_PORT1] + e[:, E_PORT2]) / h, e[:, E_PORT1] + e[:, E_PORT2],
                             e[:, E_EL1] / h, e[:, E_EL2] / h, *rms]).ravel().tolist()
        assert vsa_fmu.get_reals(OUTPUTS) == expected


def test_fmu_mode_1_rollback_is_bit_identical(vsa_fmu):
    vsa_fmu.initialize(mode=1)
    h = 1e-3
    for k in range(40):
        _set_inputs(vsa_fmu, _fmu_inputs(k, h))
        vsa_fmu.fmu.doStep(k * h, h)
    state = vsa_fmu.fmu.getFMUstate()
    serialised = vsa_fmu.fmu.serializeFMUstate(state)

    def restep():
        rows = []
        for k in range(40, 80):
            _set_inputs(vsa_fmu, _fmu_inputs(k, h))
            vsa_fmu.fmu.doStep(k * h, h)
            rows.append(vsa_fmu.get_reals(OUTPUTS))
        return rows

    first = restep()
    vsa_fmu.fmu.setFMUstate(state)
    second = restep()
    vsa_fmu.fmu.setFMUstate(vsa_fmu.fmu.deSerializeFMUstate(serialised))
    third = restep()
    assert first == second == third
    vsa_fmu.fmu.freeFMUstate(state)


def test_fmu_validates_clean_and_declares_the_new_outputs(fmu_dir):
    fmu = fmu_dir / "KneeActuator.fmu"
    assert validate_fmu(str(fmu)) == []
    variables = {v.name: v for v in read_model_description(str(fmu)).modelVariables}
    for name in [*OUTPUTS, "vsa_K0", "vsa_p_min", "vsa_m2_i_max", "vsa_substep"]:
        assert variables[name].unit and variables[name].description, name
    for leg in ("left", "right"):
        assert variables[f"power_stiffness_{leg}"].unit == "W"
        assert variables[f"pivot_{leg}"].unit == "m"
        assert variables[f"current_stiffness_{leg}"].unit == "A"


@pytest.mark.parametrize("parameters, expected", [
    ({"mode": 1, "vsa_p_min": 0.08},
     "parameter vsa_p_min = 0.08 is outside its valid range (0, vsa_p_max = 0.07)"),
    ({"mode": 1, "vsa_eta2": 1.5}, "parameter vsa_eta2 = 1.5 is outside its valid range (0, 1]"),
    ({"mode": 1, "vsa_m1_i_max": -2.0},
     "parameter vsa_m1_i_max = -2.0 is outside its valid range (0, inf)"),
    ({"mode": 2}, "parameter mode = 2 is outside its valid range {0 (ideal), 1 (vsaUT-II)}"),
])
def test_fmu_bad_parameters_fail_initialisation_named(vsa_fmu, parameters, expected):
    with pytest.raises(FMICallException) as failure:
        vsa_fmu.initialize(**parameters)
    assert failure.value.function == "fmi2ExitInitializationMode"
    assert failure.value.status == FMI2_STATUS_ERROR
    assert expected in vsa_fmu.log


def test_fmu_mode_0_reports_no_motor_powers(vsa_fmu):
    vsa_fmu.initialize()
    vsa_fmu.set(zeta_cmd_left=600.0, beta_left=BETA0 - 0.1)
    vsa_fmu.fmu.doStep(0.0, 1e-3)
    assert vsa_fmu.get_reals(["zeta_left", "pivot_left", "power_stiffness_left",
                              "power_equilibrium_left", "current_stiffness_left",
                              "current_equilibrium_left"]) == [600.0, 0.0, 0.0, 0.0, 0.0, 0.0]
