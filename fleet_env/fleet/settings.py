"""The fleet-management block of a configuration, docs/fleet_management.md §F.3 (issue 12).

Its defaults mean today's behaviour: the thesis's polygon (SPEC §3.4), every follower live
from start to end, and a perfect, instantaneous view of the leader.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from fleet_env.fleet.assignment import ASSIGNMENTS
from fleet_env.fleet.shapes import FORMATIONS, SLOT_SHAPES, check_slot_array, slot_pairs
from fleet_env.validation import (FieldTypeError, check_choice, check_count, check_number,
                                  check_positive, fail)

__all__ = ["FleetManagement"]


def _formation(name: str, value: Any) -> str | tuple[tuple[float, float], ...]:
    """A formation name of FORMATIONS, or a slot array stored as a tuple of (x, y) [m]."""
    if isinstance(value, str):
        return str(check_choice(name, value, FORMATIONS))
    return tuple((float(x), float(y)) for x, y in slot_pairs(name, value))


def _pairs(name: str, value: Any) -> list[tuple[Any, Any]]:
    """A tuple (or list) of 2-entry tuples (or lists)."""
    if not isinstance(value, (tuple, list)) or not all(
            isinstance(entry, (tuple, list)) and len(entry) == 2 for entry in value):
        fail(name, "must be a tuple of (time [s], value) pairs", value, error=FieldTypeError)
    return [tuple(entry) for entry in value]


def _events(name: str, value: Any) -> tuple[tuple[float, int], ...]:
    """``((t [s], follower_index), ...)``: t > 0, index an integer >= 0, each follower once."""
    events = tuple((check_positive(f"{name}[{i}] time", t), check_count(f"{name}[{i}] follower", j))
                   for i, (t, j) in enumerate(_pairs(name, value)))
    followers = [j for _, j in events]
    for i, j in enumerate(followers):
        if j in followers[:i]:
            fail(f"{name}[{i}]", f"follower {j} appears twice (each follower "
                 f"{'fails' if name == 'failures' else 'arrives'} at most once)", value)
    return events


@dataclass(frozen=True, kw_only=True)
class FleetManagement:
    """Formations, slot assignment, fleet events and the leader's broadcast, §F.3.

    Lists (from JSON or a command line) are accepted where tuples are expected and stored as
    tuples; numbers may be Python or numpy scalars (not bools). Invalid values raise
    ``ValueError`` naming the field. What depends on the fleet and the episode (follower
    indices, event times, the shape of a slot array) is checked by :meth:`check_against`.

    Attributes
    ----------
    formation : a name of :data:`~fleet_env.fleet.FORMATIONS` (``"polygon"``: the thesis's
        potential-held n-gon, SPEC §3.4; the slot shapes of
        :func:`~fleet_env.fleet.slot_offsets`), or an (n, 2) array of slot offsets in the
        leader's body frame [m], stored as a tuple of (x, y) tuples
    slot_assignment : how live followers take slots, one of
        :data:`~fleet_env.fleet.ASSIGNMENTS` (:func:`~fleet_env.fleet.assign_slots`)
    formation_schedule : ``((t [s], formation), ...)``: from time t on the target is that
        formation; times > 0 and strictly increasing
    failures : ``((t [s], follower_index), ...)``: that follower fails at t; each follower at
        most once, t > 0
    arrivals : ``((t [s], follower_index), ...)``: that follower is absent until t; each
        follower at most once, t > 0, and a follower that also fails fails after it arrives
    failure_rate : random failures per live robot-second, >= 0 [1/s] (0: none)
    broadcast_delay : age of the leader's messages when they arrive, >= 0 [s]
    broadcast_dropout : probability that a message is lost, 0 <= p < 1
    broadcast_period : time between the leader's messages, > 0 [s]; None: one every env step
    neighbor_noise : standard deviation of the noise on sensed neighbour offsets, >= 0 [m]
    """

    formation: str | tuple = "polygon"
    slot_assignment: str = "hungarian"
    formation_schedule: tuple = ()
    failures: tuple = ()
    arrivals: tuple = ()
    failure_rate: float = 0.0
    broadcast_delay: float = 0.0
    broadcast_dropout: float = 0.0
    broadcast_period: float | None = None
    neighbor_noise: float = 0.0

    def __post_init__(self) -> None:
        def store(name: str, value: Any) -> None:   # canonical value into the frozen field
            object.__setattr__(self, name, value)

        store("formation", _formation("formation", self.formation))
        check_choice("slot_assignment", self.slot_assignment, ASSIGNMENTS)
        schedule = tuple(
            (check_positive(f"formation_schedule[{i}] time", t),
             _formation(f"formation_schedule[{i}]", shape))
            for i, (t, shape) in enumerate(_pairs("formation_schedule", self.formation_schedule)))
        for i in range(1, len(schedule)):
            if schedule[i][0] <= schedule[i - 1][0]:
                fail(f"formation_schedule[{i}] time", "times must be strictly increasing",
                     self.formation_schedule)
        store("formation_schedule", schedule)
        store("failures", _events("failures", self.failures))
        store("arrivals", _events("arrivals", self.arrivals))
        arrives = {j: t for t, j in self.arrivals}
        for i, (t, j) in enumerate(self.failures):
            if j in arrives and t <= arrives[j]:
                fail(f"failures[{i}]", f"follower {j} must fail after it arrives at "
                     f"t = {arrives[j]:g} s", (t, j))
        for name in ("failure_rate", "broadcast_delay", "neighbor_noise"):
            store(name, check_positive(name, getattr(self, name), allow_zero=True))
        dropout = check_number("broadcast_dropout", self.broadcast_dropout)
        if not 0.0 <= dropout < 1.0:
            fail("broadcast_dropout", "must lie in [0, 1) (at 1 no message ever arrives)",
                 self.broadcast_dropout)
        store("broadcast_dropout", dropout)
        if self.broadcast_period is not None:
            store("broadcast_period", check_positive("broadcast_period", self.broadcast_period))

    # --- checks that need the fleet and the episode ----------------------------------------

    def check_against(self, n_followers: int, duration: float, control_dt: float,
                      collision_distance: float) -> None:
        """Check the fields that depend on the fleet and the episode, §F.3.

        Raises ``ValueError`` naming the field for: an event time (schedule, failure,
        arrival) outside ``(0, duration]`` [s]; a follower index outside ``[0, n_followers)``;
        a slot array (``formation`` or inside ``formation_schedule``) not shaped
        ``(n_followers, 2)``, or with slots closer than ``collision_distance`` [m] to each
        other or to the leader (:func:`~fleet_env.fleet.check_slot_array`); a
        ``broadcast_delay`` longer than the episode.
        """
        n = check_count("n_followers", n_followers, 1)
        duration = check_positive("duration", duration)
        check_positive("control_dt", control_dt)
        if not isinstance(self.formation, str):
            check_slot_array("formation", self.formation, n, collision_distance)
        for i, (t, shape) in enumerate(self.formation_schedule):
            if t > duration:
                fail(f"formation_schedule[{i}] time",
                     f"must lie in (0, duration = {duration:g} s]", t)
            if not isinstance(shape, str):
                check_slot_array(f"formation_schedule[{i}]", shape, n, collision_distance)
        for name in ("failures", "arrivals"):
            for i, (t, j) in enumerate(getattr(self, name)):
                if t > duration:
                    fail(f"{name}[{i}] time", f"must lie in (0, duration = {duration:g} s]", t)
                if j >= n:
                    fail(f"{name}[{i}] follower",
                         f"must be a follower index in [0, n_followers = {n})", j)
        if self.broadcast_delay > duration:
            fail("broadcast_delay", f"must not exceed the episode's duration = {duration:g} s",
                 self.broadcast_delay)

    # --- derived -------------------------------------------------------------------------

    @property
    def uses_slots(self) -> bool:
        """Whether any formation (initial or scheduled) is a slot shape or a slot array."""
        return any(not isinstance(shape, str) or shape in SLOT_SHAPES
                   for shape in (self.formation,) + tuple(s for _, s in self.formation_schedule))

    @property
    def has_events(self) -> bool:
        """Whether the episode has switches, failures or arrivals (scheduled or random)."""
        return bool(self.formation_schedule or self.failures or self.arrivals
                    or self.failure_rate > 0.0)

    @property
    def perfect_link(self) -> bool:
        """Whether the broadcast is today's: no delay, no dropout, a message every env step."""
        return (self.broadcast_delay == 0.0 and self.broadcast_dropout == 0.0
                and self.broadcast_period is None)

    @property
    def is_default(self) -> bool:
        """Whether every field has its default (today's behaviour)."""
        return self == FleetManagement()

    def delay_steps(self, control_dt: float) -> int:
        """``broadcast_delay`` in env steps, ``round(delay / control_dt)``."""
        return round(self.broadcast_delay / check_positive("control_dt", control_dt))

    def period_steps(self, control_dt: float) -> int:
        """``broadcast_period`` in env steps, ``max(1, round(period / control_dt))``; 1 for
        None (a message every step)."""
        control_dt = check_positive("control_dt", control_dt)
        if self.broadcast_period is None:
            return 1
        return max(1, round(self.broadcast_period / control_dt))
