"""C2's compiled law (``fleet_env.control.neural_compiled``) against its numpy reference: the
same torques, weights, reference states and diagnostics over whole episodes (issue 15)."""

import numpy as np
import pytest

import fleet_env
from fleet_env.control import NeuralGains, ReferenceGains
from fleet_env.control.policies.base import EnvSpec
from fleet_env.control.policies.neural_adaptive import NeuralAdaptivePolicy

TOL = 1e-12
STATE = ("W", "V", "reference_position", "reference_velocity", "_started")


def pair(spec, variant="hybrid", learning=True):
    """The numpy and the compiled policy with the same gains."""
    gains = ReferenceGains(variant=variant), NeuralGains(learning=learning)
    with pytest.warns(UserWarning) if variant == "closed" else _nothing():
        return [NeuralAdaptivePolicy(spec, *gains, backend=b) for b in ("numpy", "compiled")]


class _nothing:
    def __enter__(self):
        return self

    def __exit__(self, *args):
        return False


def assert_agree(policies):
    reference, compiled = policies
    for name in STATE:
        np.testing.assert_allclose(getattr(compiled, name), getattr(reference, name),
                                   rtol=0, atol=TOL, err_msg=name)
    got, want = compiled.diagnostics(), reference.diagnostics()
    assert got.keys() == want.keys()
    for key in want:
        np.testing.assert_allclose(got[key], want[key], rtol=0, atol=TOL, err_msg=key)


def drive(env, policies, seed):
    """One episode driven by the first policy, each acting on each observation (and the two
    of a pair checked to agree); returns their torques (T, len(policies), N, 2)."""
    obs, _ = env.reset(seed=seed)
    for policy in policies:
        policy.reset(seed)
    trace = []
    while env.agents:
        rows = np.stack([obs.get(a, np.zeros(env.observation_space(a).shape))
                         for a in env.possible_agents])[None]
        torques = [policy.act_batch(rows)[0] for policy in policies]
        if len(policies) == 2:
            np.testing.assert_allclose(torques[1], torques[0], rtol=0, atol=TOL)
            assert_agree(policies)
        trace.append(torques)
        obs, *_ = env.step({a: torques[0][i].astype(np.float32)
                            for i, a in enumerate(env.possible_agents) if a in env.agents})
    return np.array(trace)


@pytest.mark.parametrize("dynamics", ["known", "unknown"])
@pytest.mark.parametrize("n", [3, 5])
@pytest.mark.parametrize("variant", ["hybrid", "closed"])
@pytest.mark.parametrize("learning", [True, False], ids=["C2", "C2-PD"])
def test_the_compiled_law_is_the_numpy_law_over_an_episode(dynamics, n, variant, learning):
    env = fleet_env.parallel_env(n_followers=n, dynamics=dynamics, max_cycles=300)
    policies = pair(EnvSpec.from_env(env), variant, learning)
    assert [p.backend for p in policies] == ["numpy", "compiled"]
    trace = drive(env, policies, seed=7)
    assert len(trace) == 300 and np.abs(trace).max() > 0.1
    weights = np.abs(policies[1].W).max()
    assert weights > 1e-3 if learning else weights == 0.0   # the weights did move (or not)


def test_they_agree_on_a_batch_with_failures_arrivals_and_restarted_envs():
    config = fleet_env.make_config(n_followers=4, failures=((1.0, 1),), arrivals=((2.0, 3),),
                                   max_cycles=200)
    spec = EnvSpec.from_env(config)
    assert spec.agents_may_leave and not spec.layout.slots
    vector = fleet_env.vector_env(num_envs=3, n_followers=4, failures=((1.0, 1),),
                                  arrivals=((2.0, 3),), max_cycles=200)
    policies = pair(spec)
    obs, _ = vector.reset(seed=[1, 2, 3])
    for policy in policies:
        policy.reset([1, 2, 3])
    absent = 0
    for step in range(200):
        rows = np.asarray(obs, dtype=np.float64).reshape(3, 4, -1)
        absent += int((~rows.any(axis=-1)).sum())
        torques = [policy.act_batch(rows) for policy in policies]
        np.testing.assert_allclose(torques[1], torques[0], rtol=0, atol=TOL)
        assert_agree(policies)
        if step == 120:
            for policy in policies:
                policy.reset_envs([0, 2], [5, 6])
        obs, *_ = vector.step(torques[0].reshape(3, -1).astype(np.float32))
    assert absent > 0   # followers were absent and restarted


def test_the_two_backends_differ_where_the_law_does():
    """The agreement above is not vacuous: another variant's compiled law gives other torques."""
    env = fleet_env.parallel_env(n_followers=5, max_cycles=60)
    spec = EnvSpec.from_env(env)
    hybrid = pair(spec, "hybrid")[1]
    closed = pair(spec, "closed")[1]
    traces = [drive(env, [p], seed=1)[:, 0] for p in (hybrid, closed)]
    assert np.abs(traces[0] - traces[1]).max() > 1e-3


def test_the_backend_is_chosen_and_checked():
    plain = EnvSpec.from_env(fleet_env.make_config())
    assert NeuralAdaptivePolicy(plain).backend == "compiled"
    open_loop = ReferenceGains(variant="open")
    assert NeuralAdaptivePolicy(plain, open_loop).backend == "numpy"
    for overrides in ({"formation_schedule": ((1.0, "line"),)}, {"broadcast_delay": 0.2}):
        spec = EnvSpec.from_env(fleet_env.make_config(**overrides))
        assert NeuralAdaptivePolicy(spec).backend == "numpy"
        with pytest.raises(ValueError, match="plain task"):
            NeuralAdaptivePolicy(spec, backend="compiled")
    with pytest.raises(ValueError, match="plain task"):
        NeuralAdaptivePolicy(plain, open_loop, backend="compiled")
    with pytest.raises(ValueError, match="backend must be one of"):
        NeuralAdaptivePolicy(plain, backend="numba")
    numpy_law, compiled_law = (NeuralAdaptivePolicy(plain, backend=b)
                               for b in ("numpy", "compiled"))
    assert numpy_law.law_settings() != compiled_law.law_settings()


def test_make_policy_takes_the_backend():
    from fleet_env.control.policies import make_policy

    config = fleet_env.make_config()
    assert make_policy("nn_pd", config, backend="numpy").backend == "numpy"
    assert make_policy("nn_adaptive", config).backend == "compiled"
    assert make_policy("pf_fbl", config, backend="numpy").name == "pf_fbl"
    with pytest.raises(ValueError, match="numpy backend only"):
        make_policy("pf_fbl_ff", config, backend="compiled")
