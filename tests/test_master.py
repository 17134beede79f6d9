"""Tests of the generic co-simulation master, with tiny pythonfmu fixture FMUs.

BouncingBall (tests/fixtures/bouncing_ball_fmu.py) has analytic bounce times;
BbGain (tests/fixtures/bb_gain.py) is a sampled gain y = k u that shows the
difference between Gauss-Seidel and Jacobi exactly.
"""
import json
import math
from pathlib import Path

import numpy as np
import pytest

from tests.fmu_host import release
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.ssp.ssd import read_ssd
from fmpy.validation import validate_fmu
from pythonfmu.builder import FmuBuilder

from orchestration.fmi import FmiInstance
from orchestration.master import CosimInterrupted, run
from orchestration.results import write_outputs
from orchestration.system import export_ssp, load_system, system_from_dict

FIXTURES = Path(__file__).parent / "fixtures"
G, H0, E = 9.81, 1.0, 0.8
STEP = 0.01


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory):
    """Folder holding BouncingBall.fmu and BbGain.fmu, built once per session."""
    folder = tmp_path_factory.mktemp("fmus")
    for script in ("bouncing_ball_fmu.py", "bb_gain.py"):
        FmuBuilder.build_FMU(FIXTURES / script, dest=folder, canGetAndSetFMUstate=True)
    return folder


def ball_system(fmu_dir, events=(), ball_parameters=None, algorithm="gauss-seidel",
                stop_time=2.0, with_gain=False):
    """A system with the ball (and optionally the gain fed by ball.h)."""
    components = [{"name": "ball", "fmu": "BouncingBall.fmu",
                   "parameters": {"h0": H0, "e": E, "g": G, **(ball_parameters or {})}}]
    connections = []
    if with_gain:
        components.append({"name": "gain", "fmu": "BbGain.fmu", "parameters": {"k": 3.0}})
        connections.append({"from": "ball.h", "to": "gain.u"})
    return system_from_dict({
        "name": "bouncing", "components": components, "connections": connections,
        "events": list(events), "ordering": [c["name"] for c in components],
        "algorithm": algorithm, "step": STEP, "stop_time": stop_time}, base_dir=fmu_dir)


def analytic_bounce_times(count):
    """t1 = sqrt(2 h0 / g), then flights of 2 e^n v1 / g."""
    t1 = math.sqrt(2.0 * H0 / G)
    times, speed = [t1], G * t1
    for _ in range(count - 1):
        speed *= E
        times.append(times[-1] + 2.0 * speed / G)
    return times


GROUND = {"instance": "ball", "variable": "ev_ground", "direction": 0}
BOUNCES = {"instance": "ball", "variable": "bounces", "kind": "discrete"}


# --- event location ---------------------------------------------------------------

def test_indicator_events_are_located_at_the_analytic_bounce_times(fmu_dir):
    result = run(ball_system(fmu_dir, events=[GROUND]))
    expected = analytic_bounce_times(3)
    assert [e.time for e in result.events] == pytest.approx(expected, abs=1e-9)
    assert all(e.time >= t - 1e-12 for e, t in zip(result.events, expected))
    assert [e.direction for e in result.events] == [-1, 1, -1]
    assert all(e.iterations < 20 for e in result.events)  # Illinois beats bisection (24)
    assert all(e.rollbacks >= e.iterations for e in result.events)


def test_until_ends_the_run_at_the_chosen_event(fmu_dir):
    """The run stops at the second bounce: its last row is that event's point, it counts as
    completed, and nothing after it was stepped or logged."""
    bounces = analytic_bounce_times(3)
    result = run(ball_system(fmu_dir, events=[GROUND]),
                 until=lambda event: event.time > bounces[0] + 0.1)
    assert result.stop_reason == "event" and result.completed
    assert [e.time for e in result.events] == pytest.approx(bounces[:2], abs=1e-9)
    assert result.data["time"][-1] == result.events[-1].time
    assert result.failed_instance is None
    assert "chosen event" in result.stop_description()


def test_only_crossings_in_the_declared_direction_fire(fmu_dir):
    falling = {**GROUND, "direction": -1}
    result = run(ball_system(fmu_dir, events=[falling]))
    expected = analytic_bounce_times(3)
    assert [e.time for e in result.events] == pytest.approx(expected[0::2], abs=1e-9)
    assert {e.direction for e in result.events} == {-1}


