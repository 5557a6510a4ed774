"""The fleet manager: each env's formation target, slot assignment and fleet events.

Owned by :class:`fleet_env.sim.FleetSimulator` when the config uses fleet management
(``FleetConfig.fleet``, docs/fleet_management.md). It writes the fleet arrays of the kernel's
state (``status``, ``slot_offsets``, ``formation``, ``message_step``) at a reset and at the
steps where an env's events fall; the compiled step only reads them. Work here happens at
events, never in every step: a step costs one comparison of each env's next event step.

At an env's events (in the order of :func:`fleet_env.fleet.episode_events`):

* an **arrival** puts the follower, at rest and heading as the leader estimate, at the entry
  point ``x_c_hat + R(theta_hat) (-(extent + L), 0)`` behind the formation (``extent``: the
  farthest slot or the polygon radius), moved sideways by L until it is clear of every other
  robot by the collision distance; it holds the newest leader message of its env;
* a **failure** stops the follower where it is (its brakes lock: velocities 0) and it stays
  there as an obstacle: not integrated, still sensed and repelling, its torques ignored;
* a **switch** changes the target formation.

Then the target is rebuilt for the live followers: the polygon's radius ``r(m) = L / (2 sin
(pi / m))`` for ``m >= 2`` live followers (``L / 2`` for one), or the slots of a slot shape for
``m`` (a named shape) or the user's slot array, assigned by ``slot_assignment`` from the
followers' positions to the slots placed on the current leader estimate.
"""

from __future__ import annotations

import math

import numpy as np

from fleet_env.config import FleetConfig
from fleet_env.fleet import (
    ABSENT,
    ARRIVE,
    FAIL,
    FAILED,
    LIVE,
    SWITCH,
    Event,
    assign_slots,
    episode_events,
    initial_status,
    slot_offsets,
)
from fleet_env.formation import circumradius
from fleet_env.geometry import rotate_by
from fleet_env.kernel import KernelState

__all__ = ["FleetManager", "polygon_radius"]

#: Event step of an env with no event left.
NO_EVENT = np.iinfo(np.int64).max


def polygon_radius(live: int, side: float) -> float:
    """The live followers' polygon circumradius ``L / (2 sin(pi / m))`` [m] (SPEC §3.4), and
    ``L / 2`` for ``m <= 2``."""
    return side / 2.0 if live < 2 else circumradius(live, side)


def target_offsets(formation: str | tuple, live: int, side: float) -> np.ndarray | None:
    """Body-frame slots (k, 2) of a slot formation for ``live`` followers; None for the
    polygon."""
    if isinstance(formation, str):
        return None if formation == "polygon" else slot_offsets(formation, max(live, 1), side)
    return np.asarray(formation, dtype=np.float64)


