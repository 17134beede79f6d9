"""The continuous-time controlled S-SLIP (orchestration.continuous): the h → 0 limit of the
sampled-data loop that the master implements (run here in-process, the monolithic run)."""
import math

import numpy as np
import pytest

from controller.gait_controller import GaitSchedule, StiffnessController
from controller.references import FAST_GAIT, SLOW_GAIT, reference_for
from controller.stiffness_law import REGIME_DOUBLE, REGIME_HEIGHT, REGIME_VELOCITY, LawParams
from orchestration.continuous import run_continuous
from orchestration.gait_switch import SYSTEM
from orchestration.master import run
from orchestration.system import load_system
from plant import sslip_kernel as k
from plant.params import PAPER_SSLIP, SLOW_GAIT_START
from plant.sslip import SslipSimulator

PARAMS = PAPER_SSLIP
VLO = (SLOW_GAIT_START.y0, SLOW_GAIT_START.vx0, SLOW_GAIT_START.vy0)
ALPHA0 = SLOW_GAIT_START.alpha0


@pytest.fixture(scope="module")
def refs():
    return {spec.name: reference_for(spec, PARAMS) for spec in (SLOW_GAIT, FAST_GAIT)}


@pytest.fixture(scope="module")
def law():
    p = PARAMS
    return LawParams(p.m, p.g, p.lam1, p.lam2, p.beta0, p.zeta0)


def sampled_run(stop_time, h):
    """The sampled-data loop on the slow gait alone: the gait-switch system without switches,
    in-process."""
    system = load_system(SYSTEM)
    system.component("controller").parameters["n_switches"] = 0
    return run(system, stop_time=stop_time, step=h, backend="local")


def slow_controller(refs, law, enabled=True):
    return StiffnessController(law, GaitSchedule([refs["slow"]], []), enabled=enabled)


def grid_rows(result, grid):
    t = result.data["time"]
    idx = np.minimum(np.searchsorted(t, grid - 1e-12), len(t) - 1)
    assert np.all(np.abs(t[idx] - grid) < 1e-12)
    return result.data[idx]


@pytest.fixture(scope="module")
def passive():
    return run_continuous(PARAMS, *VLO, ALPHA0, None, 1.5)


# --- (a) u ≡ 0: the plant's own passive trajectory ----------------------------------------------
def test_passive_run_reproduces_the_plant(passive):
    sim = SslipSimulator(PARAMS, *VLO, ALPHA0)
    event_times = {e.time for e in passive.events}
    worst = 0.0
    for row in passive.data:
        sim.advance(row["time"])
        worst = max(worst, *(abs(a - row[f"plant.{n}"]) for a, n in zip(
            sim.state_tuple(), ("x", "y", "vx", "vy"))))
        if row["time"] not in event_times:      # the plant's own event may be 1e-12 s off
            assert sim.phase == row["plant.phase"]
    assert worst < 1e-8
    assert passive.completed


def test_passive_event_times_match_the_plant(passive):
    sim = SslipSimulator(PARAMS, *VLO, ALPHA0)
    plant = [(e.kind, e.time) for e in sim.advance(1.5)]
    names = {"ev_touchdown": "touchdown", "ev_liftoff": "liftoff", "ev_vlo": "vlo"}
    ours = [(names[e.indicator], e.time) for e in passive.events if e.indicator in names]
    assert [kind for kind, _ in ours] == [kind for kind, _ in plant]
    assert max(abs(a - b) for (_, a), (_, b) in zip(ours, plant)) < 1e-8
    assert all(e.instance == "plant" and e.iterations == 0 for e in passive.events)


def test_disabled_controller_is_the_passive_plant(passive, refs, law):
    controller = slow_controller(refs, law, enabled=False)
    off = run_continuous(PARAMS, *VLO, ALPHA0, controller, 1.5)
    for name in ("plant.x", "plant.y", "plant.vx", "plant.vy"):
        assert np.max(np.abs(off[name] - passive[name])) < 1e-12
    assert np.all(off["controller.u_left"] == 0.0) and np.all(off["controller.u_right"] == 0.0)
    assert controller.footfalls == 0 and math.isnan(controller.last_footfall)  # not advanced


