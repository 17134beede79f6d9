"""The compiled sampled-data loop (orchestration/compiled.py) against the monolithic
reference: same events, same communication points, same states; and the gait switch of
Sec. IV still converges when plant, controller and actuator run in one numba loop."""
import math

import numpy as np
import pytest

from orchestration import compiled
from orchestration.compiled import (PASSIVE_SYSTEM, Start, gait_switch_arguments,
                                    passive_arguments, run_compiled)

EVENT_TIME_TOL = 1e-9     # s
STATE_REL_TOL = 1e-9      # of each column's largest magnitude over the run
# u comes from the Tikhonov-damped inverse of the L_g terms, ill-conditioned where a leg is
# nearly unloaded (touch-down): two independent implementations of the law differ there by
# the reference's round-off times that gain (measured 4e-9 of max |u| = 1000 N m/rad, while
# the plant states, which integrate u, agree to 1e-11)
INPUT_REL_TOL = 1e-8
SAME_POINT = 1e-11        # s: points this close are the same communication point
PLANT_STATE = ("plant.x", "plant.y", "plant.vx", "plant.vy")
CONTROLLER_STATE = ("controller.u_left", "controller.u_right", "controller.h1",
                    "controller.h2", "controller.alpha0_next")
DISCRETE = ("plant.phase", "plant.stance_leg", "plant.steps")
CONVERGENCE = 0.01        # VLO height and speed within 1 % of the new gait's


def monolithic_reference(scenario: str, stop_time=None, zeta=None):
    """The current monolithic reference run of ``scenario`` (the master with in-process
    components): "gait_switch" (the Scenario defaults) or "passive" (the passive system
    file, optionally shorter and with other knee stiffness). The one place that names
    those APIs."""
    from orchestration import gait_switch as gs
    from orchestration.master import run
    from orchestration.system import load_system
    if scenario == "gait_switch":
        return gs.run_monolithic(gs.Scenario())
    system = load_system(PASSIVE_SYSTEM)
    if zeta is not None:
        system.component("actuator").parameters.update(
            {"zeta_cmd_left": zeta[0], "zeta_cmd_right": zeta[1]})
    return run(system, stop_time=stop_time, backend="local")


def gait_switch_scenario():
    from orchestration.gait_switch import Scenario
    return Scenario()


def agreement(result, reference, columns, step=1e-3):
    """(max |Δt| over the events, max relative difference of ``columns`` at the matching
    points). Both runs must log the same events in the same order and share every grid
    point k·step; a column's difference is relative to its largest magnitude in
    ``reference``."""
    labels = [(e.instance, e.indicator, e.direction) for e in result.events]
    assert labels == [(e.instance, e.indicator, e.direction) for e in reference.events]
    event_dt = max((abs(a.time - b.time) for a, b in zip(result.events, reference.events)),
                   default=0.0)
    t, t_ref = result["time"], reference["time"]
    nearest = np.clip(np.searchsorted(t, t_ref), 1, len(t) - 1)
    nearest = np.where(np.abs(t[nearest - 1] - t_ref) < np.abs(t[nearest] - t_ref),
                       nearest - 1, nearest)
    same = np.abs(t[nearest] - t_ref) < SAME_POINT
    on_grid = t_ref == np.round(t_ref / step) * step
    assert np.all(same[on_grid]), "a grid point is missing"
    rel = 0.0
    for column in columns:
        scale = max(float(np.max(np.abs(reference[column]))), 1e-300)
        diff = np.abs(result[column][nearest[same]] - reference[column][same].astype(float))
        rel = max(rel, float(np.max(diff)) / scale)
    return event_dt, rel


@pytest.fixture(scope="module")
def passive():
    return run_compiled(**passive_arguments())


@pytest.fixture(scope="module")
def gait_switch():
    return run_compiled(**gait_switch_arguments(gait_switch_scenario()))


def test_passive_matches_monolithic(passive):
    reference = monolithic_reference("passive")
    assert passive.stop_reason == reference.stop_reason == "stop_time"
    assert len(passive.events) >= 4 * 18 and len(passive.data) == len(reference.data)
    event_dt, rel = agreement(passive, reference, PLANT_STATE + DISCRETE)
    assert event_dt < EVENT_TIME_TOL
    assert rel < STATE_REL_TOL


def test_gait_switch_matches_monolithic(gait_switch):
    reference = monolithic_reference("gait_switch")
    assert gait_switch.stop_reason == reference.stop_reason == "stop_time"
    assert len(gait_switch.data) == len(reference.data)
    event_dt, rel = agreement(gait_switch, reference, PLANT_STATE + DISCRETE
                              + ("controller.regime", "controller.segment"))
    assert event_dt < EVENT_TIME_TOL
    assert rel < STATE_REL_TOL
    _, rel_inputs = agreement(gait_switch, reference, CONTROLLER_STATE)
    assert rel_inputs < INPUT_REL_TOL


