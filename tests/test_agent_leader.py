"""The leader as an agent (``leader_mode="agent"``, issue 14 item 4, docs/leader.md)."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test

import fleet_env
from fleet_env import car
from fleet_env.agent_leader import OBSERVATION_FIELDS, action_from_command
from fleet_env.config import make_config
from fleet_env.geometry import wrap_angle
from fleet_env.localization import truth_estimate
from fleet_env.presets import TASKS
from fleet_env.scenarios import LeaderParams, LeaderTrack, TrackSpec, path_length
from fleet_env.sim import FleetSimulator

TRUTH = dict(localization="truth")
FIELD = {name: i for i, name in enumerate(OBSERVATION_FIELDS)}
S2_LENGTH = path_length(TrackSpec.of(make_config()))


def agent_env(**kwargs):
    return fleet_env.parallel_env(leader_mode="agent", **{**TRUTH, **kwargs})


def zero_actions(env, leader=(0.0, 0.0)):
    actions = {a: np.zeros(2) for a in env.agents}
    actions["leader"] = np.asarray(leader, dtype=float)
    return actions


# ---------------------------------------------------------------- PettingZoo APIs
def test_parallel_api_test_passes_with_the_leader_agent():
    env = agent_env(max_cycles=300)
    assert env.possible_agents == ["follower_0", "follower_1", "follower_2", "leader"]
    parallel_api_test(env, num_cycles=300)


def test_aec_api_test_passes_with_the_leader_agent_and_ekf_slam():
    api_test(fleet_env.env(leader_mode="agent", max_cycles=120), num_cycles=120)


def test_spaces_of_the_leader():
    env = agent_env()
    action = env.action_space("leader")
    assert (action.low.tolist(), action.high.tolist()) == ([-1, -1], [1, 1])
    assert action.dtype == np.float32
    obs = env.observation_space("leader")
    assert obs.shape == (len(OBSERVATION_FIELDS),) and obs.dtype == np.float32
    assert obs.high[FIELD["remaining_distance"]] == pytest.approx(S2_LENGTH)


# ---------------------------------------------------------------- bad actions
@pytest.mark.parametrize("bad, error, match", [
    (np.array([np.nan, 0.0]), ValueError, "'leader' has non-finite speed"),
    (np.array([0.0, np.inf]), ValueError, "'leader' has non-finite steering"),
    (np.zeros(3), ValueError, "'leader' must have shape \\(2,\\) = \\[speed, steering\\]"),
    ("fast", TypeError, "'leader' must be real numbers \\[speed, steering\\]"),
])
def test_bad_leader_actions_raise_naming_the_leader_and_change_nothing(bad, error, match):
    env = agent_env()
    env.reset(seed=1)
    env.step(zero_actions(env, (1.0, 0.2)))
    pose, states = env.leader_pose, env.simulator.follower_states.copy()
    actions = zero_actions(env)
    actions["leader"] = bad
    with pytest.raises(error, match=match):
        env.step(actions)
    np.testing.assert_array_equal(env.leader_pose, pose)
    np.testing.assert_array_equal(env.simulator.follower_states, states)
    aec = fleet_env.env(leader_mode="agent", **TRUTH)
    aec.reset(seed=1)
    while aec.agent_selection != "leader":
        aec.step(np.zeros(2))
    with pytest.raises(error, match=match):
        aec.step(bad)


def test_a_missing_leader_action_or_a_bad_follower_action_leaves_the_leader_where_it_is():
    env = agent_env()
    env.reset(seed=1)
    pose = env.leader_pose
    actions = zero_actions(env, (1.0, 0.0))
    del actions["leader"]
    with pytest.raises(ValueError, match="'leader'"):
        env.step(actions)
    actions = zero_actions(env, (1.0, 0.0))
    actions["follower_1"] = np.array([0.0, np.nan])
    with pytest.raises(ValueError, match="'follower_1' has non-finite tau_left"):
        env.step(actions)
    np.testing.assert_array_equal(env.leader_pose, pose)
    assert env.simulator.agent_leader.step == 0


def test_finite_leader_actions_beyond_the_bounds_are_clipped():
    clipped, inside = agent_env(), agent_env()
    for env, leader in ((clipped, (7.0, -9.0)), (inside, (1.0, -1.0))):
        env.reset(seed=2)
        for _ in range(20):
            env.step(zero_actions(env, leader))
    np.testing.assert_array_equal(clipped.leader_pose, inside.leader_pose)


# ---------------------------------------------------------------- the scripted S2 leader
def s2_commands(track: LeaderTrack) -> np.ndarray:
    """What the scripted S2 leader used each step: its mean speed and steering (its odometry),
    as the agent's normalised actions (T, 2)."""
    params = LeaderParams()
    max_speed = make_config().leader_max_speed
    return np.array([action_from_command(v, alpha, max_speed, params)
                     for v, alpha in track.odometry])


