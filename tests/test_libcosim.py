"""The project's FMUs in a second host, DNV's libcosim (via libcosimpy), against our master.

System: source (StiffnessSine, tests/fixtures/stiffness_sine_fmu.py) → actuator
(KneeActuator, ideal, direct feedthrough) → plant (SslipPlant, from the slow natural
gait's VLO), with the knee angle and rate fed back to the actuator. libcosim's fixed-step
algorithm exchanges Jacobi-style (all FMUs step in parallel, outputs are transferred
after the step, direct feedthrough is never passed on within a communication point), so
it is compared with our master's Jacobi algorithm, without event location. Where our
master passes direct feedthrough on at the communication point (an exchange after each
step), the ideal actuator's path has one step less delay than in libcosim; the test then
gives our master a source delayed by one step. See docs/libcosim.md.
"""
import json
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu

from fmus.build import build_fmu, build_fmus
from orchestration.libcosim_host import LibcosimError, run_libcosim
from orchestration.master import run
from orchestration.system import system_from_dict
from plant.params import PAPER_SSLIP

pytest.importorskip("libcosimpy")

FIXTURES = Path(__file__).parent / "fixtures"
STEP, STOP = 1e-3, 0.6
TRAJECTORY = ("x", "y", "vx", "vy")
ZETA0, AMPLITUDE, OMEGA = PAPER_SSLIP.zeta0, 20.0, 7.0


@pytest.fixture(scope="module")
def sine_fmu_dir(tmp_path_factory):
    """SslipPlant, KneeActuator and StiffnessSine, built once for this module."""
    dest = tmp_path_factory.mktemp("libcosim_fmus")
    build_fmus(dest, ["SslipPlant", "KneeActuator"])
    build_fmu("StiffnessSine", FIXTURES / "stiffness_sine_fmu.py", [], dest)
    return dest


def sine_system(fmu_dir, algorithm="jacobi", source=None, actuator=None, plant=None):
    connections = []
    for leg in ("left", "right"):
        connections += [
            {"from": f"source.zeta_cmd_{leg}", "to": f"actuator.zeta_cmd_{leg}"},
            {"from": f"actuator.zeta_{leg}", "to": f"plant.zeta_{leg}"},
            {"from": f"plant.beta_{leg}", "to": f"actuator.beta_{leg}"},
            {"from": f"plant.dbeta_{leg}", "to": f"actuator.dbeta_{leg}"},
        ]
    return system_from_dict({
        "name": "sine_stiffness",
        "components": [
            {"name": "source", "fmu": "StiffnessSine.fmu", "parameters": source or {}},
            {"name": "actuator", "fmu": "KneeActuator.fmu", "parameters": actuator or {}},
            {"name": "plant", "fmu": "SslipPlant.fmu", "parameters": plant or {}},
        ],
        "connections": connections,
        "events": [{"instance": "plant", "variable": "phase", "kind": "discrete"}],
        "ordering": ["source", "actuator", "plant"],
        "algorithm": algorithm, "step": STEP, "stop_time": STOP,
    }, base_dir=fmu_dir)


LAGGED = {"tau": 0.02}  # actuator outputs are the lag state: no feedthrough in effect


@pytest.fixture(scope="module")
def libcosim_data(sine_fmu_dir):
    """libcosim runs of the ideal (direct feedthrough) and the lagged actuator."""
    return {"ideal": run_libcosim(sine_system(sine_fmu_dir), sine_fmu_dir, STOP, STEP),
            "lagged": run_libcosim(sine_system(sine_fmu_dir, actuator=LAGGED), sine_fmu_dir,
                                   STOP, STEP)}


@pytest.fixture(scope="module")
def master_data(sine_fmu_dir):
    """Our master, fixed step without event location, in the variants compared below."""
    variants = {"jacobi": {}, "gauss-seidel": {"algorithm": "gauss-seidel"},
                "jacobi lagged": {"actuator": LAGGED},
                "jacobi delayed source": {"source": {"delay": STEP}}}
    data = {}
    for name, options in variants.items():
        result = run(sine_system(sine_fmu_dir, **options), sine_fmu_dir, STOP, STEP,
                     locate_events=False)
        assert result.completed, (name, result.stop_reason, result.failure_message)
        data[name] = result.data
    return data


def max_difference(a, b, name):
    return float(np.max(np.abs(a[name].astype(float) - b[name].astype(float))))


def feedthrough_outputs(fmu_dir):
    """"instance.output" of every output that declares a direct dependency on an input."""
    names = set()
    for instance, fmu in (("source", "StiffnessSine"), ("actuator", "KneeActuator"),
                          ("plant", "SslipPlant")):
        description = read_model_description(str(fmu_dir / f"{fmu}.fmu"))
        names |= {f"{instance}.{u.variable.name}" for u in description.outputs
                  if u.dependencies}
    return names


