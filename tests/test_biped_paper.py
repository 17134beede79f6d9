"""The biped against the paper's Sec. VII numbers (issue 13): the headline walk over 60 s,
the touch-down geometry that keeps it from the paper's angles, the passive walk's standstill
with Coulomb knee friction, and the scans behind the departures (docs/biped_walk.md)."""
import dataclasses
import json
import math

import numpy as np
import pytest

from controller.components import DEFAULT_BIPED_REFERENCE
from controller.references import read_reference_file
from orchestration import biped_walk as bw
from orchestration.biped_analysis import format_summary, step_table, summarize
from orchestration.biped_scans import (COLUMNS, DEFAULT_SCANS, SCANS, Case, floors_missed,
                                       run_case)
from orchestration.cli import main
from plant.biped_model import BipedParams


@pytest.fixture(scope="module")
def walk60():
    reference = read_reference_file(DEFAULT_BIPED_REFERENCE)
    return bw.run_walk(reference, 60.0, vsa=bw.VSA_WALK)


@pytest.mark.slow
def test_the_headline_walk_meets_the_papers_numbers_for_60_s(walk60):
    """vsaUT-II knees, 60 s (the issue's floors; the paper's Sec. VII-B): no fall, >= 70
    steps, mean speed 0.65 +- 0.05 m/s over the last 10 steps, after the first two steps
    |h1| < 1.5 cm and |h2| < 0.1 m/s, hip power < 60 W, equilibrium motors <= 150 W and the
    stiffness motors below 20 W for 90 % of the time (their peaks are a departure:
    docs/biped_walk.md)."""
    assert walk60.completed, walk60.stop_description()
    s = summarize(walk60)
    assert s["steps"] >= 70
    assert s["last10_speed_mean"] == pytest.approx(0.65, abs=0.05)
    assert s["last10_stride_variation"] < 0.02           # converged: a limit cycle
    assert s["max_abs_h1"] < 0.015 and s["max_abs_h2"] < 0.1
    assert s["max_abs_hip_power_converged"] < 60.0
    assert s["vsa_equilibrium_power_max"] <= 150.0
    assert s["vsa_stiffness_power_p90"] < 20.0
    assert -196.6 - 1e-9 <= s["min_u"] and s["max_u"] <= 1000.0 + 1e-9   # Sec. VII-B bounds
    assert not s["knelt"]


@pytest.mark.slow
def test_the_walk_lands_with_both_legs_near_rest_length(walk60):
    """Why the walk cannot land at the paper's (alpha0, alpha_td) = (70, 98.3) deg: both legs
    touch the ground from one hip, so L_stance sin(alpha_stance) = L_landing sin(alpha); the
    paper's pair needs the stance leg sin 70 / sin 98.3 = 0.950 of the landing leg. The
    walk's stance knee (Table I's zeta0) is nearly at rest at touch-down: the legs are
    within 1.5 % of each other, so the angles are symmetric about the vertical (sum within
    3 deg of 180) and the hip angle sets them (docs/biped_walk.md). Every step has a double
    support (both feet loaded), if short, and reports its impact."""
    d = walk60.data
    steps = step_table(d)[2:]
    assert len(steps) > 60
    for st in steps:
        i = int(np.searchsorted(d["time"], st["t_start"]))
        landing = "left" if st["stance"] == "left" else "right"
        stance = "right" if landing == "left" else "left"
        ratio = d[f"plant.L_{stance}"][i] / d[f"plant.L_{landing}"][i]
        assert abs(ratio - 1.0) < 0.015, (st["t_start"], ratio)
        assert abs(st["alpha_td_deg"] + st["alpha_stance_td_deg"] - 180.0) < 3.0
        assert st["double_support"] > 0.0 and st["impact_peak_bw"] > 1.0


@pytest.mark.slow
def test_coulomb_knee_friction_brings_the_passive_walk_to_a_standstill():
    """Fig. 11's standstill: with 3 N m of Coulomb knee friction (and the research notes'
    0.05 N m s/rad viscous part) the constant-stiffness walk starts at about 0.7 m/s, each
    stride is slower than the one before, and it comes to rest (stride speed < 0.05 m/s)
    within 60 s without a fall; the robot then stands still."""
    params = BipedParams(b_knee=0.05, c_knee=3.0)
    passive = bw.run_passive(60.0, params=params)
    assert passive.completed, passive.stop_description()
    s = summarize(passive, skip_steps=1)
    assert s["step_speeds"][0] == pytest.approx(0.7, abs=0.05)
    strides = np.array(s["stride_speeds"])
    rest = int(np.argmax(strides < 0.05))
    assert strides[rest] < 0.05 and np.all(np.diff(strides[:rest + 1]) < 0.0)
    d = passive.data
    late = d["time"] > 50.0
    assert np.max(np.abs(d["plant.vx"][late])) < 0.01 and np.min(d["plant.y"][late]) > 0.8


