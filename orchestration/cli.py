"""The ``vskwalk`` command line: one subcommand per job."""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path

from plant.params import G_EARTH, ParameterError

COMMANDS = {}


def command(name, help_text):
    def register(fn):
        COMMANDS[name] = (fn, help_text)
        return fn
    return register


# --- vskwalk gait -------------------------------------------------------------------------
def add_gait_args(p: argparse.ArgumentParser):
    p.add_argument("--alpha0", type=float, default=70.0, help="angle of attack (deg), (0, 90)")
    p.add_argument("--zeta", type=float, default=0.224, help="normalised knee stiffness ζ̃ > 0, eq. (7)")
    p.add_argument("--beta0", type=float, default=170.0, help="knee rest angle (deg), (0, 180)")
    p.add_argument("--froude", type=float, default=0.259, help="target average Froude number > 0")
    p.add_argument("--y0-guess", type=float, default=None,
                   help="normalised VLO height near which to take the fixed point, (0, 1]")
    p.add_argument("--m", type=float, default=80.0, help="hip mass (kg) for the SI values")
    p.add_argument("--lam1", type=float, default=0.5, help="upper leg length λ1 (m)")
    p.add_argument("--lam2", type=float, default=0.5, help="lower leg length λ2 (m)")
    p.add_argument("--g", type=float, default=G_EARTH, help="gravity (m/s^2)")
    p.add_argument("--json", action="store_true", help="print one JSON object")


@command("gait", "find a natural gait of the passive S-SLIP (Sec. II-C) at a target speed")
def cmd_gait(args):
    from plant.gaits import GaitSystem, check_y0_guess, find_gaits
    from plant.params import check_positive

    for name in ("m", "lam1", "lam2", "g"):
        check_positive(name, getattr(args, name))
    system = GaitSystem.from_degrees(args.alpha0, args.zeta, args.beta0, args.lam1 / args.lam2)
    gaits = find_gaits(system, args.froude, check_y0_guess(args.y0_guess))
    records = [g.summary(args.m, args.lam1, args.lam2, args.g) for g in gaits]
    if args.json:
        out = dict(records[0])
        if len(records) > 1:
            out["alternatives"] = records[1:]
        print(json.dumps(out, indent=2))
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
    p.add_argument("--alpha0", type=float, nargs=2, default=(60.0, 80.0), metavar=("MIN", "MAX"))
    p.add_argument("--zeta", type=float, nargs=2, default=(0.1, 0.4), metavar=("MIN", "MAX"))
    p.add_argument("--beta0", type=float, nargs=2, default=(150.0, 176.0), metavar=("MIN", "MAX"))
    p.add_argument("--n-alpha0", type=int, default=5)
    p.add_argument("--n-zeta", type=int, default=4)
    p.add_argument("--n-beta0", type=int, default=3)
    p.add_argument("--froude-max", type=float, default=1.0,
                   help="follow each family up to this Froude number")
    p.add_argument("--workers", type=int, default=None, help="processes (default: all cores)")
    p.add_argument("--output", type=Path, default=Path("out/gait-map"))
    p.add_argument("--no-progress", action="store_true")


@command("gait-map", "speed ranges of natural gaits over (alpha0, zeta, beta0), like Fig. 3")
def cmd_gait_map(args):
    import concurrent.futures as cf

    from plant import gait_map

    alphas = gait_map.grid(*args.alpha0, args.n_alpha0, "alpha0")
    zetas = gait_map.grid(*args.zeta, args.n_zeta, "zeta")
    betas = gait_map.grid(*args.beta0, args.n_beta0, "beta0")
    csv_path = args.output / "gait_map.csv"
    executor = cf.ProcessPoolExecutor(max_workers=args.workers) if args.workers else None
    try:
        points = gait_map.sweep(alphas, zetas, betas, csv_path, executor=executor,
                                froude_max=args.froude_max, progress=not args.no_progress)
    except KeyboardInterrupt as exc:
        kept = len(getattr(exc, "points", []))
        print(f"interrupted: {kept} finished points kept in {csv_path}", file=sys.stderr)
        return 130
    finally:
        if executor:
            executor.shutdown(wait=False, cancel_futures=True)
    png = args.output / "gait_map.png"
    gait_map.plot(points, png, speed_scale=math.sqrt(G_EARTH * 0.9961946980917455))
    found = sum(p.exists for p in points)
    print(f"{found}/{len(points)} grid points have natural gaits; wrote {csv_path} and {png}")
    return 0


# --- FMUs and co-simulation ---------------------------------------------------------------
SYSTEMS_DIR = Path(__file__).resolve().parent / "systems"
DEFAULT_FMU_DIR = Path("build/fmus")


def add_build_args(p: argparse.ArgumentParser):
    p.add_argument("--dest", type=Path, default=DEFAULT_FMU_DIR, help="output folder")
    p.add_argument("names", nargs="*", help="FMUs to build (default: all)")