def test_an_indicator_leaving_exactly_zero_is_no_crossing(fmu_dir):
    """Thrown up from the ground, ev_ground starts at 0: the first event is the landing."""
    result = run(ball_system(fmu_dir, events=[GROUND], ball_parameters={"h0": 0.0, "v0": 2.0},
                             stop_time=0.5))
    assert [e.time for e in result.events] == pytest.approx([2.0 * 2.0 / G], abs=1e-9)


def test_discrete_output_event_is_located_by_bisection(fmu_dir):
    result = run(ball_system(fmu_dir, events=[BOUNCES], stop_time=0.5))
    (event,) = result.events
    assert (event.instance, event.indicator, event.direction) == ("ball", "bounces", 0)
    assert event.time == pytest.approx(analytic_bounce_times(1)[0], abs=1e-9)
    assert event.iterations == math.ceil(math.log2(STEP / 1e-9))


def test_result_grid_holds_every_grid_point_plus_the_event_points(fmu_dir):
    result = run(ball_system(fmu_dir, events=[GROUND]))
    times = result["time"]
    grid = [k * STEP for k in range(201)]
    event_times = [e.time for e in result.events]
    assert sorted(grid + event_times) == list(times)
    assert np.all(np.diff(times) > 0)


def test_values_at_an_event_are_right_limits(fmu_dir):
    result = run(ball_system(fmu_dir, events=[GROUND]))
    first = result.events[0].time
    row = result.data[result["time"] == first][0]
    before = result.data[result["time"] < first][-1]
    assert row["ball.bounces"] == 1 and before["ball.bounces"] == 0
    assert row["ball.v"] > 0.0 > before["ball.v"]
    assert row["ball.v"] == pytest.approx(E * G * analytic_bounce_times(1)[0], rel=1e-8)


def test_without_location_events_are_logged_at_grid_times(fmu_dir):
    result = run(ball_system(fmu_dir, events=[GROUND]), locate_events=False)
    assert len(result.data) == 201
    expected = [math.ceil(t / STEP) * STEP for t in analytic_bounce_times(3)]
    assert [e.time for e in result.events] == pytest.approx(expected, abs=1e-12)
    assert all(e.iterations == 0 and e.rollbacks == 0 for e in result.events)


# --- orderings and rollback ---------------------------------------------------------

def test_gauss_seidel_has_no_delay_through_the_gain(fmu_dir):
    data = run(ball_system(fmu_dir, with_gain=True)).data
    assert np.array_equal(data["gain.y"][1:], 3.0 * data["ball.h"][1:])


def test_jacobi_delays_the_gain_by_one_step(fmu_dir):
    data = run(ball_system(fmu_dir, with_gain=True, algorithm="jacobi")).data
    assert np.array_equal(data["gain.y"][1:], 3.0 * data["ball.h"][:-1])


def test_rollback_restores_the_exchanged_values_too(fmu_dir):
    """Jacobi after a located event: the gain still saw ball.h of the step's start."""
    result = run(ball_system(fmu_dir, events=[GROUND], with_gain=True, algorithm="jacobi"))
    data = result.data
    for event in result.events:
        k = int(np.flatnonzero(data["time"] == event.time)[0])
        assert data["gain.y"][k] == 3.0 * data["ball.h"][k - 1]


def test_restore_then_restep_is_bit_identical(fmu_dir):
    path = fmu_dir / "BouncingBall.fmu"
    description = read_model_description(path)
    vrs = [v.valueReference for v in description.modelVariables if v.causality == "output"]
    fmu = FMU2Slave(guid=description.guid, unzipDirectory=extract(path),
                    modelIdentifier=description.coSimulation.modelIdentifier, instanceName="b")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()

    def trajectory(start):
        rows = []
        for k in range(start, start + 40):  # runs through the first bounce
            fmu.doStep(k * STEP, STEP)
            rows.append(fmu.getReal(vrs[:3]) + fmu.getInteger(vrs[3:]))
        return rows

    trajectory(0)
    state = fmu.getFMUstate()
    first = trajectory(30)
    fmu.setFMUstate(state)
    second = trajectory(30)
    fmu.freeFMUstate(state)
    fmu.terminate()
    release(fmu)
    assert first == second
    assert first[-1][3] == 1  # a bounce happened in between


# --- stops and failures -------------------------------------------------------------

