"""Every bad input at the env boundary is named, and no error is lost on its way to the caller
(issue 11): exceptions across processes, seeds, actions, reset options, the AEC turn order."""

from __future__ import annotations

import importlib
import inspect
import pickle
import pkgutil

import gymnasium as gym
import numpy as np
import pytest

import baselines
import fleet_env
from baselines.jobs import UsageError
from fleet_env.sim import NonFiniteTorqueError

# An instance of each exception class the project defines, as it is raised; a class that is
# not listed here is built from one message (what a plain ``Exception`` subclass takes).
SAMPLES = {
    NonFiniteTorqueError: NonFiniteTorqueError(1, 2, 0, float("-inf")),
    UsageError: UsageError("--episodes must be a positive int, got 0"),
}


def project_exception_classes() -> set[type]:
    """Every exception class defined in the fleet_env and baselines packages."""
    found = set()
    for package in (fleet_env, baselines):
        for module_info in pkgutil.walk_packages(package.__path__, package.__name__ + "."):
            try:
                module = importlib.import_module(module_info.name)
            except ImportError:     # an optional extra that is not installed
                continue
            for _, cls in inspect.getmembers(module, inspect.isclass):
                if issubclass(cls, BaseException) and cls.__module__ == module.__name__:
                    found.add(cls)
    return found


def assert_survives_a_process_boundary(error: BaseException) -> None:
    """Pickling (a worker's error queue) and ``type(e)(e)`` (how AsyncVectorEnv re-raises)
    keep the type, the message and the fields."""
    cls = type(error)
    for rebuilt in (pickle.loads(pickle.dumps(error)), cls(error)):
        assert type(rebuilt) is cls and str(rebuilt) == str(error), cls
        assert vars(rebuilt) == vars(error), cls


@pytest.mark.parametrize("cls", list(SAMPLES), ids=lambda c: c.__name__)
def test_exceptions_survive_pickling_and_async_vector_env_reraise(cls):
    assert_survives_a_process_boundary(SAMPLES[cls])
    if cls is NonFiniteTorqueError:
        assert "follower_2" in str(SAMPLES[cls]) and "tau_right" in str(SAMPLES[cls])


def test_every_exception_class_of_the_project_survives_too():
    found = project_exception_classes()
    assert set(SAMPLES) <= found
    for cls in found - set(SAMPLES):
        assert_survives_a_process_boundary(cls("bad value for 'follower_0'"))


def test_async_vector_env_reraises_a_workers_non_finite_torque():
    # spawn, not fork: forking a test process whose numba/torch thread pools are running can
    # kill the worker before it starts; "fleet_env:" makes the worker import (register) it.
    vec = gym.vector.AsyncVectorEnv(
        [lambda: gym.make("fleet_env:fleet_env/LeaderFollower-v0", n_followers=2,
                          max_cycles=20)] * 2, context="spawn")
    try:
        vec.reset(seed=0)
        actions = np.zeros((2, 4), dtype=np.float32)
        actions[1, 2] = np.nan                          # sub-env 1, follower_1's tau_right
        vec.step_async(actions)
        with pytest.raises(NonFiniteTorqueError, match="follower_1.*tau_right"):
            vec.step_wait(timeout=60)                   # a timeout, not a hang, if it breaks
        vec.close(timeout=30)
        assert vec.closed
    finally:
        if not vec.closed:
            vec.close(terminate=True)


# ---------------------------------------------------------------- the views, one way to call each
N = 2
SMALL = {"n_followers": N, "max_cycles": 20}


def parallel_reset(seed):
    return fleet_env.parallel_env(**SMALL).reset(seed=seed)


def aec_reset(seed):
    return fleet_env.env(**SMALL).reset(seed=seed)


def centralized_reset(seed):
    return gym.make("fleet_env/LeaderFollower-v0", **SMALL).reset(seed=seed)


def vector_reset(seed):
    return fleet_env.vector_env(num_envs=2, **SMALL).reset(seed=seed)


def sb3_seed(seed):
    pytest.importorskip("stable_baselines3")
    return fleet_env.sb3_vec_env(num_envs=2, **SMALL).seed(seed)


SEEDING = [parallel_reset, aec_reset, centralized_reset, vector_reset, sb3_seed]


@pytest.mark.parametrize("seeding", SEEDING, ids=lambda f: f.__name__)
@pytest.mark.parametrize("seed, error", [
    (-1, ValueError), (1.5, TypeError), ("3", TypeError), (np.array(7), TypeError),
    (True, TypeError), ([1, 2, 3], (TypeError, ValueError)),
])
def test_bad_seeds_are_named_in_every_view(seeding, seed, error):
    with pytest.raises(error, match="seed.*non-negative int, a numpy integer scalar"):
        seeding(seed)


@pytest.mark.parametrize("seeding", SEEDING, ids=lambda f: f.__name__)
def test_int_and_numpy_integer_seeds_are_accepted(seeding):
    seeding(3)
    seeding(np.int64(3))
    seeding(None)


