"""How stable each S-SLIP gait is: Floquet multipliers of the step-to-step map at VLO, open
loop (the passive natural gait) and closed loop (the knee-stiffness controller of Sec. III),
and the gait sensitivity norm (Hobbelen & Wisse, IEEE T-RO 23(6), 2007).

The section is VLO, the hip above the stance foot (x = c1); its state is z = (y, ẋ, ẏ).

* Open loop: the natural gait's map conserves the energy (Sec. II-B), so its two
  non-trivial multipliers are those of the map restricted to the energy surface
  (``plant.gaits.floquet_multipliers``, on the plant's kernel). They are checked here
  against the same reduction of a map built on ``plant.sslip_ivp`` (solve_ivp on the
  Hamiltonian form, no code shared with the kernel): :func:`open_loop_multipliers_ivp`.
* Closed loop: the controller adds and removes energy, so all three multipliers count. The
  map is one step of a controlled run from VLO to the next VLO with the gait's reference
  alone: the sampled-data loop as co-simulated (``orchestration.compiled``: the master's
  semantics, u sampled on the grid k·h and at every event, zero-order hold), started at
  t = 0 at each VLO, or the continuous-time law (``orchestration.continuous``, the h → 0
  limit). Starting every step at t = 0 puts a sample on each VLO, as the master does (an
  event point), and makes the sampled map autonomous; in a long co-simulation the grid's
  phase against VLO drifts from step to step, which changes the map by O(h). The
  controller's state at VLO (the footfall it counts from) is a function of z, so z is the
  whole state of the map.
* Fixed point by Newton on P(z) − z; Jacobian by central differences with perturbations
  δ·(L0, √(g L0), √(g L0)). The sampled map is continuous but has kinks where an event
  crosses a grid point (the hold intervals change there), so its difference quotients
  plateau for small δ and wander by O(h) once δ moves events by a sizeable part of h:
  :func:`convergence` scans δ.
* Gait sensitivity norm: the 2-norm of the responses of the gait indicators (step time
  and step length, SI) over all steps after a unit disturbance, from the linearised map,
  GSN = (Σ_k |g_k|²)^½ with C = ∂(T, L_step)/∂z. Disturbances: a push (ẋ + 1 m/s at VLO,
  B = e_ẋ; g_k = C Jᵏ B); a drop of the ground under the robot at VLO (stance foot with it,
  the hip not yet: the hip 1 m higher above its foot, B = e_y); and Hobbelen & Wisse's
  floor-height disturbance, a terrain step d before the next foothold (the ground under every
  later foothold d higher; ``plant.sslip_kernel.set_ground``): the map becomes P(z, d), with
  the VLO state measured above the new stance foot, and g_0 = ∂(T, L_step)/∂d of the step
  onto it, g_k = C Jᵏ⁻¹ ∂P/∂d after.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from controller.gait_controller import GaitSchedule, StiffnessController
from controller.references import GaitSpec, paper_gait, reference_for
from controller.stiffness_law import LawParams
from plant.gaits import GaitSystem, energy_surface_multipliers, floquet_multipliers
from plant.params import SslipParams, check_positive
from plant.sslip_ivp import ivp_step

from .compiled import PAPER_PARAMS, CompiledController, Start, run_compiled
from .continuous import run_continuous

CONTROLLERS = ("sampled", "continuous")
DELTA = 1e-6                  # the perturbation of the reported multipliers (in the plateau)
CONVERGENCE_DELTAS = tuple(10.0 ** e for e in np.arange(-8.0, -1.9, 0.5))
SECTION_TOL = 1e-12           # s: events (VLO among them) located to this in the map's runs
IVP_DELTA = 1e-5              # the solve_ivp map's perturbation (its noise is ~1e-12)
NEWTON_TOL = 1e-11            # |P(z) − z| in the scaled units
NEWTON_STEPS = 12
GSN_STEPS = 500               # steps summed in the norm (Jᵏ has long decayed)


class StabilityError(RuntimeError):
    """A map evaluation or the fixed-point search failed (a fall, no VLO, no convergence)."""


@dataclass(frozen=True)
class VloStep:
    """One step of a map: the state at the next VLO, the step time and length."""

    z: np.ndarray       # (y, ẋ, ẏ) at the next VLO, SI
    period: float       # s
    step_length: float  # m

    @property
    def indicators(self) -> np.ndarray:
        """The gait indicators of the step (Hobbelen & Wisse): its time and length."""
        return np.array([self.period, self.step_length])


def _next_vlo(result) -> VloStep:
    """The first VLO after the first lift-off of a run started at VLO at x = 0 (what the
    run does after it does not matter)."""
    liftoffs = [e.time for e in result.events if e.indicator == "ev_liftoff"]
    vlos = [e.time for e in result.events if e.indicator == "ev_vlo"
            and liftoffs and e.time > liftoffs[0]]
    if not vlos:
        raise StabilityError(f"no VLO after a lift-off within the run "
                             f"({result.stop_description()})")
    rows = np.flatnonzero(result.data["time"] == vlos[0])
    row = result.data[rows[-1]]
    return VloStep(np.array([row["plant.y"], row["plant.vx"], row["plant.vy"]]),
                   float(vlos[0]), float(row["plant.x"]))


@dataclass(frozen=True)
class ControlledGait:
    """An S-SLIP walking one gait under the stiffness controller: the gait (its reference),
    the plant, and the law with its gains and its own model of the plant."""

    name: str
    spec: GaitSpec
    params: SslipParams
    law: LawParams

    @classmethod
    def of_gait(cls, name: str) -> "ControlledGait":
        p = PAPER_PARAMS
        return cls(f"{name} gait", paper_gait(name), p,
                   LawParams(p.m, p.g, p.lam1, p.lam2, p.beta0, p.zeta0))

    @classmethod
    def of_system(cls, system) -> "ControlledGait":
        """A user's system (orchestration.robustness.one_gait_parts): the plant's
        parameters, the controller's gait 1 and law."""
        from .robustness import one_gait_parts
        spec, params, c = one_gait_parts(system)
        if c["phase_origin"] != 0:
            raise ValueError(f"system {system.name!r}: the controller's phase_origin is "
                             f"{c['phase_origin']}; the VLO map is built for the forward "
                             f"phase from the last footfall (0), the one the compiled loop "
                             f"runs, where z is the whole state")
        law = LawParams(c["m"], c["g"], c["lam1"], c["lam2"], c["beta0"], c["zeta0"],
                        eps=c["eps"], kp=c["kp"], kd=c["kd"], kv=c["kv"],
                        zeta_min=c["zeta_min"], zeta_max=c["zeta_max"], mu=c["mu"])
        return cls(system.name, spec, params, law)

    @property
    def model(self) -> SslipParams:
        """The plant as the law models it (its reference is fitted on it, as the
        StiffnessController does)."""
        w = self.law
        return SslipParams(m=w.m, g=w.g, lam1=w.lam1, lam2=w.lam2, beta0=w.beta0,
                           zeta0=w.zeta0)


