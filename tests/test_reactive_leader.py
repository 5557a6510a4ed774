"""The reactive leader (issue 14 item 4, docs/reactive_leader.md): the re-timing's calculus, the
rate law, the kernel against the numpy reference, the fleet it waits for, and scripted mode
unchanged."""

from __future__ import annotations

import hashlib

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test

import fleet_env
from baselines import make_policy
from fleet_env.config import make_config
from fleet_env.leader_clock import (
    CLOCK,
    CLOCK_SIZE,
    ERROR,
    RATE,
    RATE_CHANGE,
    STOPPED,
    advance_clock,
    rate_target,
    retimed_sample,
    scripted_sample,
    start_clock,
)
from fleet_env.sim import FleetSimulator

#: The reference controller finishes S2 within this factor of the scripted time (measured
#: 1.06-1.08 for C1-FF and 1.03-1.04 for C2 on seeds 0 and 1, docs/reactive_leader.md).
COMPLETION_FACTOR = 1.25
#: sha256 of a default-config C1-FF episode (seed 7: observations, infos, global state)
#: computed with the code before the reactive leader (commit 800d4c2).
#: Re-pinned at issue 13 for the dependency versions `make setup` installs now (the EKF-SLAM
#: realisation's last bits follow the linear algebra): the code before issue 13, commit
#: c0bd361, gives this same value with them.
SCRIPTED_DIGEST = "c56557017541f9a71aa09430140ad51d8eb7bb46f4c1719d60964192fe50a205"


def polygon_start(env):
    """The followers on their polygon around the leader's start, at rest (shape error 0)."""
    config = env.unwrapped.config if hasattr(env, "unwrapped") else env.config
    n, r = config.n_followers, config.circumradius
    centre = env.simulator.track.position[0]
    angles = 2 * np.pi * np.arange(n) / n
    return np.column_stack((centre[0] + r * np.cos(angles), centre[1] + r * np.sin(angles),
                            np.zeros(n)))


def leader_distance(env, policy=None, seed=0, options=None):
    """Run an episode; return (steps, distance the true leader drove [m], infos of the end)."""
    obs, infos = env.reset(seed=seed, options=options)
    if policy is not None:
        policy.reset(seed=seed)
    sim = env.simulator
    last = sim.leader_sample().true_position[0].copy()
    distance, steps = 0.0, 0
    while env.agents:
        actions = (policy.act(obs) if policy is not None
                   else {a: np.zeros(2, np.float32) for a in env.agents})
        obs, _, _, _, infos = env.step(actions)
        now = sim.leader_sample().true_position[0]
        distance += float(np.linalg.norm(now - last))
        last = now.copy()
        steps += 1
    return steps, distance, next(iter(infos.values()))


# ---------------------------------------------------------------- re-timing calculus
def smooth_clock(rates):
    """Clock rows driven by the rate sequence ``rates`` from clock ``c0``: c_k = c_{k-1} + r_k
    (as :func:`advance_clock` does)."""
    clock = np.zeros((len(rates), CLOCK_SIZE))
    clock[:, RATE] = rates
    clock[1:, RATE_CHANGE] = np.diff(rates)
    clock[:, CLOCK] = 900.0 + np.cumsum(rates)
    return clock


