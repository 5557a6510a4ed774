"""What users do with the ParallelEnv: reset options, bad input, clipping, determinism."""

import subprocess
import sys
import textwrap

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import fleet_env


def zeros(env):
    return {a: np.zeros(2, dtype=np.float32) for a in env.agents}


@pytest.fixture
def env():
    e = fleet_env.parallel_env(n_followers=3, max_cycles=50)
    e.reset(seed=3)
    return e


def test_step_before_reset_raises():
    e = fleet_env.parallel_env(n_followers=3)
    with pytest.raises(RuntimeError, match="reset"):
        e.step({a: np.zeros(2) for a in e.possible_agents})


def test_step_after_end_raises():
    e = fleet_env.parallel_env(n_followers=2, max_cycles=3)
    e.reset(seed=0)
    for _ in range(3):
        e.step(zeros(e))
    assert e.agents == []
    with pytest.raises(RuntimeError, match="reset"):
        e.step({a: np.zeros(2) for a in e.possible_agents})


@pytest.mark.parametrize("bad, error, pattern", [
    ({"follower_0": [np.nan, 0.0]}, ValueError, "follower_0.*tau_right"),
    ({"follower_1": [0.0, np.inf]}, ValueError, "follower_1.*tau_left"),
    ({"follower_2": [1.0, 2.0, 3.0]}, ValueError, "follower_2.*shape"),
    ({"follower_0": "fast"}, TypeError, "follower_0"),
])
def test_bad_actions_name_agent_and_leave_state_unchanged(env, bad, error, pattern):
    before = env.simulator.follower_states.copy()
    step_before = env.simulator.step_index.copy()
    actions = zeros(env)
    actions.update(bad)
    with pytest.raises(error, match=pattern):
        env.step(actions)
    np.testing.assert_array_equal(env.simulator.follower_states, before)
    np.testing.assert_array_equal(env.simulator.step_index, step_before)
    env.step(zeros(env))      # still usable


def test_unknown_and_missing_agents(env):
    with pytest.raises(ValueError, match="follower_7"):
        env.step({**zeros(env), "follower_7": np.zeros(2)})
    partial = zeros(env)
    del partial["follower_1"]
    with pytest.raises(ValueError, match="missing.*follower_1"):
        env.step(partial)
    with pytest.raises(TypeError, match="dict"):
        env.step([np.zeros(2)] * 3)
    with pytest.raises(ValueError, match="unknown agent"):
        env.action_space("leader")


def test_out_of_range_torques_are_clipped_and_counted():
    a = fleet_env.parallel_env(n_followers=2, max_cycles=5)
    b = fleet_env.parallel_env(n_followers=2, max_cycles=5)
    a.reset(seed=1)
    b.reset(seed=1)
    _, _, _, _, info_a = a.step({"follower_0": [50.0, -7.0], "follower_1": [1.0, 0.0]})
    _, _, _, _, info_b = b.step({"follower_0": [5.0, -5.0], "follower_1": [1.0, 0.0]})
    np.testing.assert_array_equal(a.simulator.follower_states, b.simulator.follower_states)
    assert info_a["follower_0"]["clipped_torques"] == 2.0
    assert info_a["follower_1"]["clipped_torques"] == 0.0
    assert info_b["follower_0"]["clipped_torques"] == 0.0


def test_reset_options_set_followers():
    e = fleet_env.parallel_env(n_followers=3)
    poses = np.array([[0.0, 0.0, 0.1], [1.0, 0.0, 0.2], [0.0, 1.0, -0.3]])
    velocities = np.array([[0.1, 0.0], [0.0, 0.2], [0.3, -0.1]])
    obs, _ = e.reset(seed=0, options={"follower_poses": poses, "follower_velocities": velocities})
    np.testing.assert_allclose(e.simulator.follower_states[0, :, :3], poses)
    np.testing.assert_allclose(e.simulator.follower_states[0, :, 3:], velocities)
    np.testing.assert_allclose(obs["follower_2"][4:6], velocities[2], rtol=1e-6)
    # only velocities: poses from the scenario's start ring
    e.reset(seed=0, options={"follower_velocities": velocities})
    np.testing.assert_allclose(e.simulator.follower_states[0, :, 3:], velocities)


@pytest.mark.parametrize("options, pattern", [
    ({"follower_poses": np.zeros((2, 3))}, "follower_poses.*shape"),
    ({"follower_poses": np.zeros((3, 3))}, "same point"),
    ({"follower_velocities": [[np.nan, 0], [0, 0], [0, 0]]}, "follower_velocities.*follower_0"),
    ({"follower_pose": np.zeros((3, 3))}, "unknown reset option"),
])
def test_bad_reset_options(options, pattern):
    e = fleet_env.parallel_env(n_followers=3)
    with pytest.raises(ValueError, match=pattern):
        e.reset(seed=0, options=options)


def test_infos_have_documented_keys_as_floats(env):
    _, _, _, _, infos = env.step(zeros(env))
    keys = {"radius_error", "spacing_error", "shape_error", "min_pair_distance",
            "leader_estimate_error", "leader_nees", "map_size", "kinetic_energy",
            "potential_energy", "reward_potential",
            "reward_effort", "reward_collision", "collisions", "clipped_torques"}
    for info in infos.values():
        assert keys <= set(info)
        assert all(type(v) is float for v in info.values())


