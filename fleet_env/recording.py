"""Episode records: arrays over time from the public env API, for plots, videos and metrics.

One loop (:func:`record_episode`) or one recorder fed step by step (:class:`EpisodeRecorder`)
serves the CLI, the reproduction scripts and the evaluation harness alike. Both env views work:
the PettingZoo ParallelEnv (dict actions/infos) and the centralized Gymnasium env (flat action,
info arrays), wrapped or not. States come from the env's public ``simulator``; per-agent
metrics from ``infos``; torques are recorded as applied (clipped to the limit like the env).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from fleet_env.envs.validation import torques_from_dict, torques_from_flat
from fleet_env.sim import METRIC_KEYS

WINDOWS = ("all", "hold", "moving", "tail")


@dataclass(frozen=True)
class EpisodeRecord:
    """One episode sampled at every env step k = 0..T (T steps, N followers, M landmarks).

    Attributes
    ----------
    time : (T+1,) [s].
    leader_position, leader_heading : true x_c (T+1, 2) [m] and phi (T+1,) [rad].
    estimate_position, estimate_heading : the followers' leader estimate, same shapes.
    follower_states : (T+1, N, 5) ``[x, y, theta, v, omega]`` [m, m, rad, m/s, rad/s].
    torques : (T, N, 2) applied wheel torques ``[tau_right, tau_left]`` [N m].
    rewards : (T, N) per-follower rewards.
    metrics : ``METRIC_KEYS`` -> (T+1, N) infos at reset and after every step
        (``radius_error``, ``spacing_error``, ``shape_error`` [m], ``potential_energy``,
        ``kinetic_energy`` [J], ...).
    step_infos : the other info keys (reward terms, ``collisions``, ``clipped_torques``)
        -> (T, N), after every step.
    nees : (T+1,) leader pose NEES (NaN without SLAM); ``map_size`` (T+1,) landmarks mapped.
    mapped_landmarks : (M, 2) final map estimates; ``true_landmarks`` (M_true, 2).
    agents : agent names; ``radius`` r and ``side`` L [m]; ``control_dt`` [s];
        ``torque_limit`` [N m]; ``hold_time``/``moving_end`` bound SPEC §7.3's windows [s].
    scenario, label : the scenario name and a free label (e.g. the controller).
    terminated, truncated : how the episode ended (both False if stopped early).
    """

    time: np.ndarray
    leader_position: np.ndarray
    leader_heading: np.ndarray
    estimate_position: np.ndarray
    estimate_heading: np.ndarray
    follower_states: np.ndarray
    torques: np.ndarray
    rewards: np.ndarray
    metrics: Mapping[str, np.ndarray]
    step_infos: Mapping[str, np.ndarray]
    nees: np.ndarray
    map_size: np.ndarray
    mapped_landmarks: np.ndarray
    true_landmarks: np.ndarray
    agents: tuple[str, ...]
    radius: float
    side: float
    control_dt: float
    torque_limit: float
    hold_time: float
    moving_end: float
    scenario: str
    label: str = ""
    terminated: bool = False
    truncated: bool = False

    @property
    def n_steps(self) -> int:
        return int(self.torques.shape[0])

    @property
    def n_followers(self) -> int:
        return len(self.agents)

    def window(self, name: str) -> np.ndarray:
        """Boolean mask over ``time`` of a SPEC §7.3 window: ``"hold"`` (t <= t_hold),
        ``"moving"`` (t_hold < t < T_end), ``"tail"`` (t >= T_end) or ``"all"``."""
        if name not in WINDOWS:
            raise ValueError(f"window must be one of {WINDOWS}, got {name!r}")
        t = self.time
        return {"all": np.ones_like(t, dtype=bool), "hold": t <= self.hold_time,
                "moving": (t > self.hold_time) & (t < self.moving_end),
                "tail": t >= self.moving_end}[name]

    def fleet_rms(self, key: str) -> np.ndarray:
        """RMS over followers of a per-agent metric at each step, (T+1,)."""
        if key not in self.metrics:
            raise ValueError(f"unknown metric {key!r}; recorded: {sorted(self.metrics)}")
        return np.sqrt(np.mean(self.metrics[key] ** 2, axis=-1))

    def lyapunov(self) -> np.ndarray:
        """Trace of V~ = U + sum_i 1/2 nu_i^T M_bar nu_i (SPEC §4.1), the sum over followers of
        the infos' ``potential_energy`` + ``kinetic_energy``, (T+1,) [J]."""
        return (self.metrics["potential_energy"] + self.metrics["kinetic_energy"]).sum(axis=-1)

    def effort(self) -> np.ndarray:
        """Squared torque norm of each follower at each step, (T, N) [N^2 m^2]."""
        return np.sum(self.torques**2, axis=-1)

    def control_cost(self) -> float:
        """``J_tau = sum_i int ||tau_i||^2 dt`` (SPEC §7.3) [N^2 m^2 s]."""
        return float(self.effort().sum() * self.control_dt)

    def save(self, path: str | Path) -> Path:
        """Write the record to a compressed ``.npz`` file; :meth:`load` reads it back."""
        data: dict[str, Any] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, Mapping):
                data.update({f"{f.name}/{k}": v for k, v in value.items()})
            else:
                data[f.name] = np.asarray(value)
        path = Path(path)
        np.savez_compressed(path, **data)
        return path if path.suffix == ".npz" else path.with_name(path.name + ".npz")

    @classmethod
    def load(cls, path: str | Path) -> "EpisodeRecord":
        with np.load(path, allow_pickle=False) as data:
            values: dict[str, Any] = {"metrics": {}, "step_infos": {}}
            for name in data.files:
                group, _, key = name.partition("/")
                if key:
                    values[group][key] = data[name]
                else:
                    values[name] = data[name]
        for name in ("radius", "side", "control_dt", "torque_limit", "hold_time", "moving_end"):
            values[name] = float(values[name])
        for name in ("scenario", "label"):
            values[name] = str(values[name])
        for name in ("terminated", "truncated"):
            values[name] = bool(values[name])
        values["agents"] = tuple(str(a) for a in values["agents"])
        return cls(**values)


