"""Fleet management in the environment (issue 12, docs/fleet_management.md): the named tasks
through every view, failures, arrivals, the leader's broadcast and bad fleet configs."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test

import fleet_env
from baselines import make_policy
from baselines.evaluation.rollout import rollout
from fleet_env.config import make_config
from fleet_env.fleet import FAILED, LIVE
from fleet_env.presets import TASKS, cards_markdown
from fleet_env.tasks import ObservationLayout

TRUTH = {"localization": "truth"}
FAIL_STEP = 1200          # follower_failure: follower_2 fails at 60 s
ARRIVE_STEP = 800         # follower_arrival: follower_4 arrives at 40 s


def run_policy(env, name="pf_fbl_ff", seed=0, steps=None):
    """Step a ParallelEnv with a reference policy; yields (t, obs, rewards, terms, infos)."""
    policy = make_policy(name, env)
    obs, infos = env.reset(seed=seed)
    policy.reset(seed=seed)
    t = 0
    while env.agents and (steps is None or t < steps):
        obs, rewards, terms, truncs, infos = env.step(policy.act(obs))
        t += 1
        yield t, obs, rewards, terms, infos


def test_default_config_has_no_fleet_blocks_and_reports_the_new_infos():
    env = fleet_env.parallel_env(**TRUTH)
    obs, infos = env.reset(seed=0)
    assert env.observation_space("follower_0").shape == (ObservationLayout(4).size,)
    _, _, _, _, infos = env.step({a: np.ones(2, np.float32) for a in env.agents})
    for info in infos.values():
        assert info["formation_error"] == info["shape_error"]
        assert info["live_followers"] == 3.0 and info["broadcast_age"] == 0.0


@pytest.mark.parametrize("task", sorted(TASKS))
def test_named_tasks_pass_the_pettingzoo_api_tests_through_their_first_event(task):
    parallel_api_test(fleet_env.parallel_env(task=task, **TRUTH), num_cycles=1300)
    api_test(fleet_env.env(task=task, **TRUTH), num_cycles=1300)


@pytest.mark.parametrize("task", sorted(t for t in TASKS if TASKS[t].gym))
def test_named_tasks_have_gym_ids_for_make_and_make_vec(task):
    env = gym.make(TASKS[task].env_id, **TRUTH)
    assert env.unwrapped.config == make_config(task=task, **TRUTH)
    env.reset(seed=0)
    vec = gym.make_vec(TASKS[task].env_id, num_envs=2, **TRUTH)
    assert vec.unwrapped.config == make_config(task=task, **TRUTH)
    vec.reset(seed=0)
    vec.close()


def test_task_keyword_is_overridden_by_explicit_fields_and_unknown_tasks_are_named():
    config = make_config(task="lossy_link", broadcast_dropout=0.5)
    assert (config.fleet.broadcast_delay, config.fleet.broadcast_dropout) == (0.5, 0.5)
    with pytest.raises(ValueError, match="unknown task 'lossy'.*lossy_link"):
        fleet_env.parallel_env(task="lossy")


def test_env_cards_in_the_docs_are_the_presets():
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docs" / "tasks.md").read_text()
    assert cards_markdown() in text


def test_each_task_id_carries_the_latest_version_of_its_card():
    for task in TASKS.values():
        version, release, _ = task.history[-1]
        assert task.env_id.endswith(f"-{version}"), task.name
        assert f"* {version} (fleet_env {release}): " in task.card()
        assert tuple(int(x) for x in release.split(".")) <= tuple(
            int(x) for x in fleet_env.__version__.split(".")), task.name


def test_failed_follower_terminates_stays_put_is_not_hit_and_the_rest_reform():
    env = fleet_env.parallel_env(task="follower_failure", **TRUTH)
    sim = env.simulator
    errors, nearest_to_failed, parked = [], [], None
    for t, obs, rewards, terms, infos in run_policy(env):
        if t == FAIL_STEP:
            assert terms["follower_2"] and not terms["follower_0"]
            assert rewards["follower_2"] == 0.0
            assert "follower_2" not in env.agents and len(env.agents) == 4
            parked = sim.follower_states[0, 2].copy()
            assert np.all(parked[3:] == 0.0)           # brakes locked
        if t > FAIL_STEP:
            assert "follower_2" not in obs
            np.testing.assert_array_equal(sim.follower_states[0, 2], parked)
            others = sim.follower_states[0, [0, 1, 3, 4], :2]
            nearest_to_failed.append(np.linalg.norm(others - parked[:2], axis=-1).min())
            errors.append(max(info["formation_error"] for info in infos.values()))
            assert all(info["live_followers"] == 4.0 for info in infos.values())
    assert sim.status[0, 2] == FAILED
    assert min(nearest_to_failed) > env.config.collision_distance
    settled = np.array(errors[600:1400])        # 90 s .. 130 s: re-formed around it
    assert settled.max() < 0.05


def test_a_failed_followers_action_is_ignored_and_an_absent_ones_refused_naming_it():
    env = fleet_env.parallel_env(n_followers=3, failures=((0.1, 1),), arrivals=((10.0, 2),),
                                 **TRUTH)
    env.reset(seed=0)
    sim = env.simulator
    zero = np.zeros(2, np.float32)
    env.step({a: zero for a in env.agents})
    env.step({a: zero for a in env.agents})
    assert env.agents == ["follower_0"]
    parked = sim.follower_states[0, 1].copy()
    env.step({"follower_0": zero, "follower_1": np.full(2, 5.0, np.float32)})   # ignored
    np.testing.assert_array_equal(sim.follower_states[0, 1], parked)
    with pytest.raises(ValueError, match="follower_2"):
        env.step({"follower_0": zero, "follower_2": zero})


def test_arriving_follower_joins_clear_of_the_others_and_the_pentagon_forms():
    env = fleet_env.parallel_env(task="follower_arrival", **TRUTH)
    sim = env.simulator
    errors = []
    for t, obs, rewards, terms, infos in run_policy(env):
        if t < ARRIVE_STEP:
            assert "follower_4" not in env.agents and "follower_4" not in obs
        if t == ARRIVE_STEP:
            assert "follower_4" in obs and "follower_4" in env.agents
            assert infos["follower_4"]["reward_effort"] == 0.0 and not terms["follower_4"]
            assert rewards["follower_4"] == infos["follower_4"]["reward_potential"] < 0.0
            entry = sim.follower_states[0, 4, :2]
            others = sim.follower_states[0, :4, :2]
            assert np.linalg.norm(others - entry, axis=-1).min() > env.config.collision_distance
        if t > ARRIVE_STEP:
            errors.append(max(info["formation_error"] for info in infos.values()))
    assert np.all(sim.status[0] == LIVE)
    assert max(errors[800:1800]) < 0.05          # 80 s .. 130 s


def test_delayed_broadcast_shows_the_estimate_of_that_many_seconds_ago():
    env = fleet_env.parallel_env(n_followers=3, broadcast_delay=0.5, **TRUTH)
    sim = env.simulator
    layout = sim.layout
    for t, obs, _, _, infos in run_policy(env, steps=400):
        lag = max(t - 10, 0)          # 0.5 s = 10 steps; before that, the step-0 message
        expected = sim.estimate_bank["position"][0, lag]
        for i, agent in enumerate(env.agents):
            relative = obs[agent][layout.relative_position]
            np.testing.assert_allclose(relative, sim.follower_states[0, i, :2] - expected,
                                       atol=1e-5)
            assert obs[agent][layout.broadcast_age] == pytest.approx((t - lag) * 0.05)
            assert infos[agent]["broadcast_age"] == pytest.approx((t - lag) * 0.05)


def test_lossy_broadcast_holds_the_newest_received_message():
    env = fleet_env.parallel_env(n_followers=4, broadcast_delay=0.2, broadcast_dropout=0.3,
                                 broadcast_period=0.1, **TRUTH)
    sim = env.simulator
    ages = []
    for t, obs, _, _, infos in run_policy(env, steps=600):
        held = sim.state.message_step[0]
        assert np.all(held <= t - 4) or t < 4
        assert np.all(held % 2 == 0)                          # sent every 2 steps
        for i, agent in enumerate(env.agents):
            ages.append(infos[agent]["broadcast_age"])
            expected = sim.estimate_bank["velocity"][0, held[i]]
            np.testing.assert_allclose(obs[agent][sim.layout.leader_velocity], expected,
                                       atol=1e-6)
    ages = np.round(np.array(ages[80:]) / 0.05)
    assert ages.min() == 4 and ages.max() > 5                 # some messages were lost
    assert 0.15 < np.mean(ages > 5) < 0.6


def test_formation_error_grows_with_the_broadcast_delay():
    rms = []
    for delay in (0.0, 0.5, 1.0, 2.0):
        config = make_config(n_followers=5, formation="wedge", broadcast_delay=delay, **TRUTH)
        record = rollout(config, make_policy("pf_fbl", config), [0])
        error = record.metrics["formation_error"][:, record.window("moving")]
        rms.append(float(np.sqrt(np.mean(error**2))))
    assert np.all(np.diff(rms) > 0), rms


def test_vector_env_with_a_failure_equals_the_parallel_env_per_sub_env():
    config = dict(task="follower_failure", max_cycles=1300, **TRUTH)
    vec = fleet_env.vector_env(num_envs=2, **config)
    vec_obs, _ = vec.reset(seed=10)
    envs = [fleet_env.parallel_env(**config) for _ in range(2)]
    par_obs = [env.reset(seed=10 + b)[0] for b, env in enumerate(envs)]
    rng = np.random.default_rng(0)
    n, size = 5, envs[0].observation_space("follower_0").shape[0]
    for t in range(1300):
        actions = rng.uniform(-1.0, 1.0, (2, n, 2)).astype(np.float32)
        vec_obs, vec_rewards, _, _, vec_infos = vec.step(actions.reshape(2, -1))
        for b, env in enumerate(envs):
            live = list(env.agents)
            par_obs, rewards, _, _, _ = env.step({a: actions[b, int(a[-1])] for a in live})
            rows = vec_obs[b].reshape(n, size)
            for agent, value in par_obs.items():
                np.testing.assert_array_equal(rows[int(agent[-1])], value)
            assert vec_rewards[b] == pytest.approx(sum(rewards.values()), rel=1e-12, abs=1e-12)
            if t >= FAIL_STEP - 1:
                assert not vec_infos["alive"][b, 2] and np.all(rows[2] == 0.0)


def test_sb3_vec_env_gives_a_dead_follower_zero_observation_and_reward():
    venv = fleet_env.sb3_vec_env(num_envs=1, n_followers=3, failures=((0.1, 0),), **TRUTH)
    venv.reset()
    for _ in range(3):
        obs, rewards, dones, _ = venv.step(np.zeros((3, 2), np.float32))
    assert np.all(obs[0] == 0.0) and rewards[0] == 0.0 and not dones.any()
    assert np.any(obs[1] != 0.0) and rewards[1] != 0.0


@pytest.mark.parametrize("overrides, field", [
    (dict(failures=((1e4, 1),)), "failures"),
    (dict(failures=((10.0, 7),)), "failures"),
    (dict(arrivals=((10.0, -1),)), "arrivals"),
    (dict(formation=((-1.5, 0.0), (-3.0, 0.0))), "formation"),
    (dict(formation=((-1.5, 0.0), (-1.5, 0.0), (-3.0, 0.0))), "formation"),
    (dict(broadcast_dropout=1.0), "broadcast_dropout"),
    (dict(formation="star"), "formation"),
    (dict(formation_schedule=((5.0, "wedge"), (2.0, "line"))), "formation_schedule"),
])
def test_bad_fleet_configs_raise_naming_the_field(overrides, field):
    with pytest.raises(ValueError, match=field):
        fleet_env.parallel_env(n_followers=3, **overrides)


@pytest.mark.slow
@pytest.mark.parametrize("shape", ["polygon", "line", "column", "wedge", "grid"])
def test_every_shape_settles_below_5_cm_in_the_moving_window(shape):
    for n in range(3, 9):
        config = make_config(n_followers=n, formation=shape, **TRUTH)
        record = rollout(config, make_policy("pf_fbl_ff", config), [0])
        error = record.metrics["formation_error"][:, record.window("moving")]
        assert np.sqrt(np.mean(error**2)) < 0.05, (shape, n)


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_fleet_path_with_a_perfect_link_reproduces_the_thesis_task_bit_for_bit(backend):
    """A config that turns fleet management on (a switch to the polygon late in the episode)
    takes the kernel's fleet path, with a perfect link: until its event it must give exactly
    the plain task's trajectories, observations and table."""
    from fleet_env.sim import FleetSimulator

    plain = make_config(n_followers=4, dynamics="unknown", max_cycles=300)
    managed = make_config(plain, formation_schedule=((150.0, "polygon"),))
    assert managed.fleet_management and managed.fleet.perfect_link
    sims = [FleetSimulator(config, 2, backend) for config in (plain, managed)]
    for sim in sims:
        for b in range(2):
            sim.reset_env(b, np.random.default_rng(b))
    rng = np.random.default_rng(3)
    for _ in range(300):
        torques = rng.uniform(-3.0, 3.0, (2, 4, 2))
        a, b = (sim.step(torques) for sim in sims)
        np.testing.assert_array_equal(sims[0].follower_states, sims[1].follower_states)
        np.testing.assert_array_equal(a.observations, b.observations)
        np.testing.assert_array_equal(a.table, b.table)


