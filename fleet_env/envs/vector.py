"""Gymnasium ``VectorEnv`` of the centralized task: ``B`` fleets stepped in one kernel call.

``fleet_env.vector_env(num_envs=B, ...)`` or ``gym.make_vec("fleet_env/LeaderFollower-v0",
num_envs=B)``. Sub-env ``b`` is exactly ``gym.make("fleet_env/LeaderFollower-v0")`` reset with
seed ``seed + b``: same physics, rewards, observations and ``infos``, the same random streams.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from fleet_env.actions import action_bounds
from fleet_env.config import FleetConfig, make_config
from fleet_env.envs.episode import EpisodeBatch, info_keys, leader_infos, team_rewards
from fleet_env.envs.validation import (
    check_option_keys,
    check_seed,
    describe,
    option_values,
    real_batch,
    refuse_agent_leader,
)
from fleet_env.fleet import LIVE
from fleet_env.sim import StepResult
from fleet_env.tasks import METRIC_KEYS
from fleet_env.validation import is_integer


def vector_seeds(seed: int | list[int | None] | None, num_envs: int) -> list[int | None]:
    """Gymnasium's convention: an int seeds sub-env ``b`` with ``seed + b``; a list (or tuple)
    gives one seed per sub-env; ``None`` continues every sub-env's stream (fresh the first
    time). Seeds are non-negative ints or numpy integer scalars; anything else raises naming
    the seed (``seed[k]`` in a list)."""
    if isinstance(seed, (list, tuple)):
        if len(seed) != num_envs:
            raise ValueError(f"seed must be a non-negative int, a numpy integer scalar, None or "
                             f"a list of num_envs = {num_envs} of those, got {len(seed)} seeds")
        return [check_seed(s, f"seed[{k}]") for k, s in enumerate(seed)]
    if seed is not None and not is_integer(seed):
        raise TypeError(f"seed must be a non-negative int, a numpy integer scalar, None or a "
                        f"list of num_envs = {num_envs} of those, got {describe(seed)}: "
                        f"{seed!r}")
    first = check_seed(seed)
    return [None if first is None else first + b for b in range(num_envs)]


class FleetVectorEnv(VectorEnv):
    """``num_envs`` copies of :class:`fleet_env.envs.CentralizedFleetEnv` in contiguous arrays.

    * Observations ``(B, N * (12 + 3k))`` float32; actions ``(B, 2N)``: wheel torques [N m]
      in ``action_mode="torque"`` (finite values clipped to the limit and counted), else the
      normalised velocity or residual actions in [-1, 1] (docs/action_modes.md); NaN/inf
      raise ``ValueError`` and values that are not real numbers ``TypeError``, naming the
      sub-env and agent; rewards ``(B,)`` float64, the sum of each fleet's follower rewards.
    * :meth:`state`: the global state ``(B, 6N + 12)`` float32, row ``b`` the
      ParallelEnv's ``state()`` of sub-env ``b`` (``single_state_space``, ``state_space``).
    * ``infos``: Gymnasium vector-env dicts, every per-agent key as ``(B, N)`` float64 with its
      ``"_key"`` mask ``(B,)``; the reward terms are present (mask True) for sub-envs that
      stepped, absent for those that were reset instead.
    * Autoreset (``metadata["autoreset_mode"]``): ``NEXT_STEP`` (default): the step after an
      episode ended resets that sub-env and returns its first observation, reward 0,
      ``terminated = truncated = False``, ignoring its action. ``SAME_STEP``: the ended
      sub-env is reset within the step; ``infos["final_obs"]`` and ``infos["final_info"]`` hold
      its last observation and infos. ``DISABLED``: reset ended sub-envs with
      ``reset(options={"reset_mask": mask})``; stepping one before raises ``RuntimeError``.
    * ``reset(seed, options)``: ``seed`` as :func:`vector_seeds`; ``options`` may hold
      ``reset_mask`` (B,) bool, ``follower_poses`` (B, N, 3) and ``follower_velocities``
      (B, N, 2).

    Keyword arguments are the fields of :class:`fleet_env.config.FleetConfig`; ``backend``
    selects the kernel (``"numba"``) or the numpy reference (``"numpy"``).
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 1, config: FleetConfig | None = None, *,
                 autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
                 backend: str = "numba", render_mode: str | None = None,
                 **kwargs: Any) -> None:
        if render_mode is not None:
            raise ValueError(f"the vector env does not render (render_mode={render_mode!r}); "
                             f"render a single env, e.g. fleet_env.parallel_env(render_mode=...)")
        self.config = make_config(config, **kwargs)
        refuse_agent_leader(self.config, "vector env")
        self._batch = EpisodeBatch(self.config, num_envs, backend)
        self.num_envs = num_envs
        self.autoreset_mode = AutoresetMode(autoreset_mode)
        self.metadata = {**self.metadata, "autoreset_mode": self.autoreset_mode,
                         "render_fps": 1.0 / self.config.control_dt}
        self.render_mode = render_mode
        n = self.config.n_followers
        low, high = self._batch.sim.layout.bounds()
        action_low, action_high = action_bounds(self.config)
        self.single_observation_space = spaces.Box(np.tile(low, n), np.tile(high, n),
                                                   dtype=np.float32)
        self.single_action_space = spaces.Box(np.tile(action_low, n), np.tile(action_high, n),
                                              dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.single_state_space = spaces.Box(-np.inf, np.inf, (self._batch.sim.state_size,),
                                             dtype=np.float32)
        self.state_space = batch_space(self.single_state_space, num_envs)
        self._ended = np.zeros(num_envs, dtype=bool)   # episode over, reset pending
        self._started = False

    @property
    def simulator(self):
        """The batched core behind this view."""
        return self._batch.sim

    @property
    def obstacles(self) -> np.ndarray:
        """Each sub-env's obstacle discs now, (num_envs, M, 3) ``[x, y, radius]`` [m]
        (docs/obstacles.md; padding rows have radius 0). A copy."""
        return self._batch.sim.world.discs.copy()

    @property
    def np_random_generators(self) -> tuple[np.random.Generator | None, ...]:
        """Each sub-env's generator (``None`` before its first reset)."""
        return tuple(self._batch.rngs)

    # ------------------------------------------------------------------ reset
    def reset(self, *, seed: int | list[int | None] | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        b = self.num_envs
        seeds = vector_seeds(seed, b)
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if mask is None:
            mask = np.ones(b, dtype=bool)
        else:
            mask = np.asarray(mask)
            if mask.shape != (b,) or mask.dtype != np.bool_ or not mask.any():
                raise ValueError(f"options['reset_mask'] must be a (num_envs,) = ({b},) bool "
                                 f"array with at least one True, got {mask!r}")
        envs = np.flatnonzero(mask)
        poses, velocities = self._start_overrides(options, envs)
        self._batch.reset(envs, [seeds[e] for e in envs], poses, velocities)
        self._ended[envs] = False
        self._started = True
        result = self._batch.observe()
        return self._observations(result), self._infos(result, present=mask, stepped=None)

    def state(self) -> np.ndarray:
        """The global state (B, 6N + 12) float32 of every sub-env, row ``b`` equal to
        :meth:`fleet_env.envs.FleetParallelEnv.state` of sub-env ``b``."""
        if not self._started:
            raise RuntimeError("state() called before reset(); call reset() first")
        return self._batch.sim.global_state().astype(np.float32)

    def _start_overrides(self, options: dict[str, Any], envs: np.ndarray
                         ) -> tuple[list[np.ndarray | None], list[np.ndarray | None]]:
        """Per reset env, the validated ``follower_poses``/``follower_velocities`` rows."""
        n = self.config.n_followers
        check_option_keys(options)
        batched = {}
        for key, width in (("follower_poses", 3), ("follower_velocities", 2)):
            value = option_values(options, key)
            if value is not None:
                if value.shape != (self.num_envs, n, width):
                    raise ValueError(f"reset option {key!r} must have shape (num_envs, "
                                     f"n_followers, {width}) = ({self.num_envs}, {n}, {width}), "
                                     f"got {value.shape}")
                batched[key] = value
        checked = [self._batch.start_overrides({k: v[e] for k, v in batched.items()})
                   for e in envs]
        return [c[0] for c in checked], [c[1] for c in checked]

    # ------------------------------------------------------------------ step
    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                          dict[str, Any]]:
        if not self._started:
            raise RuntimeError("step() called before reset(); call reset() first")
        torques = self._torques(actions)
        batch = self._batch
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            pending = self._ended.copy()
            if pending.any():
                batch.actions.check(torques, ~pending)   # before the resets draw random numbers
                batch.reset(np.flatnonzero(pending))
                result = batch.step(torques, advance=~pending)
            else:
                result = batch.step(torques)
            rewards = team_rewards(result)
            ends = result.ends.copy()
            if pending.any():
                rewards[pending] = 0.0
                ends[:, pending] = False
            infos = self._infos(result, present=np.ones(self.num_envs, dtype=bool),
                                stepped=~pending)
            self._ended = ends[0] | ends[1]
            return self._observations(result), rewards, ends[0], ends[1], infos

        if self.autoreset_mode == AutoresetMode.DISABLED and self._ended.any():
            raise RuntimeError(f"sub-env(s) {np.flatnonzero(self._ended).tolist()} ended; reset "
                               f"them with reset(options={{'reset_mask': mask}}) before stepping")
        result = batch.step(torques)
        rewards = team_rewards(result)
        ends = result.ends.copy()
        done = ends[0] | ends[1]
        final = None
        if self.autoreset_mode == AutoresetMode.SAME_STEP and done.any():
            final = self._final(result, done)
            self._batch.reset(np.flatnonzero(done))
            batch.sim.refresh(result, done)
            stepped = ~done
        else:
            stepped = np.ones(self.num_envs, dtype=bool)
            self._ended = done
        infos = self._infos(result, present=np.ones(self.num_envs, dtype=bool), stepped=stepped)
        if final is not None:
            infos.update(final)
        return self._observations(result), rewards, ends[0], ends[1], infos

    def _torques(self, actions: Any) -> np.ndarray:
        n = self.config.n_followers
        array = real_batch(actions, self.config.agents, "(num_envs, 2 * n_followers)",
                           lambda b, agent: f"sub-env {b}, {agent!r},")
        if array.shape != (self.num_envs, 2 * n):
            pair = ", ".join(self._batch.actions.fields)
            raise ValueError(f"actions must have shape (num_envs, 2 * n_followers) = "
                             f"({self.num_envs}, {2 * n}) = [{pair}] per follower, "
                             f"got shape {array.shape}")
        return array.reshape(self.num_envs, n, 2)

    # ------------------------------------------------------------------ outputs
    def _observations(self, result: StepResult) -> np.ndarray:
        return result.observations.reshape(self.num_envs, -1)

    def _infos(self, result: StepResult, present: np.ndarray, stepped: np.ndarray | None
               ) -> dict[str, np.ndarray]:
        """Vector infos of the envs in ``present``; the reward keys only for ``stepped`` ones
        (``None``: a reset, metrics only). Absent entries are zero, as Gymnasium's own vector
        envs fill them."""
        infos: dict[str, np.ndarray] = {}
        for col, key in enumerate(info_keys(stepped is not None)):
            mask = present if key in METRIC_KEYS else stepped
            values = result.table[..., col]
            if not mask.all():
                values = np.where(mask[:, None], values, 0.0)
            infos[key] = values
            infos[f"_{key}"] = mask.copy()
        if self.config.fleet_management:    # which robots are live (docs/fleet_management.md)
            infos["alive"] = self._batch.sim.status == LIVE
            infos["_alive"] = present.copy()
        if self.config.reactive:            # the leader's progress and pace, (B,) each
            for key, values in leader_infos(self._batch.sim).items():
                infos[key] = np.where(present, values, 0.0)
                infos[f"_{key}"] = present.copy()
        return infos

    def _final(self, result: StepResult, done: np.ndarray) -> dict[str, Any]:
        """``final_obs`` (object array of the ended sub-envs' last observations) and
        ``final_info`` (their last infos), before they are reset."""
        final_obs = np.full(self.num_envs, None, dtype=object)
        observations = result.observations.reshape(self.num_envs, -1)
        for b in np.flatnonzero(done):
            final_obs[b] = observations[b].copy()
        final_info = self._infos(result, present=done, stepped=done)
        final_info = {key: np.array(value) for key, value in final_info.items()}
        return {"final_obs": final_obs, "_final_obs": done.copy(), "final_info": final_info,
                "_final_info": done.copy()}

    def close_extras(self, **kwargs: Any) -> None:
        """Nothing to release: the sub-envs are arrays of one in-process simulator."""


def vector_env(num_envs: int = 1, **kwargs: Any) -> FleetVectorEnv:
    """``num_envs`` fleets as one Gymnasium ``VectorEnv`` (the centralized task); keyword
    arguments are ``FleetConfig`` fields, ``autoreset_mode`` and ``backend``."""
    return FleetVectorEnv(num_envs=num_envs, **kwargs)


__all__ = ["FleetVectorEnv", "vector_env", "vector_seeds"]