def test_a_scan_case_row_has_every_column():
    """One short case of the chain (passive 2 s, walk 3 s): the row has the scan's columns
    and what a walk of that length measures."""
    row = run_case("hip_swing", Case("short", passive_stop=2.0), walk_stop=3.0)
    assert set(row) == set(COLUMNS)
    assert row["walk"] == "walked" and row["passive_steps"] >= 2
    assert 70.0 < row["alpha_td_deg"] < 80.0 and row["passive_first_speed"] > 0.6


def test_every_scan_starts_from_the_default_walk_and_names_the_papers_value():
    for name in DEFAULT_SCANS:
        what, cases = SCANS[name]
        first = cases[0]
        assert what and first.control == first.walk == first.plant == {}, name
        assert first.vsa == bw.VSA_WALK, name
        assert any(c.paper for c in cases) or "(ours)" in first.label, name


def test_biped_scan_runs_every_scan_but_the_grid_unless_named(tmp_path, monkeypatch):
    """The default run leaves the 216-case grid out; named, it runs; every grid case is a
    distinct combination of the six parameters."""
    from orchestration import biped_scans
    asked = []

    def run_scans(names, out_dir, progress=None):
        asked.append(list(names))
        return [], []
    monkeypatch.setattr(biped_scans, "run_scans", run_scans)
    assert main(["biped-scan", "--output", str(tmp_path / "a")]) == 0
    assert main(["biped-scan", "--scan", "soft_feet_grid", "--output", str(tmp_path / "b")]) == 0
    assert "soft_feet_grid" not in asked[0] and "all_floors" in asked[0]
    assert asked[1] == ["soft_feet_grid"]
    cases = SCANS["soft_feet_grid"][1]
    assert len({(c.walk["eps"], c.plant["contact"], c.push, c.walk["zeta_rate_max"],
                 c.vsa["m1_i_max"]) for c in cases}) == len(cases) == 216


def _row(**cells):
    """A walked row meeting every floor but the touch-down's, with ``cells`` changed."""
    row = dict.fromkeys(COLUMNS, "")
    row.update(walk="walked", walk_speed=0.62, max_abs_h1_cm=1.4, max_abs_h2=0.09,
               alpha_td_deg=75.0, alpha_stance_td_deg=104.0,
               double_support_share_min=0.06, impact_peak_bw_max=2.9, hip_power_max=30.0,
               stiffness_power_p90=5.0, stiffness_power_max=50.0,
               equilibrium_power_max=90.0, stiffness_current_rms=1.2,
               equilibrium_current_rms=4.0)
    row.update(cells)
    return row


def test_the_floors_a_row_misses_are_named_in_the_issues_terms():
    """The issue's bounds, each side of them: speed 0.65 +- 0.05 m/s, |h1| < 1.5 cm, |h2|
    < 0.1 m/s, touch-down at 70 +- 1.5 and 98.3 +- 1.5 deg, double support >= 5 %, impact
    < 3 body weights, hip < 60 W, stiffness p90 < 20 W, peaks within the RE 30's 60 W,
    equilibrium <= 150 W, RMS currents within the RE 30's 3.44 A and the RE 40's 6 A."""
    assert floors_missed(_row()) == "touch-down"
    assert floors_missed(_row(alpha_td_deg=71.4, alpha_stance_td_deg=97.0)) == "none"
    assert floors_missed(_row(alpha_td_deg=71.6, alpha_stance_td_deg=97.0)) == "touch-down"
    for edge in (0.60, 0.70):
        assert floors_missed(_row(walk_speed=edge, alpha_td_deg=70.0,
                                  alpha_stance_td_deg=98.3)) == "none"
    cases = [({"walk_speed": 0.59}, "speed"), ({"walk_speed": 0.71}, "speed"),
             ({"max_abs_h1_cm": 1.5}, "h1"), ({"max_abs_h2": 0.1}, "h2"),
             ({"double_support_share_min": 0.049}, "double support"),
             ({"impact_peak_bw_max": 3.0}, "impact"), ({"hip_power_max": 60.0}, "hip power"),
             ({"stiffness_power_p90": 20.0}, "stiffness p90"),
             ({"stiffness_power_max": 60.1}, "stiffness peak"),
             ({"equilibrium_power_max": 150.1}, "equilibrium peak"),
             ({"stiffness_current_rms": 3.45}, "stiffness current"),
             ({"equilibrium_current_rms": 6.01}, "equilibrium current")]
    for cells, name in cases:
        assert set(floors_missed(_row(**cells)).split("; ")) == {"touch-down", name}, cells
    ideal = _row(stiffness_power_p90="", stiffness_power_max="", equilibrium_power_max="",
                 stiffness_current_rms="", equilibrium_current_rms="")
    assert floors_missed(ideal) == "touch-down"           # no motors: not judged
    unmeasured = _row(stiffness_current_rms="")             # motors, but no current: missed
    assert floors_missed(unmeasured) == "touch-down; stiffness current"
    no_steps = _row(walk_speed="", alpha_td_deg="", alpha_stance_td_deg="")
    assert set(floors_missed(no_steps).split("; ")) == {"speed", "touch-down"}
    as_read_back = {k: str(v) for k, v in _row(impact_peak_bw_max=3.2).items()}
    assert floors_missed(as_read_back) == "touch-down; impact"   # the CSV's strings
    assert floors_missed(_row(walk="fell")) == floors_missed(_row(walk="knelt")) == ""