def master_resolves_feedthrough(data) -> bool:
    """True if our master's Jacobi passes direct feedthrough on at each communication
    point (an exchange after the step), False if it is plain Jacobi like libcosim."""
    return bool(np.array_equal(data["actuator.zeta_left"], data["source.zeta_cmd_left"]))


def assert_trajectories_agree(ours, theirs, tol=1e-9, skip=()):
    assert len(ours) == len(theirs)
    np.testing.assert_allclose(ours["time"], theirs["time"], rtol=0, atol=1e-15)
    for variable in TRAJECTORY:
        difference = max_difference(ours, theirs, f"plant.{variable}")
        assert difference <= tol, f"plant.{variable} differs by {difference:.3g}"
    common = [n for n in theirs.dtype.names[1:] if n in ours.dtype.names and n not in skip]
    assert len(common) > 20
    worst = max(common, key=lambda n: max_difference(ours, theirs, n))
    assert max_difference(ours, theirs, worst) <= tol, worst


# --- what libcosim does -------------------------------------------------------------------

def test_libcosim_run_has_every_communication_point(libcosim_data):
    data = libcosim_data["ideal"]
    assert data.dtype.names[0] == "time"
    assert len(data) == round(STOP / STEP) + 1
    np.testing.assert_allclose(data["time"], np.arange(len(data)) * STEP, rtol=0, atol=1e-15)
    assert set(data["plant.phase"].tolist()) == {1, 2}  # a touch-down inside the plant


def test_libcosim_is_jacobi_and_delays_direct_feedthrough(sine_fmu_dir, libcosim_data):
    description = read_model_description(str(sine_fmu_dir / "KneeActuator.fmu"))
    zeta = next(u for u in description.outputs if u.variable.name == "zeta_left")
    assert [d.name for d in zeta.dependencies] == ["zeta_cmd_left"]  # declared feedthrough

    data = libcosim_data["ideal"]
    source, actuator = data["source.zeta_cmd_left"], data["actuator.zeta_left"]
    assert actuator[0] == source[0]  # the initialisation iterations settle the chain
    np.testing.assert_array_equal(actuator[1:], source[:-1])  # then one step late
    # the plant's input, observed in libcosim: the value it used over (t_{k-1}, t_k]
    probe = run_libcosim(sine_system(sine_fmu_dir), sine_fmu_dir, 0.01, STEP,
                         record=["source.zeta_cmd_left", "plant.zeta_left"])
    np.testing.assert_array_equal(probe["plant.zeta_left"][2:],
                                  probe["source.zeta_cmd_left"][:-2])  # two steps late


# --- the comparison with our master ---------------------------------------------------------

def test_libcosim_agrees_with_the_jacobi_master_without_feedthrough(sine_fmu_dir,
                                                                     libcosim_data,
                                                                     master_data):
    # with the lagged actuator nothing feeds through, so any Jacobi master must agree;
    # declared feedthrough outputs (the plant's E_spring, E_total) are left out because a
    # master may refresh them at the communication point
    assert_trajectories_agree(master_data["jacobi lagged"], libcosim_data["lagged"],
                              skip=feedthrough_outputs(sine_fmu_dir))


def test_libcosim_agrees_with_the_jacobi_master_with_the_ideal_actuator(sine_fmu_dir,
                                                                        libcosim_data,
                                                                        master_data):
    theirs = libcosim_data["ideal"]
    if not master_resolves_feedthrough(master_data["jacobi"]):
        assert_trajectories_agree(master_data["jacobi"], theirs)  # plain Jacobi, both
        return
    # Our master exchanges once more after each step, so the ideal actuator's output
    # follows its command at the same point; libcosim adds one step of delay there. A
    # source delayed by one step gives the master exactly that delay.
    assert max_difference(master_data["jacobi"], theirs, "plant.x") > 1e-6
    ours = master_data["jacobi delayed source"]
    # Left out: the source (shifted on purpose), declared feedthrough outputs, and the
    # actuator's step energy/power: in libcosim the actuator books the stiffness jump with
    # the knee angle of the step before the plant actually sees the new stiffness.
    skip = feedthrough_outputs(sine_fmu_dir) | {
        f"{instance}.{name}_{leg}" for leg in ("left", "right")
        for instance, name in (("source", "zeta_cmd"), ("actuator", "power"),
                               ("actuator", "E_act"))}
    assert_trajectories_agree(ours, theirs, skip=skip)
    np.testing.assert_allclose(ours["source.zeta_cmd_left"][1:],
                               theirs["source.zeta_cmd_left"][:-1], rtol=0, atol=1e-12)


