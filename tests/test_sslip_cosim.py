"""System tests: SslipPlant + KneeActuator under the master, as FMUs vs in-process (the
monolithic run: same master, same components, no FMI)."""
import math

import numpy as np
import pytest
from fmpy.ssp.ssd import read_ssd

from orchestration.cli import SYSTEMS_DIR, main
from fmpy import read_model_description

from orchestration.fmi import FmiInstance, unzipped
from orchestration.master import run
from orchestration.protocol import InstanceError
from plant.component import ParameterError
from orchestration.system import export_ssp, load_system

PASSIVE = SYSTEMS_DIR / "sslip_passive.json"
TEN_STEPS = 5.45  # s: ten steps of the slow gait (T = 0.5414 s) and a bit


@pytest.fixture(scope="module")
def passive_runs(fmu_dir):
    system = load_system(PASSIVE)
    cosim = run(system, fmu_dir, stop_time=TEN_STEPS)
    mono = run(system, stop_time=TEN_STEPS, backend="local")
    return cosim, mono


STATE = ("time", "plant.x", "plant.y", "plant.vx", "plant.vy", "plant.phase", "plant.steps")


def test_cosimulation_equals_the_in_process_run(passive_runs):
    """Same master, same components: the FMI layer adds nothing. The state and the events
    agree to the bit; derived outputs to round-off, because the FMUs here run their kernels
    as plain Python and this process compiles them (test_fmu_kernels_compiled_with_numba_
    on_request compares both compiled, to the bit)."""
    cosim, mono = passive_runs
    assert cosim.data.dtype == mono.data.dtype
    for name in STATE:
        assert np.array_equal(cosim[name], mono[name]), name
    for name in cosim.data.dtype.names:
        assert np.allclose(cosim[name], mono[name], rtol=1e-13, atol=1e-13, equal_nan=True), name
    assert [e.as_row() for e in cosim.events] == [e.as_row() for e in mono.events]


def event_times(result, indicator):
    return np.array([e.time for e in result.events if e.indicator == indicator])


def test_ten_steps_event_times_match_monolithic(passive_runs):
    cosim, mono = passive_runs
    assert cosim.stop_reason == "stop_time"
    for indicator in ("ev_touchdown", "ev_liftoff", "ev_vlo"):
        tc, tm = event_times(cosim, indicator), event_times(mono, indicator)
        assert len(tc) == len(tm) >= 10, indicator
        assert np.max(np.abs(tc - tm)) < 1e-8, indicator
    assert cosim["plant.steps"][-1] == 10


def test_vlo_states_match_monolithic(passive_runs):
    cosim, mono = passive_runs
    for res in (cosim, mono):
        assert np.all(np.isin(event_times(res, "ev_vlo"), res["time"]))
    rows_c = np.isin(cosim["time"], event_times(cosim, "ev_vlo"))
    rows_m = np.isin(mono["time"], event_times(mono, "ev_vlo"))
    for v in ("plant.y", "plant.vx", "plant.vy", "plant.x"):
        assert np.max(np.abs(cosim[v][rows_c] - mono[v][rows_m])) < 1e-7, v


def test_grid_points_match_monolithic(passive_runs):
    cosim, mono = passive_runs
    grid_c = np.isclose(cosim["time"] / 1e-3, np.round(cosim["time"] / 1e-3), atol=1e-6, rtol=0)
    grid_m = np.isclose(mono["time"] / 1e-3, np.round(mono["time"] / 1e-3), atol=1e-6, rtol=0)
    assert grid_c.sum() == grid_m.sum() == round(TEN_STEPS / 1e-3) + 1
    for v in ("plant.x", "plant.y", "plant.vx", "plant.vy"):
        assert np.max(np.abs(cosim[v][grid_c] - mono[v][grid_m])) < 1e-8, v


def test_passive_walk_conserves_energy_across_fmus(passive_runs):
    cosim, _ = passive_runs
    e = cosim["plant.E_total"]
    scale = 80 * 9.81 * 0.9961946980917455
    assert np.max(np.abs(e - e[0])) / scale < 1e-8