def test_a_motors_rms_current_weights_each_step_by_its_length():
    """The summary's RMS current over a window: each sample is the RMS over the step it
    ends, so sqrt(sum(i^2 dt) / sum(dt)) with the event-located short steps weighted by
    their length (the first sample ends no step of the window), the larger knee's; the
    largest step's RMS beside it."""
    from orchestration.biped_analysis import _vsa_powers
    names = ["time"] + [f"actuator.{q}_{kind}_{leg}" for q in ("power", "current")
                        for kind in ("stiffness", "equilibrium") for leg in ("left", "right")]
    w = np.zeros(4, dtype=[(n, float) for n in names])
    w["time"] = [0.0, 1e-3, 1.5e-3, 3e-3]
    w["actuator.current_stiffness_left"] = [9.0, 2.0, 4.0, 1.0]
    w["actuator.current_stiffness_right"] = [0.0, 1.0, 1.0, 1.0]
    out = _vsa_powers(w)
    assert out["vsa_stiffness_current_rms"] == pytest.approx(
        math.sqrt((4.0 * 1e-3 + 16.0 * 0.5e-3 + 1.0 * 1.5e-3) / 3e-3))
    assert out["vsa_stiffness_current_max"] == 4.0
    assert out["vsa_equilibrium_current_rms"] == 0.0


@pytest.mark.slow
def test_the_combined_departures_meet_every_floor_but_the_touch_down_for_60_s():
    """The all_floors scan's plateau (the law on the measured feet, soft feet k 5e5, alpha 1,
    push 0.45 m/s, stiffness rate limit 5000 N m/rad/s, eps 0.2, the 150 rad/s servo):
    over 60 s it walks 70 steps or more and misses only the touch-down floor, at the edges
    of the speed and impact floors (docs/biped_walk.md)."""
    plateau = SCANS["all_floors"][1][1]
    assert "plateau" in plateau.label
    row = run_case("all_floors", plateau, walk_stop=60.0)
    assert row["walk"] == "walked" and row["walk_steps"] >= 70
    assert row["floors_missed"] == "touch-down", row


def test_biped_walk_and_passive_run_a_named_variant_whole(tmp_path):
    """`vskwalk biped-walk --variant all-floors` co-simulates the all_floors scan's plateau
    (one definition, biped_scans.VARIANTS): its soft feet, rate limit and measured-feet
    wiring are in the system it writes, the start has its push of 0.45 m/s, the summary
    names it, and --eps still wins; biped-passive takes the variant's plant and push."""
    out = tmp_path / "w"
    assert main(["biped-walk", "--variant", "all-floors", "--monolithic", "--stop-time",
                 "0.5", "--eps", "0.15", "--output", str(out)]) == 0
    system = json.loads((out / "system.json").read_text())
    given = {c["name"]: c["parameters"] for c in system["components"]}
    assert (given["plant"]["contact_k"], given["plant"]["contact_alpha"]) == (5e5, 1.0)
    assert given["controller"]["zeta_rate_max"] == 5000.0
    assert given["controller"]["eps"] == 0.15
    wired = {c["to"]: c["from"] for c in system["connections"]}
    assert wired["controller.ground_left"] == "plant.foot_y_left"
    vx = np.genfromtxt(out / "results.csv", delimiter=",", names=True)["plantvx"]
    assert vx[0] == pytest.approx(0.45)
    assert "plateau" in json.loads((out / "summary.json").read_text())["variant"]
    passive = tmp_path / "p"
    assert main(["biped-passive", "--variant", "all-floors", "--monolithic", "--stop-time",
                 "2.5", "--output", str(passive)]) == 0
    given = {c["name"]: c["parameters"]
             for c in json.loads((passive / "system.json").read_text())["components"]}
    assert given["plant"]["contact_k"] == 5e5 and given["controller"].get("zeta_rate_max", 0.0) == 0.0
    vx = np.genfromtxt(passive / "results.csv", delimiter=",", names=True)["plantvx"]
    assert vx[0] == pytest.approx(0.45)