@command("build-fmus", "build the FMI 2.0 co-simulation FMUs with pythonfmu")
def cmd_build_fmus(args):
    from fmus.build import build_fmus

    for path in build_fmus(args.dest, args.names or None):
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
    return {"stop_time": 0, "interrupted": 130}.get(stop_reason, 3)


def check_positive_flag(name: str, value) -> None:
    """A finite, positive flag value (None: not given)."""
    if value is not None and not (math.isfinite(value) and value > 0):
        raise ParameterError(f"--{name.replace('_', '-')} must be a finite number > 0, "
                             f"got {value}")


def read_reference(path: Path):
    """A FourierReference from a reference.json (``vskwalk biped-passive`` writes one)."""
    from controller.references import reference_from_record
    try:
        return reference_from_record(json.loads(path.read_text()))
    except (OSError, ValueError, KeyError, TypeError) as error:
        raise ParameterError(f"--reference {path}: not a readable reference.json "
                             f"({type(error).__name__}: {error})") from None


def fmus_for(fmu_dir: Path | None) -> Path:
    """The given FMU folder, or the cached build of the current sources (built only when
    they changed, fmus.build.cached_fmus)."""
    if fmu_dir is not None:
        return fmu_dir
    from fmus.build import cached_fmus
    return cached_fmus()


def add_cosim_args(p: argparse.ArgumentParser):
    p.add_argument("system", help="system file, or a shipped system name (e.g. sslip_passive)")
    p.add_argument("--stop-time", type=float, default=None)
    p.add_argument("--step", type=float, default=None, help="communication step (s)")
    p.add_argument("--output", type=Path, default=Path("out/cosim"))
    p.add_argument("--fmu-dir", type=Path, default=None,
                   help="prebuilt FMUs (default: build them into build/fmus)")
    p.add_argument("--event-tol", type=float, default=1e-9, help="event time tolerance (s)")
    p.add_argument("--no-events", action="store_true", help="do not locate events")
    p.add_argument("--plot", action="store_true", help="write hip.png")


@command("cosim", "co-simulate a system file with the fmpy master")
def cmd_cosim(args):
    from orchestration.master import CosimInterrupted, run
    from orchestration.results import write_outputs
    from orchestration.system import load_system

    system = load_system(resolve_system(args.system))
    for name in ("stop_time", "step", "event_tol"):
        check_positive_flag(name, getattr(args, name))
    try:
        result = run(system, fmus_for(args.fmu_dir), stop_time=args.stop_time, step=args.step,
                     event_tol=args.event_tol, locate_events=not args.no_events)
    except CosimInterrupted as exc:
        result = exc.result
    write_outputs(result, args.output)
    if args.plot and "plant.y" in result.data.dtype.names:
        from orchestration.plots import plot_hip
        plot_hip(result.data, args.output / "hip.png", title=system.name)
    print(report_stop(result, args.output))
    return exit_code(result.stop_reason)


def report_stop(result, out_dir) -> str:
    lines = [f"{len(result.data)} communication points, {len(result.events)} events -> "
             f"{out_dir}/results.csv, {out_dir}/events.csv; stop: {result.stop_reason}"]
    if result.stop_reason != "stop_time":
        lines.append(f"  {result.failed_instance} at t = {result.failure_time}: "
                     f"{result.failure_message or ''}")
        lines.extend(f"  | {line}" for line in result.failure_log[-10:])
    return "\n".join(lines)


def add_ssp_args(p: argparse.ArgumentParser):
    p.add_argument("system")
    p.add_argument("--output", type=Path, required=True, help="the .ssp file to write")
    p.add_argument("--fmu-dir", type=Path, default=None)


@command("export-ssp", "export a system file as an SSP 1.0 archive (.ssp)")
def cmd_export_ssp(args):
    from orchestration.system import export_ssp, load_system

    system = load_system(resolve_system(args.system))
    print(export_ssp(system, fmus_for(args.fmu_dir), args.output))
    return 0


# --- vskwalk gait-switch ------------------------------------------------------------------
def add_gait_switch_args(p: argparse.ArgumentParser):
    p.add_argument("--stop-time", type=float, default=12.5, help="simulated time (s)")
    p.add_argument("--step", type=float, default=1e-3, help="communication step (s)")
    p.add_argument("--switch-x", type=float, nargs=2, default=(1.0, 5.5), metavar=("X1", "X2"),
                   help="positions of the switches to the fast gait and back (m)")
    p.add_argument("--switch-method", choices=("blend", "abrupt"), default="blend")
    p.add_argument("--blend-steps", type=int, default=5)
    p.add_argument("--blend-curve", choices=("smoothstep", "linear"), default="smoothstep")
    p.add_argument("--monolithic", action="store_true",
                   help="run the monolithic sampled-data reference instead of the FMUs")
    p.add_argument("--fmu-dir", type=Path, default=None)
    p.add_argument("--output", type=Path, default=Path("out/gait-switch"))
    p.add_argument("--json", action="store_true", help="print the summary as JSON")