def test_gait_switch_converges_within_five_steps(gait_switch):
    """Segments split at the switch positions by the hip x of each VLO (as
    orchestration.gait_switch.summarize): after each switch, every VLO from the fifth on is
    within 1 % of the new gait's height and speed."""
    scenario = gait_switch_scenario()
    params = compiled.PAPER_PARAMS
    vlo_times = [e.time for e in gait_switch.events if e.indicator == "ev_vlo"]
    vlo = gait_switch.data[np.isin(gait_switch["time"], vlo_times)]
    assert len(vlo) == len(vlo_times) >= 22
    bounds = [0.0, *scenario.switch_x, math.inf]
    for spec, x0, x1 in zip(scenario.gaits[1:], bounds[1:], bounds[2:]):
        target = spec.find().to_si(params.m, params.lam1, params.lam2, params.g)
        seg = vlo[(vlo["plant.x"] >= x0) & (vlo["plant.x"] < x1)]
        ok = ((np.abs(seg["plant.y"] / target["y0"] - 1) < CONVERGENCE)
              & (np.abs(seg["plant.vx"] / target["vx0"] - 1) < CONVERGENCE))
        bad = np.flatnonzero(~ok)
        converged_from = int(bad[-1] + 1) if len(bad) else 0
        steps_to_converge = converged_from + 1       # counting the step across the switch
        assert steps_to_converge <= 5, (spec.name, x0)
        assert len(seg) - converged_from >= 3, (spec.name, x0)


def test_points_grid_and_right_limits(gait_switch):
    t = gait_switch["time"]
    assert t[0] == 0.0 and t[-1] == 12.5 and np.all(np.diff(t) > 0.0)
    grid = np.arange(12501) * 1e-3
    assert np.all(np.isin(grid[:-1], t)) and len(t) == 12501 + len(
        {e.time for e in gait_switch.events})
    at = {e.time: e for e in gait_switch.events if e.indicator in ("ev_touchdown", "ev_liftoff")}
    phase = dict(zip(t, gait_switch["plant.phase"]))
    assert all(phase[time] == (2 if e.indicator == "ev_touchdown" else 1)
               for time, e in at.items())
    zeta = np.concatenate([gait_switch["actuator.zeta_left"], gait_switch["actuator.zeta_right"]])
    zeta0 = compiled.PAPER_PARAMS.zeta0
    assert np.min(zeta) >= 0.01 * zeta0 and np.max(zeta) <= zeta0 + 1000.0
    u = np.concatenate([gait_switch["controller.u_left"], gait_switch["controller.u_right"]])
    assert np.max(np.abs(u)) == pytest.approx(1000.0)     # the bound, after touch-downs


def test_paused_runs_resume_identically(monkeypatch):
    """Buffers that fill up pause the loop; resuming with fresh ones changes nothing."""
    args = {**passive_arguments(), "stop_time": 2.0}
    whole = run_compiled(**args)
    monkeypatch.setattr(compiled, "CHUNK_EXTRA_POINTS", 1)
    monkeypatch.setattr(compiled, "CHUNK_EVENTS", compiled.N_WATCHES)
    chunked = run_compiled(**args)
    assert np.array_equal(whole.data, chunked.data)
    assert whole.events == chunked.events


def test_soft_knees_fall_and_stop_as_the_monolithic_does():
    """A failing plant ends the run: the failing step is not recorded."""
    soft = (40.0, 40.0)
    result = run_compiled(**{**passive_arguments(), "stop_time": 3.0, "zeta": soft})
    reference = monolithic_reference("passive", stop_time=3.0, zeta=soft)
    assert result.stop_reason == reference.stop_reason == "terminated"
    assert result.failure_time == reference.failure_time
    assert result["time"][-1] == reference["time"][-1] <= result.failure_time
    event_dt, rel = agreement(result, reference, PLANT_STATE)
    assert event_dt < EVENT_TIME_TOL and rel < STATE_REL_TOL


def test_bracketing_with_and_without_the_plant_hints_agrees():
    """Starting at the plant's own event times saves trials; either way the passive
    trajectory (no sampling that depends on where an event point falls) is the same."""
    args = {**passive_arguments(), "stop_time": 3.0}
    hinted = run_compiled(**{**args, "plant_hints": True})
    plain = run_compiled(**{**args, "plant_hints": False})
    event_dt, rel = agreement(hinted, plain, PLANT_STATE)
    assert event_dt < EVENT_TIME_TOL and rel < STATE_REL_TOL
    trials = [sum(e.iterations for e in r.events) for r in (hinted, plain)]
    assert trials[0] < trials[1]


def test_rejects_bad_input():
    args = passive_arguments()
    with pytest.raises(ValueError, match="step"):
        run_compiled(**{**args, "step": 0.0})
    with pytest.raises(ValueError, match="single support"):
        run_compiled(**{**args, "start": Start(1.5, 0.8, 0.0, math.radians(70))})


def test_the_compiled_biped_floor_walks_the_masters_walk():
    """The biped speed floor (orchestration/compiled_biped.py: the three kernels in the
    master's Gauss-Seidel order, on the grid only) walks as the master's monolithic run of
    the same system does: the master moves its points onto contact changes, the floor does
    not (the controller samples at the touch-downs there), and over 3 s of walking (4-5
    steps, 2 m) the hip ends within 5 mm of the master's (2.3 mm here)."""
    from controller.components import DEFAULT_BIPED_REFERENCE
    from controller.references import read_reference_file
    from orchestration import biped_walk as bw
    from orchestration.compiled_biped import run_compiled_biped
    reference = read_reference_file(DEFAULT_BIPED_REFERENCE)
    system = bw.biped_system(bw.WALK_CONTROL, reference, 3.0, vsa=bw.KNEE_ACTUATORS["vsa"])
    t, x = run_compiled_biped(system)
    master = bw.run_walk(reference, 3.0, vsa=bw.KNEE_ACTUATORS["vsa"])
    assert t[-1] == pytest.approx(3.0) and len(t) == 3001
    assert x[-1] > 1.5                                    # walked, did not fall
    assert abs(x[-1] - master.data["plant.x"][-1]) < 5e-3
