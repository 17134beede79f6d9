"""Cost of transport (orchestration.efficiency): its work accounting against the plant's
energy, and the command."""
import csv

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
    """The S-SLIP is conservative apart from the knee actuators: over the measured steps the
    sum of their E_act outputs is the change of the plant's E_total, and the positive part
    alone is what the cost of transport counts."""
    base = Gait.of("slow").spec
    target = Gait.on(GaitSpec(base.alpha0, zeta_ref, base.beta0, base.froude, base.y0_guess), P)
    system = gait_system(target)
    system.component("controller").parameters["zeta0"] = P.zeta0
    result = run(system, None, stop_time=8.0, step=1e-3, backend="local")
    measured = cost_of_transport(result, P.m, P.g)
    vlo = gs.vlo_rows(result)
    change = vlo["plant.E_total"][-1] - vlo["plant.E_total"][-STEPS - 1]
    assert measured["net_work"] == pytest.approx(change, abs=1e-3)
    assert measured["positive_work"] > 100 * abs(measured["net_work"])
    assert measured["cost_of_transport"] == pytest.approx(
        measured["positive_work"] / (P.m * P.g * measured["distance"]))
    assert measured["speed"] == pytest.approx(Gait.of("slow").vx0, rel=0.01)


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
