"""Runs that fail well (issue 12), end to end through the CLI: interrupts injected at a
chosen step and during the FMU build, failures during a run, concurrent runs."""
import csv
import os
import subprocess
import sys
from pathlib import Path

import pytest

from orchestration import cli, master
from orchestration.cli import main
from orchestration.outputs import output_lock

REPO = Path(__file__).resolve().parents[1]
SHORT = ["--stop-time", "0.4"]


def _interrupt_after(monkeypatch, steps: int):
    """Ctrl-C as the master sees it (the SIGINT handler's flag) once the run has reached
    the grid point of step ``steps`` (events add points between grid points)."""
    original = master._Master._advance_to

    def advance(self, time, end):
        reached = original(self, time, end)
        if reached >= steps * self.step * (1 - 1e-12):
            self._interrupt_requested.append(2)
        return reached

    monkeypatch.setattr(master._Master, "_advance_to", advance)


def _rows(path: Path) -> list[list[str]]:
    with path.open() as stream:
        return list(csv.reader(stream))


@pytest.mark.parametrize("backend", [["--monolithic"], []], ids=["monolithic", "cosim"])
def test_gait_switch_interrupted_at_step_k_writes_what_it_recorded(backend, tmp_path,
                                                                   monkeypatch, capsys, fmu_dir):
    _interrupt_after(monkeypatch, 150)
    out = tmp_path / "out"
    fmus = [] if backend else ["--fmu-dir", str(fmu_dir)]
    code = main(["gait-switch", *SHORT, *backend, *fmus, "--output", str(out)])
    err = capsys.readouterr().err
    assert code == 130
    assert "interrupted at t = 0.15 s" in err
    rows = _rows(out / "results.csv")
    assert rows[0][0] == "time" and len(rows) - 1 >= 151      # t = 0, 150 steps, events
    assert float(rows[-1][0]) == pytest.approx(0.15)
    assert (out / "events.csv").exists() and (out / "fig4_hip.png").exists()


def test_cosim_interrupted_reports_the_time_and_keeps_the_rows(tmp_path, monkeypatch, capsys,
                                                               fmu_dir):
    _interrupt_after(monkeypatch, 40)
    out = tmp_path / "out"
    code = main(["cosim", "sslip_passive", "--stop-time", "1", "--fmu-dir", str(fmu_dir),
                 "--output", str(out)])
    stdout = capsys.readouterr().out
    assert code == 130 and "interrupted at t = 0.04 s" in stdout
    assert float(_rows(out / "results.csv")[-1][0]) == pytest.approx(0.04)


def test_ctrl_c_during_the_fmu_build_ends_cleanly_with_nothing_written(tmp_path, monkeypatch,
                                                                       capsys):
    import fmus.build

    def interrupted_build(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(fmus.build, "cached_fmus", interrupted_build)
    out = tmp_path / "out"
    code = main(["gait-switch", *SHORT, "--output", str(out)])
    err = capsys.readouterr().err
    assert code == 130 and "interrupted" in err and "Traceback" not in err
    assert not (out / "results.csv").exists()


def test_a_fall_is_reported_with_instance_time_and_reason_and_exit_3(tmp_path, capsys):
    """The abrupt switch makes the S-SLIP fall: the run says who stopped it, when and why,
    and keeps everything up to the fall."""
    out = tmp_path / "out"
    code = main(["gait-switch", "--monolithic", "--switch-method", "abrupt", "--stop-time",
                 "12.5", "--output", str(out)])
    captured = capsys.readouterr()
    assert code == 3
    line = captured.err.strip().splitlines()[-1]
    assert line.startswith("vskwalk gait-switch: plant ended the run at t = ")
    assert "S-SLIP motion ended" in line
    rows = _rows(out / "results.csv")
    fall_time = float(line.split("t = ")[1].split(" s")[0])
    assert float(rows[-1][0]) == pytest.approx(fall_time)


def test_a_passive_run_too_short_for_its_reference_step_keeps_its_results(tmp_path, capsys):
    """1 s of passive walking holds no full step to fit the reference to: known only after
    the run, so it is an outcome (exit 3, results written, the flags to change named)."""
    out = tmp_path / "out"
    code = main(["biped-passive", "--monolithic", "--stop-time", "1", "--output", str(out)])
    err = capsys.readouterr().err
    assert code == 3
    assert "walked 0 full steps" in err and "--stop-time" in err and "Traceback" not in err
    assert (out / "results.csv").exists() and (out / "summary.json").exists()
    assert not (out / "reference.json").exists()


def test_a_second_run_into_an_output_being_written_is_refused(tmp_path, capsys):
    out = tmp_path / "out"
    with output_lock("--output", out):
        code = main(["gait-switch", "--monolithic", *SHORT, "--output", str(out)])
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith("vskwalk gait-switch: error: --output") and "another run" in err
    assert not (out / "results.csv").exists()


@pytest.mark.slow
def test_two_runs_in_one_folder_with_distinct_outputs_both_succeed(tmp_path):
    environment = {**os.environ, "PYTHONPATH": str(REPO)}
    command = [sys.executable, "-m", "orchestration.cli", "gait-switch", *SHORT]
    runs = [subprocess.Popen([*command, "--output", name], cwd=tmp_path, env=environment,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            for name in ("a", "b")]
    for run in runs:
        stdout, stderr = run.communicate(timeout=600)
        assert run.returncode == 0, stderr
        assert "Traceback" not in stderr
    assert _rows(tmp_path / "a" / "results.csv") == _rows(tmp_path / "b" / "results.csv")


def test_progress_bar_only_on_a_terminal(monkeypatch):
    from orchestration.outputs import progress_bar
    monkeypatch.setattr(sys.stderr, "isatty", lambda: False)
    assert progress_bar("x", 1.0) is None
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)
    bar = progress_bar("x", 1.0)
    bar.update(0.5)
    assert bar.n == pytest.approx(0.5)
    bar.close()
    assert progress_bar("x", 1.0, enabled=False) is None


def test_cli_exit_codes_follow_the_stop_reason():
    assert [cli.exit_code(r) for r in ("stop_time", "interrupted", "terminated", "error",
                                       "no_reference")] == [0, 130, 3, 3, 3]


def test_an_unusable_fmu_cache_is_refused_naming_it(tmp_path, monkeypatch, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("VSKWALK_CACHE", str(blocker / "cache"))
    code = main(["gait-switch", *SHORT, "--output", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("vskwalk gait-switch: error: VSKWALK_CACHE")
    assert not (tmp_path / "out").exists()
