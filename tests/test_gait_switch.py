"""The gait-switch experiment (Sec. IV): three FMUs under the master vs the monolithic
reference, the paper's acceptance figures, energy bookkeeping, event ordering."""
import json
import math

import numpy as np
import pytest

from orchestration import gait_switch as gs
from orchestration.cli import main
from tests.fmu_host import Instance

SCENARIO = gs.Scenario()
M_G_L0 = 80 * 9.81 * 0.9961946980917455


@pytest.fixture(scope="module")
def cosim(fmu_dir):
    return gs.run_cosim(SCENARIO, fmu_dir)


@pytest.fixture(scope="module")
def mono():
    return gs.run_monolithic(SCENARIO)


@pytest.fixture(scope="module")
def summary(cosim):
    return gs.summarize(cosim, SCENARIO)


def plant_events(result, indicator):
    return np.array([e.time for e in result.events if e.indicator == indicator])


def test_cosim_agrees_with_monolithic(cosim, mono):
    assert cosim.stop_reason == mono.stop_reason == "stop_time"
    for ind in ("ev_touchdown", "ev_liftoff", "ev_vlo"):
        a, b = plant_events(cosim, ind), plant_events(mono, ind)
        assert len(a) == len(b) > 20 and np.max(np.abs(a - b)) < 1e-8, ind
    assert len(cosim.data) == len(mono.data)
    assert np.max(np.abs(cosim["time"] - mono["time"])) < 1e-8
    for v in ("plant.x", "plant.y", "plant.vx", "plant.vy"):
        assert np.max(np.abs(cosim[v] - mono[v])) < 1e-7, v


def test_no_fall_and_convergence_within_six_steps(summary):
    assert not summary["fell"] and summary["steps"] >= 22
    slow1, fast, slow2 = summary["segments"]
    assert (slow1["gait"], fast["gait"], slow2["gait"]) == ("slow", "fast", "slow")
    for seg in (fast, slow2):
        assert seg["steps_to_converge"] is not None and seg["steps_to_converge"] <= 6
        assert seg["froude_avg"] == pytest.approx(seg["froude_target"], rel=0.02)
    assert slow2["vlo_count"] - slow2["steps_to_converge"] >= 10   # ran on after the switch
    assert fast["energy_change_at_switch"] > 30 and slow2["energy_change_at_switch"] < -30


def test_inputs_vanish_after_convergence(summary):
    """Last 3 steps of each switched segment: median |u|/ζ0 < 1 %, |h1| < 1 mm,
    |h2| < 0.01 m/s, VLO energy within 0.1 %. (With linear weights over 3 footfalls the fast
    segment's height error was 2.0 mm, docs/controller.md.)"""
    for seg in summary["segments"][1:]:
        assert seg["last3_median_abs_u_rel"] < 0.01
        assert seg["last3_vlo_energy_spread_rel"] < 1e-3
        assert seg["last3_max_abs_h2"] < 0.01
        assert seg["last3_max_abs_h1"] < 1e-3


def test_energy_bookkeeping_closes(cosim):
    """ΔE_total = Σ Δζ_i φ_i over the held-sample changes of stiffness (φ_i = ½(β0 − β_i)²)."""
    d = cosim.data
    beta0 = 170 * math.pi / 180
    work = np.zeros(len(d) - 1)
    for leg in ("left", "right"):
        zeta = d[f"actuator.zeta_{leg}"]
        phi = 0.5 * (beta0 - d[f"plant.beta_{leg}"]) ** 2
        work += np.diff(zeta) * phi[1:]
    change = d["plant.E_total"][1:] - d["plant.E_total"][0]
    assert np.max(np.abs(change - np.cumsum(work))) / M_G_L0 < 1e-6
    assert np.max(np.abs(change)) > 30.0      # the fast gait holds ~42 J more