class FleetManager:
    """Formation targets and fleet events of the ``B`` envs of one simulator."""

    def __init__(self, config: FleetConfig, state: KernelState, n_steps: int) -> None:
        self.config = config
        self.settings = config.fleet
        self.state = state
        self.n_steps = n_steps
        b = state.step_index.shape[0]
        self.events: list[tuple[Event, ...]] = [()] * b
        self._cursor = np.zeros(b, dtype=np.int64)
        self._formation: list[str | tuple] = [self.settings.formation] * b
        self.next_step = state.next_event       # read by the kernel, which counts due envs
        self.next_step[:] = NO_EVENT

    # ------------------------------------------------------------------ reset
    def reset_env(self, index: int, rng: np.random.Generator, leader: tuple[np.ndarray, ...]
                  ) -> None:
        """Env ``index``'s episode start: initial statuses, its event timeline (random
        failures drawn from ``rng``), held message 0 and the first target; ``leader``: the
        leader estimate's (position (2,), cos/sin heading (2,)) at step 0."""
        cfg, st = self.config, self.state
        st.status[index] = initial_status(self.settings, cfg.n_followers)
        st.message_step[index] = 0
        rate = self.settings.failure_rate
        self.events[index] = episode_events(self.settings, cfg.n_followers, self.n_steps,
                                            cfg.control_dt, rng if rate > 0 else None)
        self._cursor[index] = 0
        self._formation[index] = self.settings.formation
        self._set_next(index)
        self.retarget(index, leader)

    def _set_next(self, index: int) -> None:
        events, k = self.events[index], self._cursor[index]
        self.next_step[index] = events[k].step if k < len(events) else NO_EVENT

    # ------------------------------------------------------------------ events
    def due(self) -> np.ndarray:
        """Envs whose next event falls at (or before) their current step."""
        return np.flatnonzero(self.next_step <= self.state.step_index)

    def apply(self, index: int, leader: tuple[np.ndarray, ...]) -> list[Event]:
        """Apply env ``index``'s events up to its current step and rebuild its target;
        returns them."""
        step = self.state.step_index[index]
        events, applied = self.events[index], []
        while self._cursor[index] < len(events) and events[self._cursor[index]].step <= step:
            event = events[self._cursor[index]]
            self._cursor[index] += 1
            self._apply_event(index, event, leader)
            applied.append(event)
        self._set_next(index)
        self.retarget(index, leader)
        return applied

    def _apply_event(self, index: int, event: Event, leader: tuple[np.ndarray, ...]) -> None:
        st = self.state
        if event.kind == SWITCH:
            self._formation[index] = event.formation
        elif event.kind == FAIL:
            if st.status[index, event.follower] == LIVE:
                st.status[index, event.follower] = FAILED
                st.follower_states[index, event.follower, 3:] = 0.0
        elif event.kind == ARRIVE:
            if st.status[index, event.follower] == ABSENT:
                self._enter(index, event.follower, leader)

    def _enter(self, index: int, follower: int, leader: tuple[np.ndarray, ...]) -> None:
        """Place an arriving follower at the entry point behind the formation, clear of the
        others (module docstring)."""
        cfg, st = self.config, self.state
        position, heading = leader
        side = cfg.formation_side
        live = int((st.status[index] == LIVE).sum()) + 1
        slots = target_offsets(self._formation[index], live, side)
        extent = (polygon_radius(live, side) if slots is None
                  else float(np.max(np.linalg.norm(slots, axis=-1))))
        present = st.status[index] != ABSENT
        others = st.follower_states[index, present, :2]
        back = -(extent + side)
        for k in range(4 * cfg.n_followers + 1):
            lateral = side * ((k + 1) // 2) * (1 if k % 2 else -1)
            point = position + rotate_by(np.array([back, lateral]), heading)
            if not len(others) or np.min(np.linalg.norm(others - point, axis=-1)) > \
                    cfg.collision_distance + side / 2:
                break
        theta = math.atan2(heading[1], heading[0])
        st.follower_states[index, follower] = (point[0], point[1], theta, 0.0, 0.0)
        st.status[index, follower] = LIVE
        held = st.message_step[index, st.status[index] == LIVE]
        st.message_step[index, follower] = held.max() if len(held) else st.step_index[index]

    # ------------------------------------------------------------------ target
    def retarget(self, index: int, leader: tuple[np.ndarray, ...]) -> None:
        """Env ``index``'s formation row (slot mode, polygon radius of the live followers)
        and, for a slot shape, each live follower's assigned slot."""
        st, side = self.state, self.config.formation_side
        live = np.flatnonzero(st.status[index] == LIVE)
        formation = self._formation[index]
        slots = target_offsets(formation, len(live), side)
        st.formation[index] = (0.0 if slots is None else 1.0, polygon_radius(len(live), side))
        st.slot_offsets[index] = 0.0
        if slots is None or not len(live):
            return
        position, heading = leader
        world = position + rotate_by(slots, heading)
        chosen = assign_slots(st.follower_states[index, live, :2], world,
                              self.settings.slot_assignment)
        st.slot_offsets[index, live] = slots[chosen]

    def formation_of(self, index: int) -> str | tuple:
        """Env ``index``'s current target formation (a name or a slot array)."""
        return self._formation[index]
