"""System tests of the biped experiments (monolithic, h = 1 ms): passive walk (Fig. 11),
reference fit, stiffness-controlled walk (Figs. 12–14). About 15 s."""
import dataclasses
import json
import math

import numpy as np
import pytest

from controller.biped_reference import IMPACT_WINDOW
from orchestration import biped_walk as bw
from orchestration.biped_analysis import footfalls, step_table, summarize, vlo_times
from orchestration.biped_walk import passive_reference, run_passive, run_walk
from plant.biped_start import PASSIVE_START


@pytest.fixture(scope="module")
def passive():
    return run_passive(5.5)


@pytest.fixture(scope="module")
def reference(passive):
    return passive_reference(passive)


def test_passive_walks_and_slows_down(passive):
    """Fig. 11: from a push at left-stance VLO the constant-stiffness walk starts at
    ≈ 0.7 m/s and loses speed every step (towards a standstill)."""
    assert passive.completed
    steps = step_table(passive.data)
    speeds = [s["speed_avg"] for s in steps]
    assert len(steps) >= 5
    assert speeds[0] == pytest.approx(0.7, abs=0.05)          # measured 0.700
    assert np.all(np.diff(speeds) < 0)                        # every step slower
    # alternating legs, plausible step lengths, never fallen
    legs = [leg for _, leg, _ in footfalls(passive.data)]
    assert all(a != b for a, b in zip(legs, legs[1:]))
    assert all(0.4 < s["length"] < 0.6 for s in steps)
    assert np.min(passive.data["plant.y"]) > 0.9
    # VLO events detected, one per step
    assert len(vlo_times(passive.data)) >= len(steps)


def test_reference_fit_error_reported(reference):
    ref, rep = reference
    assert rep["harmonics"] == ref.harmonics == 10
    for key in ("y_fit_error_max", "vx_fit_error_max", "y_raw_error_max", "vx_raw_error_max",
                "y_closing_jump", "vx_impact_jump", "vx_impact_phase", "vx_impact_width"):
        assert math.isfinite(rep[key])
    # measured: y 0.78 mm, ẋ 0.066 m/s; without the impact term ẋ's error is 0.13 m/s
    assert rep["y_fit_error_max"] < 1e-3
    assert rep["vx_fit_error_max"] < 0.1
    assert 0.45 < ref.step_length < 0.6
    # the impact: ẋ drops by ≈ 0.23 m/s within the first 10 % of the step
    assert 0.1 < ref.v_jump < 0.4 and 0.0 <= ref.v_jump_phase < IMPACT_WINDOW
    # the closing: the series fits y − Δy (θ − ½), so against the raw step its error is
    # |Δy|/2 at the step's ends, give or take the series' own error
    jump, e = abs(rep["y_closing_jump"]), rep["y_fit_error_max"]
    assert jump > 1e-3                                    # the passive step is not periodic
    assert jump / 2 - e <= rep["y_raw_error_max"] <= jump / 2 + e


def test_cosimulation_refuses_controller_settings_the_fmu_does_not_take(fmu_dir, reference):
    control = dataclasses.replace(bw.WALK_CONTROL, kv=40.0)
    with pytest.raises(ValueError, match=r"\['kv'\].*no parameters"):
        bw.run_cosim(fmu_dir, control, reference[0], stop_time=0.01)


def test_walk_with_stiffness_control_converges(reference):
    """Figs. 12–13: ≥ 20 steps without a fall at 0.65 ± 0.1 m/s, a limit cycle (stride speed
    variation < 2 %), hip-height error < 1.5 cm, velocity error < 0.1 m/s, hip < 60 W."""
    ref, rep = reference
    s = summarize(run_walk(ref), rep)
    assert s["stop_reason"] == "stop_time" and s["steps"] >= 20
    assert s["last10_speed_mean"] == pytest.approx(0.65, abs=0.1)   # measured 0.659
    assert s["last10_stride_variation"] < 0.02                       # measured 0.3 %
    assert s["last10_footfall_energy_drift"] < 0.1                   # measured 0.034 J
    assert s["max_abs_h1"] < 0.015                                   # measured 0.52 cm
    assert s["max_abs_h2"] < 0.1                                     # measured 0.080 m/s
    assert s["max_abs_hip_power"] < 60.0                             # measured 32 W


@pytest.mark.parametrize("vx0", [0.5, 0.8])
def test_walk_converges_from_other_pushes(reference, vx0):
    """Robustness: other initial pushes reach the same gait (an attractor: 0.659 m/s from
    pushes of 0.5–0.8 m/s, docs/biped_walk.md)."""
    ref, rep = reference
    s = summarize(run_walk(ref, start=dataclasses.replace(PASSIVE_START, vx0=vx0)), rep)
    assert s["stop_reason"] == "stop_time" and s["steps"] >= 20
    assert s["last10_speed_mean"] == pytest.approx(0.659, abs=0.01)
    assert s["last10_stride_variation"] < 0.02


