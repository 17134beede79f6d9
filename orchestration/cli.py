"""The ``vskwalk`` command line: one subcommand per job.

Every flag is checked when it is parsed, against the Range declared beside the parameter
it sets (plant/, controller/, the master's settings); system files, reference files and
FMU parameters are checked by their loaders and by the components' own checks before
anything is simulated, and output folders before a run starts. A refusal is one line on
stderr naming the flag, field or file and its valid range, with exit status 2; a run that
ends early exits 3 and one interrupted by Ctrl-C 130, both after writing what was
recorded.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path

from plant.component import ComponentError, ParameterError, Range
from plant.gaits import Y0_GUESS_RANGE
from plant.params import (ALPHA0_RANGE, BETA0_RANGE, FROUDE_RANGE, G_EARTH, SSLIP_RANGES,
                          ZETA_N_RANGE)

from .events import EVENT_TOL_RANGE
from .outputs import (check_output_dir, check_output_file, json_text, output_lock,
                      progress_bar)
from .system import STEP_RANGE, STOP_TIME_RANGE, check_step_fits

COMMANDS = {}
INTERRUPTED = 130         # the exit status of a command stopped by Ctrl-C
COUNT = Range(1)          # a number of grid points, workers, steps
INDEX = Range(0)          # a step index


class UsageError(Exception):
    """A command line argparse or a flag's Range refuses; the message is the whole line."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise UsageError(f"{self.prog}: error: {message}")


def number(valid: Range, degrees: bool = False):
    """argparse type: a number within ``valid`` (a Range in rad for a flag in degrees)."""
    shown = Range(*(None if b is None else math.degrees(b) for b in (valid.low, valid.high)),
                  valid.open_low, valid.open_high) if degrees else valid

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        if not valid.contains(math.radians(value) if degrees else value):
            raise argparse.ArgumentTypeError(f"{text} is outside the valid range {shown.text}")
        return value
    return parse


def _stiffness(parameter: str) -> Range:
    """The Range of a StiffnessController parameter (a gait-switch flag sets it)."""
    from controller.components import StiffnessControllerComponent
    return StiffnessControllerComponent.range_of(parameter)


def _biped_control(parameter: str) -> Range:
    """The Range of a BipedController parameter (a biped-walk flag sets it)."""
    from controller.components import BipedControllerComponent
    return BipedControllerComponent.range_of(parameter)


