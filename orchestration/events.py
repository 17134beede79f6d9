"""Event detection and location of the master.

A declared indicator fires on a sign change in its direction (a discrete output on any
change), and the earliest crossing in a step is bracketed: first at the event times the
instances located themselves (hints), then by Illinois iteration, with bisection as the
fallback.
"""
from __future__ import annotations

import math

from plant.component import POSITIVE

from .results import EventRecord

#: valid event time tolerance (s)
EVENT_TOL_RANGE = POSITIVE


class Watch:
    """A declared event (an ``EventSpec``): which variable of which instance, how it fires."""

    def __init__(self, spec):
        self.name, self.variable = spec.instance, spec.variable
        self.discrete = spec.kind == "discrete"
        self.direction = spec.direction

    def fired(self, before, after) -> bool:
        """Discrete: any change. Real: a sign change in the declared direction;
        a value starting at exactly 0 never counts."""
        if self.discrete:
            return before != after
        falling = before > 0.0 and after <= 0.0
        rising = before < 0.0 and after >= 0.0
        return falling if self.direction < 0 else rising if self.direction > 0 else falling or rising

    def crossing_estimate(self, a, b, left, right) -> float:
        """Linear estimate of the crossing time in [a, b] (b for discrete events)."""
        if self.discrete or left == right:
            return b
        return a + (b - a) * left / (left - right)

    def record(self, time, before, after, iterations, rollbacks) -> EventRecord:
        direction = 0 if self.discrete else (1 if after > before else -1)
        return EventRecord(time, self.name, self.variable, direction, iterations, rollbacks)


class Bracket:
    """[a, b] around the earliest event of a step that began at t_start.

    Invariant: no watch fired between t_start and a; some fired between t_start
    and b. The first trial points straddle the earliest hint h (an event time an
    instance reports having located inside the step) at h -/+ tol/4, which closes the
    bracket in two trials when the hint is right. Then trial points come from Illinois
    (regula falsi that halves the stale end's value when the same end is kept twice) on
    the earliest Real indicator, from bisection for discrete outputs, and from bisection
    when three Illinois steps fail to halve the bracket. Regula falsi converges from one
    side; once its last move there was below tol/2, the next trial closes the bracket at
    tol/2 beyond that end. After two misses (a closing trial that did not close, or three
    steps that did not halve: a multiple root, a kink), bisection only.
    """

    def __init__(self, a, b, before, after, watches, tol, hints=()):
        self.a, self.b, self.before, self.watches, self.tol = a, b, before, watches, tol
        self.left, self.right = before, after
        self._width_mark, self._streak, self._bisect_next = b - a, 0, False
        self._last_side = None
        self._last_move = math.inf
        self._closing = False
        self._misses = 0
        self._choose_target()
        inside = sorted(h for h in hints if math.isfinite(h) and a < h <= b)
        self._hint_trials = ([t for t in (inside[0] - 0.25 * tol, inside[0] + 0.25 * tol)
                              if a < t < b] if inside else [])

    @property
    def converged(self) -> bool:
        return self.b - self.a < self.tol

    def fired_at(self, values) -> list[int]:
        return [i for i, w in enumerate(self.watches) if w.fired(self.before[i], values[i])]

    def _choose_target(self) -> None:
        candidates = [i for i in self.fired_at(self.right) if not self.watches[i].discrete]
        self.target = min(candidates, default=None, key=lambda i: self.watches[i].crossing_estimate(
            self.a, self.b, self.left[i], self.right[i]))
        if self.target is not None:
            self._fa, self._fb = self.left[self.target], self.right[self.target]
        self._last_side = None

    def next_trial(self) -> float:
        if self._hint_trials:
            return self._hint_trials[0]
        a, b = self.a, self.b
        if self.target is None or self._bisect_next or self._fa == self._fb:
            return 0.5 * (a + b)
        trial = b - self._fb * (b - a) / (self._fb - self._fa)
        margin = min(0.5 * self.tol, 0.25 * (b - a))
        self._closing = self._last_move < 0.5 * self.tol
        if self._closing:           # converged on one side: close the bracket
            trial = a + margin if self._last_side == "a" else b - margin
        return min(max(trial, a + margin), b - margin)

    def update(self, trial: float, values) -> bool:
        """Shrink the bracket with the values at ``trial``; True if trial became b."""
        was_bisection = self.target is None or self._bisect_next
        fired = bool(self.fired_at(values))
        hint_trial = bool(self._hint_trials) and trial == self._hint_trials[0]
        closing_missed = self._closing and not was_bisection and (
            fired == (self._last_side == "b"))
        if hint_trial:
            self._hint_trials = [] if fired else self._hint_trials[1:]
            was_bisection = True
        if fired:
            self._last_move = self.b - trial
            self.b, self.right = trial, values
        else:
            self._last_move = trial - self.a
            self.a, self.left = trial, values
        if self.target is not None and fired and not self.watches[self.target].fired(
                self.before[self.target], values[self.target]):
            self._choose_target()
        elif self.target is not None:
            self._illinois_update("b" if fired else "a", values[self.target])
            if hint_trial:
                self._last_side = None
        self._update_fallback(was_bisection)
        if closing_missed:          # the root is not where regula falsi crept: bisect, and
            self._misses += 1       # for good once that happened twice (a multiple root)
            self._bisect_next = True
        if self._misses >= 2:
            self._bisect_next = True
        self._closing = False
        return fired

    def _illinois_update(self, side: str, value: float) -> None:
        if side == "b":
            self._fb = value
            if self._last_side == "b":
                self._fa *= 0.5
        else:
            self._fa = value
            if self._last_side == "a":
                self._fb *= 0.5
        self._last_side = side

    def _update_fallback(self, was_bisection: bool) -> None:
        width = self.b - self.a
        if was_bisection:
            self._width_mark, self._streak, self._bisect_next = width, 0, False
            return
        self._streak += 1
        if self._streak == 3:
            self._bisect_next = width > 0.5 * self._width_mark
            self._misses += self._bisect_next
            self._width_mark, self._streak = width, 0

    def events(self, iterations: int, rollbacks: int) -> list[EventRecord]:
        """Records of every watch fired in the final bracket, earliest first."""
        fired = sorted(self.fired_at(self.right), key=lambda i: self.watches[i].crossing_estimate(
            self.a, self.b, self.left[i], self.right[i]))
        return [self.watches[i].record(self.b, self.before[i], self.right[i], iterations, rollbacks)
                for i in fired]