def test_bad_fmu_parameter_is_refused_before_the_run_naming_instance_and_parameter(fmu_dir):
    system = load_system(PASSIVE)
    system.component("plant").parameters["lam2"] = -0.5
    with pytest.raises(ParameterError, match=r"plant\.lam2 = -0\.5 is outside its valid range"):
        run(system, fmu_dir, stop_time=0.1)


def test_the_fmu_alone_refuses_a_bad_parameter_at_initialisation_with_its_message(fmu_dir):
    """A host that sets lam2 < 0 anyway (no pre-flight) gets a failed initialisation whose
    log line names the parameter and its range."""
    instance = FmiInstance("plant", read_model_description(str(fmu_dir / "SslipPlant.fmu")),
                           unzipped(str(fmu_dir / "SslipPlant.fmu")), rollback=False)
    try:
        instance.setup(0.0, 1.0)
        instance.set_value("lam2", -0.5)
        instance.enter_initialization()
        with pytest.raises(InstanceError):
            instance.exit_initialization()
        assert any("lam2 = -0.5 is outside its valid range" in line for line in instance.log)
    finally:
        instance.close()


def test_nan_input_stops_the_run_naming_the_input(fmu_dir):
    system = load_system(PASSIVE)
    result = run(system, fmu_dir, stop_time=0.1, input_overrides={"plant.zeta_left": math.nan})
    assert result.stop_reason == "error" and result.failed_instance == "plant"
    assert any("zeta_left" in line for line in result.failure_log)


def test_ssp_export_reads_back(fmu_dir, tmp_path):
    system = load_system(PASSIVE)
    path = export_ssp(system, fmu_dir, tmp_path / "sslip_passive.ssp")
    ssd = read_ssd(str(path))
    names = sorted(c.name for c in ssd.system.elements)
    assert names == ["actuator", "plant"]
    assert len(ssd.system.connections) == len(system.connections)


def test_cli_cosim_writes_the_contract_files(fmu_dir, tmp_path, capsys):
    assert main(["cosim", "sslip_passive", "--stop-time", "0.3", "--fmu-dir", str(fmu_dir),
                 "--output", str(tmp_path), "--plot"]) == 0
    header = (tmp_path / "events.csv").read_text().splitlines()[0]
    assert header == "time,instance,indicator,direction,iterations,rollbacks"
    columns = (tmp_path / "results.csv").read_text().splitlines()[0].split(",")
    assert columns[0] == "time" and "plant.x" in columns and "actuator.zeta_left" in columns
    assert (tmp_path / "hip.png").stat().st_size > 10_000
    assert "stop: stop_time" in capsys.readouterr().out


def test_fmu_kernels_compiled_with_numba_on_request(fmu_dir, tmp_path):
    """VSKWALK_FMU_NUMBA=1: the same co-simulation with the FMUs' kernels compiled."""
    import os
    import subprocess
    import sys
    script = (
        "import sys, numpy as np\n"
        "from orchestration.master import run\n"
        "from orchestration.system import load_system\n"
        f"r = run(load_system({str(PASSIVE)!r}), {str(fmu_dir)!r}, stop_time=0.7)\n"
        f"m = run(load_system({str(PASSIVE)!r}), stop_time=0.7, backend='local')\n"
        "assert r.data.dtype == m.data.dtype and r.data.tobytes() == m.data.tobytes()\n"
        "mods = [m for m in sys.modules if m.endswith('_vsk.plant.sslip_kernel')]\n"
        "compiled = all(getattr(sys.modules[m].advance, 'py_func', None) is not None for m in mods)\n"
        "np.save(sys.argv[1], np.column_stack([r['time'], r['plant.y'], r['plant.vx']]))\n"
        "print(len(mods), compiled)\n")
    env = dict(os.environ, VSKWALK_FMU_NUMBA="1", VSKWALK_CACHE=str(tmp_path / "cache"))
    out = subprocess.run([sys.executable, "-c", script, str(tmp_path / "r.npy")], env=env,
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    count, compiled = out.stdout.split()
    assert int(count) >= 1 and compiled == "True"
    compiled = np.load(tmp_path / "r.npy")
    plain = run(load_system(PASSIVE), fmu_dir, stop_time=0.7)
    assert np.max(np.abs(compiled[:, 1] - plain["plant.y"])) < 1e-12
