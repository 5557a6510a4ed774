"""Input checks at the API boundary: seeds, actions and reset options.

Errors name the agent and the field (numbers are judged by :mod:`fleet_env.validation`).
Nothing here mutates simulator state, so a rejected call leaves the environment exactly as it was.
"""

from __future__ import annotations

import difflib
import operator
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from fleet_env.validation import is_integer

TORQUE_FIELDS = ("tau_right", "tau_left")
RESET_OPTION_KEYS = ("follower_poses", "follower_velocities")
#: numpy dtype kinds of real numbers: signed and unsigned integers, floating point (no bool,
#: complex, string or object).
REAL_KINDS = "iuf"
_REAL_KIND_SET = frozenset(REAL_KINDS)
_DTYPE_KIND = operator.attrgetter("dtype.kind")
# A reset-option key this close to a known key (or to its short form) is taken for a typo.
_NEAR_MISS = {key.lower(): key for key in RESET_OPTION_KEYS}
_NEAR_MISS.update({key.removeprefix("follower_"): key for key in RESET_OPTION_KEYS})
_NEAR_MISS_CUTOFF = 0.75


def check_seed(seed: Any, name: str = "seed") -> int | None:
    """``seed`` as an int for ``np.random.default_rng``, or None; ``TypeError``/``ValueError``
    naming ``name`` and what is allowed (a non-negative int, a numpy integer scalar or None)."""
    if seed is None:
        return None
    if not is_integer(seed):
        raise TypeError(f"{name} must be a non-negative int, a numpy integer scalar or None, "
                        f"got {type(seed).__name__}: {seed!r}")
    if seed < 0:
        raise ValueError(f"{name} must be a non-negative int, a numpy integer scalar or None, "
                         f"got {seed}")
    return int(seed)


def real_array(value: Any) -> np.ndarray | None:
    """``value`` as a float64 array if it holds only real numbers (integers or floats), else
    None: bool, complex, string, object and ragged input are not torques."""
    try:
        array = np.asarray(value)
    except (TypeError, ValueError):     # ragged nesting
        return None
    if array.dtype.kind not in REAL_KINDS:
        return None
    if isinstance(value, (list, tuple)) and _holds_bool(value):
        return None
    return array.astype(np.float64, copy=False)


def _holds_bool(values: list | tuple) -> bool:
    """Whether a (nested) list holds a bool: numpy turns ``[True, 0.5]`` into floats."""
    return any(isinstance(x, (bool, np.bool_))
               or isinstance(x, (list, tuple)) and _holds_bool(x)
               or isinstance(x, np.ndarray) and x.dtype == np.bool_ for x in values)


def first_non_real(action: Any, agents: Sequence[str]) -> tuple[int, str] | None:
    """Where an action (..., 2N) of ``[tau_right, tau_left]`` pairs is not real numbers: the
    first (row of the leading axes, agent) whose pair is not, judged by the pair's own
    elements (in a complex array: the first with an imaginary part); (0, first agent) if every
    pair is (the container's dtype, e.g. object, is the problem); None if ``action`` has no
    such shape."""
    try:
        pairs = np.asarray(action, dtype=object).reshape(-1, len(agents), 2)
    except ValueError:
        return None
    if np.iscomplexobj(action):
        hits = np.argwhere((pairs.astype(complex).imag != 0).any(axis=-1))
        return (int(hits[0, 0]), agents[hits[0, 1]]) if len(hits) else (0, agents[0])
    for row, fleet in enumerate(pairs):
        for agent, pair in zip(agents, fleet):
            if real_array(pair.tolist()) is None:
                return row, agent
    return 0, agents[0]


def real_batch(actions: Any, agents: Sequence[str], layout: str,
               where: Callable[[int, str], str]) -> np.ndarray:
    """Actions of [tau_right, tau_left] pairs (..., 2N) as a float64 array; ``TypeError``
    naming ``where(row, agent)`` (the agent, or the sub-env) of the first pair that is not real
    numbers. ``layout`` describes the expected shape, for the message."""
    array = real_array(actions)
    if array is None:
        found = first_non_real(actions, agents)
        whose = "action" if found is None else f"action of {where(*found)}"
        raise TypeError(f"{whose} must be real numbers: {layout} wheel torques [N m], got "
                        f"{describe(actions)}: {actions!r}")
    return array


