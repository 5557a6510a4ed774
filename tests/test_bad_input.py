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

# One instance of every exception class the project defines, as it is raised.
EXCEPTIONS = {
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


def test_every_project_exception_is_covered():
    assert project_exception_classes() <= set(EXCEPTIONS)


@pytest.mark.parametrize("cls", list(EXCEPTIONS), ids=lambda c: c.__name__)
def test_exceptions_survive_pickling_and_async_vector_env_reraise(cls):
    error = EXCEPTIONS[cls]
    for rebuilt in (pickle.loads(pickle.dumps(error)), cls(error)):   # cls(error): AsyncVectorEnv
        assert type(rebuilt) is cls and str(rebuilt) == str(error)
        assert vars(rebuilt) == vars(error)
    if cls is NonFiniteTorqueError:
        assert "follower_2" in str(error) and "tau_right" in str(error)


def test_async_vector_env_reraises_a_workers_non_finite_torque():
    vec = gym.vector.AsyncVectorEnv(
        [lambda: gym.make("fleet_env/LeaderFollower-v0", n_followers=2, max_cycles=20)] * 2)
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