class ClosedLoopMap:
    """P(z): one controlled step of ``walk`` from VLO state z (see the module docstring);
    ``controller`` "sampled" (communication step ``step``) or "continuous"."""

    def __init__(self, walk: ControlledGait, controller: str = "sampled", step: float = 1e-3):
        if controller not in CONTROLLERS:
            raise ValueError(f"controller must be one of {list(CONTROLLERS)}, got "
                             f"{controller!r}")
        spec, params, law = walk.spec, walk.params, walk.law
        self.spec, self.params, self.controller = spec, params, controller
        self.step = check_positive("step", step)
        self.gait = spec.find(params.lam1 / params.lam2).to_si(params.m, params.lam1,
                                                               params.lam2, params.g)
        reference = reference_for(spec, walk.model)
        self._compiled = CompiledController.build(law, [reference], [])
        self._plain = StiffnessController(law, GaitSchedule([reference], []))
        self.horizon = 1.6 * self.gait["period"]   # one step and a margin

    @property
    def natural_vlo(self) -> np.ndarray:
        return np.array([self.gait["y0"], self.gait["vx0"], self.gait["vy0"]])

    @property
    def scale(self) -> np.ndarray:
        """(L0, √(g L0), √(g L0)): the units of the perturbations."""
        v = math.sqrt(self.params.g * self.params.L0)
        return np.array([self.params.L0, v, v])

    def __call__(self, z, ground: float = 0.0) -> VloStep:
        """One step from VLO state z onto a foothold ``ground`` higher than the stance
        foot; the state returned is measured above that foothold."""
        y, vx, vy = (float(v) for v in z)
        if self.controller == "sampled":
            result = run_compiled(self.params, Start(y, vx, vy, self.spec.alpha0, ground),
                                  self.horizon, self.step, controller=self._compiled,
                                  event_tol=SECTION_TOL)
        else:
            result = run_continuous(self.params, y, vx, vy, self.spec.alpha0, self._plain,
                                    self.horizon, output_step=self.horizon, ground=ground)
        step = _next_vlo(result)
        return VloStep(step.z - np.array([ground, 0.0, 0.0]), step.period, step.step_length)


