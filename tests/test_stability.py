"""Stability of the S-SLIP gaits (orchestration.stability): multipliers checked against an
independent formulation, the nonlinear map, the h → 0 limit and each other."""
import json

import numpy as np
import pytest

from orchestration.cli import main
from orchestration.robustness import Gait, gait_system
from controller.references import PAPER_GAITS as GAITS
from orchestration.stability import (DISTURBANCES, ClosedLoopMap, ControlledGait,
                                     fixed_point, gait_sensitivity_norm, linearise,
                                     open_loop_multipliers, open_loop_multipliers_ivp,
                                     stability, terrain_sensitivity_norm)
from orchestration.system import load_system


@pytest.mark.parametrize("gait", sorted(GAITS))
def test_open_loop_multipliers_agree_with_a_solve_ivp_map(gait):
    kernel = open_loop_multipliers(GAITS[gait])
    ivp = open_loop_multipliers_ivp(GAITS[gait])
    assert np.max(np.abs(np.array(kernel) - np.array(ivp))) < 1e-6
    assert max(abs(m) for m in kernel) > 1.0          # the natural gaits are unstable


@pytest.fixture(scope="module", params=sorted(GAITS))
def closed_loop(request):
    step_map = ClosedLoopMap(ControlledGait.of_gait(request.param))
    z = fixed_point(step_map, step_map.natural_vlo, step_map.scale)
    return step_map, z, linearise(step_map, z, step_map.scale)


def test_the_controller_makes_each_gait_stable(closed_loop):
    step_map, z, lin = closed_loop
    assert max(abs(m) for m in lin.multipliers) < 0.9
    # and the gait it stabilises is the natural one, to within the sampling's effect
    assert np.max(np.abs((z - step_map.natural_vlo) / step_map.scale)) < 1e-3


def test_iterating_the_map_reaches_the_newton_fixed_point(closed_loop):
    step_map, z, lin = closed_loop
    rate = max(abs(m) for m in lin.multipliers)
    state = step_map.natural_vlo
    steps = int(np.ceil(np.log(1e-11) / np.log(rate))) + 5
    for _ in range(steps):
        state = step_map(state).z
    assert np.max(np.abs((state - z) / step_map.scale)) < 1e-9


def test_multipliers_are_on_their_plateau_at_the_reported_perturbation(closed_loop):
    step_map, z, lin = closed_loop
    smaller = linearise(step_map, z, step_map.scale, delta=1e-7)
    assert np.max(np.abs(np.array(smaller.multipliers) - np.array(lin.multipliers))) < 1e-4


def test_the_gait_sensitivity_norm_is_that_of_the_nonlinear_response(closed_loop):
    """The linearised norm against the steps of the nonlinear map after a small push and a
    small drop of the ground, both relative to their size."""
    step_map, z, lin = closed_loop
    base = step_map(z)
    for name, direction in DISTURBANCES.items():
        size = 1e-4 * float(direction @ step_map.scale)
        state, total = z + size * direction, 0.0
        for _ in range(40):
            step = step_map(state)
            total += ((step.period - base.period) / size) ** 2
            total += ((step.step_length - base.step_length) / size) ** 2
            state = step.z
        assert np.sqrt(total) == pytest.approx(gait_sensitivity_norm(lin, direction), rel=0.02)


def test_the_terrain_sensitivity_norm_is_that_of_walking_onto_a_step(closed_loop):
    """A 0.1 mm step before the next foothold, walked on the nonlinear map (each state
    measured above its stance foot, so the flat map after the step), against the linearised
    norm (at 1 mm the fast gait's response is 8 % off it: not linear any more)."""
    step_map, z, lin = closed_loop
    base, size = step_map(z), 1e-4
    step = step_map(z, size)
    total = ((step.period - base.period) / size) ** 2 + (
        (step.step_length - base.step_length) / size) ** 2
    state = step.z
    for _ in range(40):
        step = step_map(state)
        total += ((step.period - base.period) / size) ** 2
        total += ((step.step_length - base.step_length) / size) ** 2
        state = step.z
    norm = terrain_sensitivity_norm(step_map, lin)
    assert np.sqrt(total) == pytest.approx(norm, rel=0.02)
    # and the controller returns to the gait above the new ground
    assert np.max(np.abs((state - z) / step_map.scale)) < 1e-6


def test_sampled_multipliers_approach_the_continuous_law_as_h_shrinks():
    """First order in h (the hold): each halving of h about halves the distance."""
    walk = ControlledGait.of_gait("fast")
    continuous = ClosedLoopMap(walk, controller="continuous")
    z = fixed_point(continuous, continuous.natural_vlo, continuous.scale)
    limit = linearise(continuous, z, continuous.scale).multipliers[0]
    distances = []
    for h in (1e-3, 5e-4, 2.5e-4):
        sampled = ClosedLoopMap(walk, step=h)
        zh = fixed_point(sampled, sampled.natural_vlo, sampled.scale)
        distances.append(abs(linearise(sampled, zh, sampled.scale).multipliers[0] - limit))
    assert distances[0] > distances[1] > distances[2]
    assert distances[2] < 0.5 * distances[0]


def test_cli_prints_the_multipliers_as_pairs(capsys, tmp_path):
    assert main(["stability", "--gait", "slow", "--json", "--output", str(tmp_path)]) == 0
    report = json.loads(capsys.readouterr().out)
    for key in ("open_loop_multipliers", "closed_loop_multipliers"):
        assert all(len(pair) == 2 for pair in report[key])
    assert set(report["gait_sensitivity_norm"]) == {"push", "ground_drop", "terrain_step"}
    assert json.loads((tmp_path / "stability.json").read_text()) == report
    assert (tmp_path / "stability_convergence.png").stat().st_size > 0


@pytest.mark.slow
def test_a_users_system_file_is_its_gait(tmp_path):
    """The shipped slow-gait system written to a file gives the multipliers of --gait slow;
    changing a gain in the file changes them."""
    path = tmp_path / "slow.json"
    gait_system(Gait.of("slow")).to_json(path)
    shipped = stability(ControlledGait.of_gait("slow"), with_convergence=False)
    from_file = stability(ControlledGait.of_system(load_system(path)), with_convergence=False)
    assert from_file["closed_loop_multipliers"] == shipped["closed_loop_multipliers"]
    system = load_system(path)
    system.component("controller").parameters["kv"] = 10.0
    softer = stability(ControlledGait.of_system(system), with_convergence=False)
    assert softer["closed_loop_multipliers"] != shipped["closed_loop_multipliers"]
    assert softer["open_loop_multipliers"] == shipped["open_loop_multipliers"]


def test_cli_refuses_an_unknown_gait(capsys):
    assert main(["stability", "--gait", "medium"]) == 2
    assert "--gait" in capsys.readouterr().err
