"""Stable-Baselines3 ``VecEnv`` pieces the training runs need and SB3 does not ship: actions in
[-1, 1], an observation feature map that also maps ``terminal_observation``, and the
concatenation of several VecEnvs (fleets of different scenarios in one rollout). This module
imports ``stable_baselines3`` (the ``rl`` extra)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from baselines.policies.features import FeatureMap


class UnitActions(VecEnvWrapper):
    """Actions in [-1, 1] for a VecEnv whose action space is ``Box(-limit, limit)`` with one
    symmetric bound (the torque limit); the env gets ``action * limit``."""

    def __init__(self, venv: VecEnv) -> None:
        space = venv.action_space
        if not (np.all(space.high == space.high.flat[0]) and np.all(space.low == -space.high)):
            raise ValueError(f"UnitActions needs symmetric equal bounds, got {space}")
        self.scale = float(space.high.flat[0])
        super().__init__(venv, action_space=spaces.Box(-1.0, 1.0, space.shape, dtype=np.float32))

    def step_async(self, actions: np.ndarray) -> None:
        self.venv.step_async(np.asarray(actions, dtype=np.float64) * self.scale)

    def step_wait(self):
        return self.venv.step_wait()

    def reset(self):
        return self.venv.reset()


class MapObservations(VecEnvWrapper):
    """Observations (and the ``terminal_observation`` of ended sub-envs, which SB3 bootstraps
    truncated episodes from) through a feature map of the same shape."""

    def __init__(self, venv: VecEnv, features: FeatureMap) -> None:
        self.features = features
        super().__init__(venv)

    def reset(self):
        return self.features(self.venv.reset())

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        for index in np.flatnonzero(dones):
            infos[index] = dict(infos[index])
            infos[index]["terminal_observation"] = self.features(
                infos[index]["terminal_observation"])
        return self.features(obs), rewards, dones, infos


class ConcatVecEnv(VecEnv):
    """Several VecEnvs of equal spaces as one: sub-env ``j`` of part ``k`` is sub-env
    ``offset_k + j``. ``seed(s)`` seeds part ``k`` with ``s + 1000 * k``."""

    def __init__(self, parts: Sequence[VecEnv]) -> None:
        if not parts:
            raise ValueError("ConcatVecEnv needs at least one VecEnv")
        first = parts[0]
        for part in parts[1:]:
            if (part.observation_space != first.observation_space
                    or part.action_space != first.action_space):
                raise ValueError("ConcatVecEnv parts must have the same spaces")
        self.parts = list(parts)
        self._edges = np.cumsum([0] + [p.num_envs for p in parts])
        super().__init__(int(self._edges[-1]), first.observation_space, first.action_space)

    def _slices(self):
        return [slice(a, b) for a, b in zip(self._edges[:-1], self._edges[1:])]

    def seed(self, seed: int | None = None) -> list[int | None]:
        seeds: list[int | None] = []
        for k, part in enumerate(self.parts):
            seeds += list(part.seed(None if seed is None else seed + 1000 * k))
        return seeds

    def set_options(self, options: list[dict] | dict | None = None) -> None:
        rows = options if isinstance(options, list) else [options] * self.num_envs
        for part, sl in zip(self.parts, self._slices()):
            part.set_options(rows[sl])

    def reset(self) -> np.ndarray:
        return np.concatenate([part.reset() for part in self.parts])

    def step_async(self, actions: np.ndarray) -> None:
        for part, rows in zip(self.parts, self._slices()):
            part.step_async(actions[rows])

    def step_wait(self):
        results = [part.step_wait() for part in self.parts]
        infos: list[dict[str, Any]] = []
        for result in results:
            infos += list(result[3])
        return (np.concatenate([r[0] for r in results]), np.concatenate([r[1] for r in results]),
                np.concatenate([r[2] for r in results]), infos)

    def close(self) -> None:
        for part in self.parts:
            part.close()

    def _each(self, indices: Any):
        wanted = set(self._get_indices(indices))
        for part, rows in zip(self.parts, self._slices()):
            local = [i - rows.start for i in range(rows.start, rows.stop) if i in wanted]
            if local:
                yield part, local

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [value for part, local in self._each(indices)
                for value in part.get_attr(attr_name, local)]

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        for part, local in self._each(indices):
            part.set_attr(attr_name, value, None if len(local) == part.num_envs else local)

    def env_method(self, method_name: str, *method_args: Any, indices: Any = None,
                   **method_kwargs: Any) -> list[Any]:
        return [value for part, local in self._each(indices)
                for value in part.env_method(method_name, *method_args, indices=local,
                                             **method_kwargs)]

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [value for part, local in self._each(indices)
                for value in part.env_is_wrapped(wrapper_class, local)]