@dataclass(frozen=True)
class Linearisation:
    """The map at a point: Jacobian J = ∂z'/∂z and C = ∂(gait indicators)/∂z."""

    z: np.ndarray
    step: object        # what the map returned at z (z, indicators)
    jacobian: np.ndarray
    indicators: np.ndarray

    @property
    def multipliers(self) -> list[complex]:
        """Eigenvalues of J, larger modulus first."""
        eig = np.linalg.eigvals(self.jacobian)
        return [complex(e) for e in sorted(eig, key=lambda e: (-abs(e), -e.imag))]


def linearise(step_map: Callable, z, scale, delta: float = DELTA) -> Linearisation:
    """Central differences of ``step_map`` (z -> an object with ``z`` and ``indicators``)
    at z with perturbations δ·scale."""
    z = np.asarray(z, float)
    centre = step_map(z)
    jac = np.empty((len(z), len(z)))
    ind = np.empty((len(centre.indicators), len(z)))
    for j in range(len(z)):
        dz = np.zeros(len(z))
        dz[j] = delta * scale[j]
        hi, lo = step_map(z + dz), step_map(z - dz)
        jac[:, j] = (hi.z - lo.z) / (2 * dz[j])
        ind[:, j] = (hi.indicators - lo.indicators) / (2 * dz[j])
    return Linearisation(z, centre, jac, ind)


def fixed_point(step_map: Callable, z0, scale) -> np.ndarray:
    """The closed-loop gait: Newton on P(z) − z from ``z0`` (residual in units of
    ``scale`` below NEWTON_TOL), the Jacobian re-estimated at each iterate."""
    z = np.asarray(z0, float)
    for _ in range(NEWTON_STEPS):
        lin = linearise(step_map, z, scale)
        residual = lin.step.z - z
        if np.max(np.abs(residual / scale)) < NEWTON_TOL:
            return z
        z = z - np.linalg.solve(lin.jacobian - np.eye(len(z)), residual)
    residual = step_map(z).z - z
    if np.max(np.abs(residual / scale)) < NEWTON_TOL:
        return z
    raise StabilityError(f"no fixed point of the step map near {np.asarray(z0).tolist()} "
                         f"(residual {residual.tolist()} after {NEWTON_STEPS} Newton steps)")


def gait_sensitivity_norm(lin: Linearisation, disturbance: np.ndarray,
                          steps: int = GSN_STEPS) -> float:
    """(Σ_k |C Jᵏ B|²)^½ for the disturbance B (a state change at VLO per unit)."""
    dz = np.asarray(disturbance, float)
    return norm_of_responses(lin.indicators @ dz, lin, lin.jacobian @ dz, steps)


def norm_of_responses(first, lin: Linearisation, dz, steps: int) -> float:
    """(|first|² + Σ_k≥0 |C Jᵏ dz|²)^½: the disturbed step's indicators, then the steps
    after it from the state change dz it leaves at the next VLO."""
    total = float(np.sum(np.asarray(first) ** 2))
    for _ in range(steps - 1):
        total += float(np.sum((lin.indicators @ dz) ** 2))
        dz = lin.jacobian @ dz
    return math.sqrt(total)


def terrain_sensitivity_norm(step_map: "ClosedLoopMap", lin: Linearisation,
                             delta: float = DELTA, steps: int = GSN_STEPS) -> float:
    """The GSN of a terrain step (per metre) at the gait ``lin`` linearises: central
    differences of P(z, d) in d (perturbation δ·L0) for ∂z'/∂d and ∂(T, L_step)/∂d."""
    d = delta * step_map.params.L0
    up, down = step_map(lin.z, d), step_map(lin.z, -d)
    first = np.array([up.period - down.period, up.step_length - down.step_length]) / (2 * d)
    return norm_of_responses(first, lin, (up.z - down.z) / (2 * d), steps)


DISTURBANCES = {"push": np.array([0.0, 1.0, 0.0]),      # ẋ + 1 m/s at VLO
                "ground_drop": np.array([1.0, 0.0, 0.0])}   # hip 1 m higher above its foot
TERRAIN = "terrain_step"      # the GSN of a step of the ground before the next foothold


# --- open loop ---------------------------------------------------------------------------------
def _natural(spec: GaitSpec, params: SslipParams):
    system = GaitSystem(spec.alpha0, spec.zeta_n, spec.beta0, params.lam1 / params.lam2)
    gait = spec.find(params.lam1 / params.lam2)
    return system, np.array([gait.y0_n, gait.px0_n, gait.py0_n])


