"""Recovery maps (orchestration.robustness) and the push they apply (SslipPlant)."""
import csv
import json
import math

import numpy as np
import pytest

from orchestration.cli import main
from orchestration.robustness import (HORIZON_STEPS, RECOVERY_STEPS, Walk, classify,
                                      gait_system, Gait, largest_tolerated, robustness_map)
from orchestration.sweep import fmu_bundle
from plant.components import SslipPlantComponent as Plant

I = Plant.index


def plant_with(**parameters):
    plant = Plant()
    plant.set([I[n] for n in parameters], list(parameters.values()))
    plant.setup(0.0)
    plant.initialize()
    return plant


def value(plant, name):
    return plant.get([I[name]])[0]


def test_a_push_changes_the_momentum_by_its_impulse_and_nothing_else():
    """Over the step holding the push: the same step without it, plus J/m on ẋ (to the
    integrator's accuracy over the rest of the 1 ms step), position continuous, and the
    kinetic energy jump ½m((v + J/m)² − v²)."""
    h, k_push, impulse = 1e-3, 300, 8.0
    pushed = plant_with(push_time=(k_push + 0.5) * h, push_impulse=impulse)
    calm = plant_with()
    for k in range(k_push):
        pushed.do_step(k * h, h)
        calm.do_step(k * h, h)
    before = pushed.get_state()
    pushed.do_step(k_push * h, h)
    calm.do_step(k_push * h, h)
    dv = value(pushed, "vx") - value(calm, "vx")
    assert dv == pytest.approx(impulse / 80.0, rel=2e-3)
    assert value(pushed, "x") - value(calm, "x") == pytest.approx(0.5 * h * impulse / 80.0,
                                                                  rel=2e-2)
    # a rollback over the push step gives the same step again (the rule has no state)
    after = pushed.current_outputs()
    pushed.set_state(before)
    pushed.do_step(k_push * h, h)
    assert pushed.current_outputs() == after


def test_a_push_on_a_communication_point_acts_once_there_also_at_the_start():
    """On the grid k h (with its round-off) the push at t_k is in the step ending at t_k and
    not again in the next; at the start time the initial state has it."""
    h, impulse = 1e-3, 8.0
    assert value(plant_with(push_time=0.0, push_impulse=impulse), "vx") == pytest.approx(
        value(plant_with(), "vx") + impulse / 80.0)
    k_push = 10
    pushed, calm = plant_with(push_time=k_push * h, push_impulse=impulse), plant_with()
    jumps = []
    for k in range(k_push + 3):
        pushed.do_step(k * h, h)
        calm.do_step(k * h, h)
        jumps.append(value(pushed, "vx") - value(calm, "vx"))
    assert jumps[:k_push - 1] == [0.0] * (k_push - 1)
    assert jumps[k_push - 1] == pytest.approx(impulse / 80.0, rel=1e-6)   # at its end
    assert jumps[-1] == pytest.approx(impulse / 80.0, rel=1e-2)            # once


def test_a_push_that_stops_the_hip_ends_the_motion_backwards():
    plant = plant_with(push_time=0.05, push_impulse=-200.0)
    running = [plant.do_step(k * 1e-3, 1e-3) for k in range(60)]
    assert not all(running)
    assert plant.sim.outcome == "backwards"


