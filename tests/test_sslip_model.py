"""The passive S-SLIP hybrid model (Sec. II): energy, events, outcomes, scaling."""
import math

import numpy as np
import pytest

from plant.sslip import SslipSimulator
from plant.sslip_ivp import ivp_step
from tests.conftest import vlo_state_si

A70 = math.radians(70)


def make_sim(params, gait, **kw):
    y0, vx0, vy0 = vlo_state_si(gait)
    return SslipSimulator(params, y0, vx0, vy0, gait.alpha0, **kw)


def test_energy_conserved_over_a_step(paper_params, slow_gait):
    sim = make_sim(paper_params, slow_gait, rtol=1e-12, atol=1e-13)
    scale = paper_params.m * paper_params.g * paper_params.L0
    h0 = sim.energies()["E_total"]
    worst = 0.0
    for t in np.linspace(0.01, slow_gait.to_si()["period"], 60):
        sim.advance(t)
        worst = max(worst, abs(sim.energies()["E_total"] - h0) / scale)
    assert sim.liftoffs == 1
    assert worst < 1e-9


def test_events_located_to_1e_10_s(paper_params, slow_gait):
    """Event times agree with solve_ivp's, and each event function is zero there."""
    sim = make_sim(paper_params, slow_gait, rtol=1e-12, atol=1e-13)
    events = {e.kind: e for e in sim.advance(5.0, stop_after_vlo=True)}
    y0, vx0, vy0 = vlo_state_si(slow_gait)
    ref = ivp_step(paper_params, A70, y0, vx0, vy0, rtol=1e-13, atol=1e-14)
    assert abs(events["touchdown"].time - ref["t_touchdown"]) < 1e-10
    assert abs(events["liftoff"].time - ref["t_liftoff"]) < 1e-10
    assert abs(events["vlo"].time - ref["period"]) < 1e-10
    x, y, vx, vy = events["touchdown"].state
    y_td = paper_params.L0 * math.sin(A70)
    assert abs(y - y_td) / abs(vy) < 1e-10          # time-to-surface from the event state
    x, y, vx, vy = events["liftoff"].state
    L = math.hypot(x, y)                          # trailing foot at c1 = 0
    assert abs(L - paper_params.L0) / abs((x * vx + y * vy) / L) < 1e-10


def test_touchdown_foot_and_relabelling(paper_params, slow_gait):
    sim = make_sim(paper_params, slow_gait)
    sim.advance(0.2)  # in double support
    assert sim.phase == 2 and sim.stance_leg == 0 and sim.leading_leg == 1
    c_left, c_right = sim.foot_positions()
    assert c_left == 0.0
    sim2 = make_sim(paper_params, slow_gait)
    x_td = sim2.advance(0.2)[0].state[0]
    assert c_right == pytest.approx(x_td + paper_params.L0 * math.cos(A70), abs=1e-11)
    sim.advance(0.5)  # past lift-off: right leg is now the stance leg
    assert sim.phase == 1 and sim.stance_leg == 1 and sim.leading_leg == -1
    assert math.isnan(sim.foot_positions()[0]) and sim.foot_positions()[1] == c_right
    assert sim.knee_angles()[0] == paper_params.beta0   # swing knee at rest (Sec. II-A)


def test_alpha0_latched_at_liftoff(paper_params, slow_gait):
    sim = make_sim(paper_params, slow_gait)
    sim.set_alpha0_next(math.radians(65))
    ev = sim.advance(0.2)
    assert ev[0].kind == "touchdown"
    assert ev[0].state[1] == pytest.approx(paper_params.L0 * math.sin(A70), abs=1e-12)
    sim.advance(0.45)
    assert sim.alpha0 == pytest.approx(math.radians(65))


def test_touchdown_at_the_apex_when_the_hip_stays_below_y_td(paper_params, fast_gait):
    """After α0 is raised (65° → 72°), the fast gait's hip never reaches the new y_td: the
    leg touches down at the top of the arc, at rest length, instead of never."""
    y0, vx0, vy0 = vlo_state_si(fast_gait)
    sim = SslipSimulator(paper_params, y0, vx0, vy0, fast_gait.alpha0)
    sim.set_alpha0_next(math.radians(72))
    events = sim.advance(0.6)
    kinds = [e.kind for e in events]
    assert kinds[:3] == ["touchdown", "liftoff", "touchdown"]
    apex = events[2]
    assert apex.state[1] < paper_params.L0 * math.sin(math.radians(72))
    assert abs(apex.state[3]) < 1e-8                     # ẏ = 0: the top of the arc
    sim2 = SslipSimulator(paper_params, y0, vx0, vy0, fast_gait.alpha0)
    sim2.set_alpha0_next(math.radians(72))
    sim2.advance(apex.time)
    assert sim2.phase == 2 and sim2.leg_length(1) == pytest.approx(paper_params.L0, abs=1e-9)


@pytest.mark.parametrize("vy0, zeta_factor, outcome", [(1.5, 1.0, "flight"),
                                                        (0.0, 0.1, "fall")])
def test_failures_are_named_outcomes(paper_params, slow_gait, vy0, zeta_factor, outcome):
    y0, vx0, _ = vlo_state_si(slow_gait)
    sim = SslipSimulator(paper_params, y0, vx0, vy0, A70)
    sim.set_knee_stiffness(zeta_factor * paper_params.zeta0, zeta_factor * paper_params.zeta0)
    events = sim.advance(5.0)
    assert events[-1].kind == outcome and sim.outcome == outcome and not sim.running
    assert sim.phase == {"flight": 3, "fall": 4}[outcome]
    frozen = sim.snapshot()
    assert sim.advance(6.0) == [] and np.array_equal(frozen, sim.snapshot(), equal_nan=True)


