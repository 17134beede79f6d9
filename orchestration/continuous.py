"""Continuous-time controlled S-SLIP: the knee-stiffness law inside the ODE (h → 0 limit).

The sampled-data loop (the master over the StiffnessController, KneeActuator and SslipPlant
components) holds u over each communication step h. Here u is recomputed at every evaluation
of the right-hand side instead, so this run is the limit h → 0 of that loop:

    q̇ = v,   m v̇ = −m g ŷ + Σ_i ζ_i w_i(q),   ζ_i = clip(ζ0 + u_i(q, v)),   w_i = −∂φ_i/∂q

(Sec. III, eqs. 12–19; ``controller.stiffness_law``). Each smooth piece is integrated by
``scipy.integrate.solve_ivp`` (DOP853) and ends at a terminal event:

* the plant's events, with the plant's own transitions (``plant.sslip_kernel.apply_transition``
  applied to an ``SslipSimulator``'s hybrid state, which also serves for the outputs):
  touch-down (y falls through y_td = L0 sin α0, or the top of the arc below y_td, as the plant), lift-off
  (trailing leg reaches L0, relabel, α0 latched from the controller's ``next_alpha0``),
  VLO (x passes c1), and the failures flight / leading leg leaves / fall / backwards;
* the controller's switching surfaces x − c1 = ±ε in single support, where u jumps between
  the height law (17) and the velocity law (18). Between them the regime is *fixed by the
  hybrid mode* (not re-decided from the state), so a piece that starts on the surface is
  integrated with the law of the side it is entering. This is done by giving the law
  ε = 1e300 (always height) or ε = 0 (never height, the surface x = c1 is not reached in a
  velocity piece).

Footfalls are committed exactly as in the sampled loop: ``controller.update`` on the real
controller at t = 0 and at each event instant (the footfall counter and reference blend only
change at touch-down); inside a piece the reference and the feet are constant and the law is
evaluated directly (``stiffness_control`` on ``controller.reference().evaluate(x − c_last)``).

Output rows: t = 0, the grid k·output_step (dense output of DOP853) and one row at every
event with the values right after it (as the master records them). Events are logged as
``EventRecord(time, "plant", "ev_touchdown" | "ev_liftoff" | "ev_vlo", direction, 0, 0)``,
a ``("plant", "phase", 0)`` record at every discrete phase change (touch-down, lift-off,
failure) and ``("controller", "ev_eps", ±1)`` at the ε surfaces. Unlike the sampled loop the
ε indicator's jump at touch-down/lift-off (it reads +1 outside single support) is not an event
here; only real crossings of |x − c1| = ε are.
"""
from __future__ import annotations

import copy
import math
from dataclasses import replace
from typing import Optional

import numpy as np
from scipy.integrate import solve_ivp

from controller.gait_controller import StiffnessController, eps_indicator
from controller.stiffness_law import REGIME_OFF, LawOutput, stiffness_control
from plant import sslip_kernel as k
from plant.codes import LEFT, PHASE_DS, PHASE_SS
from controller.components import StiffnessControllerComponent
from plant.params import SslipParams, check_positive
from plant.components import SslipPlantComponent
from plant.sslip import SslipSimulator

from .results import CosimResult, EventRecord, build_data

# the FMI type of every column, as the components declare it (plant.*, controller.*)
_DECLARED_TYPES = {f"{prefix}.{v.name}": v.type
                   for prefix, component in (("plant", SslipPlantComponent),
                                             ("controller", StiffnessControllerComponent))
                   for v in component.variables}

# single-support sub-modes of the controlled loop, by position relative to the ε band
BEFORE, HEIGHT, AFTER = "before", "height", "after"
CONTROLLER_COLUMNS = ("u_left", "u_right", "zeta_cmd_left", "zeta_cmd_right", "alpha0_next",
                      "h1", "h2", "ev_eps", "blend_weight", "regime", "segment")
PLANT_EVENT_NAMES = {k.EV_TOUCHDOWN: ("ev_touchdown", -1), k.EV_LIFTOFF: ("ev_liftoff", 1),
                     k.EV_VLO: ("ev_vlo", 1)}
_EPS_EVENT = -1    # pseudo code of a switching-surface crossing