# Tolerances of the co-simulation vs monolithic comparison. Both run the same code on the same
# samples, so any difference starts at round-off (plain-Python FMU kernels here, numba in the
# monolithic loop). Event times are located to EVENT_TOL = 1e-9 s; a shift that small moves a
# foot (≤ 2 m/s at touch-down) by ≤ 2e-9 m, where the Hunt–Crossley force k δ^1.5
# (k = 5e6 N/m^1.5) is ≈ 5e-7 N, far below anything the trajectory resolves, so the hip state
# is compared to 1e-8 m (m/s, rad). Measured: equal to the last bit.
EVENT_TOL, STATE_TOL = 1e-9, 1e-8
COMPARED = ("plant.x", "plant.y", "plant.vx", "plant.vy", "plant.hip_angle",
            "plant.beta_left", "plant.beta_right", "actuator.zeta_left", "actuator.zeta_right")


def assert_cosim_equals_monolithic(co, mono, stop_reason="stop_time"):
    assert co.stop_reason == mono.stop_reason == stop_reason
    assert co.failure_time == mono.failure_time
    assert len(co.data) == len(mono.data)
    assert np.max(np.abs(co["time"] - mono["time"])) <= EVENT_TOL
    assert [e.indicator for e in co.events] == [e.indicator for e in mono.events]
    for a, b in zip(co.events, mono.events):
        assert abs(a.time - b.time) <= EVENT_TOL, (a, b)
    for v in COMPARED:
        assert np.max(np.abs(co[v] - mono[v])) < STATE_TOL, v
    # every controller column of the mirror is the FMU's, with the same values
    controller = [n for n in mono.data.dtype.names if n.startswith("controller.")]
    assert controller and set(controller) <= set(co.data.dtype.names)
    for v in controller:
        assert np.max(np.abs(co[v].astype(float) - mono[v].astype(float))) < STATE_TOL, v
    same = lambda s: json.dumps(s, sort_keys=True, default=float)   # noqa: E731 (NaN == NaN)
    assert same(summarize(co)) == same(summarize(mono))


@pytest.mark.parametrize("locate", [True, False], ids=["located", "grid"])
def test_passive_cosimulation_equals_the_monolithic_run(fmu_dir, locate):
    """Three FMUs under the master vs the same components in-process (the monolithic run,
    backend "local") with touch-downs and lift-offs located by rollback or logged at the
    grid."""
    T = 0.8
    co = bw.run_cosim(fmu_dir, bw.PASSIVE_CONTROL, stop_time=T, locate_events=locate)
    mono = bw.run_passive(stop_time=T, locate_events=locate)
    assert_cosim_equals_monolithic(co, mono)
    touchdowns = [e.time for e in co.events if e.indicator == "ev_touchdown"]
    assert touchdowns, "the master logs the first touch-down"
    first = footfalls(mono.data)[0][0]
    if locate:   # a located event adds a point: the footfall is on it
        assert first in mono["time"] and abs(touchdowns[0] - first) <= EVENT_TOL
    else:
        assert 0 <= first - touchdowns[0] <= 1e-3 + 1e-12     # logged at the grid


def test_a_fall_ends_cosimulation_and_monolithic_run_alike(fmu_dir):
    """Pushed at 2 m/s the constant-stiffness robot falls (t ≈ 0.43 s): the plant FMU's
    Discard + terminated stops the master before it records that step; the mirror stops
    the same way, at the same time, with the same rows."""
    start = dataclasses.replace(PASSIVE_START, vx0=2.0)
    # events at the grid: the tumbling legs touch the ground often, and locating each
    # contact with plain-Python FMU kernels would take a minute; stopping is the same
    co = bw.run_cosim(fmu_dir, bw.PASSIVE_CONTROL, stop_time=0.6, start=start,
                      locate_events=False)
    mono = bw.run_passive(stop_time=0.6, start=start, locate_events=False)
    assert_cosim_equals_monolithic(co, mono, "terminated")
    assert 0.3 < mono.failure_time < 0.6 and mono["time"][-1] == mono.failure_time
    assert co.failed_instance == mono.failed_instance == "plant"


def test_cosimulation_with_other_plant_parameters_equals_the_monolithic_run(fmu_dir):
    """Non-default BipedParams reach the BipedPlant FMU as parameters."""
    from plant.biped_model import BipedParams
    params, T = BipedParams(b_knee=1.0), 0.4
    co = bw.run_cosim(fmu_dir, bw.PASSIVE_CONTROL, stop_time=T, params=params)
    mono = bw.run_passive(stop_time=T, params=params)
    assert_cosim_equals_monolithic(co, mono)
    default = bw.run_passive(stop_time=T)
    assert np.max(np.abs(default["plant.beta_left"] - mono["plant.beta_left"])) > 1e-6


