"""Stable-Baselines3 ``VecEnv``: every follower of ``B`` fleets is one sub-env (parameter sharing).

``fleet_env.sb3_vec_env(num_envs=B, ...)`` gives ``B * N`` sub-envs, follower ``i`` of fleet
``b`` at index ``b * N + i``, stepped in one kernel call; no SuperSuit needed. Fleet ``b`` is
``fleet_env.parallel_env(...)`` reset with seed ``seed + b``; its followers see that env's
observations and earn its per-agent rewards. This module imports ``stable_baselines3``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv

from fleet_env.actions import action_bounds
from fleet_env.config import FleetConfig, make_config
from fleet_env.envs.episode import EpisodeBatch
from fleet_env.envs.validation import check_seed, real_batch, refuse_agent_leader
from fleet_env.sim import NonFiniteTorqueError
from fleet_env.tasks import TABLE_COLUMNS

_REWARD = TABLE_COLUMNS.index("reward")


class _NoInfo(dict):
    """The empty ``info`` of a sub-env with nothing to report, shared by all of them (one
    object instead of ``B * N`` new dicts per step). Reading works as for ``{}``; writing
    raises: ``copy()`` it first (SB3's wrappers only write into the infos of ended sub-envs,
    which are fresh dicts)."""

    def _read_only(self, *args: Any, **kwargs: Any) -> None:
        raise TypeError("this sub-env's info is a shared read-only empty dict; copy() it "
                        "before adding keys")

    __setitem__ = __delitem__ = update = setdefault = pop = popitem = clear = _read_only
    __ior__ = _read_only

    def copy(self) -> dict:
        return {}

    def __deepcopy__(self, memo: dict) -> "_NoInfo":
        return self

    def __reduce__(self) -> tuple:
        return (_NoInfo, ())


NO_INFO = _NoInfo()


class FleetSB3VecEnv(VecEnv):
    """``num_envs`` fleets x ``n_followers`` followers as ``num_envs * n_followers`` SB3 sub-envs.

    * ``observation_space``: one follower's observation ``Box(12 + 3k,)`` float32;
      ``action_space``: ``Box(-tau_max, tau_max, (2,))`` wheel torques [N m] (finite values
      clipped and counted), or ``Box(-1, 1, (2,))`` in the velocity and residual action
      modes (docs/action_modes.md); NaN/inf raise ``ValueError`` and values that are not real numbers
      ``TypeError``, naming the sub-env; stepping before ``reset()`` raises ``RuntimeError``).
    * ``step_wait`` returns observations ``(B*N, 12 + 3k)``, rewards ``(B*N,)`` float32,
      dones ``(B*N,)`` (all followers of a fleet end together) and one info dict per sub-env:
      an ended sub-env's has ``terminal_observation`` and ``TimeLimit.truncated``, as SB3
      expects; it is then reset within the step (its row is the new episode's first
      observation). The per-agent metrics of the last step are in :attr:`last_result`.
    * ``seed(s)``: fleet ``b`` is reset with ``s + b`` at the next ``reset()`` (all its
      followers share it); ``set_options`` takes ``follower_poses``/``follower_velocities``
      per fleet (the options of sub-env ``b * N``).

    Keyword arguments are the fields of :class:`fleet_env.config.FleetConfig`; ``backend``
    as for :class:`fleet_env.sim.FleetSimulator`.
    """

    def __init__(self, num_envs: int = 1, config: FleetConfig | None = None, *,
                 backend: str = "numba", **kwargs: Any) -> None:
        self.config = make_config(config, **kwargs)
        refuse_agent_leader(self.config, "SB3 VecEnv")
        self._batch = EpisodeBatch(self.config, num_envs, backend)
        self.num_fleets = num_envs
        self.n = self.config.n_followers
        self.render_mode = None
        low, high = self._batch.sim.layout.bounds()
        super().__init__(num_envs * self.n, spaces.Box(low, high, dtype=np.float32),
                         spaces.Box(*action_bounds(self.config), dtype=np.float32))
        self._actions: np.ndarray | None = None
        self._started = False
        self.last_result = None

    @property
    def simulator(self):
        """The batched core behind this view."""
        return self._batch.sim

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Seed fleet ``b`` with ``seed + b`` at the next reset (``seed``: a non-negative int,
        a numpy integer scalar or None); return each sub-env's seed."""
        seed = check_seed(seed)
        if seed is None:   # fresh entropy, never the global numpy generator
            seed = int(np.random.SeedSequence().generate_state(1)[0])
        self._seeds = [seed + b for b in range(self.num_fleets) for _ in range(self.n)]
        return self._seeds

    def reset(self) -> np.ndarray:
        fleets = range(self.num_fleets)
        seeds = [self._seeds[b * self.n] for b in fleets]
        starts = [self._batch.start_overrides(self._options[b * self.n] or None)
                  for b in fleets]
        self._batch.reset(fleets, seeds, [s[0] for s in starts], [s[1] for s in starts])
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = [{} for _ in range(self.num_envs)]
        self._started = True
        self.last_result = self._batch.observe()
        return self.last_result.observations.reshape(self.num_envs, -1)

    def step_async(self, actions: np.ndarray) -> None:
        if not self._started:   # as the other views: the state is not initialised yet
            raise RuntimeError("step() called before reset(); call reset() first")
        self._actions = actions

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        if self._actions is None:
            raise RuntimeError("step_wait() without step_async(actions)")
        actions, self._actions = self._actions, None
        agents = self.config.agents
        torques = real_batch(actions, agents, "(num_envs, 2)",
                             lambda b, agent: f"sub-env {b * self.n + agents.index(agent)}")
        if torques.shape != (self.num_envs, 2):
            raise ValueError(f"actions must have shape (num_envs, 2) = ({self.num_envs}, 2), "
                             f"got {torques.shape}")
        sim = self._batch.sim
        try:
            result = self._batch.step(torques.reshape(self.num_fleets, self.n, 2))
        except NonFiniteTorqueError as error:
            raise ValueError(f"sub-env {error.env * self.n + error.agent}: {error}") from None
        rewards = result.table[..., _REWARD].reshape(-1).astype(np.float32)
        ended = result.ends[0] | result.ends[1]
        dones = np.repeat(ended, self.n)
        infos: list[dict[str, Any]] = [NO_INFO] * self.num_envs
        if ended.any():
            fleets = np.flatnonzero(ended)
            truncated = (result.ends[1] & ~result.ends[0]).tolist()
            for b in fleets:
                for i in range(self.n):
                    infos[b * self.n + i] = {
                        "terminal_observation": result.observations[b, i].copy(),
                        "TimeLimit.truncated": truncated[b]}
            self._batch.reset(fleets)
            sim.refresh(result, ended)
        self.last_result = result
        return result.observations.reshape(self.num_envs, -1), rewards, dones, infos

    def close(self) -> None:
        """Nothing to release: the sub-envs are arrays of one in-process simulator."""

    # Sub-envs are rows of one simulator, not objects: attributes are this view's.
    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [getattr(self, attr_name)] * len(list(self._get_indices(indices)))

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        if len(list(self._get_indices(indices))) != self.num_envs:
            raise ValueError("the sub-envs share one batched simulator: set an attribute on "
                             "all of them (indices=None)")
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: Any = None,
                   **method_kwargs: Any) -> list[Any]:
        """Calls this view's method once (all sub-envs share it) and repeats its result."""
        count = len(list(self._get_indices(indices)))
        return [getattr(self, method_name)(*method_args, **method_kwargs)] * count

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False] * len(list(self._get_indices(indices)))