@command("gait-switch", "the paper's experiment (Sec. IV, Figs. 4-6): slow -> fast -> slow gait")
def cmd_gait_switch(args):
    from orchestration import gait_switch as gs
    from orchestration.master import CosimInterrupted
    from orchestration.results import write_outputs

    check_positive_flag("stop_time", args.stop_time)
    check_positive_flag("step", args.step)
    if args.blend_steps < 1:
        raise ParameterError(f"--blend-steps must be >= 1, got {args.blend_steps}")
    scenario = gs.Scenario(tuple(args.switch_x), args.stop_time, args.step, args.switch_method,
                           args.blend_steps, args.blend_curve)
    try:
        result = (gs.run_monolithic(scenario) if args.monolithic
                  else gs.run_cosim(scenario, fmus_for(args.fmu_dir)))
    except CosimInterrupted as interrupted:
        result = interrupted.result
    write_outputs(result, args.output)
    gs.plot_figures(result, args.output, scenario.switch_x)
    summary = gs.summarize(result, scenario)
    print(json.dumps(summary, indent=2) if args.json else
          gs.format_summary(summary) + f"\nwrote {args.output}/results.csv, events.csv, fig4-6")
    return exit_code(result.stop_reason)


# --- vskwalk biped-passive / biped-walk --------------------------------------------------------
def add_biped_args(p: argparse.ArgumentParser):
    p.add_argument("--stop-time", type=float, default=None, help="simulated time (s)")
    p.add_argument("--monolithic", action="store_true", help="no FMUs: one process")
    p.add_argument("--grid-events", action="store_true",
                   help="log touch-downs/lift-offs at the grid instead of locating them")
    p.add_argument("--reference", type=Path, default=None,
                   help="biped-walk: reference.json from biped-passive (default: run it)")
    p.add_argument("--reference-step", type=int, default=None,
                   help="passive step the reference is fitted to (default 0: the first "
                        "full step, the paper's 'second step')")
    p.add_argument("--actuator", choices=("vsa", "ideal"), default="vsa",
                   help="biped-walk: knee actuators, vsaUT-II model as in the paper (default; "
                        "KneeActuator mode 1) or ideal (mode 0)")
    p.add_argument("--eps", type=float, default=None,
                   help="biped-walk: height-control zone eps (m); default 0.2, paper 0.1")
    p.add_argument("--fmu-dir", type=Path, default=None)
    p.add_argument("--output", type=Path, default=None)
    p.add_argument("--json", action="store_true")


def _biped(kind, args):
    from orchestration import biped_walk as bw
    from orchestration.biped_analysis import format_summary

    check_positive_flag("stop_time", args.stop_time)
    reference = read_reference(args.reference) if args.reference else None
    fmu_dir = None if args.monolithic else fmus_for(args.fmu_dir)
    out = args.output or Path("out") / kind
    eps = bw.WALK_CONTROL.eps if args.eps is None else args.eps
    step = bw.REFERENCE_STEP if args.reference_step is None else args.reference_step
    if not eps >= 0 or step < 0:
        raise ParameterError(f"--eps must be >= 0 and --reference-step >= 0, got {eps}, {step}")
    summary = bw.experiment(kind, out, fmu_dir, args.stop_time, reference, not args.grid_events,
                            eps, step, args.actuator)
    print(json.dumps(summary, indent=1, default=float) if args.json else
          format_summary(kind, summary) + f"\nwrote {out}/")
    return exit_code(summary["stop_reason"])


@command("biped-passive", "Fig. 11: the biped with constant knee stiffness slows to a stop")
def cmd_biped_passive(args):
    return _biped("biped-passive", args)


@command("biped-walk", "Figs. 12-14: the biped with knee-stiffness control")
def cmd_biped_walk(args):
    return _biped("biped-walk", args)


# --- entry point --------------------------------------------------------------------------
ARGUMENTS = {"gait": add_gait_args, "gait-map": add_gait_map_args,
             "build-fmus": add_build_args, "cosim": add_cosim_args, "export-ssp": add_ssp_args,
             "gait-switch": add_gait_switch_args, "biped-passive": add_biped_args,
             "biped-walk": add_biped_args}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="vskwalk", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    for name, (_, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        ARGUMENTS[name](p)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    # The project's own runs compile the FMUs' kernels with numba too (cached per FMU in
    # ~/.cache/vskwalk); other hosts get plain Python unless they set this themselves.
    os.environ.setdefault("VSKWALK_FMU_NUMBA", "1")
    fn = COMMANDS[args.command][0]
    try:
        return fn(args)
    except (ParameterError, ValueError) as exc:
        print(f"vskwalk {args.command}: error: {exc}", file=sys.stderr)
        return 2


def run_and_exit(argv=None):
    """Console entry point: like main(), but once FMUs were loaded the process leaves without
    finalising the interpreter, which pythonfmu's library can crash (docs/fmus.md)."""
    code = main(argv)
    if any(name.endswith("_vsk") for name in sys.modules):
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    return code


if __name__ == "__main__":
    sys.exit(run_and_exit())