def test_vector_env_takes_a_list_of_seeds_and_names_a_bad_one():
    vec = fleet_env.vector_env(num_envs=2, **SMALL)
    a, _ = vec.reset(seed=[5, np.uint8(6)])
    b, _ = vec.reset(seed=5)
    np.testing.assert_array_equal(a, b)            # [5, 6] is what seed=5 means
    vec.reset(seed=[None, 1])
    with pytest.raises(ValueError, match=r"seed\[1\]"):
        vec.reset(seed=[1, -2])
    with pytest.raises(TypeError, match=r"seed\[0\]"):
        vec.reset(seed=["1", 2])
    with pytest.raises(ValueError, match="num_envs = 2 of those, got 3 seeds"):
        vec.reset(seed=[1, 2, 3])


def test_sb3_vec_env_step_before_reset_raises_as_the_other_views():
    pytest.importorskip("stable_baselines3")
    vec = fleet_env.sb3_vec_env(num_envs=2, **SMALL)
    with pytest.raises(RuntimeError, match="reset"):
        vec.step(np.zeros((2 * N, 2)))
    vec.reset()
    vec.step(np.zeros((2 * N, 2)))


# ---------------------------------------------------------------- actions that are not real numbers
NOT_REAL = [[1 + 1j, 0.0], [True, False], ["1", "2"], np.array([1.0, 2.0], dtype=object),
            [True, 0.5], np.array([0.5, 1j])]
NOT_REAL_IDS = ["complex", "bool", "str", "object", "bool-in-floats", "complex-array"]


@pytest.mark.parametrize("bad", NOT_REAL, ids=NOT_REAL_IDS)
def test_parallel_env_rejects_non_real_actions_naming_the_agent(bad):
    env = fleet_env.parallel_env(**SMALL)
    env.reset(seed=0)
    before = env.simulator.follower_states.copy()
    actions = {a: np.zeros(2) for a in env.agents}
    actions["follower_1"] = bad
    with pytest.raises(TypeError, match="'follower_1'.*real numbers"):
        env.step(actions)
    np.testing.assert_array_equal(env.simulator.follower_states, before)


@pytest.mark.parametrize("bad", NOT_REAL, ids=NOT_REAL_IDS)
def test_aec_env_rejects_non_real_actions_naming_the_agent(bad):
    env = fleet_env.env(**SMALL)
    env.reset(seed=0)
    env.step(np.zeros(2))                           # follower_0
    with pytest.raises(TypeError, match="'follower_1'.*real numbers"):
        env.step(bad)


def flat(bad, n=N, agent=1):
    """A centralized action with ``bad`` as follower ``agent``'s pair, keeping its type."""
    pairs = [[0.0, 0.0] for _ in range(n)]
    pairs[agent] = list(bad)
    if isinstance(bad, np.ndarray):
        return np.concatenate([np.asarray(p, dtype=bad.dtype) for p in pairs])
    return [x for p in pairs for x in p]


@pytest.mark.parametrize("bad", NOT_REAL, ids=NOT_REAL_IDS)
def test_centralized_env_rejects_non_real_actions_naming_the_agent(bad):
    env = gym.make("fleet_env/LeaderFollower-v0", **SMALL).unwrapped
    env.reset(seed=0)
    with pytest.raises(TypeError, match="'follower_(0|1)'.*real numbers"):
        env.step(flat(bad))


@pytest.mark.parametrize("bad", NOT_REAL, ids=NOT_REAL_IDS)
def test_vector_env_rejects_non_real_actions_naming_the_sub_env(bad):
    vec = fleet_env.vector_env(num_envs=2, **SMALL)
    vec.reset(seed=0)
    actions = [flat([0.0, 0.0]), flat(bad)]
    if isinstance(bad, np.ndarray):
        actions = np.array(actions, dtype=bad.dtype)
    with pytest.raises(TypeError, match="sub-env (0|1), 'follower_(0|1)'.*real numbers"):
        vec.step(actions)


@pytest.mark.parametrize("bad", NOT_REAL, ids=NOT_REAL_IDS)
def test_sb3_vec_env_rejects_non_real_actions_naming_the_sub_env(bad):
    pytest.importorskip("stable_baselines3")
    vec = fleet_env.sb3_vec_env(num_envs=2, **SMALL)
    vec.reset()
    actions = [[0.0, 0.0]] * 3 + [list(bad)]
    if isinstance(bad, np.ndarray):
        actions = np.array(actions, dtype=bad.dtype)
    with pytest.raises(TypeError, match="sub-env [0-3] must be real numbers"):
        vec.step(actions)


def test_a_complex_array_names_the_agent_with_the_imaginary_part():
    vec = fleet_env.vector_env(num_envs=2, **SMALL)
    vec.reset(seed=0)
    actions = np.zeros((2, 2 * N), dtype=complex)
    actions[1, 3] = 1j
    with pytest.raises(TypeError, match="sub-env 1, 'follower_1'"):
        vec.step(actions)


