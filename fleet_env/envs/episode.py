"""Episode bookkeeping on the batched core, shared by every view.

:class:`EpisodeBatch` owns the :class:`~fleet_env.sim.FleetSimulator` of ``B`` environments and
one ``np.random.Generator`` per environment (re-made by a seed, else its stream continues), and
resets any subset of them. :class:`SingleEpisode` is its ``B = 1`` use by the PettingZoo and
the centralized Gymnasium views: the episode's end, and ``infos`` built from one table row per
agent with no per-value work.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from fleet_env.actions import ActionMap
from fleet_env.config import FleetConfig
from fleet_env.envs.validation import check_seed, reset_overrides
from fleet_env.fleet import LIVE
from fleet_env.leader_clock import CLOCK, RATE
from fleet_env.sim import FleetSimulator, StepResult
from fleet_env.tasks import METRIC_KEYS, REWARD_KEYS, TABLE_COLUMNS

REWARD_INFO_KEYS = REWARD_KEYS
INFO_KEYS = METRIC_KEYS + REWARD_INFO_KEYS     # the leading columns of a step's table
_REWARD = TABLE_COLUMNS.index("reward")


def team_rewards(result: StepResult) -> np.ndarray:
    """The sum of the followers' rewards of each env, (B,) float64 (the centralized reward)."""
    return result.table[..., _REWARD].sum(axis=-1)


#: Extra ``infos`` keys of a reactive leader (docs/reactive_leader.md): how far along its
#: planned track it is, in [0, 1], and its pace r in [0, 1] (the same for every follower).
LEADER_INFO_KEYS = ("leader_progress", "leader_rate")


def leader_infos(sim: FleetSimulator) -> dict[str, np.ndarray]:
    """The :data:`LEADER_INFO_KEYS` of every env, (B,) float64 each."""
    return {"leader_progress": sim.leader_progress, "leader_rate": sim.leader_rate}


def info_keys(stepped: bool) -> tuple[str, ...]:
    """The ``infos`` keys after a step (metrics and reward terms) or after a reset (metrics)."""
    return INFO_KEYS if stepped else METRIC_KEYS


class EpisodeBatch:
    """Seeding, resets and steps of ``num_envs`` environments on one batched simulator, with
    the config's action interface (:class:`fleet_env.actions.ActionMap`) in front of it."""

    def __init__(self, config: FleetConfig, num_envs: int, backend: str = "numba") -> None:
        self.config = config
        self.sim = FleetSimulator(config, num_envs, backend)
        self.actions = ActionMap(config, num_envs)
        self.rngs: list[np.random.Generator | None] = [None] * num_envs

    def step(self, actions: np.ndarray, advance: np.ndarray | None = None) -> StepResult:
        """:meth:`FleetSimulator.step` with actions (B, N, 2) in the config's action mode."""
        torques = self.actions.torques(actions, self.sim.follower_states[..., 3:], advance)
        result = self.sim.step(torques, advance)
        self.actions.observe(result.observations)
        return result

    def observe(self) -> StepResult:
        """:meth:`FleetSimulator.observe`, the observations noted for the action interface."""
        result = self.sim.observe()
        self.actions.observe(result.observations)
        return result

    def reset(self, envs: Sequence[int], seeds: Sequence[int | None] | None = None,
              poses: Sequence[np.ndarray | None] | None = None,
              velocities: Sequence[np.ndarray | None] | None = None) -> None:
        """Start new episodes in the envs ``envs``; ``seeds[k]`` (for ``envs[k]``) re-creates
        that env's generator, ``None`` continues its stream (a fresh one the first time).
        ``poses[k]`` (N, 3) / ``velocities[k]`` (N, 2), where not None, override the starts.

        A loop over the envs being reset (each draws from its own generator), never over the
        envs of a step."""
        for k, b in enumerate(envs):
            seed = None if seeds is None else seeds[k]
            if seed is not None or self.rngs[b] is None:
                self.rngs[b] = np.random.default_rng(seed)
            self.sim.reset_env(b, self.rngs[b], None if poses is None else poses[k],
                               None if velocities is None else velocities[k])
        self.actions.reset_envs(envs, seeds)

    def start_overrides(self, options: Any) -> tuple[np.ndarray | None, np.ndarray | None]:
        """One env's validated ``follower_poses``/``follower_velocities`` reset options
        (:func:`~fleet_env.envs.validation.reset_overrides`; positions within the observation
        position limit of the leader's start)."""
        return reset_overrides(options, self.config.n_followers,
                               self.sim.track_of(0).position[0],
                               self.config.observation_position_limit)