def command_track(start: np.ndarray, commands: np.ndarray, control_dt: float,
                  substeps: int) -> LeaderTrack:
    """A naive reference of the agent leader's documented model: the car of the scripted
    leader with [speed, steering] held over each step, velocity ``V_k [cos, sin](phi_k+1)``
    and acceleration ``(V_k - V_k-1)/dt [cos, sin] + V_k^2 tan(alpha_k)/L_w [-sin, cos]``."""
    params, max_speed = LeaderParams(), make_config().leader_max_speed
    n = len(commands)
    poses, speed = np.zeros((n + 1, 3)), np.zeros(n + 1)
    velocity, acceleration = np.zeros((n + 1, 2)), np.zeros((n + 1, 2))
    poses[0] = start
    for k, (a, b) in enumerate(np.clip(commands, -1, 1)):
        v, alpha = 0.5 * (a + 1.0) * max_speed, b * params.max_steering
        poses[k + 1], _ = car.drive_held(poses[k], alpha, np.full(2 * substeps + 1, v),
                                         control_dt / substeps, params.wheelbase)
        phi = wrap_angle(poses[k + 1, 2])
        speed[k + 1] = v
        velocity[k + 1] = v * np.array([math.cos(phi), math.sin(phi)])
        yaw_rate = v * math.tan(alpha) / params.wheelbase
        acceleration[k + 1] = ((v - speed[k]) / control_dt * np.array([math.cos(phi),
                                                                       math.sin(phi)])
                               + v * yaw_rate * np.array([-math.sin(phi), math.cos(phi)]))
    zeros = np.zeros(n + 1)
    return LeaderTrack(np.arange(n + 1) * control_dt, poses[:, :2], wrap_angle(poses[:, 2]),
                       speed, zeros, velocity, acceleration, np.zeros((n, 2)), 0.0, 0.0, params)


def test_the_s2_commands_reproduce_the_scripted_s2_run():
    """The scripted S2 leader's commands fed to the agent leader drive the scripted S2 track
    (within the zero-order hold of the steering, which the scripted car re-steers at each RK4
    stage), and the followers of the agent env see exactly what the followers of a scripted
    env see when that env's bank holds the agent's commanded track: the same observations
    and rewards under the same follower actions."""
    scripted = fleet_env.parallel_env(**TRUTH)
    scripted.reset(seed=3)
    track = scripted.simulator.track
    commands = s2_commands(track)
    agent = agent_env()
    agent.reset(seed=3)
    reference = command_track(np.array([*track.position[0], track.heading[0]]), commands,
                              scripted.config.control_dt, scripted.config.control_substeps)
    scripted.simulator.set_leader_estimates([truth_estimate(reference)], tracks=[reference])
    rng = np.random.default_rng(0)
    for k, command in enumerate(commands):
        torques = {a: rng.uniform(-0.5, 0.5, 2) for a in scripted.agents}
        obs_s, rew_s, _, trunc_s, _ = scripted.step(torques)
        obs_a, rew_a, _, trunc_a, info_a = agent.step({**torques, "leader": command})
        for a in torques:
            np.testing.assert_array_equal(obs_a[a], obs_s[a], err_msg=f"{a} at step {k}")
            assert rew_a[a] == rew_s[a]
        np.testing.assert_allclose(agent.leader_pose, scripted.leader_pose, rtol=0, atol=1e-9)
        np.testing.assert_allclose(agent.leader_pose[:2], track.position[k + 1], atol=5e-4)
        assert trunc_a["leader"] == trunc_s["follower_0"]
    assert trunc_a["leader"] and not agent.agents
    assert info_a["leader"]["path_position"] == pytest.approx(S2_LENGTH, abs=0.01)