def test_touchdown_before_the_eps_surface_is_ordered(cosim):
    """The slow gait touches down 2.4 mm before |x − c1| = ε: no velocity-control sample may
    appear before that touch-down, and the regime switches to DS at the touch-down point."""
    d = cosim.data
    t_td = plant_events(cosim, "ev_touchdown")[0]
    before = d[d["time"] < t_td]
    assert np.all(before["controller.regime"] == 1)
    at = d[d["time"] == t_td][0]
    assert at["plant.phase"] == 2 and at["controller.regime"] == 3
    assert 0.1 - at["plant.x"] == pytest.approx(0.0024, abs=2e-4)


def test_eps_crossings_in_single_support_are_located(cosim):
    d = cosim.data
    plant_times = set(plant_events(cosim, "ev_touchdown")) | set(plant_events(cosim, "ev_liftoff"))
    crossings = [e.time for e in cosim.events
                 if e.indicator == "ev_eps" and e.time not in plant_times]
    assert len(crossings) >= 8               # fast-gait steps leave the ε zone twice
    for t in crossings:
        row = d[d["time"] == t][0]
        assert row["plant.phase"] == 1
        assert row["controller.regime"] in (1, 2)
        assert abs(row["controller.ev_eps"]) < 2e-9 * abs(row["plant.vx"]) + 1e-12


def test_controller_fmu_alone_matches_the_controller_code(fmu_dir, unzipped, mono):
    ctrl = Instance(fmu_dir / "StiffnessController.fmu", unzipped["StiffnessController"], "c")
    ctrl.initialize()
    names = ["u_left", "u_right", "zeta_cmd_left", "alpha0_next", "h1", "h2", "ev_eps"]
    d = mono.data[:1600]
    worst = 0.0
    state = None
    for k, row in enumerate(d):
        ctrl.set(**{v: float(row[f"plant.{v}"]) for v in ("x", "y", "vx", "vy", "c_left",
                                                          "c_right")})
        ctrl.set(**{v: int(row[f"plant.{v}"]) for v in ("phase", "stance_leg", "leading_leg")})
        got = ctrl.get_reals(names)
        worst = max(worst, max(abs(g - row[f"controller.{n}"]) for g, n in zip(got, names)))
        if k == 1000:
            state = ctrl.fmu.getFMUstate()
            replay_from = ctrl.get_reals(names)
        if k + 1 < len(d):
            ctrl.fmu.doStep(float(row["time"]), float(d["time"][k + 1] - row["time"]))
    assert worst < 1e-9
    ctrl.fmu.setFMUstate(state)
    assert ctrl.get_reals(names) == replay_from
    ctrl.fmu.freeFMUstate(state)
    ctrl.close()


def test_cli_gait_switch_json_and_files(tmp_path, capsys):
    assert main(["gait-switch", "--monolithic", "--stop-time", "3", "--output", str(tmp_path),
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert {"segments", "max_abs_u"} <= set(out)
    assert {"gait", "start_x", "froude_avg", "steps_to_converge"} <= set(out["segments"][0])
    for name in ("results.csv", "events.csv", "fig4_hip.png", "fig5_inputs_errors.png",
                 "fig6_energy.png"):
        assert (tmp_path / name).stat().st_size > 100


def test_events_are_located_in_few_iterations(cosim):
    """The plant reports the event times it located itself (hint "event_time" in the system
    file) and the controller's switching surface is smooth: no bisection marathons."""
    iterations = [e.iterations for e in cosim.events]
    assert np.median(iterations) <= 8 and max(iterations) <= 20


@pytest.mark.parametrize("argv, named", [
    (["gait-switch", "--stop-time", "inf"], "--stop-time"),
    (["gait-switch", "--step", "nan"], "--step"),
    (["biped-walk", "--reference", "/nonexistent/reference.json"], "--reference"),
])
def test_cli_refuses_bad_flags_naming_them(argv, named, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert named in err and "Traceback" not in err