def test_gauss_seidel_is_not_what_libcosim_does(libcosim_data, master_data):
    ours, theirs = master_data["gauss-seidel"], libcosim_data["ideal"]
    np.testing.assert_array_equal(ours["actuator.zeta_left"], ours["source.zeta_cmd_left"])
    assert max_difference(ours, theirs, "plant.x") > 1e-6
    assert max_difference(ours, theirs, "plant.vy") > 1e-5


# --- failures do not take pytest down ------------------------------------------------------

def test_a_bad_parameter_fails_cleanly_with_its_name(sine_fmu_dir):
    # libcosim aborts its process (std::terminate from a worker thread) when an FMU fails
    # in initialisation; the child process takes that, the test sees an exception
    with pytest.raises(LibcosimError, match=r"parameter tau = -1.0 is outside"):
        run_libcosim(sine_system(sine_fmu_dir, actuator={"tau": -1.0}), sine_fmu_dir, 0.01, STEP)


def test_a_terminating_plant_keeps_the_rows_before_it(sine_fmu_dir):
    with pytest.raises(LibcosimError, match="plant: Step not complete") as failure:
        run_libcosim(sine_system(sine_fmu_dir, plant={"vx0": -0.3}), sine_fmu_dir, 2.0, STEP)
    data = failure.value.data
    assert data is not None and 0.1 < data["time"][-1] < 2.0
    assert np.all(np.diff(data["time"]) > 0)


# --- the signal source alone ------------------------------------------------------------

def test_stiffness_sine_is_a_sample_at_the_end_of_each_step(sine_fmu_dir):
    result = simulate_fmu(str(sine_fmu_dir / "StiffnessSine.fmu"), stop_time=0.05,
                          output_interval=0.01, start_values={"amplitude": 30.0})
    t = result["time"]
    np.testing.assert_allclose(result["zeta_cmd_left"], ZETA0 + 30.0 * np.sin(OMEGA * t),
                               rtol=0, atol=1e-12)
    np.testing.assert_allclose(result["zeta_cmd_right"], ZETA0 + 30.0 * np.cos(OMEGA * t),
                               rtol=0, atol=1e-12)
    delayed = simulate_fmu(str(sine_fmu_dir / "StiffnessSine.fmu"), stop_time=0.05,
                           output_interval=0.01, start_values={"delay": 0.02})
    shifted = np.maximum(delayed["time"] - 0.02, 0.0)
    np.testing.assert_allclose(delayed["zeta_cmd_left"], ZETA0 + 20.0 * np.sin(OMEGA * shifted),
                               rtol=0, atol=1e-12)


SSP_RUN = """
import json, os, sys
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimObserver import CosimObserver
execution = CosimExecution.from_ssp_file(ssp_path=sys.argv[1])   # no step: the SSP's own
observer = CosimObserver.create_last_value()
execution.add_observer(observer=observer)
slaves = {s.name.decode(): s.index for s in execution.slave_infos()}
execution.simulate_until(target_time=int(round(float(sys.argv[2]) * 1e9)))
plant = slaves["plant"]
refs = {v.name.decode(): v.reference for v in execution.slave_variables(slave_index=plant)}
print(json.dumps(observer.last_real_values(slave_index=plant,
                                           variable_references=[refs["x"], refs["y"]])))
sys.stdout.flush()
os._exit(0)
"""


def test_an_exported_ssp_runs_in_libcosim_from_its_own_step_and_parameters(fmu_dir, tmp_path):
    """libcosim reads the step size from the SSP's OSP annotation and applies every
    component's parameters; its Jacobi run matches the master's Jacobi run."""
    import subprocess
    import sys

    from orchestration.cli import SYSTEMS_DIR
    from orchestration.system import export_ssp, load_system

    system = load_system(SYSTEMS_DIR / "sslip_passive.json")
    ssp = export_ssp(system, fmu_dir, tmp_path / "sslip_passive.ssp")
    done = subprocess.run([sys.executable, "-c", SSP_RUN, str(ssp), "1.0"], capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    x, y = json.loads(done.stdout.strip().splitlines()[-1])
    system.algorithm = "jacobi"
    reference = run(system, stop_time=1.0, backend="local", locate_events=False)
    assert x == pytest.approx(reference["plant.x"][-1], abs=1e-9)
    assert y == pytest.approx(reference["plant.y"][-1], abs=1e-9)
    assert abs(x - 0.8094) < 1e-3      # the parameters were applied (defaults give another x)
