"""The host matrix of issue 11: every FMU from its defaults in fmpy, libcosim (libcosimpy),
ecos (ecospy), fmutool's check and, where their binaries are given ($FMUSIM, $FMUCHECK),
fmusim and the FMI Compliance Checker; every shipped system's SSP in libcosim and ecos. Each cell runs in a subprocess
(tests/host_cells.py; a host crash fails its cell, not the run) and must exit 0.

Agreement: an FMU alone runs the same steps in every host, so libcosim and ecos must
match fmpy to 1e-9 (they differ only in how the host counts time: libcosim in integer
nanoseconds, ecos by summing the step, and the FMU adopts the host's communication point;
measured 7e-11 and 3e-10 on SslipPlant over 5 s). An SSP runs Jacobi without event location
in both hosts, so it must match the master's Jacobi run without event location over the
same FMUs, to 1e-9 (docs/fmus.md, "Host matrix").
"""
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description

from orchestration.cli import SYSTEMS_DIR
from orchestration.master import run
from orchestration.system import export_ssp, load_system

CELLS = Path(__file__).parent / "host_cells.py"
FMUS = ["SslipPlant", "KneeActuator", "StiffnessController", "BipedPlant", "BipedController"]
SYSTEMS = sorted(p.stem for p in SYSTEMS_DIR.glob("*.json"))
TOLERANCE = 1e-9
SSP_HOSTS = ("libcosim", "ecos")
# The biped's stick-spring friction and stiff feet turn the hosts' clocks (ecos sums the
# step: times off by up to 1e-13 s, which the FMU adopts) into differences at its adaptive
# integrator's tolerance (rtol 1e-8), measured up to 8.5e-7 of the largest friction force.
SSP_TOLERANCE = {"biped_drop": 1e-6, "biped_walk": 1e-5}   # the walk's plant: rtol 1e-6
# The biped walk's 20 s cost 95-105 s per host with the FMUs' kernels in plain Python: its
# cells run 1 s. (Run whole: it walks in both hosts, x(20 s) = 13.334 m in libcosim and
# 13.332 m in ecos; its contacts amplify the hosts' clock differences over the steps.)
CELL_STOP = {"biped_walk": 1.0}
# Systems whose connections feed through directly (the gait switch: controller and ideal
# actuator): libcosim and ecos pass an output on one step later than the master's Jacobi
# (docs/libcosim.md, "Exchange semantics"), so their runs differ from it by design.
DELAYED_FEEDTHROUGH = {"sslip_gait_switch", "biped_walk"}


def _host_available(host: str) -> str:
    """'' if the host's package loads in a subprocess, else why not."""
    module = {"fmpy": "fmpy", "libcosim": "libcosimpy.CosimExecution", "ecos": "ecospy",
              "fmutool": "fmutool"}[host]
    done = subprocess.run([sys.executable, "-c", f"import {module}"], capture_output=True,
                          text=True)
    return "" if done.returncode == 0 else done.stderr.strip().splitlines()[-1]


@pytest.fixture(scope="module")
def hosts() -> dict:
    return {host: _host_available(host) for host in ("fmpy", "libcosim", "ecos", "fmutool")}


def run_cell(hosts, host: str, path: Path, out: Path, stop_time=None) -> dict:
    if hosts[host]:
        pytest.skip(f"{host} cannot be loaded here: {hosts[host]} (ecospy needs libtbb.so.12: "
                    f"apt-get install libtbb12)")
    done = subprocess.run([sys.executable, str(CELLS), host, str(path), str(out),
                           *([] if stop_time is None else [repr(stop_time)])],
                          capture_output=True, text=True, timeout=900,
                          env=dict(os.environ, VSKWALK_FMU_NUMBA="0"))
    assert done.returncode == 0, f"{host} {path.name}: exit {done.returncode}\n{done.stderr[-3000:]}"
    with np.load(out) as data:
        return {name: data[name] for name in data.files}


def worst_difference(result: dict, reference: dict) -> tuple[float, str]:
    """Largest |difference| over the outputs both have, at the times both have (to 1e-9 s)."""
    times = reference["time"]
    rows = np.searchsorted(times, result["time"] - 1e-9)
    matched = (rows < len(times)) & (np.abs(times[np.minimum(rows, len(times) - 1)]
                                            - result["time"]) < 1e-9)
    assert matched.sum() >= len(result["time"]) - 1, "the hosts' time grids differ"
    worst, where = 0.0, ""
    common = sorted(set(result) & set(reference) - {"time"})
    assert common, "no output in common"
    for name in common:
        ours, theirs = result[name][matched], reference[name][rows[matched]]
        both_nan = np.isnan(ours) & np.isnan(theirs)         # an output that is NaN by design
        difference = np.max(np.where(both_nan, 0.0, np.abs(ours - theirs)), initial=0.0)
        if np.isnan(difference):
            return np.inf, name
        scale = max(1.0, float(np.nanmax(np.abs(reference[name]), initial=0.0)))
        if difference / scale > worst:
            worst, where = difference / scale, name
    return worst, where


@pytest.fixture(scope="module")
def fmpy_results(hosts, fmu_dir, tmp_path_factory) -> dict:
    folder = tmp_path_factory.mktemp("fmpy_cells")
    return {name: run_cell(hosts, "fmpy", fmu_dir / f"{name}.fmu", folder / f"{name}.npz")
            for name in FMUS}


@pytest.mark.parametrize("name", FMUS)
def test_fmu_from_its_defaults_in_fmpy(fmpy_results, name):
    result = fmpy_results[name]
    outputs = [n for n in result if n != "time"]
    assert outputs and len(result["time"]) > 1
    assert not any(np.any(np.isinf(result[n])) for n in outputs)   # NaN: "none" (event_time)