def test_the_new_controller_parameters_reach_the_component_and_the_rate_limit_acts():
    """alpha0, alpha_td and zeta_rate_max go through the system file to the controller
    component, which gives the kernel its time: over a walk's first second every stiffness
    command changes by at most the rate times the time between samples."""
    reference = read_reference_file(DEFAULT_BIPED_REFERENCE)
    control = dataclasses.replace(bw.WALK_CONTROL, zeta_rate_max=2000.0,
                                  alpha0=math.radians(71.0), alpha_td=math.radians(98.0))
    system = bw.biped_system(control, reference, 1.0, vsa=bw.VSA_WALK)
    given = system.component("controller").parameters
    assert (given["zeta_rate_max"], given["alpha0"], given["alpha_td"]) == (
        2000.0, math.radians(71.0), math.radians(98.0))
    d = bw.run_walk(reference, 1.0, control=control, vsa=bw.VSA_WALK).data
    dt = np.diff(d["time"])
    for leg in ("left", "right"):
        change = np.abs(np.diff(d[f"controller.zeta_cmd_{leg}"]))
        assert np.all(change <= 2000.0 * dt + 1e-9) and np.max(change / np.maximum(dt, 1e-12)) > 1000.0
        assert np.allclose(d[f"controller.zeta_cmd_{leg}"] - 196.6, d[f"controller.u_{leg}"])
    theta = d["controller.theta_ref"][d["controller.rho"] >= 1.0]
    assert np.allclose(np.abs(theta[np.isfinite(theta)]), math.radians(98.0 - 71.0))


def test_the_law_feet_choice_wires_the_measured_feet_or_refuses():
    """law_feet "measured" wires the plant's foot heights into the controller's ground
    inputs (the rest unchanged); an unknown choice is refused, naming the parameter."""
    def wiring(feet):
        system = bw.biped_system(bw.PASSIVE_CONTROL, law_feet=feet).to_dict()
        return {c["to"]: c["from"] for c in system["connections"]}
    ground, measured = wiring("ground"), wiring("measured")
    assert ground["controller.ground_left"] == "plant.ground_left"
    assert measured["controller.ground_left"] == "plant.foot_y_left"
    assert measured["controller.ground_right"] == "plant.foot_y_right"
    assert {k: v for k, v in measured.items() if "ground_" not in k} == {
        k: v for k, v in ground.items() if "ground_" not in k}
    with pytest.raises(ValueError, match="law_feet"):
        bw.biped_system(bw.PASSIVE_CONTROL, law_feet="sensed")


def test_a_walk_that_kneels_is_reported_as_knelt():
    """The modelled 60 rad/s, 5 A pivot servo cannot follow the law: the robot folds onto a
    knee stop within 2 s and sits there, above y_fall, so the run completes; the summary
    says it knelt (the default walk does not: the 60 s test)."""
    reference = read_reference_file(DEFAULT_BIPED_REFERENCE)
    walked = bw.run_walk(reference, 2.5, vsa={"pivot_bandwidth": 60.0, "m1_i_max": 5.0})
    assert walked.completed
    s = summarize(walked)
    assert s["knelt"] and walked.data["plant.y"][-1] < 0.7
    assert "knelt" in format_summary("biped-walk", s)


def test_an_unknown_scan_is_refused_with_the_list(tmp_path, capsys):
    assert main(["biped-scan", "--scan", "speed", "--output", str(tmp_path / "s")]) == 2
    err = capsys.readouterr().err
    assert "'speed' is not a scan" in err and "hip_swing" in err