def test_retimed_velocity_and_acceleration_are_the_derivatives_of_the_retimed_position():
    """p~ = p(tau(t)), p~' = r p', p~'' = r^2 p'' + r' p': differences of the re-timed
    position give its velocity, and of its velocity its acceleration, on S2's cruise and turn
    with a rate swinging between 0.3 and 0.9 (truth localization: the bank's velocity and
    acceleration are the track's). Backward differences, as the clock steps: r_k is the rate
    over step k (c_k = c_(k-1) + r_k)."""
    config = make_config(localization="truth")
    sim = FleetSimulator(config, 1)
    dt = config.control_dt
    t = np.arange(2000) * dt
    rates = 0.6 + 0.3 * np.sin(2 * np.pi * t / 20.0)
    clock = smooth_clock(rates)
    sample = retimed_sample(sim.bank, np.zeros(len(t), dtype=np.int64), clock, dt)
    fd_velocity = np.diff(sample.position, axis=0) / dt
    fd_acceleration = np.diff(sample.velocity, axis=0) / dt
    speed = np.linalg.norm(sample.velocity, axis=-1)
    rate_term = (clock[:, RATE_CHANGE:RATE_CHANGE + 1] / dt * sample.velocity
                 / clock[:, RATE:RATE + 1])[1:]
    assert speed.max() > 0.08 and np.abs(rate_term).max() > 5e-3   # r' p' matters here
    # the bank itself: its velocity at a row vs its position difference, ~1.5e-4 m/s here
    np.testing.assert_allclose(fd_velocity, sample.velocity[1:], atol=3e-4)
    np.testing.assert_allclose(fd_acceleration, sample.acceleration[1:], atol=1e-4)
    # without the chain rule's r' p' term, or the r^2 on p'', the match fails
    assert np.abs(fd_acceleration - (sample.acceleration[1:] - rate_term)).max() > 4e-3
    assert np.abs(fd_velocity - sample.velocity[1:] / clock[1:, RATE:RATE + 1]).max() > 0.01


def test_full_pace_at_integer_clocks_is_the_scripted_read():
    sim = FleetSimulator(make_config(), 1)
    steps = np.array([0, 1, 600, 1500, sim.track.n_steps])
    clock = np.tile(start_clock(), (len(steps), 1))
    clock[:, CLOCK] = steps
    rows = np.zeros(len(steps), dtype=np.int64)
    retimed = retimed_sample(sim.bank, rows, clock, 0.05)
    scripted = scripted_sample(sim.bank, rows, steps)
    for name, a, b in zip(retimed._fields, retimed, scripted):
        if name == "heading":               # renormalised: equal to rounding
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-15)
        else:
            np.testing.assert_array_equal(a, b, err_msg=name)


# ---------------------------------------------------------------- rate law
def test_rate_law_hysteresis_band_and_ramp_limit():
    resume, stop = 0.25, 0.5
    errors = np.array([0.0, 0.25, 0.3, 0.375, 0.5, 0.7, 0.4, 0.3, 0.2])
    target, stopped = rate_target(errors, np.zeros(len(errors), dtype=bool), resume, stop)
    np.testing.assert_allclose(target, [1, 1, 0.8, 0.5, 0, 0, 0.4, 0.8, 1])
    assert stopped.tolist() == [False] * 4 + [True, True] + [False] * 3
    # latched: stays stopped in the band until the error is back at resume_error
    target, stopped = rate_target(errors, np.ones(len(errors), dtype=bool), resume, stop)
    np.testing.assert_allclose(target, [1, 1, 0, 0, 0, 0, 0, 0, 1])
    # the rate moves by at most rate_step per step; the clock by the new rate, clamped
    clock = np.tile(start_clock(), (3, 1))
    clock[:, CLOCK] = [10.0, 10.0, 99.5]
    clock[:, ERROR] = [0.6, 0.0, 0.0]
    for k in range(5):
        advance_clock(clock, resume, stop, 0.01, 100.0)
    np.testing.assert_allclose(clock[:, RATE], [0.95, 1.0, 1.0])
    np.testing.assert_allclose(clock[:, CLOCK], [10 + 0.99 + 0.98 + 0.97 + 0.96 + 0.95,
                                                 15.0, 100.0])
    np.testing.assert_allclose(clock[:, RATE_CHANGE], [-0.01, 0.0, 0.0])
    assert clock[:, STOPPED].tolist() == [1.0, 0.0, 0.0]