def _simulator(env: Any):
    try:
        return env.unwrapped.simulator
    except AttributeError:
        raise TypeError(f"expected a fleet_env environment (a view with a .simulator), got "
                        f"{type(env).__name__}") from None


class EpisodeRecorder:
    """Collects one episode; call :meth:`start` after ``reset``, :meth:`add` after each
    ``step`` and :meth:`finish` for the :class:`EpisodeRecord`.

    ``infos`` may be PettingZoo's ``{agent: {key: float}}`` or the centralized env's
    ``{key: (N,) array}``; ``actions`` a ``{agent: (2,)}`` dict or a flat ``(2N,)`` array.
    """

    def __init__(self, env: Any, label: str = "") -> None:
        self._sim = _simulator(env)
        self.label = str(label)
        self.agents = tuple(self._sim.config.agents)
        self._limit = self._sim.config.robot.torque_limit
        self._started = False

    def start(self, infos: Mapping[str, Any]) -> None:
        self._steps, self._states = [], []
        self._metrics: dict[str, list] = {k: [] for k in METRIC_KEYS}
        self._step_infos: dict[str, list] = {}
        self._torques, self._ended = [], (False, False)
        self._started = True
        self._sample(infos)

    def add(self, actions: Any, infos: Mapping[str, Any], terminated: Any = False,
            truncated: Any = False) -> None:
        if not self._started:
            raise RuntimeError("EpisodeRecorder.add() before start(); call start(infos) after "
                               "env.reset()")
        torques = (torques_from_dict(actions, self.agents) if isinstance(actions, Mapping)
                   else torques_from_flat(actions, self.agents))
        self._torques.append(np.clip(torques, -self._limit, self._limit))
        columns = self._sample(infos)
        for key, values in columns.items():
            if key not in METRIC_KEYS:
                self._step_infos.setdefault(key, []).append(values)
        self._ended = (_any(terminated), _any(truncated))

    def _sample(self, infos: Mapping[str, Any]) -> dict[str, np.ndarray]:
        columns = self._columns(infos)
        missing = [k for k in METRIC_KEYS if k not in columns]
        if missing:
            raise ValueError(f"infos lack the metric(s) {missing}")
        for key in METRIC_KEYS:
            self._metrics[key].append(columns[key])
        self._steps.append(int(self._sim.step_index[0]))
        self._states.append(np.array(self._sim.follower_states[0], dtype=float))
        return columns

    def _columns(self, infos: Mapping[str, Any]) -> dict[str, np.ndarray]:
        if not isinstance(infos, Mapping):
            raise TypeError(f"infos must be a dict, got {type(infos).__name__}")
        if set(infos) == set(self.agents):                 # PettingZoo: {agent: {key: value}}
            keys = infos[self.agents[0]].keys()
            return {k: np.array([infos[a][k] for a in self.agents], dtype=float) for k in keys}
        return {k: np.asarray(v, dtype=float) for k, v in infos.items()
                if np.shape(v) == (len(self.agents),)}

    def finish(self) -> EpisodeRecord:
        """The record of everything added since :meth:`start`."""
        if not self._started:
            raise RuntimeError("EpisodeRecorder.finish() before start()")
        sim, cfg = self._sim, self._sim.config
        k = np.asarray(self._steps)
        row = int(sim.estimate_index[0])
        bank, estimate, track = sim.estimate_bank, sim.estimates[row], sim.track
        n = len(self.agents)
        torques = np.array(self._torques).reshape(-1, n, 2)
        step_infos = {key: np.array(v) for key, v in self._step_infos.items()}
        rewards = sum((step_infos[key] for key in ("reward_potential", "reward_effort",
                                                   "reward_collision") if key in step_infos),
                      np.zeros((len(torques), n)))
        return EpisodeRecord(
            time=k * cfg.control_dt, leader_position=track.position[k],
            leader_heading=track.heading[k], estimate_position=bank["position"][row, k],
            estimate_heading=bank["heading"][row, k], follower_states=np.array(self._states),
            torques=torques, rewards=rewards,
            metrics={key: np.array(v) for key, v in self._metrics.items()},
            step_infos=step_infos, nees=bank["nees"][row, k], map_size=bank["map_size"][row, k],
            mapped_landmarks=np.array(estimate.map_landmarks, dtype=float).reshape(-1, 2),
            true_landmarks=np.array(estimate.true_landmarks, dtype=float).reshape(-1, 2),
            agents=self.agents, radius=float(sim.radius), side=float(cfg.formation_side),
            control_dt=float(cfg.control_dt), torque_limit=float(self._limit),
            hold_time=float(track.moving_start), moving_end=float(track.moving_end),
            scenario=cfg.scenario, label=self.label, terminated=self._ended[0],
            truncated=self._ended[1])


