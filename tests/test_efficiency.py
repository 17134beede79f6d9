"""Cost of transport (orchestration.efficiency): its work accounting against the plant's
energy, and the command."""
import csv

import numpy as np
import pytest

from controller.references import GaitSpec
from orchestration import gait_switch as gs
from orchestration.cli import main
from orchestration.efficiency import STEPS, cost_of_transport
from orchestration.master import run
from orchestration.robustness import Gait, gait_system
from plant.params import PAPER_SSLIP as P


@pytest.mark.parametrize("zeta_ref", [0.20, 0.24])
def test_the_actuators_net_work_is_the_plants_energy_change(zeta_ref):
    """The S-SLIP is conservative apart from the knee actuators, so the work the cost of
    transport sums is the plant's change of energy. A row's E_act is the work of the step
    ending there, while E_total already holds a stiffness jump made at the row: the window's
    energy change is read one row before each end. Started 10 % too fast, so that the energy
    changes over the window; checked to 1e-9 (measured: 2e-12 to 6e-12)."""
    base = Gait.of("slow").spec
    target = Gait.on(GaitSpec(base.alpha0, zeta_ref, base.beta0, base.froude, base.y0_guess), P)
    system = gait_system(target)
    system.component("plant").parameters["vx0"] = 1.1 * target.vx0   # off the gait
    result = run(system, None, stop_time=(STEPS + 1.5) * target.period, step=1e-3,
                 backend="local")
    measured = cost_of_transport(result, P.m, P.g)
    data, times = result.data, gs.vlo_rows(result)["time"]
    first, last = (int(np.flatnonzero(data["time"] == t)[-1])
                   for t in (times[-STEPS - 1], times[-1]))
    change = data["plant.E_total"][last - 1] - data["plant.E_total"][first - 1]
    assert abs(change) > 0.01
    assert measured["net_work"] == pytest.approx(change, rel=1e-9)
    assert measured["positive_work"] >= measured["net_work"]
    assert measured["cost_of_transport"] == pytest.approx(
        measured["positive_work"] / (P.m * P.g * measured["distance"]))


@pytest.fixture
def numba_fmus(monkeypatch):
    monkeypatch.setenv("VSKWALK_FMU_NUMBA", "1")
    from fmus.build import cached_fmus
    return cached_fmus()


def test_cli_writes_the_table_and_its_figure(numba_fmus, tmp_path, capsys):
    assert main(["efficiency", "--zeta", "0.2", "0.3", "--n-zeta", "2", "--output",
                 str(tmp_path), "--no-progress", "--workers", "2"]) == 0
    with open(tmp_path / "efficiency.csv", newline="") as stream:
        rows = list(csv.DictReader(stream))
    assert [r["outcome"] for r in rows] == ["walked", "no_natural_gait"]
    assert float(rows[0]["cost_of_transport"]) > 0.0
    assert (tmp_path / "efficiency.png").stat().st_size > 0
    assert "walked" in capsys.readouterr().out


@pytest.mark.slow
def test_the_biped_walks_its_knee_stiffness_and_its_motors_pay_for_it(numba_fmus, tmp_path):
    """--gait biped at Table I's ζ0 and a softer one: both walk; the electrical energy of
    each motor sample is at least its mechanical output whenever that is positive (P_el =
    P_mech + R i², checked on the hip over the measured window), so the electrical cost is
    above the hip's mechanical one; the window is the last STEPS steps of the walk."""
    from orchestration.biped_walk import VSA_WALK, WALK_CONTROL, run_biped
    from orchestration.efficiency import biped_cost_of_transport
    from controller.components import DEFAULT_BIPED_REFERENCE
    from controller.references import read_reference_file
    assert main(["efficiency", "--gait", "biped", "--zeta0", "150", "196.6", "--n-zeta", "2",
                 "--output", str(tmp_path), "--no-progress", "--workers", "2"]) == 0
    with open(tmp_path / "efficiency.csv", newline="") as stream:
        rows = list(csv.DictReader(stream))
    assert [r["outcome"] for r in rows] == ["walked", "walked"]
    assert all(float(r["cost_of_transport"]) > float(r["cost_of_transport_knees"]) > 0.0
               for r in rows)
    result = run_biped(WALK_CONTROL, read_reference_file(DEFAULT_BIPED_REFERENCE), 12.0,
                       vsa=VSA_WALK)
    measured = biped_cost_of_transport(result, 15.917, 9.81)
    d = result.data
    mech, elec = d["plant.hip_power"], d["plant.hip_power_elec"]
    assert np.all(elec[mech > 0.0] >= mech[mech > 0.0] - 1e-9)
    assert measured["hip_energy"] > 0.0 and measured["distance"] > 2.0
