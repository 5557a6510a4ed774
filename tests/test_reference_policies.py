"""The thesis controllers as reference policies, through the public env API
(``fleet_env.parallel_env`` + ``baselines.make_policy``): they must solve the scenarios."""

import warnings

import numpy as np
import pytest

import baselines
import fleet_env
from baselines.evaluation.rollout import rollout


def run_episode(env, policy, seed, options=None, on_step=None):
    """One full episode; returns the per-step infos (list of dicts) and the actions."""
    obs, infos = env.reset(seed=seed, options=options)
    policy.reset(seed)
    history, actions = [infos], []
    while env.agents:
        action = policy.act(obs)
        actions.append(np.stack([action[a] for a in env.possible_agents]))
        obs, _, _, _, infos = env.step(action)
        history.append(infos)
        if on_step is not None:
            on_step(policy)
    return history, np.array(actions)


def series(history, key):
    """(T+1, N) array of one info key."""
    return np.array([[info[key] for info in infos.values()] for infos in history])


def window_rms(env, history, key, window="moving"):
    track = env.simulator.track
    t = np.arange(len(history)) * env.config.control_dt
    mask = {"moving": (t > track.moving_start) & (t < track.moving_end)}[window]
    return float(np.sqrt(np.mean(series(history, key)[mask] ** 2)))


def random_starts(rng, n, radius, min_distance=0.6):
    """Non-degenerate starts: distinct points in an annulus around the parked leader (origin),
    at least ``min_distance`` apart, with random headings."""
    points = []
    while len(points) < n:
        c = rng.uniform(-1.6 * radius, 1.6 * radius, 2)
        if not 0.3 * radius < np.linalg.norm(c) < 1.6 * radius:
            continue
        if all(np.linalg.norm(c - q) > min_distance for q in points):
            points.append(c)
    return np.column_stack((np.array(points), rng.uniform(-np.pi, np.pi, n)))