# ---------------------------------------------------------------- the AEC turn order
def test_aec_non_finite_action_raises_at_its_own_turn_and_is_not_buffered():
    env = fleet_env.env(n_followers=3, max_cycles=20)
    env.reset(seed=0)
    env.step(np.zeros(2))                           # follower_0 buffered
    with pytest.raises(ValueError, match="'follower_1'.*tau_left"):
        env.step(np.array([0.0, np.nan]))           # not the last agent: nothing steps yet
    assert env.agent_selection == "follower_1"      # still its turn: nothing was stored
    env.step(np.zeros(2))
    env.step(np.zeros(2))                           # follower_2: the fleet steps
    assert env.agent_selection == "follower_0"
    for _ in range(2 * 3):                          # and goes on
        env.step(np.ones(2))
    assert np.isfinite(env.unwrapped.simulator.follower_states).all()


def test_aec_done_agents_take_none_and_name_an_action_given_to_them():
    env = fleet_env.env(n_followers=N, max_cycles=2)
    env.reset(seed=0)
    for _ in range(2 * N):
        env.step(np.zeros(2))
    agent = env.agent_selection
    assert env.truncations[agent]
    with pytest.raises(ValueError, match=f"'{agent}' is done.*None"):
        env.step(np.zeros(2))
    for _ in env.agent_iter():                      # still usable: the API's None steps
        env.step(None)
    assert env.agents == []


# ---------------------------------------------------------------- reset options
@pytest.mark.parametrize("poses, pattern", [
    ([[1e300, 0.0, 0.0], [1.0, 0.0, 0.0]], "follower_0.*observation_position_limit = 100"),
    ([[0.0, 0.0, 0.0], [1.0, -500.0, 0.0]], "follower_1.*observation_position_limit = 100"),
    ([[0.0, 0.0, 0.0], [1.0, 0.0, np.inf]], "follower_poses.*non-finite.*follower_1"),
])
def test_non_finite_and_far_away_start_poses_are_refused(poses, pattern):
    with pytest.raises(ValueError, match=pattern):
        fleet_env.parallel_env(**SMALL).reset(seed=0, options={"follower_poses": poses})


def test_vector_env_refuses_a_far_away_start_pose_of_one_sub_env():
    vec = fleet_env.vector_env(num_envs=2, **SMALL)
    poses = np.zeros((2, N, 3))
    poses[:, 1, 0] = 1.0
    poses[1, 0, 1] = 1e300
    with pytest.raises(ValueError, match="follower_0.*observation_position_limit"):
        vec.reset(seed=0, options={"follower_poses": poses})


@pytest.mark.parametrize("key, suggestion", [
    ("poses", "follower_poses"), ("Follower_poses", "follower_poses"),
    ("FOLLOWER_VELOCITIES", "follower_velocities"), ("velocity", "follower_velocities"),
    ("follower_pose", "follower_poses"),
])
def test_a_near_miss_of_a_reset_option_suggests_the_key(key, suggestion):
    value = np.zeros((N, 3)) if "pose" in key.lower() else np.zeros((N, 2))
    for env in (fleet_env.parallel_env(**SMALL), fleet_env.vector_env(num_envs=1, **SMALL)):
        if not hasattr(env, "possible_agents"):
            value = value[None]
        with pytest.raises(ValueError, match=f"{key!r}; did you mean '{suggestion}'"):
            env.reset(seed=0, options={key: value})


def test_reset_options_that_are_plainly_not_ours_are_ignored():
    env = fleet_env.parallel_env(**SMALL)
    a, _ = env.reset(seed=0, options={"seed": 1, "render": True, "max_cycles": 3})
    b, _ = env.reset(seed=0)
    for agent in a:
        np.testing.assert_array_equal(a[agent], b[agent])


def test_a_start_within_the_bound_is_used():
    env = fleet_env.parallel_env(**SMALL)
    origin = env.simulator.track.position[0]
    poses = np.array([[*(origin + [99.0, 0.0]), 0.0], [*(origin - [0.0, 99.0]), 1.0]])
    env.reset(seed=0, options={"follower_poses": poses})
    np.testing.assert_array_equal(env.simulator.follower_states[0, :, :3], poses)


# ---------------------------------------------------------------- infos
def test_parallel_reset_infos_have_the_step_keys_with_nothing_earned():
    env = fleet_env.parallel_env(**SMALL)
    _, reset_infos = env.reset(seed=0)
    _, _, _, _, step_infos = env.step({a: np.ones(2) for a in env.agents})
    for agent in env.possible_agents:
        assert list(reset_infos[agent]) == list(step_infos[agent])
        for key in ("reward_potential", "reward_effort", "reward_collision", "collisions",
                    "clipped_torques"):
            assert reset_infos[agent][key] == 0.0