class SingleEpisode:
    """Runs episodes of one fleet environment; the views translate its arrays."""

    def __init__(self, config: FleetConfig) -> None:
        self.config = config
        self._batch = EpisodeBatch(config, 1)
        self.sim = self._batch.sim
        self.agents = config.agents
        self.index = {agent: i for i, agent in enumerate(self.agents)}
        self.managed = config.fleet_management
        self.running = False
        self._live = list(self.agents)

    def live_agents(self) -> list[str]:
        """The agents whose robots are live (all of them without fleet management); a new
        list, recomputed only after a reset or a step with fleet events."""
        return list(self._live)

    def _update_live(self) -> None:
        if self.managed:
            status = self.sim.status[0].tolist()
            self._live = [a for a, s in zip(self.agents, status) if s == LIVE]

    def fleet_torques(self, torques: np.ndarray, agents: Sequence[str]) -> np.ndarray:
        """The (N, 2) torques of all followers from those of the acting ``agents`` (the
        others' are ignored by the step: absent and failed robots do not drive)."""
        if len(agents) == len(self.agents):
            return torques
        full = np.zeros((len(self.agents), 2))
        full[[self.index[a] for a in agents]] = torques
        return full

    @property
    def last_torques(self) -> np.ndarray | None:
        """The wheel torques (N, 2) [N m] the last step applied (before the simulator's
        clipping): the actions themselves in torque mode, else what the action interface
        made of them (:class:`fleet_env.actions.ActionMap`)."""
        torques = self._batch.actions.last_torques
        return None if torques is None else torques[0]

    @property
    def rng(self) -> np.random.Generator | None:
        """The episode's generator (made by the first ``reset``)."""
        return self._batch.rngs[0]

    def reset(self, seed: int | None, options: dict[str, Any] | None) -> StepResult:
        """Start an episode; a seed re-creates the generator, else its stream continues."""
        seed = check_seed(seed)
        poses, velocities = self._batch.start_overrides(options)
        self._batch.reset((0,), (seed,), (poses,), (velocities,))
        self.running = True
        self._update_live()
        return self._batch.observe()

    def step(self, torques: np.ndarray) -> StepResult:
        """Advance with actions (N, 2) (wheel torques in torque mode): finite torques are
        clipped to the limits (counted in ``clipped_torques``); NaN/inf raise ``ValueError``
        naming the agent, and leave the state unchanged."""
        if not self.running:
            raise RuntimeError("step() called before reset() or after the episode ended; "
                               "call reset() first")
        result = self._batch.step(torques[None])
        if result.ends[0, 0] or result.ends[1, 0]:
            self.running = False
        if self.sim.events_due:
            self._update_live()
        return result

    def info_columns(self, result: StepResult, stepped: bool) -> dict[str, np.ndarray]:
        """Info values as (N,) float64 arrays; the reward terms only after a step."""
        row = result.table[0]
        columns = {key: row[:, col] for col, key in enumerate(info_keys(stepped))}
        if self.managed:
            columns["alive"] = self.sim.status[0] == LIVE
        if self.config.reactive:
            n = len(self.agents)
            columns.update({k: np.full(n, v[0]) for k, v in leader_infos(self.sim).items()})
        return columns

    def rewards_and_infos(self, result: StepResult, stepped: bool
                          ) -> tuple[list[float], list[dict[str, float]]]:
        """Per-agent rewards and info dicts of python floats (one ``tolist`` for all). The
        keys are the same after a reset, with the reward terms 0.0 (nothing earned yet), so
        that clients which fix their info spec at a reset (TorchRL) see one set of keys."""
        rows = result.table[0].tolist()
        if stepped:
            rewards, infos = ([row[_REWARD] for row in rows],
                              [dict(zip(INFO_KEYS, row)) for row in rows])
        else:
            unpaid = dict.fromkeys(REWARD_INFO_KEYS, 0.0)
            rewards, infos = ([0.0] * len(rows),
                              [{**dict(zip(METRIC_KEYS, row)), **unpaid} for row in rows])
        if self.config.reactive:
            clock = self.sim.leader_clock[0].tolist()    # python floats, no array work
            leader = {"leader_progress": min(clock[CLOCK] / self.sim.track_steps, 1.0),
                      "leader_rate": clock[RATE]}
            for info in infos:
                info.update(leader)
        return rewards, infos
