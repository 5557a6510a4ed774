"""Batched rollouts: many seeds of one configuration in one :class:`FleetSimulator`.

Sub-environment ``b`` of ``rollout(config, policy, seeds)`` is exactly the episode that
``fleet_env.parallel_env(**config)`` runs after ``reset(seed=seeds[b])`` with
``policy.reset(seeds[b])``: the core is reset with ``np.random.default_rng(seeds[b])`` and
stepped with the policy's torques. The harness, not the policy, reads the simulator's state
to record what SPEC §7.3's metrics need; :meth:`Rollout.episode` turns one sub-environment into
a :class:`fleet_env.recording.EpisodeRecord` for the plotting functions of
:mod:`fleet_env.render.plots`.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from baselines.policies.protocol import Policy
from fleet_env.config import FleetConfig
from fleet_env.recording import EpisodeRecord
from fleet_env.scenarios import LeaderTrack
from fleet_env.sim import METRIC_KEYS, FleetSimulator

STEP_INFO_KEYS = ("reward_potential", "reward_effort", "reward_collision", "collisions",
                  "clipped_torques")


@dataclass
class Rollout:
    """Every control step of a batched rollout (B envs, T steps, N followers).

    ``states`` (B, T+1, N, 5) ``[x, y, theta, v, omega]``; ``estimate_position``,
    ``estimate_velocity`` (B, T+1, 2) the followers' leader estimate; ``torques`` (B, T, N, 2)
    as applied; ``rewards`` (B, T, N); ``metrics`` the simulator's per-agent metrics
    (``METRIC_KEYS`` -> (B, T+1, N), at reset and after every step); ``diagnostics`` the
    policy's internals after each of its steps (-> (B, T, N)); ``inertia`` (B, N, 2) the true
    ``M_bar`` diagonal of every robot. The true leader motion is ``track``.
    """

    config: FleetConfig
    policy_name: str
    seeds: list[int]
    track: LeaderTrack
    time: np.ndarray
    states: np.ndarray
    estimate_position: np.ndarray
    estimate_velocity: np.ndarray
    estimate_heading: np.ndarray
    torques: np.ndarray
    rewards: np.ndarray
    metrics: dict[str, np.ndarray]
    step_infos: dict[str, np.ndarray]
    inertia: np.ndarray
    wall_time: float
    diagnostics: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def num_envs(self) -> int:
        return len(self.seeds)

    @property
    def leader_position(self) -> np.ndarray:
        """True formation centre x_c at every step, (T+1, 2) [m]."""
        return self.track.position[: len(self.time)]

    def episode(self, index: int, label: str = "") -> EpisodeRecord:
        """Sub-environment ``index`` as an :class:`~fleet_env.recording.EpisodeRecord`."""
        cfg, steps = self.config, len(self.time)
        return EpisodeRecord(
            time=self.time, leader_position=self.leader_position,
            leader_heading=self.track.heading[:steps],
            estimate_position=self.estimate_position[index],
            estimate_heading=self.estimate_heading[index],
            follower_states=self.states[index], torques=self.torques[index],
            rewards=self.rewards[index],
            metrics={k: v[index] for k, v in self.metrics.items()},
            step_infos={k: v[index] for k, v in self.step_infos.items()},
            nees=np.full(steps, np.nan), map_size=np.zeros(steps, dtype=np.int64),
            mapped_landmarks=np.zeros((0, 2)), true_landmarks=np.zeros((0, 2)),
            agents=cfg.agents, radius=cfg.circumradius, side=cfg.formation_side,
            control_dt=cfg.control_dt, torque_limit=cfg.robot.torque_limit,
            hold_time=self.track.moving_start, moving_end=self.track.moving_end,
            scenario=cfg.scenario, label=label or self.policy_name)


def rollout(config: FleetConfig, policy: Policy, seeds: Sequence[int]) -> Rollout:
    """Run one episode per seed, all in one batched simulator, and record every step."""
    seeds = [int(s) for s in seeds]
    sim = FleetSimulator(config, num_envs=len(seeds))
    for index, seed in enumerate(seeds):
        sim.reset_env(index, np.random.default_rng(seed))
    policy.reset(seeds)
    b, n, steps = len(seeds), config.n_followers, sim.n_steps
    states = np.empty((b, steps + 1, n, 5))
    estimate = np.empty((b, steps + 1, 2))
    estimate_velocity = np.empty((b, steps + 1, 2))
    torques = np.empty((b, steps, n, 2))
    rewards = np.empty((b, steps, n))
    metrics = {key: np.empty((b, steps + 1, n)) for key in METRIC_KEYS}
    step_infos = {key: np.zeros((b, steps, n)) for key in STEP_INFO_KEYS}
    diagnostics: dict[str, np.ndarray] = {}
    rows = sim.estimate_index

    def record(k: int, result) -> None:
        states[:, k] = sim.follower_states
        estimate[:, k], estimate_velocity[:, k], _ = sim.leader_view()
        for key in METRIC_KEYS:
            metrics[key][:, k] = result.metrics[key]

    result = sim.observe()
    record(0, result)
    start = time.perf_counter()
    for k in range(steps):
        # actions pass through float32, the action space's dtype, exactly as the PettingZoo
        # view receives them from ``policy.act``: env b is then bit-for-bit a ParallelEnv
        tau = np.asarray(policy.act_batch(result.observations)).astype(np.float32)
        tau = tau.astype(np.float64)
        if not np.isfinite(tau).all():
            env, agent = np.argwhere(~np.isfinite(tau).all(axis=-1))[0]
            raise FloatingPointError(
                f"{getattr(policy, 'name', 'policy')} produced a non-finite action for "
                f"{config.agents[agent]!r} in env {env} (seed {seeds[env]}) at step {k}: "
                f"{tau[env, agent]}")
        torques[:, k] = tau
        for key, value in policy.diagnostics().items():
            diagnostics.setdefault(key, np.full((b, steps, n), np.nan))[:, k] = value
        result = sim.step(tau)
        terms = result.rewards
        rewards[:, k] = terms.total
        step_infos["reward_potential"][:, k] = terms.potential
        step_infos["reward_effort"][:, k] = terms.effort
        step_infos["reward_collision"][:, k] = terms.collision
        step_infos["collisions"][:, k] = terms.collisions
        record(k + 1, result)
    wall = time.perf_counter() - start
    heading = sim.estimate_bank["heading"][rows][:, : steps + 1]
    return Rollout(config=config, policy_name=getattr(policy, "name", type(policy).__name__),
                   seeds=seeds, track=sim.track, time=np.arange(steps + 1) * config.control_dt,
                   states=states, estimate_position=estimate,
                   estimate_velocity=estimate_velocity, estimate_heading=heading.copy(),
                   torques=torques, rewards=rewards, metrics=metrics, step_infos=step_infos,
                   inertia=sim.plant.mass_matrix_diagonal().copy(), wall_time=wall,
                   diagnostics=diagnostics)
