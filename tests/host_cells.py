"""One cell of the host matrix (docs/fmus.md, "Host matrix"): an FMU from its defaults, or
an SSP with its own step, stop time and parameters, in one FMI host; every Real output
recorded at every communication point.

    python tests/host_cells.py HOST FILE OUT.npz [STOP_TIME]

HOST is fmpy, libcosim (libcosimpy), ecos (ecospy), fmutool (its -check; OUT gets no
data), fmusim or fmucheck (the C hosts, their binaries in $FMUSIM and $FMUCHECK: release
builds of github.com/modelica/Reference-FMUs and modelica-tools/FMUComplianceChecker). FILE is an .fmu or an .ssp (libcosim and ecos only). STOP_TIME replaces the file's
own. OUT holds ``time`` and one array
per output, ``instance.variable`` (``instance`` is the model identifier for an FMU alone).
Imports only the host and numpy, so that it runs in any environment that has them; run as
a subprocess by tests/test_host_matrix.py, where a host crash cannot take the tests down.
"""
from __future__ import annotations

import io
import os
import subprocess
import sys
import tempfile
import zipfile
from xml.etree import ElementTree

import numpy as np

SSP_NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
          "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations"}
PARAMETER_SET = "parameters"   # the one name orchestration/system.py gives every set


def fmu_experiment(fmu) -> tuple[str, float, float, list[str]]:
    """(model identifier, default step, default stop time, Real output names) of ``fmu``
    (a path or a file object)."""
    with zipfile.ZipFile(fmu) as archive:
        root = ElementTree.fromstring(archive.read("modelDescription.xml"))
    experiment = root.find("DefaultExperiment")
    outputs = [v.get("name") for v in root.iter("ScalarVariable")
               if v.get("causality") == "output" and v.find("Real") is not None]
    return (root.find("CoSimulation").get("modelIdentifier"),
            float(experiment.get("stepSize")), float(experiment.get("stopTime")), outputs)


def ssp_experiment(ssp: str) -> tuple[float, float]:
    """(step, stop time) written in the SSP (OSP FixedStepAlgorithm, DefaultExperiment)."""
    with zipfile.ZipFile(ssp) as archive:
        root = ElementTree.fromstring(archive.read("SystemStructure.ssd"))
    experiment = root.find("ssd:DefaultExperiment", SSP_NS)
    step = experiment.find(".//osp:FixedStepAlgorithm", SSP_NS).get("baseStepSize")
    return float(step), float(experiment.get("stopTime"))


def steps_of(step: float, stop_time: float) -> int:
    return int(round(stop_time / step))


def run_fmpy(fmu: str, stop_time=None) -> dict:
    from fmpy import simulate_fmu
    model, step, stop, outputs = fmu_experiment(fmu)
    stop = stop_time or stop
    result = simulate_fmu(fmu, stop_time=stop, step_size=step, output_interval=step,
                          output=outputs)
    return {"time": result["time"], **{f"{model}.{n}": result[n] for n in outputs}}


def run_libcosim(path: str, stop_time=None) -> dict:
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave
    if path.endswith(".fmu"):
        model, step, stop, _ = fmu_experiment(path)
        execution = CosimExecution.from_step_size(step_size=int(round(step * 1e9)))
        execution.add_local_slave(CosimLocalSlave(fmu_path=path, instance_name=model))
    else:
        step, stop = ssp_experiment(path)
        execution = CosimExecution.from_ssp_file(ssp_path=path)     # its own step
    stop = stop_time or stop
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer=observer)
    reads = []
    for slave in execution.slave_infos():
        variables = [v for v in execution.slave_variables(slave_index=slave.index)
                     if v.causality == 2 and v.type == 0]   # CosimVariableCausality.OUTPUT, REAL
        reads.append((slave.index, [v.reference for v in variables],
                      [f"{slave.name.decode()}.{v.name.decode()}" for v in variables]))
    rows, times = [], []
    for k in range(steps_of(step, stop)):
        if not execution.step():
            raise SystemExit(f"libcosim step {k} failed")
        times.append((k + 1) * step)
        row = []
        for index, references, _ in reads:
            row += observer.last_real_values(slave_index=index, variable_references=references)
        rows.append(row)
    names = [n for _, _, group in reads for n in group]
    data = np.array(rows)
    return {"time": np.array(times), **{n: data[:, j] for j, n in enumerate(names)}}


