"""Every FMU in a C host with no Python of its own (tests/fixtures/c_host.c), run with
neither LD_PRELOAD nor PYTHONPATH: the FMU's loader brings in the libpython and
site-packages it was built with, the export library starts Python, runs, restores a
serialised state, unloads and the host exits 0, with the values of an fmpy run in this
process (issue 11: pythonfmu's export library needed both and crashed every C host at exit,
exit code 139, in Py_FinalizeEx)."""
import os
import shutil
import subprocess
from pathlib import Path

import pytest

from fmu_host import Instance

STEPS, STEP = 400, 1e-3
# a few outputs of each FMU, read after the run
OUTPUTS = {
    "SslipPlant": ["x", "y", "vx", "vy"],
    "KneeActuator": ["zeta_left", "power_left"],
    "StiffnessController": ["u_left", "zeta_cmd_left"],
    "BipedPlant": ["x", "y", "vx"],
    "BipedController": ["hip_torque_cmd", "zeta_cmd_left"],
}


@pytest.fixture(scope="module")
def c_host(tmp_path_factory) -> Path:
    compiler = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    if compiler is None:
        pytest.skip("no C compiler to build the C host")
    host = tmp_path_factory.mktemp("c_host") / "c_host"
    source = Path(__file__).parent / "fixtures" / "c_host.c"
    subprocess.run([compiler, "-O1", "-o", str(host), str(source), "-ldl"], check=True)
    return host


def bare_environment() -> dict:
    """This process's environment without the settings a C host used to need."""
    return {k: v for k, v in os.environ.items() if k not in ("LD_PRELOAD", "PYTHONPATH")}


def fmpy_run(fmu_dir, unzipped, name, outputs) -> list[float]:
    instance = Instance(fmu_dir / f"{name}.fmu", unzipped[name], name="fmpy")
    try:
        instance.initialize()
        for k in range(STEPS):
            instance.fmu.doStep(k * STEP, STEP)
        return instance.get_reals(outputs)
    finally:
        instance.close()


@pytest.mark.parametrize("name", sorted(OUTPUTS))
def test_fmu_runs_in_a_c_host_and_the_host_exits_0(c_host, fmu_dir, unzipped, name):
    instance = Instance(fmu_dir / f"{name}.fmu", unzipped[name], name="probe")
    references = [str(instance.variables[o].valueReference) for o in OUTPUTS[name]]
    instance.close()
    run = subprocess.run([str(c_host), str(unzipped[name]), name, str(STEPS), repr(STEP),
                          *references], capture_output=True, text=True, timeout=300,
                         env=bare_environment())
    assert run.returncode == 0, run.stderr[-2000:]
    lines = run.stdout.split()
    assert lines[:2] == ["state:", "same"]          # serialised state restored bit for bit
    assert [float(v) for v in lines[2:]] == fmpy_run(fmu_dir, unzipped, name, OUTPUTS[name])