# ---------------------------------------------------------------- observation and reward
def test_the_leader_observes_its_estimate_map_and_the_formation_error():
    env = fleet_env.parallel_env(leader_mode="agent")          # EKF-SLAM online
    env.reset(seed=4)
    for _ in range(60):
        obs, _, _, _, infos = env.step(zero_actions(env, (0.5, 0.0)))
    own = obs["leader"]
    estimate = env.leader_estimate
    np.testing.assert_allclose(own[:2], estimate[:2], rtol=1e-6)
    np.testing.assert_allclose(own[2:4], [math.cos(estimate[2]), math.sin(estimate[2])],
                               atol=1e-6)
    errors = [infos[a]["formation_error"] for a in env.agents if a != "leader"]
    assert own[FIELD["max_formation_error"]] == pytest.approx(max(errors), rel=1e-6)
    assert own[FIELD["mean_formation_error"]] == pytest.approx(np.mean(errors), rel=1e-6)
    assert own[FIELD["map_size"]] == infos["leader"]["map_size"] == infos["follower_0"][
        "map_size"] > 0
    # the followers see the leader's online estimate, which is not the truth but close
    error = infos["leader"]["leader_estimate_error"]
    assert error == infos["follower_0"]["leader_estimate_error"]
    assert 0.0 < error == pytest.approx(np.hypot(*(env.leader_pose - estimate)[:2]))
    assert error < 0.1
    assert own[FIELD["path_progress"]] > 0 and own[FIELD["remaining_distance"]] < S2_LENGTH


def test_the_bank_written_step_by_step_is_the_bank_of_the_episode_estimate():
    """The per-step bank writes equal the whole-row conversion of the episode's estimate."""
    from fleet_env.sim import _stack_estimates

    env = fleet_env.parallel_env(leader_mode="agent", max_cycles=150)   # EKF-SLAM
    env.reset(seed=8)
    while env.agents:
        env.step(zero_actions(env, (0.6, -0.2)))
    sim = env.simulator
    k = sim.agent_leader.step
    expected = _stack_estimates([sim.estimates[0]])
    assert k == 150 and sim.estimates[0].map_size[k] > 0
    for name, values in expected.items():
        np.testing.assert_array_equal(sim.estimate_bank[name][0, :k + 1], values[0, :k + 1],
                                      err_msg=name)
    np.testing.assert_array_equal(sim.bank.true_position[0, :k + 1],
                                  sim.track_of(0).position[:k + 1])


def test_truth_localization_observes_the_true_pose_and_no_map():
    env = agent_env()
    obs, infos = env.reset(seed=4)
    assert infos["leader"]["reward_progress"] == 0.0
    for _ in range(30):
        obs, *_ = env.step(zero_actions(env, (1.0, 0.3)))
    np.testing.assert_allclose(obs["leader"][:2], env.leader_pose[:2], rtol=1e-6)
    assert obs["leader"][FIELD["map_size"]] == 0.0
    np.testing.assert_array_equal(env.leader_pose, env.leader_estimate)


def test_the_leader_reward_is_progress_minus_the_weighted_mean_formation_error():
    env = agent_env()
    env.reset(seed=5)
    _, rewards, _, _, infos = env.step(zero_actions(env, (1.0, 0.0)))
    errors = [infos[f"follower_{i}"]["formation_error"] for i in range(3)]
    leader = infos["leader"]
    assert leader["progress"] > 0
    assert rewards["leader"] == pytest.approx(leader["progress"] - 0.02 * np.mean(errors))
    assert leader["reward_formation"] == pytest.approx(-0.02 * np.mean(errors))


