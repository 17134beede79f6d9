"""The sweep engine (orchestration.sweep): order, resume, failures, timeouts, interrupts."""
import csv
import os
import signal
import threading

import pytest

from orchestration.sweep import Sweep, SweepInterrupted, check_scheduler, run_sweep

from sweep_tasks import square

SQUARES = Sweep(square, ("x",), ("outcome", "value"))


def rows_of(path):
    with open(path, newline="") as stream:
        return list(csv.reader(stream))


def test_rows_come_in_the_order_of_the_cases(tmp_path):
    cases = [{"x": x} for x in (5, 1, 4, 2, 3)]
    rows = run_sweep(SQUARES, cases, tmp_path / "s.csv", {}, workers=2)
    assert [int(r["value"]) for r in rows] == [25, 1, 16, 4, 9]
    assert rows_of(tmp_path / "s.csv") == [["x", "outcome", "value"]] + [
        [str(c["x"]), "ok", str(c["x"] ** 2)] for c in cases]


def test_a_second_run_computes_only_the_missing_cases(tmp_path):
    marks = tmp_path / "marks"
    marks.mkdir()
    shared = {"marks": str(marks)}
    run_sweep(SQUARES, [{"x": x} for x in (1, 2)], tmp_path / "s.csv", shared, workers=2)
    assert len(list(marks.iterdir())) == 2
    rows = run_sweep(SQUARES, [{"x": x} for x in (1, 2, 3)], tmp_path / "s.csv", shared,
                     workers=2)
    assert len(list(marks.iterdir())) == 3          # only x = 3 ran again
    assert [r["value"] for r in rows] == ["1", "4", "9"]


def test_a_failing_case_is_a_row_and_the_sweep_goes_on(tmp_path):
    rows = run_sweep(SQUARES, [{"x": 12}, {"x": 13}, {"x": 14}], tmp_path / "s.csv", {},
                     workers=2)
    assert [r["outcome"] for r in rows] == ["ok", "error: ValueError: 13 is refused", "ok"]


def test_a_hanging_case_is_given_up_and_the_others_finish(tmp_path):
    rows = run_sweep(SQUARES, [{"x": 99}, {"x": 2}, {"x": 3}], tmp_path / "s.csv", {},
                     workers=2, timeout=0.2, grace=0.5)
    assert [r["outcome"] for r in rows] == ["timeout", "ok", "ok"]
    assert [r["value"] for r in rows] == ["", "4", "9"]


def test_ctrl_c_keeps_the_finished_cases_and_a_rerun_resumes(tmp_path):
    cases = [{"x": x} for x in range(20, 60)]
    timer = threading.Timer(2.0, os.kill, (os.getpid(), signal.SIGINT))
    timer.start()
    try:
        with pytest.raises(SweepInterrupted) as stopped:
            run_sweep(SQUARES, cases, tmp_path / "s.csv", {"pause": 0.2}, workers=2)
    finally:
        timer.cancel()
    kept = stopped.value.rows
    assert 0 < len(kept) < len(cases)
    assert rows_of(tmp_path / "s.csv")[1:] == [[r["x"], r["outcome"], r["value"]] for r in kept]
    rows = run_sweep(SQUARES, cases, tmp_path / "s.csv", {}, workers=2)
    assert [int(r["value"]) for r in rows] == [x * x for x in range(20, 60)]


def test_a_dying_worker_costs_only_its_own_case(tmp_path):
    rows = run_sweep(SQUARES, [{"x": x} for x in (1, 77, 2, 3)], tmp_path / "s.csv", {},
                     workers=2)
    assert [r["outcome"] for r in rows] == ["ok", "error: worker died", "ok", "ok"]
    assert [r["value"] for r in rows] == ["1", "", "4", "9"]
    assert [row[0] for row in rows_of(tmp_path / "s.csv")[1:]] == ["1", "77", "2", "3"]


def test_timed_out_and_failed_cases_are_run_again_by_a_rerun(tmp_path):
    marks = tmp_path / "marks"
    marks.mkdir()
    run_sweep(SQUARES, [{"x": 99}, {"x": 13}, {"x": 2}], tmp_path / "s.csv", {},
              workers=2, timeout=0.2, grace=0.5)
    rows = run_sweep(SQUARES, [{"x": 2}, {"x": 13}], tmp_path / "s.csv",
                     {"marks": str(marks)}, workers=2)
    assert [m.name.split("-")[0] for m in marks.iterdir()] == ["13"]   # 2 was done
    assert rows[1]["outcome"].startswith("error: ValueError")


def test_rows_of_other_cases_in_the_file_are_kept(tmp_path):
    run_sweep(SQUARES, [{"x": 1}, {"x": 2}], tmp_path / "s.csv", {}, workers=2)
    rows = run_sweep(SQUARES, [{"x": 3}], tmp_path / "s.csv", {}, workers=2)
    assert [r["x"] for r in rows] == ["3"]
    assert [row[0] for row in rows_of(tmp_path / "s.csv")[1:]] == ["3", "1", "2"]


def test_a_csv_of_other_settings_is_refused(tmp_path):
    run_sweep(SQUARES, [{"x": 1}], tmp_path / "s.csv", {}, settings={"gait": "slow"})
    with pytest.raises(ValueError, match="settings"):
        run_sweep(SQUARES, [{"x": 1}], tmp_path / "s.csv", {}, settings={"gait": "fast"})
    assert run_sweep(SQUARES, [{"x": 2}], tmp_path / "s.csv", {},
                     settings={"gait": "slow"})[0]["value"] == "4"


def test_a_csv_of_another_sweep_is_refused(tmp_path):
    (tmp_path / "s.csv").write_text("a,b\n1,2\n")
    with pytest.raises(ValueError, match="columns"):
        run_sweep(SQUARES, [{"x": 1}], tmp_path / "s.csv", {})


def test_schedulers_are_named_or_addresses():
    assert check_scheduler("tcp://10.0.0.1:8786") == "tcp://10.0.0.1:8786"
    with pytest.raises(ValueError, match="processes"):
        check_scheduler("threads")


@pytest.mark.slow
def test_a_local_dask_cluster_gives_the_same_csv(tmp_path):
    cases = [{"x": x} for x in range(6)]
    run_sweep(SQUARES, cases, tmp_path / "p.csv", {}, workers=2)
    run_sweep(SQUARES, cases, tmp_path / "d.csv", {}, scheduler="local", workers=2)
    assert (tmp_path / "p.csv").read_bytes() == (tmp_path / "d.csv").read_bytes()