@pytest.mark.parametrize("vsa", [None, bw.VSA_WALK], ids=["ideal", "vsaUT-II"])
def test_walk_cosimulation_equals_the_monolithic_run(fmu_dir, reference, vsa):
    """The stiffness-controlled walk through two touch-downs (≈ 1 s), both knee actuators."""
    ref, _ = reference
    T = 1.1
    co = bw.run_cosim(fmu_dir, bw.WALK_CONTROL, ref, stop_time=T, vsa=vsa)
    mono = bw.run_walk(ref, stop_time=T, vsa=vsa)
    assert sum(e.indicator == "ev_touchdown" for e in co.events) >= 2
    assert_cosim_equals_monolithic(co, mono)
    if vsa is not None:
        for v in ("actuator.power_stiffness_left", "actuator.power_equilibrium_right"):
            assert np.max(np.abs(co[v])) > 1.0            # the motors work ...
            assert np.max(np.abs(co[v] - mono[v])) < 1e-6, v   # ... and agree


def test_cli_biped_passive_monolithic(tmp_path, capsys):
    import json as _json

    from orchestration.cli import main
    assert main(["biped-passive", "--monolithic", "--stop-time", "5.5", "--output",
                 str(tmp_path), "--json"]) == 0
    summary = _json.loads(capsys.readouterr().out)
    assert summary["steps"] >= 3 and summary["reference_fit"]["harmonics"] == 10
    for name in ("results.csv", "events.csv", "reference.json", "summary.json", "fig11.png",
                 "fig11_power.png"):
        assert (tmp_path / name).stat().st_size > 100


def test_cli_biped_walk_reports_hip_and_vsa_powers(tmp_path, capsys, reference, fmu_dir):
    """`biped-walk` (vsaUT-II knees by default) reads a reference file, reports the three
    powers of Fig. 14 after the first steps, writes the system it mirrors and Figs. 12-14
    (Fig. 14 with its last two strides)."""
    import json as _json

    from controller.references import reference_record
    from orchestration.cli import main
    ref_file = tmp_path / "reference.json"
    ref_file.write_text(_json.dumps(reference_record(reference[0])))
    assert main(["biped-walk", "--monolithic", "--stop-time", "4.0", "--reference",
                 str(ref_file), "--output", str(tmp_path / "walk"), "--json"]) == 0
    s = _json.loads(capsys.readouterr().out)
    assert s["steps"] >= 4 and not s["fell"]
    for key in ("max_abs_hip_power_converged", "vsa_stiffness_power_p90",
                "vsa_equilibrium_power_max"):
        assert 0.0 < s[key] < 1000.0, key
    assert {"left", "right"} <= set(s["by_stance"])
    for figure in ("fig12.png", "fig13.png", "fig14.png"):   # by the paper's numbers
        assert (tmp_path / "walk" / figure).stat().st_size > 10_000, figure
    from orchestration.system import load_system
    system = load_system(tmp_path / "walk" / "system.json")
    system.check_fmus(fmu_dir)            # names, causalities and types match the FMUs
    params = system.component("actuator").parameters
    assert params["mode"] == 1 and params["vsa_pivot_bandwidth"] == bw.VSA_WALK["pivot_bandwidth"]
    assert reference_record(reference[0]) == _json.loads(
        system.component("controller").parameters["reference"])


def test_the_shipped_default_reference_is_what_biped_passive_writes(passive):
    """BipedController's default gait reference (parameter ``reference`` empty) is the
    reference of the passive walk with its defaults: regenerate it with
    ``python -c "from orchestration import biped_walk as bw; print(bw.reference_json(
    bw.passive_reference(bw.run_passive())[0]))"`` when the biped changes."""
    from controller.components import DEFAULT_BIPED_REFERENCE
    reference, _ = passive_reference(passive)
    assert json.loads(bw.reference_json(reference)) == json.loads(
        DEFAULT_BIPED_REFERENCE.read_text())


def test_biped_controller_fmu_runs_alone_from_its_defaults(fmu_dir, unzipped):
    from tests.fmu_host import Instance
    controller = Instance(fmu_dir / "BipedController.fmu", unzipped["BipedController"])
    try:
        controller.initialize()
        for k in range(50):
            controller.fmu.doStep(k * 1e-3, 1e-3)
        commands = controller.get_reals(["zeta_cmd_left", "zeta_cmd_right", "hip_torque_cmd"])
    finally:
        controller.close()
    assert all(math.isfinite(c) for c in commands)


