"""The batched views: Gymnasium VectorEnv and the SB3 VecEnv against independent single envs."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import fleet_env
from fleet_env.envs.centralized import CentralizedFleetEnv
from fleet_env.envs.episode import INFO_KEYS
from fleet_env.tasks import METRIC_KEYS

CONFIG = dict(n_followers=3, dynamics="unknown", randomize_dynamics=True, max_cycles=12)


def random_actions(rng, shape):
    return rng.uniform(-6.0, 6.0, size=shape).astype(np.float32)     # some get clipped


def assert_infos_equal(ours, theirs):
    assert set(ours) == set(theirs)
    for key, value in theirs.items():
        if key in ("final_obs", "final_info"):
            continue
        np.testing.assert_array_equal(ours[key], value, err_msg=key)
        assert np.asarray(ours[key]).dtype == np.asarray(value).dtype, key


def test_b1_reproduces_the_parallel_env_step_for_step():
    vec = fleet_env.vector_env(num_envs=1, **CONFIG)
    par = fleet_env.parallel_env(**CONFIG)
    obs, infos = vec.reset(seed=11)
    p_obs, p_infos = par.reset(seed=11)
    agents = par.possible_agents
    rng = np.random.default_rng(0)
    np.testing.assert_array_equal(obs[0], np.concatenate([p_obs[a] for a in agents]))
    resets = 0
    for _ in range(40):
        action = random_actions(rng, (1, 6))
        obs, reward, term, trunc, infos = vec.step(action)
        if not par.agents:                         # NEXT_STEP: this step is the reset
            p_obs, p_infos = par.reset()
            resets += 1
            assert reward[0] == 0.0 and not term[0] and not trunc[0]
            assert not infos["_reward_effort"][0] and infos["_radius_error"][0]
        else:
            p_obs, p_rew, p_term, p_trunc, p_infos = par.step(
                {a: action[0, 2 * i:2 * i + 2] for i, a in enumerate(agents)})
            assert reward[0] == sum(p_rew.values())
            assert (term[0], trunc[0]) == (p_term[agents[0]], p_trunc[agents[0]])
        np.testing.assert_array_equal(obs[0], np.concatenate([p_obs[a] for a in agents]))
        for key in p_infos[agents[0]]:
            np.testing.assert_array_equal(infos[key][0], [p_infos[a][key] for a in agents])
    assert resets >= 2


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_matches_gymnasium_sync_vector_env_through_autoresets(mode):
    """B sub-envs behave exactly as Gymnasium's SyncVectorEnv of the single env, seeded
    seed + b: observations, rewards, ends, infos and their masks, staggered autoresets."""
    b = 4
    ours = fleet_env.vector_env(num_envs=b, autoreset_mode=mode, **CONFIG)
    theirs = SyncVectorEnv([lambda: CentralizedFleetEnv(**CONFIG)] * b, autoreset_mode=mode)
    assert ours.single_observation_space == theirs.single_observation_space
    assert ours.single_action_space == theirs.single_action_space
    assert ours.metadata["autoreset_mode"] == mode
    rng = np.random.default_rng(5)
    (o1, i1), (o2, i2) = ours.reset(seed=3), theirs.reset(seed=3)
    np.testing.assert_array_equal(o1, o2)
    assert_infos_equal(i1, i2)
    ended = 0
    for step in range(45):
        if step == 5:      # stagger the episodes
            mask = np.array([True, False, True, False])
            o1, i1 = ours.reset(options={"reset_mask": mask})
            o2, i2 = theirs.reset(options={"reset_mask": mask.copy()})
            np.testing.assert_array_equal(o1, o2)
            assert_infos_equal(i1, i2)
        action = random_actions(rng, (b, 6))
        mine, ref = ours.step(action), theirs.step(action)
        for k in range(4):
            np.testing.assert_array_equal(mine[k], ref[k])
        assert mine[1].dtype == ref[1].dtype == np.float64
        assert_infos_equal(mine[4], ref[4])
        if mode == AutoresetMode.SAME_STEP and "final_obs" in ref[4]:
            ended += 1
            for e in np.flatnonzero(ref[4]["_final_obs"]):
                np.testing.assert_array_equal(mine[4]["final_obs"][e], ref[4]["final_obs"][e])
            assert_infos_equal(mine[4]["final_info"], ref[4]["final_info"])
        ended += int((mine[2] | mine[3]).any())
    assert ended >= 3


def test_spaces_dtypes_and_make_vec():
    vec = gym.make_vec("fleet_env/LeaderFollower-v0", num_envs=5, n_followers=4, max_cycles=20)
    assert isinstance(vec, fleet_env.FleetVectorEnv)
    obs, infos = vec.reset(seed=0)
    assert obs.shape == (5, 4 * 24) and obs.dtype == np.float32
    assert vec.observation_space.contains(obs)
    assert set(infos) == set(METRIC_KEYS) | {f"_{k}" for k in METRIC_KEYS}
    obs, rew, term, trunc, infos = vec.step(vec.action_space.sample())
    assert vec.observation_space.contains(obs)
    assert rew.shape == (5,) and term.dtype == trunc.dtype == np.bool_
    assert all(infos[k].shape == (5, 4) and infos[k].dtype == np.float64 for k in INFO_KEYS)
    assert all(infos[f"_{k}"].all() for k in INFO_KEYS)


def test_seeding_per_sub_env():
    vec = fleet_env.vector_env(num_envs=3, **CONFIG)
    first, _ = vec.reset(seed=[7, 8, 7])
    np.testing.assert_array_equal(first[0], first[2])
    assert not np.array_equal(first[0], first[1])
    again, _ = vec.reset(seed=6)                     # sub-env b <- 6 + b
    np.testing.assert_array_equal(again[1], first[0])
    continued, _ = vec.reset()                        # streams continue
    assert not np.array_equal(continued[1], again[1])
    single = CentralizedFleetEnv(**CONFIG)
    single.reset(seed=7)
    np.testing.assert_array_equal(single.reset()[0], continued[1])


def test_bad_actions_name_the_sub_env_and_change_nothing():
    vec = fleet_env.vector_env(num_envs=2, n_followers=3)
    vec.reset(seed=0)
    state = vec.simulator.follower_states.copy()
    action = np.zeros((2, 6))
    action[1, 3] = np.inf
    with pytest.raises(ValueError, match="follower_1.*env 1.*tau_left"):
        vec.step(action)
    np.testing.assert_array_equal(vec.simulator.follower_states, state)
    with pytest.raises(ValueError, match="shape"):
        vec.step(np.zeros((2, 5)))
    with pytest.raises(ValueError, match="reset_mask"):
        vec.reset(options={"reset_mask": np.zeros(2, dtype=bool)})
    with pytest.raises(ValueError, match="follower_poses"):
        vec.reset(options={"follower_poses": np.zeros((3, 3))})


def test_reset_options_per_sub_env():
    vec = fleet_env.vector_env(num_envs=2, n_followers=3, scenario="static")
    poses = np.array([[[-3, 0, 0], [0, 3, 0], [3, 0, 0]], [[1, 1, 0], [2, 2, 0], [3, 3, 0]]],
                     dtype=float)
    vec.reset(seed=0, options={"follower_poses": poses})
    np.testing.assert_array_equal(vec.simulator.follower_states[..., :3], poses)
    with pytest.raises(ValueError, match="same point"):
        vec.reset(options={"follower_poses": np.zeros((2, 3, 3))})


def test_rejected_action_during_an_autoreset_step_changes_nothing():
    """A NaN action of a stepping sub-env must not consume the pending sub-env's reset."""
    make = lambda: fleet_env.vector_env(num_envs=2, n_followers=3, max_cycles=2)   # noqa: E731
    a, b = make(), make()
    for env in (a, b):
        env.reset(seed=4)
        env.step(np.zeros((2, 6)))
        env.reset(options={"reset_mask": np.array([True, False])})
        _, _, _, trunc, _ = env.step(np.zeros((2, 6)))
        assert trunc.tolist() == [False, True]       # sub-env 1 resets on the next step
    bad = np.zeros((2, 6))
    bad[0, 2] = np.nan
    with pytest.raises(ValueError, match="follower_1.*env 0.*tau_right"):
        a.step(bad)
    out_a, out_b = a.step(np.ones((2, 6))), b.step(np.ones((2, 6)))
    for x, y in zip(out_a[:4], out_b[:4]):
        np.testing.assert_array_equal(x, y)