def run_ecos(path: str, stop_time=None) -> dict:
    from ecospy import EcosSimulation, EcosSimulationStructure
    if path.endswith(".fmu"):
        model, step, stop, outputs = fmu_experiment(path)
        structure = EcosSimulationStructure()
        structure.add_model(model, path)
        simulation = EcosSimulation(structure=structure, step_size=step)
        names = [f"{model}.{n}" for n in outputs]
        parameter_set = None
    else:
        step, stop = ssp_experiment(path)
        simulation = EcosSimulation(ssp_path=path, step_size=step)
        names = ssp_outputs(path)
        parameter_set = PARAMETER_SET
    stop = stop_time or stop
    with simulation as sim:
        sim.init(parameter_set=parameter_set)
        rows, times = [], []
        for _ in range(steps_of(step, stop)):
            times.append(sim.step())
            rows.append([sim.get_real(n.replace(".", "::", 1)) for n in names])
        sim.terminate()
    data = np.array(rows)
    return {"time": np.array(times), **{n: data[:, j] for j, n in enumerate(names)}}


def ssp_outputs(ssp: str) -> list[str]:
    """``instance.variable`` of every Real output of every component of ``ssp``."""
    names = []
    with zipfile.ZipFile(ssp) as archive:
        root = ElementTree.fromstring(archive.read("SystemStructure.ssd"))
        for component in root.iter(f"{{{SSP_NS['ssd']}}}Component"):
            fmu = io.BytesIO(archive.read(component.get("source")))
            names += [f"{component.get('name')}.{n}" for n in fmu_experiment(fmu)[3]]
    return names


def run_fmutool(fmu: str, stop_time=None) -> dict:
    done = subprocess.run(["fmutool", "-input", fmu, "-check"], capture_output=True,
                          text=True)
    text = done.stdout + done.stderr
    if done.returncode != 0 or "compliant with FMI-2.0" not in text or "ERROR" in text:
        raise SystemExit(f"fmutool -check: exit {done.returncode}\n{text}")
    return {}


def read_csv(path: str, model: str) -> dict:
    """A C host's CSV result (a header of quoted names, "time" first) as the cells' dict."""
    with open(path) as handle:
        names = [n.strip().strip('"') for n in handle.readline().split(",")]
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {"time": data[:, 0], **{f"{model}.{n}": data[:, j]
                                   for j, n in enumerate(names) if j > 0}}


def run_c_host(arguments, fmu: str, model: str) -> tuple[dict, str]:
    """Run a C host on ``fmu``; ``arguments(csv)`` is its command line writing ``csv``.
    (The result and the host's output.)"""
    with tempfile.TemporaryDirectory() as folder:
        csv = os.path.join(folder, "result.csv")
        command = arguments(csv)
        done = subprocess.run(command, capture_output=True, text=True)   # no preload needed
        text = done.stdout + done.stderr
        if done.returncode != 0:
            raise SystemExit(f"{command[0]}: exit {done.returncode}\n{text[-3000:]}")
        return read_csv(csv, model), text


def run_fmusim(fmu: str, stop_time=None) -> dict:
    """fmusim of the Modelica Reference-FMUs (its binary in $FMUSIM)."""
    model, step, stop, _ = fmu_experiment(fmu)
    result, _ = run_c_host(lambda csv: [
        os.environ["FMUSIM"], "--interface-type", "cs", "--stop-time", repr(stop_time or stop),
        "--output-interval", repr(step), "--output-file", csv, fmu], fmu, model)
    return result


def run_fmucheck(fmu: str, stop_time=None) -> dict:
    """The FMI Compliance Checker (its binary in $FMUCHECK): no error and no warning, from
    the checker or reported by the FMU."""
    model, step, stop, _ = fmu_experiment(fmu)
    result, text = run_c_host(lambda csv: [
        os.environ["FMUCHECK"], "-h", repr(step), "-s", repr(stop_time or stop), "-n", "0",
        "-o", csv, fmu], fmu, model)
    summary = text[text.find("FMU check summary"):]
    if not all(line in summary for line in ("0 warning(s) and error(s)", "0 Warning(s)",
                                            "0 Error(s)")):
        raise SystemExit(f"fmuCheck reported problems:\n{summary or text[-3000:]}")
    return result


HOSTS = {"fmpy": run_fmpy, "libcosim": run_libcosim, "ecos": run_ecos, "fmutool": run_fmutool,
         "fmusim": run_fmusim, "fmucheck": run_fmucheck}


def main(argv: list[str]) -> int:
    host, path, out, *stop = argv
    np.savez(out, **HOSTS[host](path, float(stop[0]) if stop else None))
    print(f"{host} {path}: done")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