def test_failure_ends_the_run_like_the_plant():
    sim = SslipSimulator(PARAMS, VLO[0], 0.2, 0.0, ALPHA0)
    sim.advance(3.0)
    res = run_continuous(PARAMS, VLO[0], 0.2, 0.0, ALPHA0, None, 3.0)
    assert res.stop_reason == "terminated" and res.failed_instance == "plant"
    assert sim.outcome == "backwards" and res["plant.outcome"][-1] == k.EV_BACKWARDS
    assert res.failure_time == pytest.approx(sim.t, abs=1e-8)
    assert res.events[-1].indicator == "phase"


# --- (c) energy with u ≡ 0 ------------------------------------------------------------------
def test_passive_energy_is_conserved(passive):
    e = passive["plant.E_total"]
    assert np.ptp(e) / e[0] < 1e-10


# --- the controlled loop --------------------------------------------------------------------
@pytest.fixture(scope="module")
def controlled(refs, law):
    return run_continuous(PARAMS, *VLO, ALPHA0, slow_controller(refs, law), 1.5)


def test_columns_are_those_of_the_sampled_run(controlled):
    sampled = sampled_run(0.01, 1e-3)
    for name in controlled.data.dtype.names:
        assert controlled.data.dtype[name] == sampled.data.dtype[name], name
    assert controlled.completed


def test_controlled_rows_hold_the_applied_law(controlled, law):
    d = controlled.data
    loaded = d["plant.phase"] == k.PHASE_DS
    assert set(d["controller.regime"][loaded]) == {REGIME_DOUBLE}
    zeta = [np.clip(law.zeta0 + d[f"controller.u_{leg}"], law.lower, law.upper)
            for leg in ("left", "right")]
    spring = sum(0.5 * z * (law.beta0 - d[f"plant.beta_{leg}"]) ** 2
                 for z, leg in zip(zeta, ("left", "right")))
    assert np.allclose(d["plant.E_spring"], spring, rtol=1e-12, atol=1e-12)  # ζ applied
    assert np.all(d["controller.zeta_cmd_left"] == law.zeta0 + d["controller.u_left"])
    assert np.max(np.abs(d["controller.h1"])) < 1e-3   # tracks the natural gait it starts on


def test_eps_surfaces_switch_the_regime(refs, law):
    """Fast gait: single support leaves |x − c1| ≤ ε; the regime on every row matches the
    side of the surface, and each crossing is a logged controller event."""
    start = FAST_GAIT.find().to_si(PARAMS.m, PARAMS.lam1, PARAMS.lam2, PARAMS.g)
    controller = StiffnessController(law, GaitSchedule([refs["fast"]], []))
    res = run_continuous(PARAMS, start["y0"], start["vx0"], start["vy0"], FAST_GAIT.alpha0,
                         controller, 1.2)
    d = res.data
    ss = d["plant.phase"] == k.PHASE_SS
    off = np.abs(d["plant.x"] - np.where(d["plant.stance_leg"] == 0, d["plant.c_left"],
                                         d["plant.c_right"])) - law.eps
    clear = ss & (np.abs(off) > 1e-9)
    assert np.any(clear & (off > 0)) and np.any(clear & (off < 0))
    assert np.all(d["controller.regime"][clear & (off < 0)] == REGIME_HEIGHT)
    assert np.all(d["controller.regime"][clear & (off > 0)] == REGIME_VELOCITY)
    crossings = [e for e in res.events if e.indicator == "ev_eps"]
    assert len(crossings) >= 2 and all(e.instance == "controller" for e in crossings)
    assert res.completed


# --- (b) the sampled-data loop converges to it, first order ---------------------------------------
def test_sampled_loop_converges_first_order(controlled, refs, law):
    grid = np.arange(1, 1501) * 1e-3
    cont = grid_rows(controlled, grid)
    errors = []
    for h in (1e-3, 2.5e-4):
        res = sampled_run(1.5, h)
        rows = grid_rows(res, grid)
        errors.append((np.max(np.abs(rows["plant.y"] - cont["plant.y"])),
                       np.max(np.abs(rows["plant.vx"] - cont["plant.vx"]))))
    (ey1, ev1), (ey2, ev2) = errors
    assert 1e-7 < ey2 < ey1 < 1e-3
    assert 2.0 < ey1 / ey2 < 6.0      # ZOH: first order, h ratio 4
    assert 2.0 < ev1 / ev2 < 6.0