# ---------------------------------------------------------------- the registry and protocol
def test_registry_and_protocol():
    env = fleet_env.parallel_env(n_followers=3)
    assert baselines.POLICIES == ("pf_fbl", "pf_fbl_ff", "nn_adaptive", "nn_pd")
    for name in baselines.POLICIES:
        policy = baselines.make_policy(name, env)
        assert isinstance(policy, baselines.Policy) and policy.name == name
    with pytest.raises(ValueError, match="unknown policy"):
        baselines.make_policy("pid", env)
    with pytest.raises(TypeError, match="unknown override 'gain'"):
        baselines.make_policy("pf_fbl", env, gain=3.0)
    with pytest.raises(TypeError, match="fixes"):
        baselines.make_policy("pf_fbl", env, feedforward=True)
    with pytest.raises(ValueError, match="FormationGains.center_gain"):
        baselines.make_policy("pf_fbl", env, center_gain=-1.0)
    with pytest.raises(TypeError, match="fleet_env environment"):
        baselines.make_policy("pf_fbl", object())
    with pytest.raises(ValueError, match="center_gain"):   # the bandwidth rule (closed)
        baselines.make_policy("nn_adaptive", env, variant="closed", center_gain=20.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        baselines.make_policy("nn_adaptive", env)           # defaults pass silently


def test_policies_read_the_env_they_are_made_for():
    env = fleet_env.parallel_env(n_followers=4, formation_side=2.0, control_substeps=2,
                                 n_neighbors=2)
    policy = baselines.make_policy("nn_adaptive", env)
    spec = policy.spec
    assert spec.control_dt == pytest.approx(0.02) and spec.side == 2.0
    assert spec.radius == pytest.approx(env.config.circumradius)
    assert spec.layout.size == env.observation_space("follower_0").shape[0]
    assert spec.torque_limit == 5.0
    # the AEC view and the centralized Gymnasium view work as well
    assert baselines.make_policy("pf_fbl", fleet_env.env(n_followers=4)).spec.radius == \
        pytest.approx(fleet_env.parallel_env(n_followers=4).config.circumradius)


def test_bad_observations_are_rejected_naming_agent_and_field():
    env = fleet_env.parallel_env(n_followers=3)
    policy = baselines.make_policy("pf_fbl_ff", env)
    obs, _ = env.reset(seed=0)
    with pytest.raises(RuntimeError, match="reset"):
        policy.act(obs)
    policy.reset(0)
    bad = dict(obs)
    bad["follower_1"] = obs["follower_1"].copy()
    bad["follower_1"][4] = np.nan
    with pytest.raises(ValueError, match="follower_1.*body_velocity.v"):
        policy.act(bad)
    with pytest.raises(ValueError, match="missing.*follower_2"):
        policy.act({a: o for a, o in obs.items() if a != "follower_2"})
    with pytest.raises(ValueError, match="follower_0.*shape"):
        policy.act({**obs, "follower_0": obs["follower_0"][:5]})
    with pytest.raises(ValueError, match=r"\(B, N, D\)"):
        policy.act_batch(np.zeros((2, 3, obs["follower_0"].size)))


@pytest.mark.parametrize("name", baselines.POLICIES)
def test_each_follower_acts_from_its_own_observation_only(name):
    env = fleet_env.parallel_env(n_followers=3, dynamics="unknown")
    obs, _ = env.reset(seed=1)
    a, b = baselines.make_policy(name, env), baselines.make_policy(name, env)
    a.reset(7)
    b.reset(7)
    rng = np.random.default_rng(0)
    for _ in range(5):   # several steps: stateful policies keep per-agent state
        other = dict(obs)
        other["follower_2"] = obs["follower_2"] + rng.normal(0, 0.1, obs["follower_2"].shape
                                                              ).astype(np.float32)
        act_a, act_b = a.act(obs), b.act(other)
        for agent in ("follower_0", "follower_1"):
            np.testing.assert_array_equal(act_a[agent], act_b[agent])
        assert not np.array_equal(act_a["follower_2"], act_b["follower_2"])
        obs, *_ = env.step(act_a)


def test_batched_rollout_equals_single_parallel_envs():
    """Env b of one batched rollout == a ParallelEnv + policy reset with seed b."""
    config = fleet_env.make_config(n_followers=3, dynamics="unknown", max_cycles=60)
    seeds = [3, 11]
    batched = rollout(config, baselines.make_policy("nn_adaptive", config), seeds)
    for b, seed in enumerate(seeds):
        env = fleet_env.parallel_env(config=config)
        history, actions = run_episode(env, baselines.make_policy("nn_adaptive", env), seed)
        np.testing.assert_allclose(actions, batched.torques[b], rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(env.simulator.follower_states[0], batched.follower_states[b, -1],
                                   rtol=1e-6, atol=1e-8)


# ---------------------------------------------------------------- the science
@pytest.mark.parametrize("n", range(3, 9))
def test_c1_static_leader_lyapunov_and_convergence(n):
    """SPEC §4.1: V~ = U + sum 1/2 nu^T M nu is non-increasing and the followers converge to
    the regular polygon (rotation-invariant shape error < 1 % of L)."""
    # truth localization: SPEC §4.1 is about a static x_c (an EKF estimate moves at each scan)
    env = fleet_env.parallel_env(n_followers=n, scenario="static", static_duration=40.0,
                                 localization="truth")
    policy = baselines.make_policy("pf_fbl", env)
    starts = random_starts(np.random.default_rng(100 + n), n, env.config.circumradius)
    history, actions = run_episode(env, policy, seed=n, options={"follower_poses": starts})
    assert np.abs(actions).max() < env.config.robot.torque_limit   # premise: no saturation
    v_tilde = (series(history, "potential_energy") + series(history, "kinetic_energy")).sum(1)
    # tolerance: the 20 Hz zero-order hold of the torques (the largest rise is the first
    # step from rest, ~3e-5 V~(0); 600x smaller at 100 Hz); a wrong law rises by joules
    assert np.diff(v_tilde).max() <= 1e-4 * v_tilde[0]
    assert v_tilde[-1] < 1e-5 * v_tilde[0]
    shape = np.sqrt(np.mean(series(history[-1:], "shape_error") ** 2))
    assert shape < 0.01 * env.config.formation_side
    radius = np.abs(series(history[-1:], "radius_error")).max()
    assert radius < 0.01 * env.config.formation_side


def test_c1_ff_removes_the_moving_leader_lag_on_s2():
    """SPEC §4.2-§4.3: C1 lags the moving leader (~0.4 m shape error); C1-FF tracks (< 1 cm)."""
    env = fleet_env.parallel_env(n_followers=3, scenario="thesis_s2", localization="truth")
    shape = {}
    for name in ("pf_fbl", "pf_fbl_ff"):
        history, _ = run_episode(env, baselines.make_policy(name, env), seed=0)
        shape[name] = window_rms(env, history, "shape_error")
    assert shape["pf_fbl_ff"] < 0.01
    assert shape["pf_fbl"] > 20 * shape["pf_fbl_ff"]
    assert shape["pf_fbl"] > 0.1                 # the lag K_v1 V_c / K_c of SPEC §4.2


def test_c2_learns_the_unknown_dynamics():
    """SPEC §6 on the mismatched plant: C2 beats C2-PD by >= 5x and C1 in radius error; its
    weights stay bounded over the whole episode."""
    env = fleet_env.parallel_env(n_followers=3, scenario="thesis_s2", dynamics="unknown")
    radius, norms = {}, []

    def watch(policy):
        d = policy.diagnostics()
        norms.append((d["output_weight_norm"].max(), d["hidden_weight_norm"].max()))

    for name in ("nn_adaptive", "nn_pd", "pf_fbl"):
        history, _ = run_episode(env, baselines.make_policy(name, env), seed=0,
                                 on_step=watch if name == "nn_adaptive" else None)
        radius[name] = window_rms(env, history, "radius_error")
    assert radius["nn_pd"] > 5 * radius["nn_adaptive"]
    assert radius["pf_fbl"] > 5 * radius["nn_adaptive"]
    norms = np.array(norms)
    assert np.isfinite(norms).all()
    assert norms[:, 0].max() < 10.0 and norms[:, 1].max() < 10.0
    # bounded, not creeping: the last quarter stays within the range reached before it
    quarter = len(norms) // 4
    assert norms[-quarter:, 0].max() <= 1.05 * norms[:-quarter, 0].max()


@pytest.mark.slow
@pytest.mark.parametrize("dynamics", ["known", "unknown"])
@pytest.mark.parametrize("scenario", ["thesis_s1", "thesis_s2", "static"])
def test_no_nan_in_any_action_over_full_episodes(scenario, dynamics):
    for name in baselines.POLICIES:
        env = fleet_env.parallel_env(n_followers=4, scenario=scenario, dynamics=dynamics)
        history, actions = run_episode(env, baselines.make_policy(name, env), seed=5)
        assert np.isfinite(actions).all(), name
        assert np.abs(actions).max() <= env.config.robot.torque_limit
        assert len(actions) == env.simulator.n_steps


# ---------------------------------------------------------------- Stable-Baselines3 adapters
def test_sb3_predict_adapter_and_model_policy():
    sb3 = pytest.importorskip("stable_baselines3", reason="needs the 'rl' extra")
    ss = pytest.importorskip("supersuit", reason="needs the 'rl' extra")
    env = fleet_env.parallel_env(n_followers=3, max_cycles=40)
    vec = ss.concat_vec_envs_v1(ss.pettingzoo_env_to_vec_env_v1(env), 2, num_cpus=0,
                                base_class="stable_baselines3")
    vec = sb3.common.vec_env.VecMonitor(vec)
    adapter = baselines.PredictAdapter(baselines.make_policy("pf_fbl_ff", env), num_envs=2,
                                       seed=0)
    mean, _ = sb3.common.evaluation.evaluate_policy(adapter, vec, n_eval_episodes=6)
    assert np.isfinite(mean)
    obs = vec.reset()
    actions, state = adapter.predict(obs, episode_start=np.ones(6, dtype=bool))
    assert actions.shape == (6, 2) and state is None
    vec.close()
    # and back: anything with predict() as a batched policy (here the adapter itself)
    spec = baselines.EnvSpec.from_env(env)
    wrapped = baselines.ModelPolicy(adapter, spec)
    wrapped.reset(0)
    np.testing.assert_allclose(wrapped.act_batch(obs.reshape(2, 3, -1)), actions.reshape(2, 3, 2),
                               atol=1e-6)