def describe(value: Any) -> str:
    """A value's type, and its numpy dtype where it has one, for error messages."""
    dtype = getattr(value, "dtype", None)
    return type(value).__name__ + ("" if dtype is None else f" of dtype {dtype}")


def as_torque(agent: str, value: Any, fields: Sequence[str] = TORQUE_FIELDS) -> np.ndarray:
    """One agent's action as a float64 (2,) array; ``TypeError``/``ValueError`` naming it and
    the action's ``fields`` (the wheel torques, or those of another ``action_mode``)."""
    pair = f"[{', '.join(fields)}]"
    array = real_array(value)
    if array is None:
        what = " (wheel torques [N m])" if tuple(fields) == TORQUE_FIELDS else ""
        raise TypeError(f"action of {agent!r} must be real numbers {pair}{what}, got "
                        f"{describe(value)}: {value!r}")
    if array.shape != (2,):
        raise ValueError(f"action of {agent!r} must have shape (2,) = {pair}, "
                         f"got shape {array.shape}")
    bad = ~np.isfinite(array)
    if bad.any():
        names = [fields[k] for k in np.flatnonzero(bad)]
        raise ValueError(f"action of {agent!r} has non-finite {', '.join(names)}: {array}")
    return array


def torques_from_dict(actions: Any, agents: Sequence[str],
                      fields: Sequence[str] = TORQUE_FIELDS) -> np.ndarray:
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
    return np.stack([as_torque(a, actions[a], fields) for a in agents])


def stack_action_dict(actions: Any, agents: Sequence[str],
                      fields: Sequence[str] = TORQUE_FIELDS) -> np.ndarray:
    """:func:`torques_from_dict` for the step's hot path: one array conversion when the keys
    and shapes are right, else the full per-agent checks (and their errors). Finiteness is
    left to the simulator, which rejects NaN/inf naming the agent and field before it changes
    anything."""
    if type(actions) is dict and len(actions) == len(agents):
        try:
            values = [actions[a] for a in agents]
        except KeyError:
            values = None
        if values is not None and _plain_real(values):
            try:
                array = np.array(values, dtype=np.float64)
            except ValueError:      # ragged: the per-agent checks name the agent
                array = None
            if array is not None and array.shape == (len(agents), 2):
                return array
    return torques_from_dict(actions, agents, fields)


def _plain_real(values: list[Any]) -> bool:
    """Whether every action in ``values`` is obviously real numbers (real ndarrays, or
    lists/tuples of python floats and ints); else the full per-agent checks run. On every
    step's path: the usual all-ndarray case is one set of dtype kinds."""
    try:
        return _REAL_KIND_SET.issuperset(map(_DTYPE_KIND, values))
    except AttributeError:          # not all arrays: lists of python numbers, or bad input
        pass
    for value in values:
        kind = type(value)
        if kind is np.ndarray:
            if value.dtype.kind not in REAL_KINDS:
                return False
        elif kind is list or kind is tuple:
            for x in value:
                if type(x) is not float and type(x) is not int:
                    return False
        else:
            return False
    return True


def reshape_flat_action(action: Any, agents: Sequence[str]) -> np.ndarray:
    """:func:`torques_from_flat` for the step's hot path (finiteness left to the simulator)."""
    array = real_array(action)
    if array is not None and array.shape == (2 * len(agents),):
        return array.reshape(len(agents), 2)
    return torques_from_flat(action, agents)


def torques_from_flat(action: Any, agents: Sequence[str]) -> np.ndarray:
    """A centralized action (2N,) = [tau_right_0, tau_left_0, tau_right_1, ...] as (N, 2)."""
    array = real_batch(action, agents, f"({2 * len(agents)},) = [tau_right, tau_left] per "
                       f"follower", lambda _, agent: repr(agent))
    if array.shape != (2 * len(agents),):
        raise ValueError(f"action must have shape ({2 * len(agents)},) = [tau_right, tau_left] "
                         f"per follower, got shape {array.shape}")
    return np.stack([as_torque(a, array[2 * i:2 * i + 2]) for i, a in enumerate(agents)])