class _Loop:
    """Hybrid state (an SslipSimulator's ``hs``), the controller and the law per mode."""

    def __init__(self, sim: SslipSimulator, controller: Optional[StiffnessController],
                 zeta_bounds):
        self.sim, self.controller = sim, controller
        self.P = sim.P
        self.p = sim.params
        self.lo, self.hi = zeta_bounds
        self.active = controller is not None and controller.enabled
        self.ss_mode = HEIGHT
        self.n_rhs = self.n_clip = 0
        if controller is not None:
            law = controller.law
            self.law_of = {BEFORE: replace(law, eps=0.0), AFTER: replace(law, eps=0.0),
                           HEIGHT: replace(law, eps=1e300)}
            self.eps = law.eps

    # --- state ------------------------------------------------------------------------
    @property
    def phase(self) -> int:
        return self.sim.phase

    def feet(self) -> list[float]:
        return [c for _, c in self.sim.loaded_feet()]

    def grounds(self) -> tuple[float, float]:
        """Ground heights under the feet of leg 1 and leg 2 (NaN in SS)."""
        return self.sim.ground(0), self.sim.ground(1)

    def set_state(self, t, s):
        self.sim.hs[k.H_T] = t
        self.sim.hs[k.H_X:k.H_VY + 1] = s

    def commit_controller(self):
        """controller.update at the current state: commits a new footfall (as the sampled
        loop does at its first communication point after it)."""
        if self.controller is not None and self.sim.running:
            sim = self.sim
            self.controller.update(sim.x, sim.y, sim.vx, sim.vy, sim.phase, sim.stance_leg,
                                   self.feet(), self.grounds())
        self._ref = self.controller.reference() if self.active and self.sim.running else None

    def choose_ss_mode(self):
        if self.controller is None:
            self.ss_mode = HEIGHT
            return
        d = self.sim.x - float(self.sim.hs[k.H_C1])
        self.ss_mode = BEFORE if d < -self.eps else (AFTER if d > self.eps else HEIGHT)

    # --- control inside the ODE -----------------------------------------------------------
    def law_output(self, x, y, vx, vy, feet) -> LawOutput:
        law = self.law_of[self.ss_mode] if len(feet) == 1 else self.controller.law
        ref_values = self._ref.evaluate(x - feet[-1])
        return stiffness_control((x, y, vx, vy), feet, ref_values, law, self.grounds())

    def role_zetas(self, x, y, vx, vy, feet):
        """(ζ of leg 1, ζ of leg 2) applied at this state."""
        if not self.active:
            return self.p.zeta0, self.p.zeta0
        out = self.law_output(x, y, vx, vy, feet)
        z0 = self.p.zeta0
        z1 = min(self.hi, max(self.lo, z0 + out.u1))
        z2 = min(self.hi, max(self.lo, z0 + out.u2)) if len(feet) == 2 else z0
        self.n_rhs += 1
        if out.u1 in (self.controller.law.u_min, self.controller.law.u_max) or (
                len(feet) == 2 and out.u2 in (self.controller.law.u_min,
                                              self.controller.law.u_max)):
            self.n_clip += 1
        return z1, z2

    def rhs_factory(self):
        P, m, g = self.P, self.p.m, self.p.g
        feet = self.feet()
        g1, g2 = self.grounds()
        leg_force = k.leg_force

        def rhs(_t, s):
            x, y, vx, vy = s.tolist()
            z1, z2 = self.role_zetas(x, y, vx, vy, feet)
            fx, fy = leg_force(x, y - g1, feet[0], z1, P)
            if len(feet) == 2:
                fx2, fy2 = leg_force(x, y - g2, feet[1], z2, P)
                fx += fx2
                fy += fy2
            return np.array((vx, vy, fx / m, fy / m - g))
        return rhs

    # --- events of the current piece ------------------------------------------------------
    def events(self):
        """[(function, direction, code, payload)] armed for the next piece."""
        P, sim = self.P, self.sim
        lam1, lam2, L0, bfall = P[k.P_LAM1], P[k.P_LAM2], P[k.P_L0], P[k.P_BETA_FALL]
        feet = self.feet()
        c1 = feet[0]
        g1, g2 = self.grounds()
        geo = k.leg_geometry
        evs = []
        if self.phase == PHASE_SS:
            y_td = sim.y_td
            evs.append((lambda t, s: s[1] - y_td, -1, k.EV_TOUCHDOWN, None))
            if sim.y <= y_td:   # the plant's apex rule: touch down at the top of the arc
                evs.append((lambda t, s: s[3], -1, k.EV_APEX, None))
            # VLO once per stance, armed only from strictly behind the foot (as the plant)
            if sim.hs[k.H_VLO_SEEN] == 0.0 and sim.x - c1 < 0.0:
                evs.append((lambda t, s: s[0] - c1, 1, k.EV_VLO, None))
            evs.append((lambda t, s: geo(s[0], s[1] - g1, c1, lam1, lam2)[0] - L0, 1,
                        k.EV_FLIGHT, None))
            evs.append((lambda t, s: geo(s[0], s[1] - g1, c1, lam1, lam2)[1] - bfall, -1,
                        k.EV_FALL, None))
            evs.append((lambda t, s: s[2], -1, k.EV_BACKWARDS, None))
            if self.active:
                eps = self.eps
                if self.ss_mode == BEFORE:
                    evs.append((lambda t, s: s[0] - c1 + eps, 1, _EPS_EVENT, HEIGHT))
                elif self.ss_mode == HEIGHT:
                    evs.append((lambda t, s: s[0] - c1 - eps, 1, _EPS_EVENT, AFTER))
                    evs.append((lambda t, s: s[0] - c1 + eps, -1, _EPS_EVENT, BEFORE))
                else:
                    evs.append((lambda t, s: s[0] - c1 - eps, -1, _EPS_EVENT, HEIGHT))
        else:
            c2 = feet[1]
            evs.append((lambda t, s: geo(s[0], s[1] - g1, c1, lam1, lam2)[0] - L0, 1,
                        k.EV_LIFTOFF, None))
            evs.append((lambda t, s: geo(s[0], s[1] - g2, c2, lam1, lam2)[0] - L0, 1,
                        k.EV_LEADING_LEAVES, None))
            evs.append((lambda t, s: geo(s[0], s[1] - g1, c1, lam1, lam2)[1] - bfall, -1,
                        k.EV_FALL, None))
            evs.append((lambda t, s: geo(s[0], s[1] - g2, c2, lam1, lam2)[1] - bfall, -1,
                        k.EV_FALL, None))
            evs.append((lambda t, s: s[2], -1, k.EV_BACKWARDS, None))
        fns = []
        for fn, direction, _, _ in evs:
            fn.terminal, fn.direction = True, direction
            fns.append(fn)
        return fns, evs

    # --- outputs ----------------------------------------------------------------------
    def point(self, t, s) -> dict:
        """Plant outputs (SslipSimulator.outputs with the applied stiffness) and the
        controller's, at state s of the current mode."""
        self.set_state(t, s)
        sim = self.sim
        feet = self.feet()
        control = None
        if self.controller is not None and sim.running:
            x, y, vx, vy = (float(v) for v in s)
            z1, z2 = self.role_zetas(x, y, vx, vy, feet)
            if len(feet) == 1:
                z2 = self.p.zeta0
            zl, zr = (z1, z2) if sim.stance_leg == LEFT else (z2, z1)
            sim.set_knee_stiffness(zl, zr)
            ctrl = self.controller
            if self.active:
                out = self.law_output(x, y, vx, vy, feet)
                u_roles, regime, h1, h2 = (out.u1, out.u2), out.regime, out.h1, out.h2
            else:
                ref_values = ctrl.reference().evaluate(x - feet[-1])
                u_roles, regime = (0.0, 0.0), REGIME_OFF
                h1 = y - self.grounds()[len(feet) - 1] - ref_values[0]
                h2 = vx - ref_values[3]
            u = [0.0, 0.0]
            u[sim.stance_leg], u[1 - sim.stance_leg] = u_roles
            z0 = ctrl.law.zeta0
            control = (u[0], u[1], z0 + u[0], z0 + u[1], ctrl.next_alpha0(), h1, h2,
                       eps_indicator(sim.phase, x, feet[0], ctrl.law.eps), ctrl.weight(),
                       int(regime), int(ctrl.segment))
        elif self.controller is not None:
            ctrl = self.controller
            z0 = ctrl.law.zeta0
            control = (0.0, 0.0, z0, z0, ctrl.next_alpha0(), 0.0, 0.0, 1.0, 1.0 * ctrl.weight(),
                       REGIME_OFF, int(ctrl.segment))
        values = {f"plant.{name}": v for name, v in sim.outputs().items()}
        if control is not None:
            values.update({f"controller.{c}": v for c, v in zip(CONTROLLER_COLUMNS, control)})
        return values