def test_a_ground_step_lands_the_next_foot_on_the_new_ground_once():
    """ground_step_height from ground_step_time: the first touch-down after it (and every
    later one) stands on the new ground, the foot already down stays at 0; a rollback over
    the step's time repeats it; the ground is an output the controller reads."""
    h, k_step, height = 1e-3, 50, -0.04
    plant = plant_with(ground_step_time=k_step * h, ground_step_height=height)
    grounds = []
    for k in range(k_step):
        plant.do_step(k * h, h)
    before = plant.get_state()
    plant.do_step(k_step * h, h)
    after = plant.current_outputs()
    plant.set_state(before)
    plant.do_step(k_step * h, h)
    assert plant.current_outputs() == after
    for k in range(k_step + 1, 1200):
        plant.do_step(k * h, h)
        grounds.append((value(plant, "ground_left"), value(plant, "ground_right"),
                        plant.get([I["contact_right"]], "Boolean")[0]))
    assert grounds[0][:2] == (0.0, 0.0)
    landed = [g for g in grounds if g[2]]
    assert landed and all(g[1] == height for g in landed)   # the right foot, landed below
    assert grounds[-1][0] == height                          # and the left foot after it
    assert value(plant, "y_td") == pytest.approx(height + 0.996 * math.sin(math.radians(70)),
                                                 abs=2e-3)
    from controller.components import STIFFNESS_INPUTS
    assert {"ground_left", "ground_right"} <= {name for name, *_ in STIFFNESS_INPUTS}


def test_classify_counts_steps_to_the_first_of_the_recovered_run():
    y, vx = 1.0, 2.0
    good, off = (y, vx), (1.05 * y, vx)
    series = [off, off, good, off] + [good] * RECOVERY_STEPS + [good] * 5
    ys, vxs = zip(*series)
    assert classify(ys, vxs, y, vx, fell=False) == ("recovered", 5)
    ys, vxs = zip(*([off] * HORIZON_STEPS + [good] * RECOVERY_STEPS))
    assert classify(ys, vxs, y, vx, fell=False) == ("other_gait", HORIZON_STEPS)
    assert classify(ys[:3], vxs[:3], y, vx, fell=True) == ("fell", 3)
    assert classify([], [], y, vx, fell=False) == ("stopped", 0)    # up, but no step made
    from orchestration.robustness import stopped_stepping
    assert stopped_stepping([1.0, 1.5], end=3.0, period=0.5)             # stood after two
    assert not stopped_stepping([1.0, 2.5], end=4.0, period=0.5)         # a slower gait


def test_largest_tolerated_counts_out_from_zero():
    rows = [{"disturbance": "push", "magnitude": m, "phase": p, "outcome": o}
            for m, p, o in ((10.0, 0.0, "recovered"), (10.0, 0.5, "recovered"),
                            (20.0, 0.0, "recovered"), (20.0, 0.5, "fell"),
                            (30.0, 0.0, "recovered"), (30.0, 0.5, "recovered"),
                            (-10.0, 0.0, "fell"), (-10.0, 0.5, "recovered"))]
    assert largest_tolerated(rows) == {"push_positive": 10.0, "push_negative": 0.0}


@pytest.fixture(scope="module")
def numba_fmus(monkeypatch_module):
    """The FMUs with their kernels compiled, as the CLI runs them (a case takes about 1 s
    instead of 30)."""
    monkeypatch_module.setenv("VSKWALK_FMU_NUMBA", "1")
    from fmus.build import cached_fmus
    return cached_fmus()


@pytest.fixture(scope="module")
def monkeypatch_module():
    with pytest.MonkeyPatch.context() as patch:
        yield patch


SMALL_MAP = [{"disturbance": "push", "magnitude": m, "phase": p}
             for m in (-45.0, 10.0) for p in (0.0, 0.5)] + [
            {"disturbance": "stiffness", "magnitude": 0.2, "phase": math.nan},
            {"disturbance": "step", "magnitude": -0.05, "phase": math.nan},
            {"disturbance": "step", "magnitude": 0.15, "phase": math.nan}]


