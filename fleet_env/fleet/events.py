"""The event timeline of one episode, docs/fleet_management.md §F.4 (issue 12).

A :class:`~fleet_env.fleet.FleetManagement` names times [s]; an episode runs in env steps of
``control_dt``. :func:`episode_events` turns the schedule, the failures, the arrivals and
the random failures into one sorted tuple of :class:`Event` in env steps, and
:func:`initial_status` gives each follower's status at reset.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fleet_env.fleet.settings import FleetManagement
from fleet_env.validation import check_count, check_instance, check_positive, fail

__all__ = ["ABSENT", "ARRIVE", "Event", "FAIL", "FAILED", "LIVE", "SWITCH", "episode_events",
           "initial_status"]

#: Event kinds: a formation switch, a follower's failure, a follower's arrival.
SWITCH, FAIL, ARRIVE = 0, 1, 2
#: Follower status: not yet arrived, driving in the formation, failed (an obstacle at rest).
ABSENT, LIVE, FAILED = 0, 1, 2

# order of the kinds at the same step: arrivals, then failures, then switches, so that a
# switch's assignment (and a failure's re-assignment) sees the fleet of that step
_KIND_ORDER = {ARRIVE: 0, FAIL: 1, SWITCH: 2}


@dataclass(frozen=True)
class Event:
    """One fleet event: at env step ``step`` (>= 1), ``kind`` happens.

    Attributes
    ----------
    step : the env step at which the event takes effect, ``max(1, round(t / control_dt))``
    kind : :data:`SWITCH`, :data:`FAIL` or :data:`ARRIVE`
    follower : the follower's index for FAIL and ARRIVE, -1 for SWITCH
    formation : the new formation for SWITCH (a name or a tuple of (x, y) slots [m]), else None
    """

    step: int
    kind: int
    follower: int = -1
    formation: str | tuple | None = None


def _step(t: float, control_dt: float) -> int:
    """The env step of time t [s]: ``round(t / control_dt)`` (half to even), at least 1."""
    return max(1, round(t / control_dt))


def episode_events(settings: FleetManagement, n_followers: int, n_steps: int,
                   control_dt: float, rng: np.random.Generator | None) -> tuple[Event, ...]:
    """The events of one episode of ``n_steps`` env steps, sorted, §F.4.

    Times become steps by ``max(1, round(t / control_dt))``; events after step ``n_steps``
    are dropped. Sorted by step; at the same step arrivals come first, then failures (each
    in follower index order), then switches (in schedule order: of two switches rounded to
    the same step the later one is the target).

    Random failures (``settings.failure_rate > 0``): exactly ``n_followers`` draws
    ``rng.exponential(1 / failure_rate, size=n_followers)`` are made, one per follower in
    index order, whatever the schedule, so the stream is predictable; follower j's draw
    ``e_j`` [s] is its live time before it fails, so it fails at ``e_j`` (or, if it arrives,
    at its arrival time + ``e_j``), unless it has a scheduled failure (the draw is then
    unused). ``rng`` is required only when ``failure_rate > 0``.

    Follower indices are expected to lie in ``[0, n_followers)`` (checked, as by
    :meth:`FleetManagement.check_against`).
    """
    check_instance("settings", settings, FleetManagement)
    n = check_count("n_followers", n_followers, 1)
    n_steps = check_count("n_steps", n_steps, 1)
    control_dt = check_positive("control_dt", control_dt)
    for name in ("failures", "arrivals"):
        for i, (_, j) in enumerate(getattr(settings, name)):
            if j >= n:
                fail(f"{name}[{i}] follower", f"must be a follower index in [0, {n})", j)
    events = [Event(_step(t, control_dt), SWITCH, -1, shape)
              for t, shape in settings.formation_schedule]
    events += [Event(_step(t, control_dt), FAIL, j) for t, j in settings.failures]
    events += [Event(_step(t, control_dt), ARRIVE, j) for t, j in settings.arrivals]
    if settings.failure_rate > 0.0:
        if not isinstance(rng, np.random.Generator):
            fail("rng", "must be a numpy Generator when failure_rate > 0", rng)
        draws = rng.exponential(1.0 / settings.failure_rate, size=n)
        scheduled = {j for _, j in settings.failures}
        arrives = {j: t for t, j in settings.arrivals}
        events += [Event(_step(arrives.get(j, 0.0) + float(draws[j]), control_dt), FAIL, j)
                   for j in range(n) if j not in scheduled]
    events = [e for e in events if e.step <= n_steps]
    # stable: switches at one step keep their schedule order
    events.sort(key=lambda e: (e.step, _KIND_ORDER[e.kind], e.follower))
    return tuple(events)


def initial_status(settings: FleetManagement, n_followers: int) -> np.ndarray:
    """Each follower's status at reset, (n,) int8: :data:`LIVE`, or :data:`ABSENT` for a
    follower with an arrival."""
    check_instance("settings", settings, FleetManagement)
    n = check_count("n_followers", n_followers, 1)
    status = np.full(n, LIVE, dtype=np.int8)
    for i, (_, j) in enumerate(settings.arrivals):
        if j >= n:
            fail(f"arrivals[{i}] follower", f"must be a follower index in [0, {n})", j)
        status[j] = ABSENT
    return status
