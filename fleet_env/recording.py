"""Episode records: B episodes of one configuration as arrays over time (SPEC §7.3).

One record type, :class:`EpisodeRecord` (a leading ``B`` axis of environments on every
per-episode array), filled by one recorder, :class:`EpisodeRecorder`, that samples a
:class:`~fleet_env.sim.FleetSimulator` after its reset and after every step. Two feeders:

* :func:`record_episode`: one episode (B = 1) through the public env API, the PettingZoo
  ParallelEnv (dict actions/infos) or the centralized Gymnasium env (flat action, info
  arrays), wrapped or not;
* ``baselines.evaluation.rollout.rollout``: B seeds in one batched simulator.

Plots, videos, metrics and reports all read the record; SPEC §7.3's time windows are defined
here once (:meth:`EpisodeRecord.window`). Torques are recorded as applied (clipped to the
torque limit like the simulator does).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from fleet_env.control import apply_filter_inverse
from fleet_env.envs.validation import torques_from_dict, torques_from_flat
from fleet_env.fleet import LIVE
from fleet_env.formation import formation_potential
from fleet_env.sim import METRIC_KEYS

WINDOWS = ("all", "hold", "moving", "tail")
REWARD_TERMS = ("reward_potential", "reward_effort", "reward_collision")


@dataclass(frozen=True)
class EpisodeRecord:
    """B episodes sampled at every env step k = 0..T (N followers, M landmarks).

    The fields of :attr:`PER_ENV` have the environments first; the time axis is shared, and
    so is the leader's true motion for a fixed path driven on the truth (random paths,
    estimate navigation and a reactive leader, sampled at each env's clock, give every env its
    own: ``leader_positions``).

    Attributes
    ----------
    time : (T+1,) [s].
    leader_position, leader_heading : true x_c (T+1, 2) [m] and phi (T+1,) [rad] of the
        first env (of every env when the track is shared).
    leader_positions, leader_headings : each env's own, (B, T+1, 2) and (B, T+1).
    estimate_position, estimate_velocity : (B, T+1, 2) the followers' leader estimate
        x_c_hat [m] and its velocity [m/s]; ``estimate_heading`` (B, T+1) [rad].
    follower_states : (B, T+1, N, 5) ``[x, y, theta, v, omega]`` [m, m, rad, m/s, rad/s].
    torques : (B, T, N, 2) applied wheel torques ``[tau_right, tau_left]`` [N m].
    rewards : (B, T, N) per-follower rewards.
    metrics : ``METRIC_KEYS`` -> (B, T+1, N), at reset and after every step
        (``radius_error``, ``shape_error`` [m], ``potential_energy`` [J], ...).
    step_infos : reward terms, ``collisions``, ``clipped_torques`` -> (B, T, N).
    diagnostics : the policy's internals after each of its steps -> (B, T, N) (may be empty).
    estimate_error : (B, T+1) ``||x_c - x_c_hat||`` [m]; ``nees`` (B, T+1) leader pose NEES
        (NaN without SLAM, SPEC §5.5); ``map_size`` (B, T+1) landmarks mapped.
    mapped_landmarks, true_landmarks : (B, M, 2) the map at the last recorded step and the
        true landmarks [m], padded with NaN rows to the largest (:meth:`landmarks` strips
        them).
    inertia : (B, N, 2) the true ``M_bar`` diagonal of every robot [kg, kg m^2].
    terminated, truncated : (B,) how each episode ended (False if stopped early).
    potential_gains : ``(K_c, K_a)`` [N/m] of the controller's formation potential U, the
        gains of its Lyapunov functions (SPEC §4.1, §4.3).
    agents : agent names; ``radius`` r, ``side`` L, ``offset`` d, ``collision_distance``
        [m]; ``control_dt`` [s]; ``torque_limit`` [N m]; ``hold_time`` and ``moving_end``
        bound SPEC §7.3's windows [s].
    scenario, label : the scenario name and a free label (e.g. the controller);
        ``wall_time`` the seconds the stepping took.
    status : (B, T+1, N) int8 follower statuses ``fleet_env.fleet`` ABSENT/LIVE/FAILED at
        each step, or None (a config without fleet management: every follower live).
    event_step, event_kind, event_follower : (B, E) int64 each episode's fleet events
        (:class:`fleet_env.fleet.Event`: the env step, SWITCH/FAIL/ARRIVE, the follower or
        -1), in order, padded with -1 to the most events of an episode; None without fleet
        management. Event step k takes effect at record index k (``time[k]``).
    """

    #: The fields with the leading B axis (the others are shared by the B episodes).
    PER_ENV: ClassVar[tuple[str, ...]] = (
        "leader_positions", "leader_headings",
        "estimate_position", "estimate_velocity", "estimate_heading", "follower_states",
        "torques", "rewards", "metrics", "step_infos", "diagnostics", "estimate_error", "nees",
        "map_size", "mapped_landmarks", "true_landmarks", "inertia", "terminated", "truncated",
        "status", "event_step", "event_kind", "event_follower")

    time: np.ndarray
    leader_position: np.ndarray
    leader_heading: np.ndarray
    leader_positions: np.ndarray
    leader_headings: np.ndarray
    estimate_position: np.ndarray
    estimate_velocity: np.ndarray
    estimate_heading: np.ndarray
    follower_states: np.ndarray
    torques: np.ndarray
    rewards: np.ndarray
    metrics: Mapping[str, np.ndarray]
    step_infos: Mapping[str, np.ndarray]
    diagnostics: Mapping[str, np.ndarray]
    estimate_error: np.ndarray
    nees: np.ndarray
    map_size: np.ndarray
    mapped_landmarks: np.ndarray
    true_landmarks: np.ndarray
    inertia: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    potential_gains: tuple[float, float]
    agents: tuple[str, ...]
    radius: float
    side: float
    offset: float
    collision_distance: float
    control_dt: float
    torque_limit: float
    hold_time: float
    moving_end: float
    scenario: str
    label: str = ""
    wall_time: float = 0.0
    status: np.ndarray | None = None
    event_step: np.ndarray | None = None
    event_kind: np.ndarray | None = None
    event_follower: np.ndarray | None = None

    # ------------------------------------------------------------------ shape
    @property
    def num_envs(self) -> int:
        return int(self.follower_states.shape[0])

    @property
    def n_steps(self) -> int:
        return int(self.torques.shape[1])

    @property
    def n_followers(self) -> int:
        return len(self.agents)

    def select(self, envs: int | slice | Sequence[int]) -> "EpisodeRecord":
        """The episodes ``envs`` (an index keeps its axis: B = 1) as a new record."""
        index = [envs] if isinstance(envs, (int, np.integer)) else envs
        if isinstance(index, slice):
            index = range(self.num_envs)[index]
        index = np.asarray(index, dtype=np.int64)
        if index.ndim != 1 or not len(index) or index.min() < -self.num_envs \
                or index.max() >= self.num_envs:
            raise ValueError(f"envs must pick at least one of the {self.num_envs} episodes, "
                             f"got {envs!r}")
        changes = {}
        for name in self.PER_ENV:
            value = getattr(self, name)
            if value is None:
                continue
            changes[name] = ({k: v[index] for k, v in value.items()}
                             if isinstance(value, Mapping) else value[index])
        changes["leader_position"] = changes["leader_positions"][0]
        changes["leader_heading"] = changes["leader_headings"][0]
        return replace(self, **changes)

    def episode(self, env: int) -> "EpisodeRecord":
        """Episode ``env`` alone, a record with B = 1."""
        return self.select(int(env))

    # ------------------------------------------------------------------ SPEC §7.3
    def window(self, name: str) -> np.ndarray:
        """Boolean mask over ``time`` of a SPEC §7.3 window: ``"hold"`` (t <= t_hold),
        ``"moving"`` (t_hold < t < T_end), ``"tail"`` (t >= T_end) or ``"all"``."""
        if name not in WINDOWS:
            raise ValueError(f"window must be one of {WINDOWS}, got {name!r}")
        t = self.time
        return {"all": np.ones_like(t, dtype=bool), "hold": t <= self.hold_time,
                "moving": (t > self.hold_time) & (t < self.moving_end),
                "tail": t >= self.moving_end}[name]

    # ------------------------------------------------------------------ fleet management
    @property
    def fleet_managed(self) -> bool:
        """Whether the record holds fleet statuses and events (a fleet-managed config)."""
        return self.status is not None

    def live(self) -> np.ndarray:
        """(B, T+1, N) bool: the follower is driving (LIVE) at the step; all True without
        fleet management."""
        if self.status is None:
            return np.ones(self.follower_states.shape[:3], dtype=bool)
        return self.status == LIVE

    def events(self, env: int = 0) -> np.ndarray:
        """Episode ``env``'s events as (E_env, 3) int rows ``(step, kind, follower)``."""
        if self.event_step is None:
            return np.zeros((0, 3), dtype=np.int64)
        rows = np.stack([self.event_step[env], self.event_kind[env],
                         self.event_follower[env]], axis=-1)
        return rows[rows[:, 0] >= 0]

    def fleet_rms(self, key: str) -> np.ndarray:
        """RMS over the live followers of a per-agent metric at each step, (B, T+1) (0 at
        a step without a live follower)."""
        if key not in self.metrics:
            raise ValueError(f"unknown metric {key!r}; recorded: {sorted(self.metrics)}")
        if self.status is None:
            return np.sqrt(np.mean(self.metrics[key] ** 2, axis=-1))
        live = self.live()
        squares = np.where(live, self.metrics[key] ** 2, 0.0).sum(axis=-1)
        return np.sqrt(squares / np.maximum(live.sum(axis=-1), 1))

    def landmarks(self, env: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """Final mapped (m, 2) and true (M, 2) landmarks of episode ``env`` [m]."""
        mapped, true = self.mapped_landmarks[env], self.true_landmarks[env]
        return (mapped[~np.isnan(mapped).any(axis=-1)], true[~np.isnan(true).any(axis=-1)])

    def potential(self) -> np.ndarray:
        """U (SPEC §3.1) with the controller's gains about the leader estimate (what the
        followers control), (B, T+1) [J]."""
        return formation_potential(self.follower_states[..., :2], self.estimate_position,
                                   self.radius, self.side, *self.potential_gains)

    def kinetic_energy(self, relative: bool = False) -> np.ndarray:
        """``sum_i 1/2 nu_i^T M_bar nu_i`` with the true ``M_bar`` (B, T+1) [J]; ``relative``:
        of ``e~ = nu - J^-1 x_c_hat_dot`` instead (SPEC §4.3)."""
        nu = self.follower_states[..., 3:5]
        if relative:
            nu = nu - apply_filter_inverse(self.follower_states[..., 2],
                                           self.estimate_velocity[:, :, None], self.offset)
        return 0.5 * np.sum(self.inertia[:, None] * nu**2, axis=(-2, -1))

    def lyapunov(self) -> np.ndarray:
        """``V~ = U + sum_i 1/2 nu_i^T M_bar nu_i`` (SPEC §4.1), (B, T+1) [J]."""
        return self.potential() + self.kinetic_energy()

    def tracking_lyapunov(self) -> np.ndarray:
        """``W = U + sum_i 1/2 e~_i^T M_bar e~_i`` (SPEC §4.3), (B, T+1) [J]."""
        return self.potential() + self.kinetic_energy(relative=True)

    def applied_torques(self) -> np.ndarray:
        """``torques`` of the followers live during each step, 0 for the others (the
        simulator ignores an absent or failed robot's torques), (B, T, N, 2) [N m]."""
        if self.status is None:
            return self.torques
        return np.where(self.live()[:, :-1, :, None], self.torques, 0.0)

    def effort(self) -> np.ndarray:
        """Squared applied torque norm of each follower at each step, (B, T, N) [N^2 m^2]."""
        return np.sum(self.applied_torques()**2, axis=-1)

    def control_cost(self) -> np.ndarray:
        """``J_tau = sum_i int ||tau_i||^2 dt`` (SPEC §7.3) per episode, (B,) [N^2 m^2 s]."""
        return self.effort().sum(axis=(1, 2)) * self.control_dt

    # ------------------------------------------------------------------ files
    def save(self, path: str | Path) -> Path:
        """Write the record to a compressed ``.npz`` file; :meth:`load` reads it back."""
        data: dict[str, Any] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if value is None:              # an optional field left out: load's default
                continue
            if isinstance(value, Mapping):
                data.update({f"{f.name}/{k}": v for k, v in value.items()})
                data[f"{f.name}/"] = np.zeros(0)   # keeps an empty mapping's name
            else:
                data[f.name] = np.asarray(value)
        path = Path(path)
        np.savez_compressed(path, **data)
        return path if path.suffix == ".npz" else path.with_name(path.name + ".npz")

    @classmethod
    def load(cls, path: str | Path) -> "EpisodeRecord":
        values: dict[str, Any] = {}
        with np.load(path, allow_pickle=False) as data:
            for name in data.files:
                group, slash, key = name.partition("/")
                if slash:
                    values.setdefault(group, {})
                    if key:
                        values[group][key] = data[name]
                else:
                    values[name] = data[name]
        for f in fields(cls):
            if f.type in ("float", "str"):
                values[f.name] = (float if f.type == "float" else str)(values[f.name])
        b = len(values["estimate_position"])
        for name in ("leader_position", "leader_heading"):   # saved before per-env tracks
            if f"{name}s" not in values:
                values[f"{name}s"] = np.repeat(values[name][None], b, axis=0)
        values["agents"] = tuple(str(a) for a in values["agents"])
        values["potential_gains"] = tuple(float(g) for g in values["potential_gains"])
        return cls(**values)


# ---------------------------------------------------------------------- the recorder
def potential_gains_of(policy: Any, config: Any) -> tuple[float, float]:
    """``(K_c, K_a)`` of the controller's potential: ``policy.potential_gains`` when the
    policy exposes them (the reference policies do), else the task's reward gains."""
    gains = getattr(policy, "potential_gains", None)
    if gains is None:
        return float(config.center_gain), float(config.agent_gain)
    center, agent = gains
    return float(center), float(agent)


def _simulator(env: Any):
    try:
        return env.unwrapped.simulator
    except AttributeError:
        raise TypeError(f"expected a fleet_env environment (a view with a .simulator), got "
                        f"{type(env).__name__}") from None


def _padded(points: Sequence[np.ndarray]) -> np.ndarray:
    """Stack (M_b, 2) arrays into (B, max M_b, 2), NaN-padded."""
    out = np.full((len(points), max(len(p) for p in points), 2), np.nan)
    for b, p in enumerate(points):
        out[b, : len(p)] = p
    return out


class EpisodeRecorder:
    """Samples a :class:`~fleet_env.sim.FleetSimulator`'s B episodes step by step.

    Call :meth:`start` after the reset with the per-agent metric columns, :meth:`add` after
    each step and :meth:`finish` for the :class:`EpisodeRecord`. Columns are
    ``{info key: (B, N)}``: ``METRIC_KEYS`` at the start; after a step also the reward
    terms, ``collisions`` and ``clipped_torques``. ``potential_gains`` are the controller's
    (default: the task's, see :func:`potential_gains_of`).
    """

    def __init__(self, simulator: Any, label: str = "",
                 potential_gains: tuple[float, float] | None = None) -> None:
        if not hasattr(simulator, "follower_states"):
            raise TypeError(f"expected a FleetSimulator, got {type(simulator).__name__}")
        if getattr(simulator.config, "agent_leader", False):
            raise ValueError("recording an agent leader (leader_mode='agent') is not "
                             "supported: its commands come from a leader policy through the "
                             "PettingZoo views (parallel_env(leader_mode='agent')), which a "
                             "follower rollout does not have")
        self._sim = simulator
        #: a reactive leader is read at each env's clock, not at the step: sampled each step
        self._retimed = bool(simulator.config.reactive)
        self.label = str(label)
        self.potential_gains = (potential_gains_of(None, simulator.config)
                                if potential_gains is None else potential_gains)
        self._limit = simulator.config.robot.torque_limit
        self._started = False

    def start(self, columns: Mapping[str, np.ndarray]) -> None:
        """Begin a recording at the just-reset state with its metric ``columns``."""
        self._steps, self._states, self._torques, self._status = [], [], [], []
        self._metrics: dict[str, list] = {k: [] for k in METRIC_KEYS}
        self._step_infos: dict[str, list] = {}
        self._diagnostics: dict[str, list] = {}
        self._leader: list[tuple[np.ndarray, ...]] = []
        b = self._sim.num_envs
        self._ended = (np.zeros(b, dtype=bool), np.zeros(b, dtype=bool))
        self._sample(columns)
        self._started = True

    def add(self, torques: np.ndarray, columns: Mapping[str, np.ndarray],
            terminated: Any = False, truncated: Any = False,
            diagnostics: Mapping[str, np.ndarray] | None = None) -> None:
        """Record one step: the commanded ``torques`` (B, N, 2) [N m], the step's
        ``columns``, the episode ends (B,) and the policy's ``diagnostics`` (B, N)."""
        if not self._started:
            raise RuntimeError("EpisodeRecorder.add() before start(); call start(columns) "
                               "after the reset")
        b, n = self._sim.num_envs, self._sim.config.n_followers
        tau = np.asarray(torques, dtype=np.float64).reshape(b, n, 2)
        self._torques.append(np.clip(tau, -self._limit, self._limit))
        for key, values in self._sample(columns).items():
            if key not in METRIC_KEYS:
                self._step_infos.setdefault(key, []).append(values)
        for key, values in (diagnostics or {}).items():
            self._diagnostics.setdefault(key, []).append(
                np.array(values, dtype=float).reshape(b, n))
        self._ended = (np.broadcast_to(terminated, (b,)).copy(),
                       np.broadcast_to(truncated, (b,)).copy())

    def _sample(self, columns: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        b, n = self._sim.num_envs, self._sim.config.n_followers
        missing = [k for k in METRIC_KEYS if k not in columns]
        if missing:
            raise ValueError(f"the columns lack the metric(s) {missing}")
        arrays = {k: np.array(v, dtype=float).reshape(b, n) for k, v in columns.items()}
        for key in METRIC_KEYS:
            self._metrics[key].append(arrays[key])
        self._steps.append(int(self._sim.step_index[0]))
        self._states.append(np.array(self._sim.follower_states, dtype=float))
        if self._sim.manager is not None:
            self._status.append(np.array(self._sim.status, dtype=np.int8))
        if self._retimed:
            self._leader.append(self._retimed_leader())
        return arrays

    def _retimed_leader(self) -> tuple[np.ndarray, ...]:
        """A reactive leader now, per env: true pose (B, 3), estimate position and velocity
        (B, 2), estimate heading (B,) and its reported error, NEES and map size (B, 3)."""
        sample = self._sim.leader_sample()
        heading = np.arctan2(sample.heading[:, 1], sample.heading[:, 0])
        return (self._sim.leader_poses(sample), sample.position.copy(), sample.velocity.copy(),
                heading, sample.reported.copy())

    def finish(self, wall_time: float = 0.0) -> EpisodeRecord:
        """The record of everything added since :meth:`start`."""
        if not self._started:
            raise RuntimeError("EpisodeRecorder.finish() before start()")
        sim, cfg = self._sim, self._sim.config
        k, rows = np.asarray(self._steps), np.array(sim.estimate_index)
        track = sim.track_of(0)
        estimates = [sim.estimates[row] for row in rows]
        leader = self._leader_fields(k, rows)
        mapped = leader["map_size"][:, -1]              # the map as of the last step

        def stack(lists: dict[str, list]) -> dict[str, np.ndarray]:
            return {key: np.stack(v, axis=1) for key, v in lists.items()}

        step_infos = stack(self._step_infos)
        b, n = sim.num_envs, cfg.n_followers
        torques = (np.stack(self._torques, axis=1) if self._torques
                   else np.zeros((b, 0, n, 2)))
        rewards = sum((step_infos[key] for key in REWARD_TERMS if key in step_infos),
                      np.zeros(torques.shape[:3]))
        return EpisodeRecord(
            time=k * cfg.control_dt, **leader,
            follower_states=np.stack(self._states, axis=1), torques=torques, rewards=rewards,
            metrics=stack(self._metrics), step_infos=step_infos,
            diagnostics=stack(self._diagnostics),
            mapped_landmarks=_padded([np.reshape(e.map_landmarks, (-1, 2))[: int(m)]
                                      for e, m in zip(estimates, mapped)]),
            true_landmarks=_padded([np.reshape(e.true_landmarks, (-1, 2)) for e in estimates]),
            inertia=np.array(sim.plant.mass_matrix_diagonal(), dtype=float),
            terminated=self._ended[0], truncated=self._ended[1],
            potential_gains=self.potential_gains, agents=tuple(cfg.agents),
            radius=float(sim.radius), side=float(cfg.formation_side),
            offset=float(cfg.robot.offset), collision_distance=float(cfg.collision_distance),
            control_dt=float(cfg.control_dt), torque_limit=float(self._limit),
            hold_time=float(track.moving_start), moving_end=float(track.moving_end),
            scenario=cfg.scenario, label=self.label, wall_time=float(wall_time),
            **self._fleet_fields())

    def _leader_fields(self, k: np.ndarray, rows: np.ndarray) -> dict[str, np.ndarray]:
        """The record's leader fields at the recorded steps ``k`` of bank ``rows``: read from
        the bank and the true tracks, or for a reactive leader the samples taken each step
        (each env's leader at its own clock)."""
        sim = self._sim
        if self._retimed:
            pose, position, velocity, heading, reported = (np.stack(v, axis=1)
                                                           for v in zip(*self._leader))
            return dict(leader_position=pose[0, :, :2], leader_heading=pose[0, :, 2],
                        leader_positions=pose[..., :2], leader_headings=pose[..., 2],
                        estimate_position=position, estimate_velocity=velocity,
                        estimate_heading=heading, estimate_error=reported[..., 0],
                        nees=reported[..., 1], map_size=reported[..., 2])
        bank, track = sim.estimate_bank, sim.track_of(0)
        tracks = [sim.track_of(env) for env in range(sim.num_envs)]
        return dict(leader_position=track.position[k], leader_heading=track.heading[k],
                    leader_positions=np.stack([t.position[k] for t in tracks]),
                    leader_headings=np.stack([t.heading[k] for t in tracks]),
                    estimate_position=bank["position"][rows][:, k],
                    estimate_velocity=bank["velocity"][rows][:, k],
                    estimate_heading=bank["heading"][rows][:, k],
                    estimate_error=bank["position_error"][rows][:, k],
                    nees=bank["nees"][rows][:, k], map_size=bank["map_size"][rows][:, k])

    def _fleet_fields(self) -> dict[str, np.ndarray]:
        """``status`` and the padded event arrays of a fleet-managed simulator, else {}."""
        manager = self._sim.manager
        if manager is None:
            return {}
        events = manager.events
        rows = np.full((len(events), max((len(e) for e in events), default=0), 3), -1,
                       dtype=np.int64)
        for b, env_events in enumerate(events):      # once per episode, at the end
            if env_events:
                rows[b, : len(env_events)] = [(e.step, e.kind, e.follower) for e in env_events]
        return {"status": np.stack(self._status, axis=1), "event_step": rows[..., 0],
                "event_kind": rows[..., 1], "event_follower": rows[..., 2]}


# ---------------------------------------------------------------------- env API feeder
def _info_columns(infos: Mapping[str, Any], agents: tuple[str, ...]) -> dict[str, np.ndarray]:
    """``{key: (N,)}`` from PettingZoo's ``{agent: {key: float}}`` or the centralized env's
    ``{key: (N,) array}`` infos."""
    if not isinstance(infos, Mapping):
        raise TypeError(f"infos must be a dict, got {type(infos).__name__}")
    if set(infos) == set(agents):                      # PettingZoo: {agent: {key: value}}
        keys = infos[agents[0]].keys()
        return {k: np.array([infos[a][k] for a in agents], dtype=float) for k in keys}
    return {k: np.asarray(v, dtype=float) for k, v in infos.items()
            if np.shape(v) == (len(agents),)}


def _any(flag: Any) -> bool:
    return any(flag.values()) if isinstance(flag, Mapping) else bool(flag)


def record_episode(env: Any, policy: Any, seed: int | None = None, *,
                   options: Mapping[str, Any] | None = None, max_steps: int | None = None,
                   label: str = "", on_step: Callable[[], None] | None = None) -> EpisodeRecord:
    """Run one episode of ``env`` with ``policy`` and record it (a record with B = 1).

    ``policy`` is a callable ``observations -> actions`` or an object with ``act`` (and
    optionally ``reset(seed)``, called with ``seed`` before the episode, ``diagnostics()``
    and ``potential_gains``), like the ``baselines`` policies. Works with the ParallelEnv
    (dict observations and actions) and the centralized Gymnasium env (arrays).
    ``max_steps`` stops early; ``on_step()`` is called after the reset and after every step
    (e.g. to grab ``env.render()`` frames).
    """
    act = getattr(policy, "act", policy)
    if not callable(act):
        raise TypeError(f"policy must be callable (observations -> actions) or have an act() "
                        f"method, got {type(policy).__name__}")
    if max_steps is not None and (not isinstance(max_steps, int) or max_steps < 0):
        raise ValueError(f"max_steps must be None or an int >= 0, got {max_steps!r}")
    sim = _simulator(env)
    agents = tuple(sim.config.agents)
    recorder = EpisodeRecorder(sim, label, potential_gains_of(policy, sim.config))
    diagnostics = getattr(policy, "diagnostics", None) if act is not policy else None
    observations, infos = env.reset(seed=seed, options=None if options is None else dict(options))
    if act is not policy and callable(getattr(policy, "reset", None)):
        policy.reset(seed)
    recorder.start(_info_columns(infos, agents))
    if on_step is not None:
        on_step()
    steps = 0
    while max_steps is None or steps < max_steps:
        actions = act(observations)
        torques = (torques_from_dict(actions, agents) if isinstance(actions, Mapping)
                   else torques_from_flat(actions, agents))
        observations, _, terminated, truncated, infos = env.step(actions)
        if sim.config.action_mode != "torque":   # the torques the action interface applied
            torques = env.unwrapped.last_torques
        recorder.add(torques, _info_columns(infos, agents), _any(terminated), _any(truncated),
                     diagnostics() if callable(diagnostics) else None)
        steps += 1
        if on_step is not None:
            on_step()
        if _any(terminated) or _any(truncated):
            break
    return recorder.finish()