def test_the_shipped_biped_walk_system_is_the_experiment(fmu_dir, reference):
    """orchestration/systems/biped_walk.json is the system ``biped-walk`` co-simulates
    (vsaUT-II knees; the controller on the reference it ships, which is the passive walk's):
    the same content, and the same run bit for bit over 0.5 s as the experiment on the
    reference it computes. Regenerate the file from ``bw.biped_system(bw.WALK_CONTROL, None,
    vsa=bw.KNEE_ACTUATORS["vsa"]).to_dict()`` when they change."""
    from orchestration.cli import SYSTEMS_DIR
    from orchestration.master import run
    from orchestration.system import load_system
    shipped = json.loads((SYSTEMS_DIR / "biped_walk.json").read_text())
    expected = bw.biped_system(bw.WALK_CONTROL, None, vsa=bw.KNEE_ACTUATORS["vsa"]).to_dict()
    assert {k: v for k, v in shipped.items() if k != "description"} == expected
    ours = run(load_system(SYSTEMS_DIR / "biped_walk.json"), fmu_dir=fmu_dir, stop_time=0.5)
    experiment = bw.run_cosim(fmu_dir, bw.WALK_CONTROL, reference[0], 0.5,
                              vsa=bw.KNEE_ACTUATORS["vsa"])
    for name in ("plant.x", "plant.y", "controller.zeta_cmd_left", "controller.hip_torque_cmd"):
        assert np.array_equal(ours[name], experiment[name]), name


def test_touchdowns_are_measured_at_the_first_sample_in_contact(passive):
    """Issue 13's touch-down measures (orchestration.biped_analysis.touchdown): alpha of the
    landing leg at its first sample in contact, the double support the plant's own phase
    output shows after it, a downward foot and a load above the body weight at impact."""
    from orchestration.biped_analysis import step_table
    from plant.codes import PHASE_DS
    d = passive.data
    t = d["time"]
    rows = step_table(d)
    assert len(rows) >= 4
    for row in rows:
        i = int(np.searchsorted(t, row["t_start"]))
        assert d[f"plant.contact_{row['stance']}"][i] and not d[f"plant.contact_{row['stance']}"][i - 1]
        assert row["alpha_td_deg"] == pytest.approx(math.degrees(d[f"plant.alpha_{row['stance']}"][i]))
        ds = np.flatnonzero(d["plant.phase"][i:] != PHASE_DS)[0]      # samples in DS from i
        assert row["double_support"] == pytest.approx(t[i + ds] - t[i])
        assert row["foot_speed_td"] < 0.0 and row["impact_peak_bw"] > 1.0


def test_the_vlo_indicator_rises_at_the_walks_vlos():
    """plant.ev_vlo declared as an event: the master locates exactly the VLOs that
    biped_analysis reads off the recorded points of the same run (hip over the stance foot
    in single support), and nothing else; the run starts at a VLO (its first event)."""
    from orchestration.master import run
    from orchestration.biped_stability import VLO_EVENT
    system = bw.biped_system(bw.PASSIVE_CONTROL, None, 5.5)
    system.events.append(VLO_EVENT)
    result = run(system, None, backend="local")
    located = [e.time for e in result.events if e.indicator == "ev_vlo"]
    read_off = [t for t, _ in vlo_times(result.data)]
    assert len(read_off) >= 6 and located[0] < 1e-8
    assert located == pytest.approx(read_off, abs=1e-9)


@pytest.mark.slow
@pytest.mark.parametrize("origin", ["start", "stance_angle"])
def test_each_phase_origin_walks(passive, origin):
    """The walk with the reference's phase from the start (the paper's original) or on the
    stance-leg angle (its Sec. VIII suggestion; the reference fitted on that phase from the
    same passive step): 20 s without a fall, at the footfall walk's speed within 5 %, and the
    controller's phase is the one asked for (differs from x − c_last)."""
    reference, _ = passive_reference(passive, angle_phase=origin == "stance_angle")
    control = dataclasses.replace(bw.WALK_CONTROL, phase_origin=origin)
    walked = run_walk(reference, 20.0, control=control, vsa=bw.VSA_WALK)
    assert walked.completed, walked.stop_description()
    summary = summarize(walked)
    assert summary["speed_mean"] == pytest.approx(0.665, rel=0.05)
    d = walked.data
    c_last = np.where(d["controller.ctrl_stance"] == 0, d["plant.c_left"], d["plant.c_right"])
    single = d["plant.phase"] == 1
    phase = d["controller.ref_phase"][single]
    assert np.max(np.abs(phase - (d["plant.x"] - c_last)[single])) > 1e-3