def test_a_frame_draws_failed_robots_grey_and_leaves_absent_ones_out():
    from fleet_env.render import RenderConfig

    palette = RenderConfig().palette
    env = fleet_env.parallel_env(n_followers=3, failures=((0.1, 0),), arrivals=((50.0, 2),),
                                 formation="line", render_mode="rgb_array", **TRUTH)
    env.reset(seed=0)
    for _ in range(3):
        env.step({a: np.zeros(2, np.float32) for a in env.agents})
    snapshot = fleet_env.render.snapshot_of(env.simulator)
    assert snapshot.slot_mode and snapshot.status.tolist() == [2, 1, 0]
    frame = env.render()
    colours = {tuple(c) for c in frame.reshape(-1, 3)}
    assert palette.failed in colours and palette.follower(1) in colours
    assert palette.follower(0) not in colours and palette.follower(2) not in colours


def test_random_failures_are_seeded_and_follow_the_rate():
    def failure_steps(seed):
        env = fleet_env.parallel_env(n_followers=6, failure_rate=0.01, **TRUTH)
        env.reset(seed=seed)
        return [(e.step, e.follower) for e in env.simulator.manager.events[0]]

    first = failure_steps(1)
    assert first == failure_steps(1) and first != failure_steps(2)
    # 6 robots x 157 s at 0.01 /s: P(a robot fails) = 1 - exp(-1.57) = 0.79
    counts = [len(failure_steps(seed)) for seed in range(40)]
    assert 0.65 < np.mean(counts) / 6 < 0.92
