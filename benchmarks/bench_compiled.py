"""The compiled sampled-data loop (orchestration/compiled.py): the speed floor. Printed.

Plant, knee-stiffness controller and ideal actuator in one numba loop, for the passive S-SLIP
(orchestration/systems/sslip_passive.json, 10 s) and the gait switch (Sec. IV, slow → fast →
slow, 12.5 s), both at h = 1 ms with events located: its wall time after a warm-up compile
(best of 3), against the current monolithic reference run once in the same process.
Run: python benchmarks/bench_compiled.py
"""
from dataclasses import replace

from _common import timed  # noqa: E402  (puts the project on sys.path)

from orchestration import gait_switch as gs  # noqa: E402
from orchestration.compiled import (PASSIVE_SYSTEM, gait_switch_arguments,  # noqa: E402
                                    passive_arguments, run_compiled)
from orchestration.master import run  # noqa: E402
from orchestration.system import load_system  # noqa: E402

REPEATS = 3


def monolithic(scenario: str, stop_time=None):
    """The current monolithic reference (the master with in-process components) of
    "passive" or "gait_switch": the one place to repoint."""
    if scenario == "gait_switch":
        default = gs.Scenario()
        return gs.run_monolithic(replace(default, stop_time=stop_time or default.stop_time))
    return run(load_system(PASSIVE_SYSTEM), stop_time=stop_time, backend="local")


def main():
    t_setup, switch_args = timed(lambda: gait_switch_arguments(gs.Scenario()))
    cases = {"passive": passive_arguments(), "gait_switch": switch_args}
    t_warm, _ = timed(lambda: [run_compiled(**{**args, "stop_time": 0.05})
                               for args in cases.values()])
    for name in cases:
        monolithic(name, stop_time=0.05)
    print(f"warm-up: compiled loop {t_warm:.2f} s (compiling, or loading numba's cache); "
          f"gait-switch setup (gait search + reference fit) {t_setup:.2f} s")
    print(f"{'scenario':<12} {'simulated':>9} {'points':>7} {'events':>6} "
          f"{'compiled':>10} {'monolithic':>11} {'ratio':>7}")
    for name, args in cases.items():
        runs = [timed(lambda a=args: run_compiled(**a)) for _ in range(REPEATS)]
        t_compiled, result = min(runs, key=lambda pair: pair[0])
        t_mono, _ = timed(lambda n=name: monolithic(n))
        print(f"{name:<12} {args['stop_time']:>7.1f} s {len(result.data):>7} "
              f"{len(result.events):>6} {t_compiled * 1e3:>7.1f} ms {t_mono:>9.2f} s "
              f"{t_mono / t_compiled:>6.0f}x")
    print("(the monolithic times include setting up their components; the compiled times "
          "exclude the gait-switch setup above)")


if __name__ == "__main__":
    main()