def test_failure_in_a_later_step_keeps_the_rows_before_it(fmu_dir):
    result = run(ball_system(fmu_dir, events=[GROUND], ball_parameters={"fail_at_time": 0.505}))
    assert result.stop_reason == "error"
    assert result.failed_instance == "ball"
    assert result.failure_time == pytest.approx(0.5)
    assert any("fail_at_time" in line for line in result.failure_log)
    assert result["time"][-1] == pytest.approx(0.5)
    assert len(result.data) == 52  # 51 grid points and the first bounce
    assert len(result.events) == 1


def test_bad_parameter_fails_at_initialisation_naming_it(fmu_dir):
    result = run(ball_system(fmu_dir, ball_parameters={"e": 1.5}))
    assert result.stop_reason == "error"
    assert result.failed_instance == "ball"
    assert any("parameter e" in line for line in result.failure_log)
    assert len(result.data) == 0


def test_fmu_terminating_stops_the_run(fmu_dir):
    result = run(ball_system(fmu_dir, ball_parameters={"stop_at_time": 0.3}))
    assert result.stop_reason == "terminated"
    assert result.failed_instance == "ball"
    assert result["time"][-1] == pytest.approx(0.29)


def test_keyboard_interrupt_keeps_the_partial_result(fmu_dir, monkeypatch):
    calls = {"n": 0}
    original = FmiInstance.read_outputs

    def read_then_interrupt(self):
        calls["n"] += 1
        if calls["n"] == 20:
            raise KeyboardInterrupt
        original(self)

    monkeypatch.setattr(FmiInstance, "read_outputs", read_then_interrupt)
    with pytest.raises(CosimInterrupted) as caught:
        run(ball_system(fmu_dir))
    assert caught.value.result.stop_reason == "interrupted"
    assert len(caught.value.result.data) > 10


def test_ctrl_c_stops_between_steps_not_inside_an_fmu(fmu_dir, monkeypatch):
    """A SIGINT arriving while an FMU steps is held until the communication point: the FMU
    is not torn down with fmi2Fatal, the run ends as interrupted and keeps its rows."""
    import os
    import signal
    calls = {"n": 0}
    original = FmiInstance.step

    def step_and_signal(self, time, step_size):
        calls["n"] += 1
        if calls["n"] == 30:
            os.kill(os.getpid(), signal.SIGINT)
        original(self, time, step_size)

    monkeypatch.setattr(FmiInstance, "step", step_and_signal)
    handler = signal.getsignal(signal.SIGINT)
    with pytest.raises(CosimInterrupted) as caught:
        run(ball_system(fmu_dir))
    result = caught.value.result
    assert result.stop_reason == "interrupted" and result.failure_log == []
    assert len(result.data) >= 30 and all(not line.startswith("[FATAL]")
                                          for lines in result.logs.values() for line in lines)
    assert signal.getsignal(signal.SIGINT) is handler


# --- recording, overrides, files ------------------------------------------------------

def test_record_restricts_the_columns(fmu_dir):
    result = run(ball_system(fmu_dir, with_gain=True), record=["gain.y", "ball.bounces"])
    assert result.data.dtype.names == ("time", "gain.y", "ball.bounces")
    assert result.data.dtype["ball.bounces"].kind == "i"


def test_input_override_replaces_the_connection(fmu_dir):
    result = run(ball_system(fmu_dir, with_gain=True), input_overrides={"gain.u": 5.0})
    assert np.all(result["gain.y"][1:] == 15.0)


def test_output_files_have_the_contract_headers(fmu_dir, tmp_path):
    result = run(ball_system(fmu_dir, events=[GROUND], stop_time=0.5))
    results_csv, events_csv = write_outputs(result, tmp_path / "out")
    events_lines = events_csv.read_text().splitlines()
    assert events_lines[0] == "time,instance,indicator,direction,iterations,rollbacks"
    assert events_lines[1].split(",")[1:] == ["ball", "ev_ground", "-1",
                                             str(result.events[0].iterations),
                                             str(result.events[0].rollbacks)]
    table = np.genfromtxt(results_csv, delimiter=",", names=True, deletechars="")
    assert table.dtype.names[0] == "time" and "ball.h" in table.dtype.names
    assert np.array_equal(table["ball.h"], result["ball.h"])


# --- system files -------------------------------------------------------------------

def test_system_json_round_trip_resolves_fmus_next_to_the_file(fmu_dir, tmp_path):
    system = ball_system(fmu_dir, events=[GROUND, BOUNCES], with_gain=True)
    path = fmu_dir / "round_trip.json"
    system.to_json(path)
    loaded = load_system(path)
    assert loaded.to_dict() == system.to_dict()
    assert loaded.fmu_path(loaded.components[0]) == fmu_dir / "BouncingBall.fmu"
    assert loaded.fmu_path(loaded.components[0], tmp_path) == tmp_path / "BouncingBall.fmu"
    assert json.loads(path.read_text())["connections"] == [{"from": "ball.h", "to": "gain.u"}]


