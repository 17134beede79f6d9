"""The kernels numba compiles inside an FMU are found again by the next host process,
although fmpy extracts the FMU afresh for each run (issue 11), and an unwritable cache
folder costs the cache, never the run."""
import json
import os
import subprocess
import sys

import pytest

pytest.importorskip("numba")

# one fmpy run of the FMU from its defaults, then numba's cache statistics of every kernel
# of the FMU's vendored package that ran
RUN = r"""
import json, sys
from fmpy import simulate_fmu
simulate_fmu(sys.argv[1], stop_time=0.02, output_interval=1e-3)
hits = misses = 0
for name, module in list(sys.modules.items()):
    if name.startswith("sslipplant_vsk."):
        for value in vars(module).values():
            stats = getattr(value, "stats", None)
            if stats is not None and hasattr(stats, "cache_hits"):
                hits += sum(stats.cache_hits.values())
                misses += sum(stats.cache_misses.values())
print(json.dumps({"hits": hits, "misses": misses}))
"""


def fmpy_run(fmu, cache) -> dict:
    environment = dict(os.environ, VSKWALK_FMU_NUMBA="1", VSKWALK_CACHE=str(cache))
    run = subprocess.run([sys.executable, "-c", RUN, str(fmu)], capture_output=True,
                         text=True, env=environment, timeout=600)
    assert run.returncode == 0, run.stderr[-2000:]
    return json.loads(run.stdout.splitlines()[-1])


def test_compiled_kernels_are_reused_by_the_next_host_process(fmu_dir, tmp_path):
    first = fmpy_run(fmu_dir / "SslipPlant.fmu", tmp_path)
    assert first["misses"] > 0 and first["hits"] == 0       # compiled, and saved
    assert list((tmp_path / "numba").rglob("*.nbi"))
    second = fmpy_run(fmu_dir / "SslipPlant.fmu", tmp_path)
    assert second["hits"] > 0 and second["misses"] == 0      # loaded, nothing compiled


def test_an_unwritable_cache_folder_only_costs_the_cache(fmu_dir, tmp_path):
    """A cache folder that cannot be created (its parent is a file: refused even to root)
    leaves numba its own places; the run compiles and succeeds."""
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("")
    result = fmpy_run(fmu_dir / "SslipPlant.fmu", blocker / "cache")
    assert result["misses"] > 0
    assert blocker.is_file()
