import os
from pathlib import Path

import pytest
from fmpy import extract

from fmus.build import build_fmu, build_fmus

from plant.gaits import GaitSystem, find_gaits

# FMUs run their kernels as plain Python in the tests (the CLI would switch numba on);
# tests/test_sslip_cosim.py checks the numba path in a subprocess.
os.environ["VSKWALK_FMU_NUMBA"] = "0"

FIXTURES = Path(__file__).parent / "fixtures"
SLOW = dict(alpha0=70.0, zeta=0.224, beta0=170.0, froude=0.259)
FAST = dict(alpha0=65.0, zeta=0.224, beta0=170.0, froude=0.457)


def paper_gait(spec):
    system = GaitSystem.from_degrees(spec["alpha0"], spec["zeta"], spec["beta0"])
    return find_gaits(system, spec["froude"])[0]


@pytest.fixture(scope="session")
def slow_gait():
    return paper_gait(SLOW)


@pytest.fixture(scope="session")
def fast_gait():
    return paper_gait(FAST)


@pytest.fixture(scope="session")
def paper_params(slow_gait):
    return slow_gait.si_params(80.0, 0.5, 0.5)


def vlo_state_si(gait, m=80.0, lam1=0.5, lam2=0.5):
    si = gait.to_si(m, lam1, lam2)
    return si["y0"], si["vx0"], si["vy0"]


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory):
    dest = tmp_path_factory.mktemp("fmus")
    build_fmus(dest)
    build_fmu("CollisionProbe", FIXTURES / "collision_probe_fmu.py", ["plant"], dest)
    return dest


@pytest.fixture(scope="session")
def unzipped(fmu_dir, tmp_path_factory):
    """Each FMU extracted once, so every instance of it in this process loads one copy."""
    root = tmp_path_factory.mktemp("unzipped")
    return {fmu.stem: Path(extract(str(fmu), unzipdir=str(root / fmu.stem)))
            for fmu in sorted(fmu_dir.glob("*.fmu"))}