def test_a_small_map_through_the_fmus(numba_fmus, tmp_path):
    rows = robustness_map(Walk.of_gait("slow"), SMALL_MAP, tmp_path / "r.csv",
                          {"fmu_dir": str(numba_fmus)}, workers=2)
    outcomes = {(r["magnitude"], r["phase"]): r["outcome"] for r in rows}
    assert outcomes[("10.0", "0.0")] == outcomes[("10.0", "0.5")] == "recovered"
    assert outcomes[("-45.0", "0.0")] == "fell"          # stopped: 0.56 m/s taken of 0.81
    # 5 cm down: back on the gait above the lower ground; 15 cm up: the hip at VLO is below
    # the new touch-down height, the foot lands there with the hip rising and lifts again
    assert outcomes[("-0.05", "nan")] == "recovered"
    assert outcomes[("0.15", "nan")] == "fell"
    with open(tmp_path / "r.csv", newline="") as stream:
        assert next(csv.reader(stream)) == ["disturbance", "magnitude", "phase", "outcome",
                                            "steps", "failure"]
    failures = {(r["magnitude"], r["phase"]): r["failure"] for r in rows}
    assert failures[("-45.0", "0.0")] and not failures[("10.0", "0.0")]


@pytest.mark.slow
def test_the_map_is_the_same_on_a_local_dask_cluster(numba_fmus, tmp_path):
    """The FMU files go to the workers as bytes (written once into their cache)."""
    walk = Walk.of_gait("slow")
    robustness_map(walk, SMALL_MAP, tmp_path / "p.csv", {"fmu_dir": str(numba_fmus)},
                   workers=2)
    robustness_map(walk, SMALL_MAP, tmp_path / "d.csv", {"fmus": fmu_bundle(numba_fmus)},
                   scheduler="local", workers=2)
    assert (tmp_path / "p.csv").read_bytes() == (tmp_path / "d.csv").read_bytes()


@pytest.mark.slow
def test_a_users_system_file_is_mapped_as_its_gait(numba_fmus, tmp_path, capsys):
    """A system file of the fast gait (written from the shipped one) gives the rows the
    --gait fast map gives; a system that switches gaits is refused."""
    path = tmp_path / "fast.json"
    gait_system(Gait.of("fast")).to_json(path)
    argv = ["robustness", "--disturbance", "push", "--n-magnitude", "2", "--push-max", "5",
            "--n-phase", "1", "--no-progress", "--workers", "2"]
    assert main([*argv, "--system", str(path), "--output", str(tmp_path / "a")]) == 0
    assert main([*argv, "--gait", "fast", "--output", str(tmp_path / "b")]) == 0
    assert ((tmp_path / "a" / "robustness.csv").read_text()
            == (tmp_path / "b" / "robustness.csv").read_text())
    capsys.readouterr()
    switching = gait_system(Gait.of("fast"))
    switching.component("controller").parameters["n_switches"] = 2
    switching.to_json(path)
    assert main([*argv, "--system", str(path), "--output", str(tmp_path / "c")]) == 2
    assert "n_switches" in capsys.readouterr().err


def test_cli_refuses_a_bad_scheduler(capsys, tmp_path):
    assert main(["robustness", "--scheduler", "threads", "--output", str(tmp_path)]) == 2
    assert "--scheduler" in capsys.readouterr().err


def test_cli_writes_the_map_and_its_summary(numba_fmus, capsys, tmp_path):
    assert main(["robustness", "--disturbance", "mass", "--n-change", "2", "--change-max",
                 "0.05", "--output", str(tmp_path), "--no-progress", "--json",
                 "--workers", "2"]) == 0
    summary = json.loads(capsys.readouterr().out)
    with open(tmp_path / "robustness.csv", newline="") as stream:
        rows = list(csv.DictReader(stream))
    assert [r["magnitude"] for r in rows] == ["-0.05", "0.05"]
    assert summary["outcomes"] == {o: sum(r["outcome"] == o for r in rows)
                                   for o in {r["outcome"] for r in rows}}
    assert summary["largest_tolerated"] == largest_tolerated(rows)
    assert (tmp_path / "robustness_parameters.png").stat().st_size > 0
    # the same folder for the other gait is refused (its rows would be taken for this one's)
    assert main(["robustness", "--gait", "fast", "--disturbance", "mass", "--n-change", "2",
                 "--change-max", "0.05", "--output", str(tmp_path), "--no-progress"]) == 2
    assert "settings" in capsys.readouterr().err


