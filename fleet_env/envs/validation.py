"""Input checks at the API boundary: actions and reset options.

Errors name the agent and the field; the array checks are :mod:`fleet_env.validation`'s. Nothing here mutates simulator state, so a rejected call
leaves the environment exactly as it was.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from fleet_env.validation import check_array

TORQUE_FIELDS = ("tau_right", "tau_left")
RESET_OPTION_KEYS = ("follower_poses", "follower_velocities")


def as_torque(agent: str, value: Any) -> np.ndarray:
    """One agent's action as a float64 (2,) array; ``TypeError``/``ValueError`` naming it."""
    array = check_array(f"action of {agent!r} [tau_right, tau_left]", value, (2,), finite=False)
    bad = ~np.isfinite(array)
    if bad.any():
        fields = [TORQUE_FIELDS[k] for k in np.flatnonzero(bad)]
        raise ValueError(f"action of {agent!r} has non-finite {', '.join(fields)}: {array}")
    return array


def torques_from_dict(actions: Any, agents: Sequence[str]) -> np.ndarray:
    """Stack a PettingZoo action dict into (N, 2), checking the agent keys."""
    if not isinstance(actions, Mapping):
        raise TypeError(f"actions must be a dict {{agent: action}}, got {type(actions).__name__}")
    unknown = [a for a in actions if a not in agents]
    if unknown:
        raise ValueError(f"actions for unknown or finished agent(s) {unknown}; "
                         f"live agents are {list(agents)}")
    missing = [a for a in agents if a not in actions]
    if missing:
        raise ValueError(f"missing actions for agent(s) {missing}; every live agent must act")
    return np.stack([as_torque(a, actions[a]) for a in agents])


def stack_action_dict(actions: Any, agents: Sequence[str]) -> np.ndarray:
    """:func:`torques_from_dict` for the step's hot path: one array conversion when the keys
    and shapes are right, else the full per-agent checks (and their errors). Finiteness is
    left to the simulator, which rejects NaN/inf naming the agent and field before it changes
    anything."""
    if type(actions) is dict and len(actions) == len(agents):
        try:
            array = np.array([actions[a] for a in agents], dtype=np.float64)
        except (KeyError, TypeError, ValueError):
            array = None
        if array is not None and array.shape == (len(agents), 2):
            return array
    return torques_from_dict(actions, agents)


def reshape_flat_action(action: Any, agents: Sequence[str]) -> np.ndarray:
    """:func:`torques_from_flat` for the step's hot path (finiteness left to the simulator)."""
    try:
        array = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError):
        array = None
    if array is not None and array.shape == (2 * len(agents),):
        return array.reshape(len(agents), 2)
    return torques_from_flat(action, agents)


def torques_from_flat(action: Any, agents: Sequence[str]) -> np.ndarray:
    """A centralized action (2N,) = [tau_right_0, tau_left_0, tau_right_1, ...] as (N, 2)."""
    array = check_array("action [tau_right, tau_left] per follower", action,
                        (2 * len(agents),), finite=False)
    return np.stack([as_torque(a, array[2 * i:2 * i + 2]) for i, a in enumerate(agents)])


def reset_overrides(options: Any, n: int) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Validate ``reset(options=...)``: optional ``follower_poses`` (n, 3) [x, y, theta] and
    ``follower_velocities`` (n, 2) [v, omega]; other keys not starting with "follower" are
    ignored."""
    if options is None:
        return None, None
    if not isinstance(options, Mapping):
        raise TypeError(f"options must be a dict, got {type(options).__name__}")
    # Other keys are ignored, as Gymnasium and PettingZoo's API test expect; keys that look
    # like ours but are misspelled are rejected so a typo does not pass silently.
    typos = sorted(k for k in options if isinstance(k, str) and k.startswith("follower")
                   and k not in RESET_OPTION_KEYS)
    if typos:
        raise ValueError(f"unknown reset option(s) {typos}; valid: {list(RESET_OPTION_KEYS)}")
    poses = _option_array(options, "follower_poses", (n, 3))
    velocities = _option_array(options, "follower_velocities", (n, 2))
    if poses is not None:
        delta = poses[:, None, :2] - poses[None, :, :2]
        dist = np.hypot(delta[..., 0], delta[..., 1]) + np.eye(n)
        if dist.min() < 1e-6:
            i, j = np.unravel_index(np.argmin(dist), dist.shape)
            raise ValueError(f"follower_poses: follower_{i} and follower_{j} start at the same "
                             f"point; the potential field is singular there (SPEC §3.1)")
    return poses, velocities


def _option_array(options: Mapping, key: str, shape: tuple[int, int]) -> np.ndarray | None:
    if options.get(key) is None:
        return None
    array = check_array(f"reset option {key!r}", options[key], shape, finite=False)
    if not np.isfinite(array).all():
        row = int(np.argwhere(~np.isfinite(array))[0, 0])
        raise ValueError(f"reset option {key!r} has a non-finite entry for follower_{row}")
    return array
