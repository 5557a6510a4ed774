"""Batched rollouts: many seeds of one configuration in one :class:`FleetSimulator`.

Sub-environment ``b`` of ``rollout(config, policy, seeds)`` is exactly the episode that
``fleet_env.parallel_env(**config)`` runs after ``reset(seed=seeds[b])`` with
``policy.reset(seeds[b])``: the core is reset with ``np.random.default_rng(seeds[b])`` and
stepped with the policy's actions, turned into torques by the config's action interface
(:class:`fleet_env.actions.ActionMap`; the identity in the default torque mode). The harness, not the policy, reads the simulator's state:
the result is a :class:`fleet_env.recording.EpisodeRecord` with B = ``len(seeds)``, filled by
the same :class:`~fleet_env.recording.EpisodeRecorder` as a single env's
:func:`~fleet_env.recording.record_episode`, for the metrics, the figures and the reports.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np

from baselines.policies.protocol import Policy
from fleet_env.actions import ActionMap
from fleet_env.config import FleetConfig
from fleet_env.recording import EpisodeRecord, EpisodeRecorder, potential_gains_of
from fleet_env.sim import METRIC_KEYS, FleetSimulator
from fleet_env.tasks import REWARD_KEYS

STEP_COLUMNS = METRIC_KEYS + REWARD_KEYS   # what every step records (infos keys)


def _checked_torques(policy: Policy, observations: np.ndarray, config: FleetConfig,
                     seeds: list[int], step: int) -> np.ndarray:
    """The policy's actions (B, N, 2), through float32 like the PettingZoo view's actions."""
    # actions pass through float32, the action space's dtype, exactly as the PettingZoo
    # view receives them from ``policy.act``: env b is then bit-for-bit a ParallelEnv
    tau = np.asarray(policy.act_batch(observations)).astype(np.float32).astype(np.float64)
    if not np.isfinite(tau).all():
        env, agent = np.argwhere(~np.isfinite(tau).all(axis=-1))[0]
        raise FloatingPointError(
            f"{getattr(policy, 'name', 'policy')} produced a non-finite action for "
            f"{config.agents[agent]!r} in env {env} (seed {seeds[env]}) at step {step}: "
            f"{tau[env, agent]}")
    return tau


def rollout(config: FleetConfig, policy: Policy, seeds: Sequence[int]) -> EpisodeRecord:
    """Run one episode per seed, all in one batched simulator, and record every step.

    Raises ``FloatingPointError`` when the policy produces a non-finite action. The record's
    label is the policy's name and its ``potential_gains`` the policy's (SPEC §4.1).
    """
    seeds = [int(s) for s in seeds]
    sim = FleetSimulator(config, num_envs=len(seeds))
    for index, seed in enumerate(seeds):
        sim.reset_env(index, np.random.default_rng(seed))
    bind = getattr(policy, "bind_obstacle_map", None)
    if callable(bind):        # a reference controller that knows the obstacle map
        bind(sim.known_obstacles)
    actions = ActionMap(config, len(seeds))
    actions.reset_envs(range(len(seeds)), seeds)
    policy.reset(seeds)
    recorder = EpisodeRecorder(sim, getattr(policy, "name", type(policy).__name__),
                               potential_gains_of(policy, config))
    result = sim.observe()
    recorder.start(result.metrics)
    start = time.perf_counter()
    for k in range(sim.n_steps):
        actions.observe(result.observations)
        action = _checked_torques(policy, result.observations, config, seeds, k)
        tau = actions.torques(action, sim.follower_states[..., 3:])
        diagnostics = policy.diagnostics()
        result = sim.step(tau)
        recorder.add(tau, {key: result.column(key) for key in STEP_COLUMNS},
                     result.terminated, result.truncated, diagnostics)
    return recorder.finish(wall_time=time.perf_counter() - start)