def test_disabled_autoreset_requires_an_explicit_reset():
    vec = fleet_env.vector_env(num_envs=2, autoreset_mode="Disabled", n_followers=3,
                               max_cycles=2)
    vec.reset(seed=0)
    for _ in range(2):
        _, _, _, trunc, _ = vec.step(np.zeros((2, 6)))
    assert trunc.all()
    with pytest.raises(RuntimeError, match="reset_mask"):
        vec.step(np.zeros((2, 6)))
    vec.reset(options={"reset_mask": np.array([True, True])})
    vec.step(np.zeros((2, 6)))


# ---------------------------------------------------------------- Stable-Baselines3
sb3 = pytest.importorskip("stable_baselines3", reason="needs the 'rl' extra")


def test_sb3_vec_env_matches_independent_parallel_envs():
    fleets, n = 3, CONFIG["n_followers"]
    vec = fleet_env.sb3_vec_env(num_envs=fleets, **CONFIG)
    assert vec.num_envs == fleets * n and vec.observation_space.shape == (24,)
    assert vec.seed(20)[:n + 1] == [20] * n + [21]
    obs = vec.reset()
    pars = [fleet_env.parallel_env(**CONFIG) for _ in range(fleets)]
    ref = [p.reset(seed=20 + b)[0] for b, p in enumerate(pars)]
    agents = pars[0].possible_agents
    np.testing.assert_array_equal(obs, np.concatenate([[r[a] for a in agents] for r in ref]))
    rng = np.random.default_rng(1)
    ends = 0
    for _ in range(30):
        actions = random_actions(rng, (fleets * n, 2))
        obs, rewards, dones, infos = vec.step(actions)
        assert rewards.dtype == np.float32 and dones.shape == (fleets * n,)
        for b, par in enumerate(pars):
            step = par.step({a: actions[b * n + i] for i, a in enumerate(agents)})
            rows = slice(b * n, (b + 1) * n)
            np.testing.assert_array_equal(rewards[rows],
                                          np.float32([step[1][a] for a in agents]))
            done = not par.agents
            assert dones[rows].tolist() == [done] * n
            last = np.stack([step[0][a] for a in agents])
            if done:
                ends += 1
                for i in range(n):
                    info = infos[b * n + i]
                    np.testing.assert_array_equal(info["terminal_observation"], last[i])
                    assert info["TimeLimit.truncated"] is True
                reset_obs, _ = par.reset()
                last = np.stack([reset_obs[a] for a in agents])
            else:
                assert dict(infos[b * n]) == {}
            np.testing.assert_array_equal(obs[rows], last)
    assert ends == 2 * fleets
    with pytest.raises(TypeError, match="copy"):
        infos[0]["key"] = 1


def test_sb3_vec_env_api_and_errors():
    vec = fleet_env.sb3_vec_env(num_envs=2, n_followers=2)
    vec.reset()
    assert vec.get_attr("render_mode") == [None] * 4
    assert vec.env_is_wrapped(gym.Wrapper) == [False] * 4
    with pytest.raises(ValueError, match="sub-env 3"):
        vec.step(np.array([[0.0, 0.0]] * 3 + [[np.nan, 0.0]]))
    with pytest.raises(ValueError, match="all of them"):
        vec.set_attr("x", 1, indices=[0])


def test_ppo_learns_on_sb3_vec_env():
    from stable_baselines3.common.vec_env import VecMonitor

    vec = VecMonitor(fleet_env.sb3_vec_env(num_envs=2, n_followers=3, max_cycles=100))
    model = sb3.PPO("MlpPolicy", vec, n_steps=64, batch_size=128, n_epochs=2, seed=0,
                    device="cpu", verbose=0)
    model.learn(total_timesteps=1200)
    assert model.num_timesteps >= 1200
    assert len(model.ep_info_buffer) > 0            # VecMonitor saw episodes end
    actions, _ = model.predict(vec.reset(), deterministic=True)
    assert actions.shape == (6, 2) and np.isfinite(actions).all()