def run_continuous(params: SslipParams, y0: float, vx0: float, vy0: float, alpha0: float,
                   controller: Optional[StiffnessController], stop_time: float,
                   rtol: float = 1e-10, atol: float = 1e-12, output_step: float = 1e-3,
                   zeta_bounds: tuple[float, float] | None = None, x0: float = 0.0,
                   stance_leg: int = LEFT, max_pieces: int = 100000,
                   ground: float = 0.0) -> CosimResult:
    """The controlled S-SLIP in continuous time from single support at (x0, y0, vx0, vy0)
    with the stance foot under the hip (on ground at 0; the first touch-down lands on
    ``ground``); ``controller=None`` (or ``enabled=False``) is the passive plant with ζ = ζ0.

    ``controller`` is deep-copied (the caller's object is not advanced). ``zeta_bounds``
    clip ζ0 + u like the ideal actuator, default (law.lower, law.upper). Columns named as
    the master's: ``plant.*`` (every SslipSimulator output, with the stiffness applied at
    that instant) and ``controller.*``; ``result.logs["continuous"]`` holds counters.
    """
    stop_time = check_positive("stop_time", stop_time)
    output_step = check_positive("output_step", output_step)
    sim = SslipSimulator(params, y0, vx0, vy0, alpha0, x0=x0, stance_leg=stance_leg,
                         rtol=rtol, atol=atol)
    if controller is not None and controller.phase_origin != "footfall":
        raise ValueError(f"the continuous-time loop runs the phase from the last footfall; "
                         f"the controller's phase_origin is {controller.phase_origin!r}")
    if sim.set_ground(ground):
        raise ValueError(f"the start is at or below the touch-down height on ground "
                         f"{ground:.6g} m (y0 = {y0:.6g} m): it would touch down at once")
    controller = copy.deepcopy(controller)
    if zeta_bounds is None:
        zeta_bounds = (controller.law.lower, controller.law.upper) if controller else (0.0, math.inf)
    loop = _Loop(sim, controller, zeta_bounds)
    loop.commit_controller()
    loop.choose_ss_mode()
    if loop.controller is not None:
        sim.set_alpha0_next(loop.controller.next_alpha0())

    t = 0.0
    s = np.array(sim.state_tuple())
    first = loop.point(t, s)
    columns = list(first)
    rows = [(t, *first.values())]
    log: list[EventRecord] = []
    n_grid = max(1, math.ceil(stop_time / output_step - 1e-9))
    grid = [stop_time if i == n_grid else i * output_step for i in range(1, n_grid + 1)]
    gi = 0
    stop_reason, message, pieces, nfev = "stop_time", None, 0, 0

    def record(time, state):
        values = loop.point(time, state)
        rows.append((time, *(values[c] for c in columns)))

    while t < stop_time and sim.running:
        pieces += 1
        if pieces > max_pieces:
            stop_reason, message = "error", f"more than {max_pieces} smooth pieces"
            break
        fns, evs = loop.events()
        sol = solve_ivp(loop.rhs_factory(), (t, stop_time), s, method="DOP853", rtol=rtol,
                        atol=atol, events=fns, dense_output=True)
        nfev += sol.nfev
        if sol.status == -1:
            stop_reason, message = "error", f"solve_ivp: {sol.message}"
            break
        hit = None
        if sol.status == 1:
            hit = min((te[0], i) for i, te in enumerate(sol.t_events) if len(te))
        t_end = hit[0] if hit else stop_time
        while gi < len(grid) and grid[gi] < t_end:
            if grid[gi] > t:
                record(grid[gi], sol.sol(grid[gi]))
            gi += 1
        if hit is None:
            t, s = stop_time, sol.y[:, -1]
            record(t, s)
            gi = len(grid)
            break
        t, i = hit
        s = np.array(sol.y_events[i][0], dtype=float)
        _, direction, code, payload = evs[i]
        loop.set_state(t, s)
        if code == k.EV_APEX:
            code = k.EV_TOUCHDOWN if s[1] <= sim.y_td else k.EV_NONE
        if code == _EPS_EVENT:
            loop.ss_mode = payload
            log.append(EventRecord(t, "controller", "ev_eps", 1 if direction > 0 else -1, 0, 0))
        else:
            if code == k.EV_LIFTOFF and loop.controller is not None:
                sim.set_alpha0_next(loop.controller.next_alpha0())
            phase_before = sim.phase
            k.apply_transition(sim.hs, sim.P, code)
            if code == k.EV_LIFTOFF and sim.phase == PHASE_DS:
                log.append(EventRecord(t, "plant", "ev_touchdown", -1, 0, 0))
            s = np.array(sim.state_tuple())
            if code in PLANT_EVENT_NAMES:
                name, d = PLANT_EVENT_NAMES[code]
                log.append(EventRecord(t, "plant", name, d, 0, 0))
            if sim.phase != phase_before:
                log.append(EventRecord(t, "plant", "phase", 0, 0, 0))
            loop.commit_controller()
            if code == k.EV_LIFTOFF:
                loop.choose_ss_mode()
        if grid and gi < len(grid) and grid[gi] == t:
            gi += 1
        record(t, s)
        if not sim.running:
            stop_reason = "terminated"
    types = [_DECLARED_TYPES[c] for c in columns]
    failed = stop_reason != "stop_time"
    info = [f"pieces={pieces}", f"nfev={nfev}", f"rhs_control_evals={loop.n_rhs}",
            f"rhs_clipped={loop.n_clip}", f"outcome={sim.outcome}"]
    return CosimResult(build_data(columns, types, rows), log, stop_reason=stop_reason,
                       failed_instance="plant" if failed else None,
                       failure_time=t if failed else None, failure_message=message,
                       logs={"continuous": info})