def whole(valid: Range):
    """argparse type: an integer within ``valid``."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if not valid.contains(value):
            raise argparse.ArgumentTypeError(f"{text} is outside the valid range {valid.text}")
        return value
    return parse


def command(name, help_text):
    def register(fn):
        COMMANDS[name] = (fn, help_text)
        return fn
    return register


# --- vskwalk gait -------------------------------------------------------------------------
def add_gait_args(p: argparse.ArgumentParser):
    p.add_argument("--alpha0", type=number(ALPHA0_RANGE, degrees=True), default=70.0,
                   help="angle of attack (deg), (0, 90)")
    p.add_argument("--zeta", type=number(ZETA_N_RANGE), default=0.224,
                   help="normalised knee stiffness ζ̃ > 0, eq. (7)")
    p.add_argument("--beta0", type=number(BETA0_RANGE, degrees=True), default=170.0,
                   help="knee rest angle (deg), (0, 180)")
    p.add_argument("--froude", type=number(FROUDE_RANGE), default=0.259,
                   help="target average Froude number > 0")
    p.add_argument("--y0-guess", type=number(Y0_GUESS_RANGE), default=None,
                   help="normalised VLO height near which to take the fixed point, (0, 1]")
    p.add_argument("--m", type=number(SSLIP_RANGES["m"]), default=80.0,
                   help="hip mass (kg) for the SI values")
    p.add_argument("--lam1", type=number(SSLIP_RANGES["lam1"]), default=0.5,
                   help="upper leg length λ1 (m)")
    p.add_argument("--lam2", type=number(SSLIP_RANGES["lam2"]), default=0.5,
                   help="lower leg length λ2 (m)")
    p.add_argument("--g", type=number(SSLIP_RANGES["g"]), default=G_EARTH,
                   help="gravity (m/s^2)")
    p.add_argument("--json", action="store_true", help="print one JSON object")


@command("gait", "find a natural gait of the passive S-SLIP (Sec. II-C) at a target speed")
def cmd_gait(args):
    from plant.gaits import GaitSystem, find_gaits

    system = GaitSystem.from_degrees(args.alpha0, args.zeta, args.beta0, args.lam1 / args.lam2)
    gaits = find_gaits(system, args.froude, args.y0_guess)
    records = [g.summary(args.m, args.lam1, args.lam2, args.g) for g in gaits]
    if args.json:
        out = dict(records[0])
        if len(records) > 1:
            out["alternatives"] = records[1:]
        print(json_text(out, indent=2))
        return 0
    if len(records) > 1:
        print(f"{len(records)} natural gaits at Fr = {args.froude:g}; showing the first "
              f"(choose with --y0-guess): " + ", ".join(f"y0_n = {r['y0_n']:.6f}" for r in records))
    print(format_gait(records[0]))
    return 0


def format_gait(r: dict) -> str:
    flo = ", ".join(f"{complex(re, im):.4f} (|λ| = {abs(complex(re, im)):.4f})"
                    for re, im in r["floquet"])
    stable = "stable" if max(r["floquet_abs"]) < 1 else "open-loop UNSTABLE"
    return "\n".join([
        "Natural gait Σ̃ (eq. 9), normalised:",
        f"  alpha0 = {r['alpha0_deg']:.4g} deg, zeta_n = {r['zeta_n']:.6g}, beta0 = {r['beta0_deg']:.4g} deg,"
        f" lambda1:lambda2 = {r['lam_ratio']:.6g}",
        f"  y0_n = {r['y0_n']:.8f}, px0_n = {r['vx0_n']:.8f}, py0_n = {r['vy0_n']:.3e}",
        f"  period_n = {r['period_n']:.6f}, step_length_n = {r['step_length_n']:.6f},"
        f" Froude = {r['froude']:.6f}, H_n = {r['energy_n']:.6f}",
        f"  fixed-point residual = {r['residual']:.2e}",
        f"  Floquet multipliers (VLO map at fixed energy): {flo} -> {stable}",
        f"SI (m = {r['m']:g} kg, lambda1 = {r['lam1']:g} m, lambda2 = {r['lam2']:g} m, g = {r['g']:g}):",
        f"  L0 = {r['L0']:.6f} m, zeta0 = {r['zeta0']:.4f} N m/rad",
        f"  VLO: y0 = {r['y0']:.6f} m, vx0 = {r['vx0']:.6f} m/s, vy0 = {r['vy0']:.3e} m/s",
        f"  period T = {r['period']:.6f} s, step length L_g = {r['step_length']:.6f} m,"
        f" average speed = {r['speed_avg']:.6f} m/s, H = {r['energy']:.4f} J",
    ])


# --- vskwalk gait-map ---------------------------------------------------------------------
def add_gait_map_args(p: argparse.ArgumentParser):
    p.add_argument("--alpha0", type=number(ALPHA0_RANGE, degrees=True), nargs=2,
                   default=(60.0, 80.0), metavar=("MIN", "MAX"), help="(deg), in (0, 90)")
    p.add_argument("--zeta", type=number(ZETA_N_RANGE), nargs=2, default=(0.1, 0.4),
                   metavar=("MIN", "MAX"), help="normalised knee stiffness, > 0")
    p.add_argument("--beta0", type=number(BETA0_RANGE, degrees=True), nargs=2,
                   default=(150.0, 176.0), metavar=("MIN", "MAX"), help="(deg), in (0, 180)")
    p.add_argument("--n-alpha0", type=whole(COUNT), default=5)
    p.add_argument("--n-zeta", type=whole(COUNT), default=4)
    p.add_argument("--n-beta0", type=whole(COUNT), default=3)
    p.add_argument("--froude-max", type=number(FROUDE_RANGE), default=1.0,
                   help="follow each family up to this Froude number")
    add_sweep_args(p, timeout=60.0)
    p.add_argument("--output", type=Path, default=Path("out/gait-map"))
    p.add_argument("--no-progress", action="store_true")


def add_sweep_args(p: argparse.ArgumentParser, timeout: float | None, timeout_help: str = ""):
    """--scheduler, --workers, --timeout of a sweep (orchestration.sweep)."""
    p.add_argument("--scheduler", type=scheduler_name, default="processes",
                   help="processes (a local pool), local (a Dask LocalCluster) or the address "
                        "of a Dask scheduler")
    p.add_argument("--workers", type=whole(COUNT), default=None,
                   help="processes or Dask workers (default: all cores)")
    p.add_argument("--timeout", type=number(TIMEOUT_RANGE), default=timeout,
                   help="wall seconds a case may take" + timeout_help)


def add_map_args(p: argparse.ArgumentParser, timeouts: dict, output: Path,
                 json_help: str) -> None:
    """The sweep settings and outputs of a map over the S-SLIP and the biped (robustness,
    efficiency): ``timeouts`` the per-case defaults by walk kind ("sslip", "biped")."""
    add_sweep_args(p, timeout=None, timeout_help=(
        f" (default {timeouts['sslip']:g}; the biped {timeouts['biped']:g}: the first case "
        f"in a worker compiles its kernels)"))
    p.add_argument("--output", type=Path, default=output)
    p.add_argument("--fmu-dir", type=Path, default=None,
                   help="FMU folder (default: the cached build of the current sources)")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--json", action="store_true", help=json_help)


def interrupted(stop, csv_path: Path, what: str) -> int:
    """Ctrl-C during a sweep: what was kept, and the exit status 130."""
    print(f"interrupted: {len(stop.rows)} finished {what} kept in {csv_path}; run again to "
          f"finish the others", file=sys.stderr)
    return INTERRUPTED


def scheduler_name(text: str) -> str:
    """argparse type: processes, local or a Dask scheduler address."""
    from .sweep import check_scheduler
    try:
        return check_scheduler(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


TIMEOUT_RANGE = Range(0.0, open_low=True)      # s


@command("gait-map", "speed ranges of natural gaits over (alpha0, zeta, beta0), like Fig. 3")
def cmd_gait_map(args):
    from plant import gait_map

    from .sweep import Sweep, SweepInterrupted, run_sweep

    alphas = gait_map.grid(*args.alpha0, args.n_alpha0, "--alpha0")
    zetas = gait_map.grid(*args.zeta, args.n_zeta, "--zeta")
    betas = gait_map.grid(*args.beta0, args.n_beta0, "--beta0")
    cases = gait_map.grid_cases(alphas, zetas, betas)
    check_output_dir("--output", args.output)
    csv_path = args.output / "gait_map.csv"
    sweep = Sweep(gait_map.gait_map_case, gait_map.KEYS, gait_map.FIELDS)
    with output_lock("--output", args.output):
        try:
            rows = run_sweep(sweep, cases, csv_path, {"froude_max": args.froude_max},
                             args.scheduler, args.workers, args.timeout,
                             progress=not args.no_progress,
                             settings={"sweep": "gait-map", "froude_max": args.froude_max})
        except SweepInterrupted as stop:
            return interrupted(stop, csv_path, "points")
        points = [gait_map.point_from_row(r) for r in rows if r["outcome"] == "ok"]
        png = args.output / "gait_map.png"
        gait_map.plot(points, png, speed_scale=math.sqrt(G_EARTH * 0.9961946980917455))
    found = sum(p.exists for p in points)
    incomplete = len(rows) - len(points)
    print(f"{found}/{len(rows)} grid points have natural gaits"
          + (f" ({incomplete} not computed whole: see the outcome column)" if incomplete else "")
          + f"; wrote {csv_path} and {png}")
    return 0


# --- one controlled S-SLIP gait: a shipped one or a user's system file -------------------------
def add_one_gait_args(p: argparse.ArgumentParser, gaits, biped: bool = False) -> None:
    p.add_argument("--gait", choices=sorted(gaits) + (["biped"] if biped else []),
                   default=None,
                   help="S-SLIP gait under the stiffness controller (Sec. IV's slow or fast "
                        "natural gait; default slow)"
                        + ("; biped: vskwalk biped-walk's walk" if biped else ""))
    p.add_argument("--system", type=Path, default=None,
                   help="instead of --gait, a system file walking one gait: instances plant "
                        "(SslipPlant) and controller (StiffnessController, n_switches 0)")


def one_gait(args, kind):
    """``kind.of_gait`` of --gait or ``kind.of_system`` of the --system file."""
    from .system import load_system
    if args.system is not None and args.gait is not None:
        raise ValueError("give --gait or --system, not both")
    if args.system is None:
        return kind.of_gait(args.gait or "slow")
    try:
        return kind.of_system(load_system(args.system))
    except ValueError as error:
        raise ParameterError(f"--system {args.system}: {error}") from None


# the sampled controller's step for a VLO map: several samples in each of the map's phases
STABILITY_STEP_RANGE = Range(0.0, 0.01, open_low=True)     # s


# --- vskwalk stability --------------------------------------------------------------------
def add_stability_args(p: argparse.ArgumentParser):
    from controller.references import PAPER_GAITS
    add_one_gait_args(p, PAPER_GAITS, biped=True)
    p.add_argument("--step", type=number(STABILITY_STEP_RANGE), default=None,
                   help="communication step h of the sampled-data controller (s; default "
                        "1 ms, a biped --system's own step)")
    p.add_argument("--output", type=Path, default=None,
                   help="folder for stability.json and the convergence figure")
    p.add_argument("--json", action="store_true", help="print one JSON object")


@command("stability", "Floquet multipliers at VLO (open and closed loop) and the gait "
                      "sensitivity norms of an S-SLIP gait or the biped walk")
def cmd_stability(args):
    from .stability import ControlledGait, StabilityError, format_report, stability

    biped = _biped_stability_system(args)
    walk = None if biped is not None else one_gait(args, ControlledGait)
    if args.output is not None:
        check_output_dir("--output", args.output)
    try:
        if biped is not None:
            from .biped_stability import biped_stability, format_biped_report
            if biped and args.step is None:      # a --system file's own step
                STABILITY_STEP_RANGE.check("the system's step", biped.step)
            report = biped_stability(biped or None, args.step)
            format_report = format_biped_report
        else:
            report = stability(walk, 1e-3 if args.step is None else args.step)
    except StabilityError as failure:
        print(f"vskwalk stability: {failure}", file=sys.stderr)
        return 3
    if args.output is not None:
        from .outputs import write_json
        from .plots import plot_stability_convergence
        with output_lock("--output", args.output):
            write_json(args.output / "stability.json", report)
            plot_stability_convergence(report, args.output / "stability_convergence.png")
    print(json_text(report, indent=2) if args.json else format_report(report))
    return 0


def _biped_stability_system(args):
    """For a biped: the --system file's System, or "" for --gait biped (the walk's own);
    None for an S-SLIP gait."""
    from .system import load_system
    if args.gait == "biped":
        if args.system is not None:
            raise ValueError("give --gait or --system, not both")
        return ""
    if args.system is None:
        return None
    system = load_system(args.system)
    models = {Path(c.fmu).stem for c in system.components}
    return system if "BipedPlant" in models else None


# --- vskwalk robustness -------------------------------------------------------------------
PUSH_MAX_RANGE = Range(0.0, open_low=True)     # N s
CHANGE_MAX_RANGE = Range(0.0, 1.0, open_low=True, open_high=True)
STEP_MAX_RANGE = Range(0.0, 1.0, open_low=True)   # m, a ground step (the leg is ~1 m long)


def add_robustness_args(p: argparse.ArgumentParser):
    from controller.gait_controller import PHASE_ORIGINS
    from controller.references import PAPER_GAITS
    from .robustness import DISTURBANCES, TIMEOUTS
    add_one_gait_args(p, PAPER_GAITS, biped=True)
    p.add_argument("--phase-origin", choices=PHASE_ORIGINS, default=None,
                   help="the reference's phase: the forward position from the most recent "
                        "footfall (the controller's default) or from the start, or the "
                        "stance-leg angle")
    p.add_argument("--disturbance", choices=DISTURBANCES, nargs="+", default=None,
                   help="push (impulse x phase), mass, stiffness and/or gain (relative "
                        "changes), step (of the ground before the next foothold); default "
                        "all (the biped: push, mass, stiffness, step)")
    p.add_argument("--push-max", type=number(PUSH_MAX_RANGE), default=40.0,
                   help="largest push impulse (N s); the grid spans -max..max")
    p.add_argument("--n-magnitude", type=whole(COUNT), default=20,
                   help="push impulses in the grid")
    p.add_argument("--n-phase", type=whole(COUNT), default=20,
                   help="phases of the step in the grid, from VLO")
    p.add_argument("--change-max", type=number(CHANGE_MAX_RANGE), default=0.5,
                   help="largest relative change of mass, stiffness and actuator gain, in "
                        "(0, 1)")
    p.add_argument("--n-change", type=whole(COUNT), default=20,
                   help="changes of mass, stiffness and gain in the grid")
    p.add_argument("--step-max", type=number(STEP_MAX_RANGE), default=0.1,
                   help="largest ground step (m); the grid spans -max (down)..max (up)")
    p.add_argument("--n-step", type=whole(COUNT), default=20,
                   help="ground steps in the grid")
    add_map_args(p, TIMEOUTS, Path("out/robustness"), "print the summary as JSON")


@command("robustness", "recovery maps of an S-SLIP gait: pushes, mass, knee-stiffness and gain "
                       "changes, ground steps, through the master and the FMUs")
def cmd_robustness(args):
    import numpy as np

    from controller.gait_controller import PHASE_ORIGINS
    from .robustness import (BIPED, BIPED_DISTURBANCES, DISTURBANCES, Walk, cases,
                             largest_tolerated, plot_maps, robustness_map)
    from .sweep import SweepInterrupted, fmu_bundle_or_dir

    if args.disturbance is None:
        args.disturbance = list(BIPED_DISTURBANCES if args.gait == BIPED else DISTURBANCES)
    if args.gait == BIPED:
        unmapped = sorted(set(args.disturbance) - set(BIPED_DISTURBANCES))
        if unmapped:
            raise ParameterError(f"--disturbance {' '.join(unmapped)}: the biped walk is "
                                 f"mapped for {' '.join(BIPED_DISTURBANCES)}")
    if args.gait == BIPED and args.system is None:
        walk = Walk.of_biped(args.phase_origin or "footfall")
    else:
        walk = one_gait(args, Walk)
        if args.phase_origin is not None and PHASE_ORIGINS.index(args.phase_origin) != 0:
            walk = walk.with_controller(phase_origin=PHASE_ORIGINS.index(args.phase_origin))
    check_output_dir("--output", args.output)
    magnitudes = np.linspace(-args.push_max, args.push_max, args.n_magnitude)
    phases = np.arange(args.n_phase) / args.n_phase
    changes = np.linspace(-args.change_max, args.change_max, args.n_change)
    steps = np.linspace(-args.step_max, args.step_max, args.n_step)
    grid = cases(args.disturbance, magnitudes, phases, changes, steps)
    fmu_dir = fmus_for(args.fmu_dir)
    shared = fmu_bundle_or_dir(fmu_dir, args.scheduler)
    csv_path = args.output / "robustness.csv"
    with output_lock("--output", args.output):
        try:
            rows = robustness_map(walk, grid, csv_path, shared, args.scheduler,
                                  args.workers, args.timeout,
                                  progress=not args.no_progress)
        except SweepInterrupted as stop:
            return interrupted(stop, csv_path, "cases")
        summary = {"walk": walk.name, "cases": len(rows),
                   "outcomes": {o: sum(r["outcome"] == o for r in rows)
                                for o in sorted({r["outcome"] for r in rows})},
                   "largest_tolerated": largest_tolerated(rows)}
        from .outputs import write_json
        write_json(args.output / "robustness_summary.json", summary)
        figures = plot_maps(rows, args.output, walk.name)
    if args.json:
        print(json_text(summary, indent=2))
    else:
        print(f"{walk.name}: {len(rows)} cases {summary['outcomes']}; largest tolerated: "
              + ", ".join(f"{k} {v:g}" if v is not None else f"{k} -"
                          for k, v in summary["largest_tolerated"].items())
              + f"; wrote {csv_path}, " + ", ".join(str(f) for f in figures))
    return 0


# --- vskwalk efficiency -------------------------------------------------------------------
def add_efficiency_args(p: argparse.ArgumentParser):
    from controller.references import PAPER_GAITS
    from .efficiency import TIMEOUTS
    p.add_argument("--gait", choices=sorted(PAPER_GAITS) + ["biped"], default="slow",
                   help="the speed (Froude number) and angle of attack of this gait; biped: "
                        "vskwalk biped-walk's walk over its knees' zeta0 (--zeta0)")
    p.add_argument("--zeta", type=number(ZETA_N_RANGE), nargs=2, default=(0.18, 0.30),
                   metavar=("MIN", "MAX"), help="normalised knee stiffness of the reference "
                                               "gaits, > 0")
    p.add_argument("--zeta0", type=number(SSLIP_RANGES["zeta0"]), nargs=2, default=(150.0, 250.0),
                   metavar=("MIN", "MAX"), help="--gait biped: the knees' base stiffness "
                                               "(N m/rad), > 0")
    p.add_argument("--n-zeta", type=whole(COUNT), default=13)
    add_map_args(p, TIMEOUTS, Path("out/efficiency"), "print the rows as JSON")


@command("efficiency", "cost of transport of the controlled S-SLIP walking the natural gaits "
                       "of other knee stiffnesses at one speed")
def cmd_efficiency(args):
    from plant import gait_map

    from .efficiency import (biped_efficiency_map, efficiency_map, plot_biped_efficiency,
                             plot_efficiency)
    from .sweep import SweepInterrupted, fmu_bundle_or_dir

    biped = args.gait == "biped"
    zetas = (gait_map.grid(*args.zeta0, args.n_zeta, "--zeta0") if biped
             else gait_map.grid(*args.zeta, args.n_zeta, "--zeta"))
    check_output_dir("--output", args.output)
    fmu_dir = fmus_for(args.fmu_dir)
    shared = fmu_bundle_or_dir(fmu_dir, args.scheduler)
    csv_path = args.output / "efficiency.csv"
    with output_lock("--output", args.output):
        try:
            if biped:
                rows = biped_efficiency_map(zetas, csv_path, shared, args.scheduler,
                                            args.workers, args.timeout,
                                            progress=not args.no_progress)
            else:
                rows = efficiency_map(args.gait, zetas, csv_path, shared, args.scheduler,
                                      args.workers, args.timeout,
                                      progress=not args.no_progress)
        except SweepInterrupted as stop:
            return interrupted(stop, csv_path, "cases")
        png = args.output / "efficiency.png"
        if biped:
            plot_biped_efficiency(rows, png)
        else:
            plot_efficiency(rows, png, args.gait)
    if args.json:
        print(json_text(rows, indent=2))
        return 0
    if biped:
        print(f"{'zeta0':>7} {'outcome':>14} {'CoT el.':>8} {'CoT knees':>9} {'speed':>6}")
        for r in rows:
            if r["outcome"] == "walked":
                print(f"{float(r['zeta0']):7.1f} {r['outcome']:>14} "
                      f"{float(r['cost_of_transport']):8.4f} "
                      f"{float(r['cost_of_transport_knees']):9.4f} {float(r['speed']):6.3f}")
            else:
                print(f"{float(r['zeta0']):7.1f} {r['outcome']:>14}")
        print(f"wrote {csv_path} and {png}")
        return 0
    print(f"{'zeta_ref':>9} {'outcome':>16} {'CoT':>8} {'W+ (J)':>8} {'net (J)':>8} "
          f"{'max|u|':>7}")
    for r in rows:
        cells = [r.get(k, "") for k in ("cost_of_transport", "positive_work", "net_work",
                                       "u_max")]
        shown = [f"{float(c):8.4f}" if c else f"{'':>8}" for c in cells[:3]]
        print(f"{float(r['zeta_ref']):9.3f} {r['outcome']:>16} {' '.join(shown)} "
              f"{float(cells[3]):7.1f}" if cells[3] else
              f"{float(r['zeta_ref']):9.3f} {r['outcome']:>16}")
    print(f"wrote {csv_path} and {png}")
    return 0


# --- FMUs and co-simulation ---------------------------------------------------------------
SYSTEMS_DIR = Path(__file__).resolve().parent / "systems"
DEFAULT_FMU_DIR = Path("build/fmus")


def add_build_args(p: argparse.ArgumentParser):
    p.add_argument("--dest", type=Path, default=DEFAULT_FMU_DIR, help="output folder")
    p.add_argument("names", nargs="*", help="FMUs to build (default: all)")


@command("build-fmus", "build the FMI 2.0 co-simulation FMUs with pythonfmu")
def cmd_build_fmus(args):
    from fmus.build import BuildError, build_fmus

    check_output_dir("--dest", args.dest)
    try:
        paths = build_fmus(args.dest, args.names or None)
    except BuildError as error:
        raise ParameterError(str(error)) from None
    for path in paths:
        print(path)
    return 0


def resolve_system(name_or_path: str) -> Path:
    """A system file path, or the name of a shipped system in orchestration/systems/."""
    path = Path(name_or_path)
    if path.exists():
        return path
    shipped = SYSTEMS_DIR / f"{name_or_path}.json"
    if shipped.exists():
        return shipped
    names = sorted(p.stem for p in SYSTEMS_DIR.glob("*.json"))
    raise ValueError(f"system {name_or_path!r} is neither a file nor a shipped system {names}")


def exit_code(stop_reason: str) -> int:
    """0 completed, 130 interrupted (Ctrl-C), 3 ended early (fell, failed)."""
    return {"stop_time": 0, "interrupted": INTERRUPTED}.get(stop_reason, 3)


def read_reference(path: Path):
    """A FourierReference from a reference.json (``vskwalk biped-passive`` writes one)."""
    from controller.references import read_reference_file
    try:
        return read_reference_file(path)
    except ParameterError as error:
        raise ParameterError(f"--reference {path}: {error}") from None


def fmus_for(fmu_dir: Path | None) -> Path:
    """The given FMU folder (it must hold FMUs), or the cached build of the current sources
    (built only when they changed, fmus.build.cached_fmus)."""
    if fmu_dir is not None:
        if not fmu_dir.is_dir():
            raise ParameterError(f"--fmu-dir {fmu_dir}: not a folder")
        if not any(fmu_dir.glob("*.fmu")):
            raise ParameterError(f"--fmu-dir {fmu_dir}: holds no .fmu files")
        return fmu_dir
    from fmus.build import cached_fmus
    from plant.cache import cache_root
    try:
        return cached_fmus()
    except OSError as error:
        raise ParameterError(f"VSKWALK_CACHE {cache_root()}: the FMUs cannot be built there "
                             f"({error.strerror or error}); set VSKWALK_CACHE to a writable "
                             f"folder or give --fmu-dir") from None


def add_cosim_args(p: argparse.ArgumentParser):
    p.add_argument("system", help="system file, or a shipped system name (e.g. sslip_passive)")
    p.add_argument("--stop-time", type=number(STOP_TIME_RANGE), default=None)
    p.add_argument("--step", type=number(STEP_RANGE), default=None,
                   help="communication step (s)")
    p.add_argument("--output", type=Path, default=Path("out/cosim"))
    p.add_argument("--fmu-dir", type=Path, default=None,
                   help="prebuilt FMUs (default: the build of the current sources, cached)")
    p.add_argument("--event-tol", type=number(EVENT_TOL_RANGE), default=1e-9,
                   help="event time tolerance (s)")
    p.add_argument("--no-events", action="store_true", help="do not locate events")
    p.add_argument("--plot", action="store_true", help="write hip.png")


@command("cosim", "co-simulate a system file with the fmpy master")
def cmd_cosim(args):
    from orchestration.master import CosimError, CosimInterrupted, check_run, run
    from orchestration.results import write_outputs
    from orchestration.system import load_system

    system = load_system(resolve_system(args.system))
    stop_time = system.stop_time if args.stop_time is None else args.stop_time
    step = system.step if args.step is None else args.step
    check_step_fits(step, stop_time, "--step" if args.step else "the system's step",
                    "--stop-time" if args.stop_time else "the system's stop_time")
    check_output_dir("--output", args.output)
    fmu_dir = fmus_for(args.fmu_dir)
    check_run(system, fmu_dir, args.stop_time, args.step, args.event_tol)
    with output_lock("--output", args.output):
        try:
            result = run(system, fmu_dir, stop_time=args.stop_time, step=args.step,
                         event_tol=args.event_tol, locate_events=not args.no_events,
                         progress=progress_bar(system.name, args.stop_time or system.stop_time))
        except (CosimInterrupted, CosimError) as exc:
            result = exc.result
        write_outputs(result, args.output)
    if args.plot and "plant.y" in result.data.dtype.names:
        from orchestration.plots import plot_hip
        plot_hip(result.data, args.output / "hip.png", title=system.name)
    print(report_stop(result, args.output))
    return exit_code(result.stop_reason)


def report_stop(result, out_dir) -> str:
    lines = [f"{len(result.data)} communication points, {len(result.events)} events -> "
             f"{out_dir}/results.csv, {out_dir}/events.csv; stop: {result.stop_reason}",
             f"  {result.stop_description()}"]
    if result.stop_reason not in ("stop_time", "interrupted"):
        lines.extend(f"  | {line}" for line in result.failure_log[-10:])
    return "\n".join(lines)


def add_ssp_args(p: argparse.ArgumentParser):
    p.add_argument("system")
    p.add_argument("--output", type=Path, required=True, help="the .ssp file to write")
    p.add_argument("--fmu-dir", type=Path, default=None)


@command("export-ssp", "export a system file as an SSP 1.0 archive (.ssp)")
def cmd_export_ssp(args):
    from orchestration.system import export_ssp, load_system

    from orchestration.master import check_run

    system = load_system(resolve_system(args.system))
    check_output_file("--output", args.output)
    fmu_dir = fmus_for(args.fmu_dir)
    check_run(system, fmu_dir)
    print(export_ssp(system, fmu_dir, args.output))
    return 0


# --- vskwalk gait-switch ------------------------------------------------------------------
def add_gait_switch_args(p: argparse.ArgumentParser):
    p.add_argument("--stop-time", type=number(STOP_TIME_RANGE), default=12.5,
                   help="simulated time (s)")
    p.add_argument("--step", type=number(STEP_RANGE), default=None,
                   help="communication step (s), default 0.001")
    p.add_argument("--switch-x", type=number(_stiffness("switch_x1")), nargs=2,
                   default=(1.0, 5.5), metavar=("X1", "X2"),
                   help="positions of the switches to the fast gait and back (m), X1 < X2")
    p.add_argument("--switch-method", choices=("blend", "abrupt"), default="blend")
    p.add_argument("--blend-steps", type=whole(_stiffness("blend_steps")), default=5)
    p.add_argument("--blend-curve", choices=("smoothstep", "linear"), default="smoothstep")
    p.add_argument("--monolithic", action="store_true",
                   help="run the monolithic sampled-data reference instead of the FMUs")
    p.add_argument("--fmu-dir", type=Path, default=None)
    p.add_argument("--output", type=Path, default=Path("out/gait-switch"))
    p.add_argument("--json", action="store_true", help="print the summary as JSON")


@command("gait-switch", "the paper's experiment (Sec. IV, Figs. 4-6): slow -> fast -> slow gait")
def cmd_gait_switch(args):
    from orchestration import gait_switch as gs
    from orchestration.master import CosimError, CosimInterrupted, check_run
    from orchestration.results import write_outputs

    if not args.switch_x[0] < args.switch_x[1]:
        raise ParameterError(f"--switch-x {args.switch_x[0]:g} {args.switch_x[1]:g}: the switch "
                             f"back (X2) must lie ahead of the switch to the fast gait (X1)")
    step = gs.Scenario.step if args.step is None else args.step
    check_step_fits(step, args.stop_time, "--step" if args.step else "the default step",
                    "--stop-time")
    if args.monolithic and args.fmu_dir is not None:
        raise ParameterError("--fmu-dir is not read with --monolithic (no FMUs)")
    check_output_dir("--output", args.output)
    scenario = gs.Scenario(tuple(args.switch_x), args.stop_time, step, args.switch_method,
                           args.blend_steps, args.blend_curve)
    fmu_dir = None if args.monolithic else fmus_for(args.fmu_dir)
    check_run(gs.scenario_system(scenario), fmu_dir, scenario.stop_time, scenario.step,
              backend="local" if args.monolithic else "fmi")
    with output_lock("--output", args.output):
        bar = progress_bar("gait-switch", scenario.stop_time, enabled=not args.json)
        try:
            result = (gs.run_monolithic(scenario, progress=bar) if args.monolithic
                      else gs.run_cosim(scenario, fmu_dir, progress=bar))
        except (CosimInterrupted, CosimError) as stopped:
            result = stopped.result
        write_outputs(result, args.output)
        if len(result.data) < 2:     # it never stepped: nothing to plot or summarise
            print(f"vskwalk gait-switch: {result.stop_description()}", file=sys.stderr)
            return exit_code(result.stop_reason)
        gs.plot_figures(result, args.output, scenario.switch_x)
    summary = gs.summarize(result, scenario)
    print(json_text(summary, indent=2) if args.json else
          gs.format_summary(summary) + f"\nwrote {args.output}/results.csv, events.csv, fig4-6")
    if not result.completed:
        print(f"vskwalk gait-switch: {result.stop_description()}", file=sys.stderr)
    return exit_code(result.stop_reason)


# --- vskwalk biped-passive / biped-walk --------------------------------------------------------
def add_biped_args(p: argparse.ArgumentParser):
    p.add_argument("--stop-time", type=number(STOP_TIME_RANGE), default=None,
                   help="simulated time (s)")
    p.add_argument("--monolithic", action="store_true", help="no FMUs: one process")
    p.add_argument("--grid-events", action="store_true",
                   help="log touch-downs/lift-offs at the grid instead of locating them")
    p.add_argument("--reference", type=Path, default=None,
                   help="biped-walk: reference.json from biped-passive (default: run it)")
    p.add_argument("--reference-step", type=whole(INDEX), default=None,
                   help="passive step the reference is fitted to (default 0: the first "
                        "full step, the paper's 'second step')")
    p.add_argument("--actuator", choices=("vsa", "ideal"), default=None,
                   help="biped-walk: knee actuators, vsaUT-II model as in the paper (default; "
                        "KneeActuator mode 1) or ideal (mode 0)")
    p.add_argument("--eps", type=number(_biped_control("eps")), default=None,
                   help="biped-walk: height-control zone eps (m); default 0.2, paper 0.1")
    from .biped_scans import VARIANTS
    p.add_argument("--variant", choices=tuple(VARIANTS), default=None,
                   help="run a named variant of the default walk instead (biped_scans."
                        "VARIANTS): all-floors is the law on the measured feet, soft feet, "
                        "push 0.45 m/s and a stiffness rate limit (docs/biped_walk.md); with "
                        "--reference give the one biped-passive --variant wrote")
    p.add_argument("--fmu-dir", type=Path, default=None)
    p.add_argument("--output", type=Path, default=None)
    p.add_argument("--json", action="store_true")


def _biped(kind, args):
    from orchestration import biped_walk as bw
    from orchestration.biped_analysis import format_summary

    if kind == "biped-passive":
        for flag, value in (("--reference", args.reference), ("--eps", args.eps),
                            ("--actuator", args.actuator)):
            if value is not None:
                raise ParameterError(f"{flag} is read by biped-walk only (biped-passive has no "
                                     f"stiffness control)")
    if args.reference is not None and args.reference_step is not None:
        raise ParameterError("--reference-step selects the passive step a reference is fitted "
                             "to; with --reference no reference is fitted")
    if args.monolithic and args.fmu_dir is not None:
        raise ParameterError("--fmu-dir is not read with --monolithic (no FMUs)")
    if args.stop_time is not None and args.stop_time < bw.STEP:
        raise ParameterError(f"--stop-time {args.stop_time:g} is shorter than one "
                             f"communication step ({bw.STEP:g} s)")
    reference = read_reference(args.reference) if args.reference else None
    out = check_output_dir("--output", args.output or Path("out") / kind)
    fmu_dir = None if args.monolithic else fmus_for(args.fmu_dir)
    step = bw.REFERENCE_STEP if args.reference_step is None else args.reference_step
    variant = None
    if args.variant is not None:
        from .biped_scans import VARIANTS
        variant = VARIANTS[args.variant]
    with output_lock("--output", out):
        summary = bw.experiment(kind, out, fmu_dir, args.stop_time, reference,
                                not args.grid_events, args.eps, step, args.actuator or "vsa",
                                progress=not args.json, variant=variant)
    print(json_text(summary) if args.json else
          format_summary(kind, summary) + f"\nwrote {out}/")
    if summary["stop_reason"] != "stop_time":
        print(f"vskwalk {kind}: {summary.get('message') or summary['stop']}", file=sys.stderr)
    return exit_code(summary["stop_reason"])


@command("biped-passive", "Fig. 11: the biped with constant knee stiffness slows to a stop")
def cmd_biped_passive(args):
    return _biped("biped-passive", args)


@command("biped-walk", "Figs. 12-14: the biped with knee-stiffness control")
def cmd_biped_walk(args):
    return _biped("biped-walk", args)


def add_biped_scan_args(p: argparse.ArgumentParser):
    p.add_argument("--scan", action="append", default=None,
                   help="a scan to run (repeat for more; default: all but the grid "
                        "soft_feet_grid; an unknown name lists them)")
    p.add_argument("--output", type=Path, default=Path("out/biped-scan"))


@command("biped-scan", "the scans behind the biped's departures from the paper: passive walk, "
                       "reference and controlled walk per case (docs/biped_walk.md)")
def cmd_biped_scan(args):
    from .biped_scans import DEFAULT_SCANS, SCANS, markdown, run_scans

    check_output_dir("--output", args.output)
    names = args.scan or list(DEFAULT_SCANS)
    unknown = [n for n in names if n not in SCANS]
    if unknown:
        raise ValueError(f"--scan {unknown[0]!r} is not a scan; the scans are {list(SCANS)}")
    with output_lock("--output", args.output):
        rows, figures = run_scans(names, args.output,
                                  progress=lambda line: print(line, flush=True))
        (args.output / "biped_scans.md").write_text(markdown(rows))
    print(markdown(rows))
    written = ["biped_scans.csv", "biped_scans.md"] + [p.name for p in figures]
    print(f"wrote {', '.join(written)} in {args.output}")
    return 0


# --- entry point --------------------------------------------------------------------------
ARGUMENTS = {"gait": add_gait_args, "gait-map": add_gait_map_args,
             "build-fmus": add_build_args, "cosim": add_cosim_args, "export-ssp": add_ssp_args,
             "gait-switch": add_gait_switch_args, "biped-passive": add_biped_args,
             "biped-walk": add_biped_args, "stability": add_stability_args,
             "robustness": add_robustness_args, "efficiency": add_efficiency_args,
             "biped-scan": add_biped_scan_args}


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="vskwalk", description=__doc__.split("\n\n")[0],
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    for name, (_, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        ARGUMENTS[name](p)
    return parser


def main(argv=None) -> int:
    """Run one command; returns its exit status (2: refused, one line on stderr)."""
    try:
        args, unknown = build_parser().parse_known_args(argv)
        if unknown:   # argparse would report these from the top-level parser
            raise UsageError(f"vskwalk {args.command}: error: unrecognized arguments: "
                             f"{' '.join(unknown)}")
    except UsageError as error:
        print(error, file=sys.stderr)
        return 2
    except SystemExit as leaving:        # --help
        return leaving.code or 0
    # The project's own runs compile the FMUs' kernels with numba too (cached per FMU in
    # ~/.cache/vskwalk); other hosts get plain Python unless they set this themselves.
    os.environ.setdefault("VSKWALK_FMU_NUMBA", "1")
    fn = COMMANDS[args.command][0]
    try:
        return fn(args)
    except (ParameterError, ComponentError, ValueError) as exc:
        print(f"vskwalk {args.command}: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:     # outside a run (during a build, a search, the writing)
        print(f"vskwalk {args.command}: interrupted; the files written so far are complete, "
              f"the others were not written", file=sys.stderr)
        return INTERRUPTED


def _one_line(error: Exception) -> str:
    return " ".join(str(error).split())


def run_and_exit(argv=None):
    """Console entry point: main(), its return value the process's exit status. An
    interrupted command (its kept results already written and its locks released) leaves
    at once: at a normal exit the interpreter joins a process pool's manager thread, which
    can hang forever when Ctrl-C reached the pool's workers too (seen once in three on a
    biped map: the message printed, the process never ended)."""
    status = main(argv)
    if status == INTERRUPTED:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(INTERRUPTED)
    sys.exit(status)


if __name__ == "__main__":
    run_and_exit()