def leader_returns(speed: float, **kwargs) -> tuple[float, float, float]:
    """The leader's return, formation part of it and path position after 200 steps at a
    normalised ``speed`` behind zero-torque followers."""
    env = agent_env(**kwargs)
    env.reset(seed=6)
    total = formation = 0.0
    for _ in range(200):
        _, rewards, _, _, infos = env.step(zero_actions(env, (speed, 0.0)))
        total += rewards["leader"]
        formation += infos["leader"]["reward_formation"]
    return total, formation, infos["leader"]["path_position"]


def test_the_leader_reward_increases_with_progress_and_pays_for_the_formation_error():
    progress_only = {v: leader_returns(v, leader_error_weight=0.0) for v in (-1.0, 0.0, 1.0)}
    assert progress_only[-1.0][2] == 0.0                      # speed 0: no progress
    assert progress_only[-1.0][2] < progress_only[0.0][2] < progress_only[1.0][2]
    assert progress_only[-1.0][0] < progress_only[0.0][0] < progress_only[1.0][0]
    for total, _, position in progress_only.values():
        assert total == pytest.approx(position)               # sum of ds: the path position
    # with the default weight, leaving motionless followers behind costs more than it gains
    default = {v: leader_returns(v) for v in (-1.0, 1.0)}
    assert default[1.0][1] < default[-1.0][1] < 0.0
    assert default[1.0][0] < default[-1.0][0]


# ---------------------------------------------------------------- views and config
def test_fixed_shape_views_refuse_the_agent_leader():
    for make in (lambda: fleet_env.vector_env(num_envs=2, leader_mode="agent"),
                 lambda: fleet_env.sb3_vec_env(num_envs=2, leader_mode="agent"),
                 lambda: gym.make("fleet_env/LeaderFollower-v0", leader_mode="agent")):
        with pytest.raises(ValueError, match="leader_mode='agent'.*parallel_env"):
            make()
    with pytest.raises(ValueError, match="one env per simulator"):
        FleetSimulator(make_config(leader_mode="agent"), num_envs=2)
    assert not TASKS["learned_leader"].gym
    assert TASKS["learned_leader"].env_id not in gym.registry


@pytest.mark.parametrize("overrides, field", [
    (dict(leader_mode="agent", failures=((60.0, 2),)), "leader_mode"),
    (dict(leader_mode="agent", broadcast_delay=0.5), "leader_mode"),
    (dict(leader_mode="agent", leader_navigation="estimate"), "leader_mode"),
    (dict(leader_mode="agent", reactive_stop_error=0.8), "reactive_stop_error"),
    (dict(leader_max_speed=0.0), "leader_max_speed"),
    (dict(leader_max_speed=float("nan")), "leader_max_speed"),
    (dict(leader_progress_weight=-1.0), "leader_progress_weight"),
    (dict(leader_error_weight=float("inf")), "leader_error_weight"),
])
def test_bad_agent_leader_settings_raise_naming_the_field(overrides, field):
    with pytest.raises(ValueError, match=f"invalid {field}"):
        make_config(**overrides)


def test_the_learned_leader_task_builds_the_agent_leader():
    env = fleet_env.parallel_env(task="learned_leader", **TRUTH)
    assert env.config.leader_mode == "agent" and env.possible_agents[-1] == "leader"
    obs, _ = env.reset(seed=0)
    assert env.observation_space("leader").contains(obs["leader"])


@pytest.mark.parametrize("scenario", ["random", "static", "victoria_park"])
def test_other_scenarios_drive_the_agent_leader_from_their_start(scenario):
    env = fleet_env.parallel_env(leader_mode="agent", scenario=scenario)     # EKF-SLAM
    obs, _ = env.reset(seed=9)
    start = env.leader_pose
    space = env.observation_space("leader")
    for _ in range(40):
        obs, _, _, _, infos = env.step(zero_actions(env, (1.0, 0.0)))
        assert space.contains(obs["leader"])
    driven = 40 * env.config.leader_max_speed * env.config.control_dt
    assert np.hypot(*(env.leader_pose - start)[:2]) == pytest.approx(driven)   # straight
    if scenario == "static":        # no path: progress is the distance driven
        assert infos["leader"]["progress"] == pytest.approx(driven / 40)
        assert obs["leader"][FIELD["remaining_distance"]] == 0.0
    else:
        assert 0.0 < infos["leader"]["path_position"] <= driven + 1e-9