def open_loop_multipliers(spec: GaitSpec, params: SslipParams = PAPER_PARAMS) -> list[complex]:
    """The natural gait's two multipliers on its energy surface (plant kernel; normalised
    units, which do not change eigenvalues)."""
    system, z = _natural(spec, params)
    return list(floquet_multipliers(system, z))


def open_loop_multipliers_ivp(spec: GaitSpec, params: SslipParams = PAPER_PARAMS,
                              delta: float = IVP_DELTA) -> list[complex]:
    """The same multipliers from a map built on ``plant.sslip_ivp`` (independent of the
    kernel), reduced to the energy surface alike."""
    system, z = _natural(spec, params)
    unit = system.params

    def step(zz):
        r = ivp_step(unit, spec.alpha0, *zz, rtol=1e-12, atol=1e-13)
        return np.array([r["y"], r["vx"], r["vy"]])

    jac = np.empty((3, 3))
    for j in range(3):
        dz = np.zeros(3)
        dz[j] = delta
        jac[:, j] = (step(z + dz) - step(z - dz)) / (2 * delta)
    return list(energy_surface_multipliers(system, z, jac))


# --- the report -------------------------------------------------------------------------------
def pairs(values) -> list[list[float]]:
    return [[float(complex(v).real), float(complex(v).imag)] for v in values]


def convergence(step_map: ClosedLoopMap, z, deltas=CONVERGENCE_DELTAS) -> list[dict]:
    """The closed-loop multipliers at z for each perturbation size δ."""
    rows = []
    for delta in deltas:
        lin = linearise(step_map, z, step_map.scale, delta)
        rows.append({"delta": float(delta), "multipliers": pairs(lin.multipliers),
                     "moduli": [abs(m) for m in lin.multipliers]})
    return rows


def stability(walk: ControlledGait, step: float = 1e-3, with_convergence: bool = True) -> dict:
    """Everything ``vskwalk stability`` reports for ``walk``."""
    spec, params = walk.spec, walk.params
    report = {"gait": walk.name, "step": step, "delta": DELTA,
              "open_loop_multipliers": pairs(open_loop_multipliers(spec, params)),
              "open_loop_multipliers_ivp": pairs(open_loop_multipliers_ivp(spec, params))}
    for controller in CONTROLLERS:
        step_map = ClosedLoopMap(walk, controller, step)
        z = fixed_point(step_map, step_map.natural_vlo, step_map.scale)
        lin = linearise(step_map, z, step_map.scale)
        key = "closed_loop" if controller == "sampled" else "continuous"
        report[f"{key}_vlo"] = z.tolist()
        report[f"{key}_period"] = lin.step.period
        report[f"{key}_step_length"] = lin.step.step_length
        report[f"{key}_multipliers"] = pairs(lin.multipliers)
        report[f"{key}_moduli"] = [abs(m) for m in lin.multipliers]
        norms = {name: gait_sensitivity_norm(lin, b) for name, b in DISTURBANCES.items()}
        norms[TERRAIN] = terrain_sensitivity_norm(step_map, lin)
        if controller == "sampled":
            report["gait_sensitivity_norm"] = norms
            if with_convergence:
                report["convergence"] = convergence(step_map, z)
        else:
            report["continuous_gait_sensitivity_norm"] = norms
    report["natural_vlo"] = ClosedLoopMap(walk, "sampled", step).natural_vlo.tolist()
    return report


def format_report(report: dict) -> str:
    def show(values):
        return ", ".join(f"{re:+.4f}{im:+.4f}i" if im else f"{re:+.4f}" for re, im in values)
    moduli = "  ".join(f"{m:.4f}" for m in report["closed_loop_moduli"])
    gsn = report["gait_sensitivity_norm"]
    return "\n".join([
        f"stability of the {report['gait']} (VLO section, h = {report['step'] * 1e3:g} ms)",
        f"  open loop (energy surface):   {show(report['open_loop_multipliers'])}",
        f"    solve_ivp map:              {show(report['open_loop_multipliers_ivp'])}",
        f"  closed loop, sampled-data:    {show(report['closed_loop_multipliers'])}"
        f"   |.| {moduli}",
        f"  closed loop, continuous-time: {show(report['continuous_multipliers'])}",
        f"  gait sensitivity norm: push {gsn['push']:.4f} (s, m per m/s), "
        f"terrain step {gsn[TERRAIN]:.4f}, ground drop {gsn['ground_drop']:.4f} "
        f"(s, m per m)"])
