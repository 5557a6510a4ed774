"""The policy protocol shared by the reference controllers and learned policies.

A policy acts for every follower of a fleet environment from the followers' own observations:

* ``reset(seed)`` starts new episodes; ``seed`` is an int, ``None`` or a sequence of seeds,
  one per sub-environment of a batched rollout (the batch size ``B`` is its length);
* ``act(observations: dict[agent, (D,)]) -> dict[agent, (2,)]``: the PettingZoo form (B = 1);
* ``act_batch(observations (B, N, D)) -> (B, N, 2)``: the batched form, the same law.

Per-agent internal state (NN weights, reference models) is shaped (B, N, ...), kept across
steps and reset per episode; ``reset_envs(indices, seeds)`` restarts single sub-environments
(vector envs with autoreset). Env ``b`` of ``reset([s_0, ..., s_{B-1}])`` behaves exactly like
a policy reset with ``s_b``, so a batched rollout of many seeds equals that many single runs.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np

# the reference controllers' base lives in fleet_env (the residual action mode uses them)
from fleet_env.control.policies.base import (  # noqa: F401
    BatchedPolicy,
    EnvSpec,
    _config_of,
    _field_names,
    _seed_list,
)


@runtime_checkable
class Policy(Protocol):
    """Every member the evaluation harness, the rollouts and the env adapters use.

    The reference controllers (:class:`BatchedPolicy`) and learned policies
    (:class:`~baselines.policies.predict.ModelPolicy`) implement all of it; a policy of your
    own must too (:func:`check_policy` names what is missing).

    Attributes
    ----------
    name : a short name for messages and tables
    agents : agent names in observation order
    """

    name: str
    agents: tuple[str, ...]

    def reset(self, seed: int | Sequence[int | None] | None = None) -> None:
        """Start ``len(seed)`` episodes (one for an int or ``None``)."""

    def act(self, observations: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """PettingZoo form: ``{agent: obs (D,)}`` -> ``{agent: action (2,)}`` (wheel torques
        ``[tau_right, tau_left]`` in the env's default ``action_mode="torque"``)."""

    def act_batch(self, observations: np.ndarray) -> np.ndarray:
        """Batched form: observations (B, N, D) -> actions (B, N, 2) in the env's action
        mode (docs/action_modes.md)."""

    def diagnostics(self) -> dict[str, np.ndarray]:
        """Internal per-agent quantities of the last step, name -> (B, N)."""


#: The members of :class:`Policy`, in declaration order.
POLICY_MEMBERS = ("name", "agents", "reset", "act", "act_batch", "diagnostics")
_METHODS = frozenset(POLICY_MEMBERS[2:])


def check_policy(policy: Any, label: str = "policy") -> Any:
    """Return ``policy`` if it has every member of :class:`Policy`, else raise ``TypeError``
    naming the missing members (and what is not callable)."""
    missing = [m for m in POLICY_MEMBERS if not hasattr(policy, m)]
    not_callable = [m for m in _METHODS - set(missing) if not callable(getattr(policy, m))]
    if missing or not_callable:
        parts = [f"lacks {', '.join(missing)}"] if missing else []
        parts += [f"{', '.join(sorted(not_callable))} not callable"] if not_callable else []
        raise TypeError(f"{label} ({type(policy).__name__}) is not a Policy: "
                        f"{'; '.join(parts)} (members: {', '.join(POLICY_MEMBERS)})")
    return policy


def looks_like_policy(value: Any) -> bool:
    """True for an object that means to be a policy (it has some member beyond
    ``__call__``), so that a missing member is reported rather than taken for a factory."""
    return any(hasattr(value, m) for m in ("act", "act_batch", "reset", "agents"))


__all__ = ["POLICY_MEMBERS", "BatchedPolicy", "EnvSpec", "Policy", "check_policy",
           "looks_like_policy"]