def test_walking_backwards_is_an_outcome(paper_params, slow_gait):
    y0, _, _ = vlo_state_si(slow_gait)
    sim = SslipSimulator(paper_params, y0, 0.05, 0.0, A70)
    sim.advance(10.0)
    assert sim.outcome == "backwards" and sim.phase == 5


def test_step_independent_of_output_grid(paper_params, slow_gait):
    """Stopping at communication points does not change the trajectory beyond tolerance."""
    coarse, fine = make_sim(paper_params, slow_gait), make_sim(paper_params, slow_gait)
    coarse.advance(1.5)
    for t in np.arange(1, 1501) * 1e-3:
        fine.advance(t)
    assert np.allclose(coarse.state_tuple(), fine.state_tuple(), atol=1e-7)


def test_same_normalised_gait_on_another_system(slow_gait):
    """Σ̃ describes the gait on any system with the same λ1:λ2 (eqs. 7–10)."""
    out = []
    for m, lam in [(80.0, 0.5), (30.0, 0.3)]:
        p = slow_gait.si_params(m, lam, lam)
        sim = make_sim(p, slow_gait) if m == 80 else SslipSimulator(
            p, *(slow_gait.to_si(m, lam, lam)[k] for k in ("y0", "vx0", "vy0")), slow_gait.alpha0)
        sim.advance(10, stop_after_vlo=True)
        scale_v = math.sqrt(p.g * p.L0)
        out.append((sim.x / p.L0, sim.y / p.L0, sim.vx / scale_v, sim.t / math.sqrt(p.L0 / p.g)))
    assert np.allclose(out[0], out[1], atol=1e-9)


def test_knee_stiffness_is_an_input(paper_params, slow_gait):
    soft, stiff = make_sim(paper_params, slow_gait), make_sim(paper_params, slow_gait)
    stiff.set_knee_stiffness(1.2 * paper_params.zeta0, 1.2 * paper_params.zeta0)
    soft.advance(0.3)
    stiff.advance(0.3)
    assert stiff.y > soft.y + 1e-4
    with pytest.raises(ValueError, match="zeta_left"):
        soft.set_knee_stiffness(-1.0, 100.0)


def test_snapshot_restore_bit_identical(paper_params, slow_gait):
    sim = make_sim(paper_params, slow_gait)
    sim.advance(0.1)
    snap = sim.snapshot()
    sim.advance(0.7)
    first = sim.snapshot()
    sim.restore(snap)
    sim.advance(0.7)
    assert np.array_equal(first, sim.snapshot(), equal_nan=True)


@pytest.mark.parametrize("ground", [-0.03, 0.01])
def test_a_ground_step_agrees_with_solve_ivp_and_conserves_energy(paper_params, slow_gait,
                                                                   ground):
    """A step down / up before the next foothold (beyond the paper): event times and the next
    VLO agree with the independent solve_ivp step on feet at two heights, the foothold lands
    on the new ground at rest length, and H = K + m g y + spring energy is conserved."""
    sim = make_sim(paper_params, slow_gait, rtol=1e-12, atol=1e-13)
    sim.set_ground(ground)
    h0 = sim.energies()["E_total"]
    events = {e.kind: e for e in sim.advance(5.0, stop_after_vlo=True)}
    y0, vx0, vy0 = vlo_state_si(slow_gait)
    ref = ivp_step(paper_params, A70, y0, vx0, vy0, rtol=1e-13, atol=1e-14, ground=ground)
    assert abs(events["touchdown"].time - ref["t_touchdown"]) < 1e-10
    assert abs(events["liftoff"].time - ref["t_liftoff"]) < 1e-10
    assert abs(events["vlo"].time - ref["period"]) < 1e-10
    assert sim.y == pytest.approx(ref["y"], abs=1e-10)
    assert sim.vx == pytest.approx(ref["vx"], abs=1e-10)
    assert sim.ground(0) == ground and sim.outputs()["ground_right"] == ground
    assert sim.outputs()["ground_left"] == 0.0          # the lifted foot stood at 0
    assert sim.leg_length(0) < paper_params.L0
    x_td, y_td = events["touchdown"].state[:2]
    assert y_td - ground == pytest.approx(paper_params.L0 * math.sin(A70), abs=1e-10)
    scale = paper_params.m * paper_params.g * paper_params.L0
    assert abs(sim.energies()["E_total"] - h0) / scale < 1e-9


def test_a_step_up_higher_than_the_hip_is_a_fall(paper_params, slow_gait):
    sim = make_sim(paper_params, slow_gait)
    sim.set_ground(1.5 * paper_params.L0)
    sim.advance(5.0)
    assert sim.outcome == "fall"


def test_a_raised_ground_below_a_descending_hip_touches_down_at_once(paper_params, slow_gait):
    """Set during the fall towards touch-down so that the hip is already below the new y_td:
    the foot lands there and then (as after a lift-off below y_td)."""
    sim = make_sim(paper_params, slow_gait)
    sim.advance(0.05)
    assert sim.phase == 1 and sim.vy < 0.0
    events = sim.set_ground(0.1)
    assert [e.kind for e in events] == ["touchdown"] and events[0].time == sim.t
    assert sim.phase == 2
    assert sim.leg_length(1) == pytest.approx(paper_params.L0, abs=1e-12)