def test_reward_is_sum_of_terms(env):
    actions = {a: np.array([1.0, -0.5]) for a in env.agents}
    _, rewards, _, _, infos = env.step(actions)
    for a, info in infos.items():
        total = info["reward_potential"] + info["reward_effort"] + info["reward_collision"]
        assert rewards[a] == pytest.approx(total)
        assert info["reward_effort"] == pytest.approx(-0.01 * 1.25)
        assert info["reward_potential"] == pytest.approx(-info["potential_energy"])


def test_collision_penalty_and_termination():
    poses = np.array([[-3.0, -3.0, 0.0], [-2.7, -3.0, 0.0], [2.0, 2.0, 0.0]])
    for terminate in (False, True):
        e = fleet_env.parallel_env(n_followers=3, scenario="static",
                                   terminate_on_collision=terminate)
        e.reset(seed=0, options={"follower_poses": poses})
        _, _, term, trunc, infos = e.step(zeros(e))
        assert infos["follower_0"]["collisions"] == 1.0
        assert infos["follower_2"]["collisions"] == 0.0
        assert infos["follower_0"]["min_pair_distance"] == pytest.approx(0.3, abs=1e-3)
        assert infos["follower_0"]["reward_collision"] == -1.0
        assert all(term.values()) == terminate and not any(trunc.values())
        assert (e.agents == []) == terminate


def test_same_seed_same_episode_and_seed_changes_it():
    def run(seed):
        e = fleet_env.parallel_env(n_followers=3, dynamics="unknown", randomize_dynamics=True,
                                   max_cycles=40)
        obs, _ = e.reset(seed=seed)
        out = [np.stack(list(obs.values()))]
        while e.agents:
            obs, *_ = e.step({a: np.array([0.5, 0.2]) for a in e.agents})
            out.append(np.stack(list(obs.values())))
        return np.array(out)
    np.testing.assert_array_equal(run(5), run(5))
    assert not np.array_equal(run(5), run(6))


def test_reset_without_seed_continues_the_stream():
    e = fleet_env.parallel_env(n_followers=3)
    first, _ = e.reset(seed=9)
    second, _ = e.reset()
    again, _ = e.reset(seed=9)
    np.testing.assert_array_equal(first["follower_0"], again["follower_0"])
    assert not np.array_equal(first["follower_0"], second["follower_0"])


SCRIPT = textwrap.dedent("""
    import hashlib, numpy as np, fleet_env
    e = fleet_env.parallel_env(n_followers=4, dynamics="unknown", randomize_dynamics=True,
                               max_cycles=60)
    obs, _ = e.reset(seed=2024)
    h = hashlib.sha256()
    k = 0
    while e.agents:
        acts = {a: np.array([np.sin(k + i), np.cos(k * i)]) for i, a in enumerate(e.agents)}
        obs, rew, *_ = e.step(acts)
        for a in sorted(obs):
            h.update(obs[a].tobytes()); h.update(np.float64(rew[a]).tobytes())
        k += 1
    print(h.hexdigest())
""")


def test_identical_seeds_identical_trajectories_across_processes():
    digests = [subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True,
                              check=True).stdout.strip() for _ in range(2)]
    assert digests[0] == digests[1] and len(digests[0]) == 64


_fuzz_env = fleet_env.parallel_env(n_followers=3, dynamics="unknown", max_cycles=10_000)
_fuzz_env.reset(seed=0)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(arrays(np.float64, st.sampled_from([(2,), (3,), (1, 2), (2, 1)]),
              elements=st.floats(allow_nan=True, allow_infinity=True, width=64)))
def test_fuzz_actions_raise_or_stay_finite_and_in_space(action):
    env = _fuzz_env
    if not env.agents:
        env.reset(seed=0)
    actions = {a: np.zeros(2) for a in env.agents}
    actions["follower_1"] = action
    try:
        obs, rewards, *_ = env.step(actions)
    except ValueError as error:
        assert "follower_1" in str(error)
        return
    for a, o in obs.items():
        assert np.isfinite(o).all() and env.observation_space(a).contains(o)
        assert np.isfinite(rewards[a])


def test_a_runaway_robot_ends_the_episode():
    """Saturated torques accelerate a frictionless robot without bound (the SPEC model has no
    speed limit); past runaway_speed the episode terminates for all agents, long before RK4
    would diverge."""
    env = fleet_env.parallel_env(n_followers=3, scenario="static", localization="truth")
    env.reset(seed=0)
    full = {a: np.array([5.0, 5.0]) for a in env.agents}
    for step in range(400):
        _, _, term, trunc, _ = env.step(full)
        if not env.agents:
            break
    assert all(term.values()) and not any(trunc.values())
    speeds = np.abs(env.simulator.follower_states[0, :, 3:5])
    assert speeds.max() > 25.0 and np.isfinite(speeds).all()
    assert 20 <= step < 30          # v_dot = 20 m/s^2 at full torque: 25 m/s after ~1.25 s
    slow = fleet_env.parallel_env(n_followers=3, scenario="static", localization="truth",
                                  runaway_speed=1e6, max_cycles=40)
    slow.reset(seed=0)
    while slow.agents:
        _, _, term, trunc, _ = slow.step(full)
    assert not any(term.values()) and all(trunc.values())   # the bound is the config's