def check_option_keys(options: Mapping) -> None:
    """Reject reset-option keys that look like a misspelling of ours (``"poses"``,
    ``"Follower_poses"``, ``"follower_pose"``...), suggesting the right key; keys that are
    plainly not ours are left alone, as Gymnasium and PettingZoo's API tests expect."""
    for key in options:
        if not isinstance(key, str) or key in RESET_OPTION_KEYS:
            continue
        close = difflib.get_close_matches(key.lower(), list(_NEAR_MISS), n=1,
                                          cutoff=_NEAR_MISS_CUTOFF)
        if close or key.lower().startswith("follower"):
            hint = f"; did you mean {_NEAR_MISS[close[0]]!r}?" if close else ""
            raise ValueError(f"unknown reset option {key!r}{hint} (valid: "
                             f"{list(RESET_OPTION_KEYS)})")


def reset_overrides(options: Any, n: int, origin: np.ndarray, position_limit: float
                    ) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Validate ``reset(options=...)``: optional ``follower_poses`` (n, 3) [x, y, theta] and
    ``follower_velocities`` (n, 2) [v, omega], finite. Positions must lie within
    ``position_limit`` [m] (the observation's position limit) of ``origin`` (the leader's start
    [x, y]) in x and y: farther, the observation would saturate. Keys that are plainly not ours
    are ignored; near misses of ours raise (:func:`check_option_keys`)."""
    if options is None:
        return None, None
    if not isinstance(options, Mapping):
        raise TypeError(f"options must be a dict, got {type(options).__name__}")
    check_option_keys(options)
    poses = _option_array(options, "follower_poses", (n, 3))
    velocities = _option_array(options, "follower_velocities", (n, 2))
    if poses is not None:
        offset = np.abs(poses[:, :2] - origin).max(axis=-1)
        if offset.max() > position_limit:
            i = int(np.argmax(offset))
            raise ValueError(f"follower_poses: follower_{i} starts at {poses[i, :2].tolist()}, "
                             f"more than observation_position_limit = {position_limit} m from "
                             f"the leader's start {np.asarray(origin).tolist()} in x or y")
        delta = poses[:, None, :2] - poses[None, :, :2]
        dist = np.hypot(delta[..., 0], delta[..., 1]) + np.eye(n)
        if dist.min() < 1e-6:
            i, j = np.unravel_index(np.argmin(dist), dist.shape)
            raise ValueError(f"follower_poses: follower_{i} and follower_{j} start at the same "
                             f"point; the potential field is singular there (SPEC §3.1)")
    return poses, velocities


def option_values(options: Mapping, key: str) -> np.ndarray | None:
    """Reset option ``key`` as a float64 array (None if absent); ``TypeError`` naming it if it
    is not real numbers."""
    if options.get(key) is None:
        return None
    array = real_array(options[key])
    if array is None:
        raise TypeError(f"reset option {key!r} must be real numbers, got "
                        f"{describe(options[key])}")
    return array


def _option_array(options: Mapping, key: str, shape: tuple[int, int]) -> np.ndarray | None:
    array = option_values(options, key)
    if array is None:
        return None
    if array.shape != shape:
        raise ValueError(f"reset option {key!r} must have shape {shape}, got {array.shape}")
    if not np.isfinite(array).all():
        row = int(np.argwhere(~np.isfinite(array))[0, 0])
        raise ValueError(f"reset option {key!r} has a non-finite entry for follower_{row}")
    return array


def refuse_agent_leader(config: Any, view: str) -> None:
    """``ValueError`` for ``leader_mode="agent"`` in a fixed-shape ``view``: the leader agent
    has its own action and observation spaces, which only the PettingZoo views carry."""
    if config.leader_mode == "agent":
        raise ValueError(f"leader_mode='agent' is not available in the {view}: the 'leader' "
                         f"agent has its own action and observation spaces; use the PettingZoo "
                         f"views fleet_env.parallel_env(...) or fleet_env.env(...)")
