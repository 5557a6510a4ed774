"""Adapters between the policy protocol and Stable-Baselines3's ``predict`` style.

SuperSuit's ``pettingzoo_env_to_vec_env_v1`` + ``concat_vec_envs_v1`` flatten ``B`` fleet envs
of ``N`` followers into ``B * N`` vector entries, env-major (entry ``b * N + i`` is follower
``i`` of env ``b``). :class:`PredictAdapter` lets a reference policy run where SB3 expects a
model (e.g. ``stable_baselines3.common.evaluation.evaluate_policy``); :class:`ModelPolicy`
lets an SB3 model (anything with ``predict``) run where a :class:`~baselines.policies.protocol.Policy`
is expected (e.g. the batched rollouts of :mod:`baselines.evaluation.rollout`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from baselines.policies.protocol import BatchedPolicy, EnvSpec


class PredictAdapter:
    """A batched policy seen through ``predict(observation, state, episode_start,
    deterministic) -> (actions, state)`` on ``B * N`` flattened follower observations.

    Sub-environments whose ``episode_start`` flag is set restart the policy's per-episode
    state (fresh seeds from the policy's generator).
    """

    def __init__(self, policy: BatchedPolicy, num_envs: int, seed: int | None = None) -> None:
        self.policy = policy
        self.num_envs = num_envs
        self.n_agents = len(policy.agents)
        policy.reset(None if seed is None else [seed + b for b in range(num_envs)])

    def predict(self, observation: np.ndarray, state: Any = None,
                episode_start: np.ndarray | None = None, deterministic: bool = True
                ) -> tuple[np.ndarray, None]:
        b, n = self.num_envs, self.n_agents
        obs = np.asarray(observation)
        if obs.shape[0] != b * n:
            raise ValueError(f"expected {b * n} observations (B * N, env-major), got "
                             f"{obs.shape[0]}")
        if episode_start is not None:
            starts = np.asarray(episode_start, dtype=bool).reshape(b, n).any(axis=1)
            if starts.any():
                self.policy.reset_envs(np.flatnonzero(starts))
        actions = self.policy.act_batch(obs.reshape(b, n, -1))
        return actions.reshape(b * n, 2).astype(np.float32), None


class ModelPolicy:
    """An SB3 model (or any object with ``predict``) as a stateless
    :class:`~baselines.policies.protocol.Policy` over (B, N, D) observations (deterministic actions).

    ``centralized=False`` (parameter sharing): the model sees one follower's observation
    ``(D,)`` and returns its ``(2,)`` action, so the batch is predicted as ``B * N`` rows;
    ``centralized=True``: the model sees the concatenated ``(N * D,)`` observation of a fleet
    and returns ``(2N,)`` (the ``fleet_env/LeaderFollower-v0`` view). ``preprocess`` maps the
    flattened observations before ``predict`` (e.g. ``VecNormalize.normalize_obs`` of the
    training run); actions are multiplied by ``action_scale`` (e.g. the torque limit for a
    model trained on actions rescaled to [-1, 1]) and clipped to the env's action bounds
    (the torque limit, or [-1, 1] in the velocity and residual action modes).
    """

    def __init__(self, model: Any, spec: EnvSpec, name: str = "sb3_model", *,
                 centralized: bool = False,
                 preprocess: Callable[[np.ndarray], np.ndarray] | None = None,
                 action_scale: float = 1.0) -> None:
        if not np.isfinite(action_scale) or action_scale <= 0:
            raise ValueError(f"action_scale must be a finite number > 0, got {action_scale!r}")
        self.model = model
        self.spec = spec
        self.agents = spec.agents
        self.name = name
        self.centralized = bool(centralized)
        self.decentralized = not self.centralized
        self.preprocess = preprocess
        self.action_scale = float(action_scale)

    def reset(self, seed: int | Sequence[int | None] | None = None) -> None:
        """Nothing to reset: a feed-forward SB3 policy keeps no episode state."""

    def act_batch(self, observations: np.ndarray) -> np.ndarray:
        obs = np.asarray(observations, dtype=np.float32)
        if obs.ndim != 3 or obs.shape[1:] != (len(self.agents), self.spec.layout.size):
            raise ValueError(f"{self.name}: observations must have shape (B, "
                             f"{len(self.agents)}, {self.spec.layout.size}), got {obs.shape}")
        b, n, size = obs.shape
        flat = obs.reshape(b, n * size) if self.centralized else obs.reshape(b * n, size)
        if self.preprocess is not None:
            flat = self.preprocess(flat)
        actions, _ = self.model.predict(flat, deterministic=True)
        torques = np.asarray(actions, dtype=np.float64).reshape(b, n, 2) * self.action_scale
        limit = self.spec.torque_limit if self.spec.action_mode == "torque" else 1.0
        return np.clip(torques, -limit, limit)

    def act(self, observations: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        stacked = np.stack([np.asarray(observations[a]) for a in self.agents])[None]
        actions = self.act_batch(stacked)[0].astype(np.float32)
        return {a: actions[i] for i, a in enumerate(self.agents)}

    def diagnostics(self) -> dict[str, np.ndarray]:
        return {}