def _any(flag: Any) -> bool:
    return any(flag.values()) if isinstance(flag, Mapping) else bool(flag)


def record_episode(env: Any, policy: Any, seed: int | None = None, *,
                   options: Mapping[str, Any] | None = None, max_steps: int | None = None,
                   label: str = "", on_step: Callable[[], None] | None = None) -> EpisodeRecord:
    """Run one episode of ``env`` with ``policy`` and record it.

    ``policy`` is a callable ``observations -> actions`` or an object with ``act`` (and
    optionally ``reset(seed)``, called with ``seed`` before the episode), like the
    ``baselines`` policies. Works with the ParallelEnv (dict observations and actions) and the
    centralized Gymnasium env (arrays). ``max_steps`` stops early; ``on_step()`` is called
    after the reset and after every step (e.g. to grab ``env.render()`` frames).
    """
    act = getattr(policy, "act", policy)
    if not callable(act):
        raise TypeError(f"policy must be callable (observations -> actions) or have an act() "
                        f"method, got {type(policy).__name__}")
    if max_steps is not None and (not isinstance(max_steps, int) or max_steps < 0):
        raise ValueError(f"max_steps must be None or an int >= 0, got {max_steps!r}")
    recorder = EpisodeRecorder(env, label)
    observations, infos = env.reset(seed=seed, options=None if options is None else dict(options))
    if act is not policy and callable(getattr(policy, "reset", None)):
        policy.reset(seed)
    recorder.start(infos)
    if on_step is not None:
        on_step()
    steps = 0
    while max_steps is None or steps < max_steps:
        actions = act(observations)
        observations, _, terminated, truncated, infos = env.step(actions)
        recorder.add(actions, infos, terminated, truncated)
        steps += 1
        if on_step is not None:
            on_step()
        if _any(terminated) or _any(truncated):
            break
    return recorder.finish()
