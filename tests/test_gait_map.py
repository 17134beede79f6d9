"""Gait map of Fig. 3: its points, on the sweep engine (tests/test_sweep.py: resume, Ctrl-C), CSV + PNG."""
import csv
import json
import math

import pytest

from orchestration.cli import main
from orchestration.sweep import Sweep, run_sweep
from plant import gait_map


def test_point_contains_the_slow_gait():
    p = gait_map.gait_map_point(70.0, 0.224, 170.0)
    assert p.exists and p.froude_min < 0.259 < p.froude_max
    none = gait_map.gait_map_point(70.0, 0.1, 150.0)
    assert not none.exists and math.isnan(none.froude_min)


def test_the_sweep_engine_writes_the_points_and_their_figure(tmp_path):
    sweep = Sweep(gait_map.gait_map_case, gait_map.KEYS, gait_map.FIELDS)
    cases = gait_map.grid_cases([65.0, 70.0], [0.224], [170.0])
    rows = run_sweep(sweep, cases, tmp_path / "m.csv", {"froude_max": 1.0}, workers=2)
    assert [r["outcome"] for r in rows] == ["ok", "ok"]
    points = gait_map.read_csv(tmp_path / "m.csv")
    assert [p.alpha0_deg for p in points] == [65.0, 70.0]
    assert points == [gait_map.point_from_row(r) for r in rows]
    fast = points[0]
    assert fast.froude_min < 0.457 < fast.froude_max
    gait_map.plot(points, tmp_path / "m.png")
    assert (tmp_path / "m.png").stat().st_size > 10_000


def test_a_point_out_of_time_is_marked_and_left_out_of_the_points(tmp_path):
    case = {"alpha0_deg": 70.0, "zeta_n": 0.224, "beta0_deg": 170.0}
    row = gait_map.gait_map_case(case, {"froude_max": 1.0}, timeout=1e-6)
    assert row["outcome"] == "timeout" and row["n_gaits"] == 0   # the deadline was kept
    with open(tmp_path / "m.csv", "w", newline="") as stream:
        writer = csv.DictWriter(stream, fieldnames=gait_map.CSV_COLUMNS)
        writer.writeheader()
        writer.writerow({**case, **row})
        writer.writerow({**case, "alpha0_deg": 65.0, **gait_map.gait_map_case(
            {**case, "alpha0_deg": 65.0}, {"froude_max": 1.0}, timeout=60.0)})
    assert [p.alpha0_deg for p in gait_map.read_csv(tmp_path / "m.csv")] == [65.0]


def test_cli_gait_json(capsys):
    assert main(["gait", "--alpha0", "70", "--zeta", "0.224", "--beta0", "170",
                 "--froude", "0.259", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("y0", "vx0", "vy0", "y0_n", "vx0_n", "vy0_n", "period", "step_length", "froude",
                "energy_n", "floquet"):
        assert key in out
    assert out["vx0"] == pytest.approx(0.807, abs=1e-3)
    assert len(out["floquet"]) == 2 and all(len(z) == 2 for z in out["floquet"])


@pytest.mark.parametrize("argv, name", [
    (["--beta0", "185"], "beta0"), (["--alpha0", "0"], "alpha0"), (["--zeta", "-1"], "zeta"),
    (["--m", "0"], "m"), (["--lam1", "-0.5"], "lam1"), (["--froude", "nan"], "froude"),
    (["--froude", "0.05"], "span Fr"),
])
def test_cli_bad_input_names_the_parameter(capsys, argv, name):
    assert main(["gait", *argv]) == 2
    assert name in capsys.readouterr().err


def test_cli_gait_map(tmp_path, capsys):
    assert main(["gait-map", "--alpha0", "65", "70", "--n-alpha0", "2", "--zeta", "0.224",
                 "0.224", "--n-zeta", "1", "--beta0", "170", "170", "--n-beta0", "1",
                 "--output", str(tmp_path), "--no-progress", "--workers", "2"]) == 0
    assert (tmp_path / "gait_map.png").exists()
    assert "2/2 grid points" in capsys.readouterr().out