def test_a_walk_with_another_phase_origin_is_another_sweep():
    walk = Walk.of_gait("slow")
    moved = walk.with_controller(phase_origin=1)
    controller = next(c for c in moved.system["components"] if c["name"] == "controller")
    assert controller["parameters"]["phase_origin"] == 1
    assert moved.settings() != walk.settings()
    assert "phase_origin" not in next(c for c in walk.system["components"]
                                      if c["name"] == "controller")["parameters"]


def test_the_phase_from_the_start_is_refused_where_it_is_undefined(tmp_path):
    """With gait switches (a blend changes the step length the phase wraps by) and in the
    stability map (whose state is z alone only with the footfall phase)."""
    from orchestration.stability import ControlledGait
    from orchestration.system import load_system
    from plant.params import ParameterError
    from controller.components import StiffnessControllerComponent as C
    controller = C()
    controller.set([C.index["phase_origin"], C.index["n_switches"]], [1, 2], "Integer")
    with pytest.raises(ParameterError, match="phase_origin"):
        controller.initialize()
    path = tmp_path / "slow.json"
    system = gait_system(Gait.of("slow"))
    system.component("controller").parameters["phase_origin"] = 1
    system.to_json(path)
    with pytest.raises(ValueError, match="phase_origin"):
        ControlledGait.of_system(load_system(path))


@pytest.mark.slow
def test_the_stance_angle_phase_walks_through_the_fmus_and_switches_gaits(numba_fmus,
                                                                          tmp_path):
    """phase_origin 2 (the stance-leg angle): the slow gait recovers from a push and a step
    down through the FMUs, and the shipped gait-switch system walks both its switches with it
    (a blend of two angle references)."""
    walk = Walk.of_gait("slow").with_controller(phase_origin=2)
    cases_ = [{"disturbance": "push", "magnitude": 10.0, "phase": 0.5},
              {"disturbance": "step", "magnitude": -0.05, "phase": math.nan}]
    rows = robustness_map(walk, cases_, tmp_path / "r.csv", {"fmu_dir": str(numba_fmus)},
                          workers=2)
    assert [r["outcome"] for r in rows] == ["recovered", "recovered"]
    from orchestration import gait_switch as gs
    from orchestration.master import run
    from orchestration.system import load_system
    system = load_system(gs.SYSTEM)
    system.component("controller").parameters["phase_origin"] = 2
    result = run(system, numba_fmus)
    assert result.stop_reason == "stop_time"
    segments = set(result.data["controller.segment"].tolist())
    assert segments == {0, 1, 2}


def test_classify_takes_a_target_per_vlo():
    """The biped's left and right steps differ: each VLO against its stance leg's target."""
    targets_y, targets_vx = np.array([1.0, 2.0] * 4), np.array([0.5, 0.6] * 4)
    assert classify(targets_y * 1.005, targets_vx, targets_y, targets_vx,
                    fell=False)[0] == "recovered"
    swapped = targets_y[::-1]
    assert classify(swapped, targets_vx, targets_y, targets_vx, fell=False)[0] == "other_gait"


@pytest.mark.slow
def test_the_biped_walk_is_mapped_through_the_fmus(numba_fmus, tmp_path):
    """vskwalk biped-walk's walk: its per-leg VLO targets are those of its own settled walk
    (within 1 %: it recovers from nothing), a small push is recovered from, a large one
    fells it, and disturbances it is not mapped for are refused naming them."""
    walk = Walk.of_gait("biped")
    assert walk.kind == "biped" and walk.target_vx[0] != walk.target_vx[1]
    cases_ = [{"disturbance": "push", "magnitude": m, "phase": 0.0}
              for m in (0.0, 1.0, -20.0)] + [
        {"disturbance": "step", "magnitude": 0.02, "phase": math.nan}]
    rows = robustness_map(walk, cases_, tmp_path / "r.csv", {"fmu_dir": str(numba_fmus)},
                          workers=2)
    outcomes = {(r["disturbance"], float(r["magnitude"])): (r["outcome"], r["failure"])
                for r in rows}
    assert outcomes[("push", 0.0)] == ("recovered", "")      # its targets are its own walk
    assert outcomes[("push", 1.0)] == ("recovered", "")
    assert outcomes[("push", -20.0)] == ("fell", "fall")
    assert outcomes[("step", 0.02)] == ("recovered", "")     # 2 cm up, heights above the foot
    assert main(["robustness", "--gait", "biped", "--disturbance", "gain", "--output",
                 str(tmp_path / "x")]) == 2