@pytest.mark.parametrize("host", ["libcosim", "ecos"])
@pytest.mark.parametrize("name", FMUS)
def test_fmu_from_its_defaults_agrees_with_fmpy(hosts, fmu_dir, fmpy_results, tmp_path, host,
                                                name):
    result = run_cell(hosts, host, fmu_dir / f"{name}.fmu", tmp_path / "cell.npz")
    worst, where = worst_difference(result, fmpy_results[name])
    assert worst <= TOLERANCE, f"{host} {name}: {where} differs by {worst:.3g}"


@pytest.mark.parametrize("host", ["fmusim", "fmucheck"])
@pytest.mark.parametrize("name", FMUS)
def test_fmu_from_its_defaults_in_a_c_host_agrees_with_fmpy(fmu_dir, fmpy_results, tmp_path,
                                                           host, name):
    """fmusim and the FMI Compliance Checker (0 errors, 0 warnings from the checker and the
    FMU): their binaries are not on the package index, so these cells run where $FMUSIM or
    $FMUCHECK names one (docs/fmus.md, "Host matrix"), with no preload or PYTHONPATH."""
    binary = os.environ.get(host.upper())
    if not binary:
        pytest.skip(f"set {host.upper()} to the {host} binary to run this cell")
    result = run_cell({host: ""}, host, fmu_dir / f"{name}.fmu", tmp_path / "cell.npz")
    worst, where = worst_difference(result, fmpy_results[name])
    assert worst <= TOLERANCE, f"{host} {name}: {where} differs by {worst:.3g}"


@pytest.mark.parametrize("name", FMUS)
def test_fmu_passes_fmutool_check(hosts, fmu_dir, tmp_path, name):
    run_cell(hosts, "fmutool", fmu_dir / f"{name}.fmu", tmp_path / "cell.npz")


def feedthrough_outputs(system, fmu_dir) -> set[str]:
    """``instance.variable`` of every output that depends directly on an input."""
    names = set()
    for component in system.components:
        description = read_model_description(str(fmu_dir / Path(component.fmu).name))
        names |= {f"{component.name}.{u.variable.name}" for u in description.outputs
                  if u.dependencies is None or u.dependencies}
    return names


def without(result: dict, names: set) -> dict:
    return {n: v for n, v in result.items() if n not in names}


@pytest.fixture(scope="module")
def ssp_results(hosts, fmu_dir, tmp_path_factory) -> dict:
    """(system, host) -> the host's run of the system's SSP."""
    folder = tmp_path_factory.mktemp("ssp_cells")
    results = {}
    for name in SYSTEMS:
        ssp = export_ssp(load_system(SYSTEMS_DIR / f"{name}.json"), fmu_dir,
                         folder / f"{name}.ssp")
        for host in SSP_HOSTS:
            results[name, host] = (run_cell(hosts, host, ssp, folder / f"{name}-{host}.npz",
                                            CELL_STOP.get(name))
                                   if not hosts[host] else hosts[host])
    return results


def ssp_result(ssp_results, name, host) -> dict:
    result = ssp_results[name, host]
    if isinstance(result, str):
        pytest.skip(f"{host} cannot be loaded here: {result}")
    return result


@pytest.mark.slow
@pytest.mark.parametrize("host", SSP_HOSTS)
@pytest.mark.parametrize("name", SYSTEMS)
def test_shipped_system_ssp_runs_to_its_stop_time(ssp_results, host, name):
    result = ssp_result(ssp_results, name, host)
    system = load_system(SYSTEMS_DIR / f"{name}.json")
    stop_time = CELL_STOP.get(name, system.stop_time)
    assert result["time"][-1] == pytest.approx(stop_time, abs=1e-9)
    assert len(result["time"]) == round(stop_time / system.step)
    assert not any(np.any(np.isinf(v)) for v in result.values())


@pytest.mark.slow
@pytest.mark.parametrize("name", SYSTEMS)
def test_libcosim_and_ecos_agree_on_every_output_without_feedthrough(ssp_results, fmu_dir,
                                                                      name):
    """Both hosts run Jacobi and step the same dynamics; they differ only in when they
    read an output that depends directly on an input (ecos after the inputs of the next
    point are set, libcosim right after the step), so those are left out."""
    system = load_system(SYSTEMS_DIR / f"{name}.json")
    skip = feedthrough_outputs(system, fmu_dir)
    libcosim = without(ssp_result(ssp_results, name, "libcosim"), skip)
    ecos = without(ssp_result(ssp_results, name, "ecos"), skip)
    worst, where = worst_difference(ecos, libcosim)
    assert worst <= SSP_TOLERANCE.get(name, TOLERANCE), f"{name}: {where} differs by {worst:.3g}"


@pytest.mark.slow
@pytest.mark.parametrize("host", SSP_HOSTS)
@pytest.mark.parametrize("name", [n for n in SYSTEMS if n not in DELAYED_FEEDTHROUGH])
def test_shipped_system_ssp_agrees_with_the_jacobi_master(ssp_results, fmu_dir, host, name):
    """Where nothing feeds through along a connection, the hosts' Jacobi is the master's
    Jacobi without event location: the same run (which also shows that every parameter set
    in the SSP was applied)."""
    system = load_system(SYSTEMS_DIR / f"{name}.json")
    system.algorithm = "jacobi"
    master = run(system, fmu_dir=fmu_dir, locate_events=False)
    reference = {"time": master["time"],
                 **{n: master[n] for n in master.data.dtype.names if n != "time"}}
    skip = feedthrough_outputs(system, fmu_dir)
    worst, where = worst_difference(without(ssp_result(ssp_results, name, host), skip),
                                    reference)
    assert worst <= SSP_TOLERANCE.get(name, TOLERANCE), f"{host} {name}: {where} differs by {worst:.3g}"