@pytest.mark.parametrize("change, message", [
    (lambda d: d.update(connections=[{"from": "ball.height", "to": "gain.u"}]), "ball.height"),
    (lambda d: d.update(connections=[{"from": "gain.u", "to": "ball.h"}]), "not output"),
    (lambda d: d.update(connections=[{"from": "ball.h", "to": "gain.y"}]), "not input"),
    (lambda d: d.update(connections=[{"from": "ball.bounces", "to": "gain.u"}]), "Integer"),
    (lambda d: d.update(connections=[{"from": "ball.h", "to": "pump.u"}]), "pump"),
    (lambda d: d["events"].append({"instance": "ball", "variable": "ev_ground",
                                   "direction": 2}), "direction"),
    (lambda d: d["events"].append({"instance": "ball", "variable": "bounces"}), "Real"),
    (lambda d: d["components"][0]["parameters"].update(mass=1.0), "mass"),
    (lambda d: d["connections"].append({"from": "ball.v", "to": "gain.u"}), "more than one"),
    (lambda d: d.update(ordering=["gain"]), "ordering"),
    (lambda d: d.update(algorithm="newton"), "newton"),
])
def test_invalid_systems_are_refused_naming_the_item(fmu_dir, change, message):
    data = ball_system(fmu_dir, with_gain=True).to_dict()
    change(data)
    with pytest.raises(ValueError, match=message):
        system_from_dict(data, base_dir=fmu_dir).check_fmus()


def test_ssp_export_reads_back_with_fmpy(fmu_dir, tmp_path):
    system = ball_system(fmu_dir, events=[GROUND], with_gain=True)
    path = export_ssp(system, fmu_dir, tmp_path / "bouncing.ssp")
    ssd = read_ssd(str(path))
    components = {c.name: c for c in ssd.system.elements}
    assert list(components) == ["ball", "gain"]
    assert components["ball"].source == "resources/BouncingBall.fmu"
    assert {(c.name, c.kind) for c in components["gain"].connectors} >= {("u", "input"),
                                                                         ("y", "output")}
    (connection,) = ssd.system.connections
    assert (connection.startElement, connection.startConnector, connection.endElement,
            connection.endConnector) == ("ball", "h", "gain", "u")
    (parameters,) = components["gain"].parameterBindings[0].parameterValues
    assert [(p.name, float(p.value)) for p in parameters.parameters] == [("k", 3.0)]


def test_fixture_fmus_pass_fmpy_validation(fmu_dir):
    for name in ("BouncingBall.fmu", "BbGain.fmu"):
        assert validate_fmu(str(fmu_dir / name)) == []


# --- event location (orchestration/events.py) ------------------------------------------------
def _locate(bracket, indicator):
    trials = 0
    while not bracket.converged:
        t = bracket.next_trial()
        bracket.update(t, [indicator(t)])
        trials += 1
    return trials


def _bracket(indicator, hints=()):
    from orchestration.events import Bracket, Watch
    from orchestration.system import EventSpec
    watch = Watch(EventSpec("plant", "z", -1))
    return Bracket(0.0, 1e-3, [indicator(0.0)], [indicator(1e-3)], [watch], 1e-9, hints)


def test_a_right_hint_closes_the_bracket_in_two_trials():
    t_event = 3.3e-4

    def indicator(t):
        return math.cos(2e3 * t) - math.cos(2e3 * t_event)    # falling through t_event

    bracket = _bracket(indicator, hints=[t_event])
    assert _locate(bracket, indicator) == 2
    assert bracket.a < t_event <= bracket.b and bracket.b - bracket.a < 1e-9


def test_a_wrong_hint_costs_little_and_illinois_finishes_the_job():
    t_event = 3.3e-4

    def indicator(t):
        return math.cos(2e3 * t) - math.cos(2e3 * t_event)

    for hint in (6e-4, 1e-4, math.nan):
        bracket = _bracket(indicator, hints=[hint])
        trials = _locate(bracket, indicator)
        assert bracket.a < t_event <= bracket.b and trials <= 10, hint
    assert _locate(_bracket(indicator), indicator) <= 8     # Illinois alone, smooth indicator