# ---------------------------------------------------------------- kernel vs numpy
@pytest.mark.parametrize("overrides", [
    dict(n_followers=3),
    dict(n_followers=5, dynamics="unknown", formation="wedge", failures=((0.6, 1),)),
    dict(n_followers=3, scenario="random", localization="truth"),   # a true track per env
])
def test_kernel_matches_numpy_reference_on_a_reactive_config(overrides):
    """Both backends from mid-cruise clocks (between rows, various rates and latches) with a
    fast ramp, so the rate law's band, stop and resume all act within 30 steps."""
    config = make_config(leader_mode="reactive", ramp_time=0.5, reactive_resume_error=0.8,
                         reactive_stop_error=2.5, **overrides)
    fast, slow = (FleetSimulator(config, 4, backend=b) for b in ("numba", "numpy"))
    clock = np.array([[700.3, 0.6, 0.0, 0.0, 0.0], [1500.75, 1.0, 0.0, 0.0, 1.0],
                      [2.5, 0.2, 0.0, 0.0, 0.0], [fast.track.n_steps - 3.5, 1.0, 0.0, 0.0, 0.0]])
    for sim in (fast, slow):
        for b in range(4):
            sim.reset_env(b, np.random.default_rng(b))
        sim.leader_clock[:] = clock
    np.testing.assert_allclose(fast.observe().table, slow.observe().table, rtol=1e-9,
                               atol=1e-9)
    rng = np.random.default_rng(3)
    rates = []
    for _ in range(30):
        torques = rng.uniform(-3.0, 3.0, size=(4, config.n_followers, 2))
        a, b = fast.step(torques), slow.step(torques)
        np.testing.assert_allclose(fast.follower_states, slow.follower_states, rtol=1e-11,
                                   atol=1e-11)
        np.testing.assert_allclose(fast.leader_clock, slow.leader_clock, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(a.observations, b.observations, rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(a.table, b.table, rtol=1e-9, atol=1e-9)
        np.testing.assert_array_equal(a.ends, b.ends)
        rates.append(fast.leader_rate.copy())
    rates = np.array(rates)
    assert (np.abs(np.diff(rates, axis=0)) <= config.reactive_rate_step + 1e-12).all()
    assert np.ptp(rates, axis=0).max() > 0.5           # the law acted
    assert a.ends[1, 3] and fast.leader_progress[3] == 1.0   # env 3's leader finished


def test_reactive_leader_pose_is_each_envs_own_track_at_its_clock():
    """Random paths (one true track per env): ``leader_poses`` reads env b's own track at its
    clock, interpolated between rows; the estimate pose is the re-timed bank."""
    config = make_config(leader_mode="reactive", scenario="random", localization="truth",
                         n_followers=3)
    sim = FleetSimulator(config, 2)
    for b in range(2):
        sim.reset_env(b, np.random.default_rng(10 + b))
    sim.leader_clock[:, CLOCK] = [1000.0, 2000.25]
    poses = sim.leader_poses()
    first, second = sim.track_of(0), sim.track_of(1)
    assert not np.allclose(first.position[1000], second.position[1000])   # two paths
    np.testing.assert_allclose(poses[0], [*first.position[1000], first.heading[1000]],
                               atol=1e-12)
    expected = 0.75 * second.position[2000] + 0.25 * second.position[2001]
    np.testing.assert_allclose(poses[1, :2], expected, atol=1e-12)
    np.testing.assert_allclose(sim.estimate_poses()[:, :2], poses[:, :2], atol=1e-12)


# ---------------------------------------------------------------- the fleet it waits for
def test_zero_torque_followers_keep_the_leader_near_its_start():
    """Followers that do not drive: the leader starts (they begin on the polygon), falls
    behind its schedule as the error grows, stops, and covers < 10 % of S2."""
    env = fleet_env.parallel_env(task="reactive_leader", localization="truth")
    scripted = fleet_env.parallel_env(task="reactive_leader", localization="truth",
                                      leader_mode="scripted")
    options = {"follower_poses": polygon_start(env)}
    steps, distance, info = leader_distance(env, options=options)
    _, scripted_distance, _ = leader_distance(scripted, options=options)
    assert distance > 0.05                      # it did start
    assert distance < 0.1 * scripted_distance
    assert steps == env.simulator.n_steps       # the time limit ended it
    assert info["leader_rate"] == 0.0 and info["leader_progress"] < 0.3


@pytest.mark.parametrize("seed", [0, 1])
def test_reference_controller_fleet_finishes_within_the_documented_factor(seed):
    env = fleet_env.parallel_env(task="reactive_leader")
    steps, distance, info = leader_distance(env, make_policy("pf_fbl_ff", env), seed=seed)
    scripted_steps = env.simulator.track.n_steps
    assert info["leader_progress"] == 1.0
    assert scripted_steps <= steps <= COMPLETION_FACTOR * scripted_steps
    np.testing.assert_allclose(distance, np.linalg.norm(
        np.diff(env.simulator.track.position, axis=0), axis=1).sum(), rtol=1e-6)


# ---------------------------------------------------------------- scripted unchanged
def test_scripted_default_episode_is_bit_for_bit_the_old_code():
    h = hashlib.sha256()
    env = fleet_env.parallel_env()
    obs, _ = env.reset(seed=7)
    policy = make_policy("pf_fbl_ff", env)
    policy.reset(seed=7)
    while env.agents:
        obs, _, _, _, infos = env.step(policy.act(obs))
        for a in sorted(obs):
            h.update(obs[a].tobytes())
            # the infos the old code had (issue 13 added the obstacle ones after them)
            h.update(np.array([v for k, v in infos[a].items()
                               if k not in ("obstacle_collisions", "min_obstacle_distance")]
                              ).tobytes())
        h.update(env.state().tobytes())
    assert h.hexdigest() == SCRIPTED_DIGEST


def test_a_leader_that_never_slows_is_the_scripted_episode_bit_for_bit():
    """Thresholds no error reaches: the rate stays 1, the clock on integer rows, and the
    reactive episode is the scripted one, value for value, ending at the same step."""
    kwargs = dict(n_followers=4, localization="truth", dynamics="unknown")
    reactive = fleet_env.parallel_env(leader_mode="reactive", reactive_resume_error=1e8,
                                      reactive_stop_error=1e9, **kwargs)
    scripted = fleet_env.parallel_env(**kwargs)
    runs = []
    for env in (reactive, scripted):
        obs, _ = env.reset(seed=4)
        policy = make_policy("nn_adaptive", env)
        policy.reset(seed=4)
        trace = []
        while env.agents:
            obs, rewards, _, _, _ = env.step(policy.act(obs))
            trace.append((np.stack(list(obs.values())), np.array(list(rewards.values()))))
        runs.append(trace)
    assert len(runs[0]) == len(runs[1]) == scripted.simulator.track.n_steps
    for (o1, r1), (o2, r2) in zip(*runs):
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(r1, r2)


# ---------------------------------------------------------------- config and APIs
@pytest.mark.parametrize("overrides, field", [
    (dict(leader_mode="agent", failures=((60.0, 2),)), "leader_mode"),   # no fleet events
    (dict(leader_mode="Reactive"), "leader_mode"),
    (dict(reactive_resume_error=-0.1), "reactive_resume_error"),
    (dict(reactive_stop_error=0.0), "reactive_stop_error"),
    (dict(reactive_stop_error=0.2), "reactive_stop_error"),      # below resume (0.25)
    (dict(reactive_stop_error=float("nan")), "reactive_stop_error"),
    (dict(reactive_time_limit=0.9), "reactive_time_limit"),
    (dict(reactive_time_limit=float("inf")), "reactive_time_limit"),
    (dict(leader_mode="reactive", reactive_time_limit=40.0), "reactive_time_limit"),
    (dict(leader_mode="reactive", broadcast_delay=0.5), "leader_mode"),
])
def test_bad_reactive_settings_raise_naming_the_field(overrides, field):
    with pytest.raises(ValueError, match=f"invalid {field}"):
        make_config(**overrides)


def test_reactive_settings_type_errors_name_the_field():
    with pytest.raises(TypeError, match="reactive_stop_error"):
        make_config(reactive_stop_error=True)


def test_reactive_task_passes_the_pettingzoo_parallel_api_test():
    parallel_api_test(fleet_env.parallel_env(task="reactive_leader", localization="truth"),
                      num_cycles=300)


def test_reactive_task_passes_gymnasium_check_env_and_reports_the_leader():
    env = gym.make("fleet_env/ReactiveLeader-v0", localization="truth")
    check_env(env.unwrapped)
    _, info = env.reset(seed=0)
    assert info["leader_progress"].shape == (5,) and (info["leader_rate"] == 1.0).all()
    env.close()
    vec = fleet_env.vector_env(num_envs=3, task="reactive_leader", localization="truth")
    _, infos = vec.reset(seed=0)
    for _ in range(3):
        _, _, _, _, infos = vec.step(np.zeros((3, 10), dtype=np.float32))
    assert infos["leader_rate"].shape == (3,) and (infos["leader_rate"] < 1.0).all()
    assert ((infos["leader_progress"] > 0.0) & (infos["leader_progress"] < 0.01)).all()
    vec.close()


def test_recording_a_leader_that_never_slows_is_the_scripted_record():
    """Thresholds no error reaches: the record of the reactive run (its leader sampled at
    each env's clock) equals the scripted run's (read from the bank at the steps)."""
    from baselines.evaluation.rollout import rollout

    kwargs = dict(n_followers=3, max_cycles=400)
    configs = (make_config(leader_mode="reactive", reactive_resume_error=1e8,
                           reactive_stop_error=1e9, **kwargs), make_config(**kwargs))
    records = [rollout(c, make_policy("pf_fbl_ff", c), [3, 4]) for c in configs]
    for field in ("leader_position", "leader_heading", "leader_positions", "leader_headings",
                  "estimate_position", "estimate_velocity", "estimate_heading",
                  "estimate_error", "nees", "map_size", "follower_states"):
        np.testing.assert_allclose(getattr(records[0], field), getattr(records[1], field),
                                   rtol=0, atol=1e-12, err_msg=field)


def test_recording_a_stopped_reactive_leader_keeps_it_near_its_start():
    """Zero torques: the recorded leader (each env at its own clock) stops, as its infos say."""
    config = make_config(leader_mode="reactive", localization="truth", n_followers=3,
                         max_cycles=1500)
    from fleet_env.recording import EpisodeRecorder
    from fleet_env.tasks import METRIC_KEYS, TABLE_COLUMNS

    sim = FleetSimulator(config, 2)
    for b in range(2):
        sim.reset_env(b, np.random.default_rng(b))

    def columns(result):
        return {k: result.table[..., TABLE_COLUMNS.index(k)] for k in METRIC_KEYS}

    recorder = EpisodeRecorder(sim, "zero")
    recorder.start(columns(sim.observe()))
    for _ in range(1500):
        recorder.add(np.zeros((2, 3, 2)), columns(sim.step(np.zeros((2, 3, 2)))))
    record = recorder.finish()
    travelled = np.linalg.norm(np.diff(record.leader_positions, axis=1), axis=-1).sum(axis=1)
    planned = np.linalg.norm(np.diff(sim.track.position[:1501], axis=0), axis=-1).sum()
    assert (travelled < 0.5 * planned).all() and (record.leader_positions[:, -1] ==
                                                  sim.leader_poses()[:, :2]).all()


def test_recording_an_agent_leader_is_refused_with_a_reason():
    from fleet_env.recording import EpisodeRecorder

    sim = FleetSimulator(make_config(leader_mode="agent", localization="truth"), 1)
    with pytest.raises(ValueError, match="leader_mode='agent'"):
        EpisodeRecorder(sim)
