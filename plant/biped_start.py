"""The biped's start state: left stance at vertical leg orientation (VLO), pushed forward.

The left virtual leg stands vertical under the hip with its knee at the static angle of one
leg carrying the robot (less the swing leg's hanging parts), the foot sunk into the ground by
the Hunt–Crossley static deflection, the hip moving forward at ``Start.vx0``. The right (swing)
leg's posture is the caller's: the experiments place it on the controller's own trajectory as
if it had lifted off at ``Start.alpha_lo`` with ``Start.theta_lo`` (docs/biped_walk.md,
"Initial condition"), so that the first samples command no jump. Physics only: the swing
posture comes in as numbers.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import biped_model as bm
from .biped_model import BipedParams, leg_length
from .codes import LEFT, RIGHT


@dataclass(frozen=True)
class Start:
    """Left-stance VLO start: the hip at ``x0`` above the left foot moving forward at ``vx0``;
    the right (swing) leg as if it had lifted off at stance angle ``alpha_lo`` with
    swing-minus-stance hip angle ``theta_lo``."""

    vx0: float
    alpha_lo: float = math.radians(76.0)
    theta_lo: float = math.radians(-28.3)
    x0: float = 0.0


# The push of the experiments: the robot falls forward from VLO, so the first full step
# averages 0.70 m/s, as Fig. 11 starts (docs/biped_walk.md).
PASSIVE_START = Start(vx0=0.6)


def thigh_offset(beta: float, lam1: float, lam2: float) -> float:
    """γ(β): the angle at the hip between the upper leg and the virtual leg (knee in front),
    from the triangle hip–knee–foot with sides λ1, λ2 and L(β) (eq. 1)."""
    L = leg_length(beta, lam1, lam2)
    return math.acos(max(-1.0, min(1.0, (lam1 ** 2 + L ** 2 - lam2 ** 2) / (2 * lam1 * L))))


def stance_knee_static(params: BipedParams, load: float) -> float:
    """Knee angle of a vertical leg carrying ``load`` (N) with the spring ζ0 at β0:
    ζ0 (β0 − β) = F λ1 λ2 sin β / L(β)."""
    beta = params.beta0
    for _ in range(50):
        L = leg_length(beta, params.lam1, params.lam2)
        beta = params.beta0 - load * params.lam1 * params.lam2 * math.sin(beta) / (L * params.zeta0)
    return beta


@dataclass(frozen=True)
class VloStance:
    """The stance leg of the start: knee angle, virtual-leg length and hip height."""

    beta: float
    length: float
    y: float

    def alpha_rate(self, vx: float) -> float:
        """dα/dt of the stance leg as the hip passes over its foot at speed ``vx``: vx / y."""
        return vx / self.y


def vlo_stance(params: BipedParams) -> VloStance:
    """The left leg at VLO carrying the robot less the swing leg's shank and the rod part of
    its thigh, its foot sunk by (F/k)^(1/n) (Hunt–Crossley, plant/contact.py)."""
    load = (params.m_total - params.m_upper_right * (1 - params.upper_hip_fraction)
            - params.m_lower) * params.g
    beta = stance_knee_static(params, load)
    length = leg_length(beta, params.lam1, params.lam2)
    contact = params.contact
    return VloStance(beta, length, length - (load / contact.k) ** (1.0 / contact.n))


def vlo_state(params: BipedParams, stance: VloStance, start: Start, swing) -> np.ndarray:
    """The state (q, q̇, z) of the start: the left leg vertical (``stance``), the hip at
    (``start.x0``, ``stance.y``) moving at ``start.vx0``, the right leg at ``swing`` = (hip
    angle swing minus stance, its rate, knee angle, its rate)."""
    hip, dhip, knee, dknee = swing
    vx = start.vx0
    s = np.zeros(bm.NS)
    s[bm.IX], s[bm.IY] = start.x0, stance.y
    s[bm.ITH + LEFT] = thigh_offset(stance.beta, params.lam1, params.lam2)
    s[bm.ITH + RIGHT] = s[bm.ITH + LEFT] + hip
    s[bm.IBE + LEFT], s[bm.IBE + RIGHT] = stance.beta, knee
    q = bm.NQ
    s[q + bm.IX] = vx
    s[q + bm.ITH + LEFT] = -vx / stance.length
    s[q + bm.ITH + RIGHT] = -vx / stance.length + dhip
    s[q + bm.IBE + RIGHT] = dknee
    return s