@pytest.mark.slow
@pytest.mark.parametrize("origin", ["start", "stance_angle"])
def test_the_biped_walk_is_mapped_with_each_phase_origin(numba_fmus, tmp_path, origin):
    """--phase-origin for the biped: the walk's controller takes the phase (and, on the
    stance-leg angle, a reference fitted on it), its targets are its own settled walk's, and
    a small push is recovered from through the FMUs."""
    from controller.gait_controller import PHASE_ORIGINS
    walk = Walk.of_biped(origin)
    controller = next(c for c in walk.system["components"] if c["name"] == "controller")
    assert controller["parameters"]["phase_origin"] == PHASE_ORIGINS.index(origin)
    assert (json.loads(controller["parameters"]["reference"]).get("angle_phase", False)
            == (origin == "stance_angle"))
    cases_ = [{"disturbance": "push", "magnitude": m, "phase": 0.0} for m in (0.0, 1.0)]
    rows = robustness_map(walk, cases_, tmp_path / "r.csv", {"fmu_dir": str(numba_fmus)},
                          workers=2)
    assert {float(r["magnitude"]): r["outcome"] for r in rows} == {0.0: "recovered",
                                                                    1.0: "recovered"}


def test_a_step_needs_the_ground_heights_wired_to_the_controller():
    """Unconnected, the controller's ground inputs stay 0 and it would measure heights above
    the old ground: the map refuses, naming the connections."""
    from orchestration.robustness import NominalVlo, disturbed_system
    walk = Walk.of_gait("slow")
    system = json.loads(json.dumps(walk.system))
    system["connections"] = [c for c in system["connections"]
                             if not c["to"].startswith("controller.ground_")]
    import dataclasses
    blind = dataclasses.replace(walk, system=system)
    with pytest.raises(ValueError, match="plant.ground_left -> controller.ground_left"):
        disturbed_system(blind, "step", -0.05, math.nan, NominalVlo(1.0, 0.8))
    disturbed_system(walk, "step", -0.05, math.nan, NominalVlo(1.0, 0.8))   # wired: fine


def test_loops_that_cannot_run_a_reference_refuse_it(paper_params):
    """The compiled loop and the continuous-time one run the forward phase from the last
    footfall only; the biped controller a reference on the phase its phase_origin names: a
    stance-leg-angle reference or another phase origin is refused, not run as something
    else."""
    from controller.biped_controller import BipedController
    from controller.gait_controller import GaitSchedule, StiffnessController
    from controller.references import SLOW_GAIT, reference_for
    from controller.stiffness_law import LawParams
    from orchestration.compiled import CompiledController
    from orchestration.continuous import run_continuous
    p = paper_params
    law = LawParams(p.m, p.g, p.lam1, p.lam2, p.beta0, p.zeta0)
    angle = reference_for(SLOW_GAIT, p, angle_phase=True)
    with pytest.raises(ValueError, match="stance-leg-angle"):
        CompiledController.build(law, [angle], [])
    controller = StiffnessController(law, GaitSchedule([angle], []), phase_origin="stance_angle")
    with pytest.raises(ValueError, match="phase_origin"):
        run_continuous(p, 0.96, 0.8, 0.0, SLOW_GAIT.alpha0, controller, 0.1)
    with pytest.raises(ValueError, match="stance-leg angle"):
        BipedController(reference=angle)
