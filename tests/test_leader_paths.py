"""The leader on any path (issue 14): random paths per episode, a user's own waypoints,
estimate navigation, per-env true tracks, the leader pose properties and the random-path task."""

import hashlib
import math
import subprocess
import sys
import textwrap

import gymnasium as gym
import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

import fleet_env
from fleet_env.config import FleetConfig, SlamSettings, make_config
from fleet_env.leader_slam import band_world, navigated_realisation
from fleet_env.paths import PathSpline, RandomPaths, check_leader_path, random_path
from fleet_env.scenarios import (
    S2_WAYPOINTS,
    LeaderParams,
    TrackSpec,
    build_leader_track,
    random_track,
    scenario_path,
    speed_profile,
    track_for,
)
from fleet_env.sim import FleetSimulator

RANDOM = TrackSpec.of(FleetConfig(scenario="random"))
#: Documented bound (docs/leader.md) on the truth-navigated leader's distance from its random
#: path's reference point s(t) [m]: the car starts on the path and the curvature stays below
#: the steering limit, so only the RK4 discretisation separates them (measured <= 0.2 mm).
TRUTH_TRACKING_ERROR = 1e-3
TRACK_FIELDS = ("time", "position", "heading", "speed", "steering", "velocity",
                "acceleration", "odometry")


def track_digest(track) -> str:
    h = hashlib.sha256()
    for name in TRACK_FIELDS:
        h.update(np.ascontiguousarray(getattr(track, name)).tobytes())
    return h.hexdigest()


# ---------------------------------------------------------------- random paths
def test_two_seeds_give_different_paths_and_worlds():
    settings = SlamSettings()
    (a, path_a), (b, path_b) = (random_track(RANDOM, np.random.default_rng(s)) for s in (1, 2))
    assert np.abs(a.position - b.position).max() > 1.0           # metres apart somewhere
    world_a = band_world(path_a, settings, np.random.default_rng(1))
    world_b = band_world(path_b, settings, np.random.default_rng(2))
    assert world_a.shape != world_b.shape or np.abs(world_a - world_b).max() > 0.5
    again, _ = random_track(RANDOM, np.random.default_rng(1))
    assert track_digest(again) == track_digest(a)


SCRIPT = textwrap.dedent("""
    import hashlib, numpy as np, fleet_env
    env = fleet_env.parallel_env(task="random_paths", max_cycles=5)
    env.reset(seed=3)
    sim = env.simulator
    h = hashlib.sha256()
    h.update(sim.track_of(0).position.tobytes())
    h.update(sim.estimates[sim.estimate_index[0]].true_landmarks.tobytes())
    h.update(sim.estimate_bank["position"][sim.estimate_index[0]].tobytes())
    print(h.hexdigest())
""")


def test_one_seed_gives_the_same_path_and_world_in_two_processes():
    digests = [subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True,
                              check=True).stdout.strip() for _ in range(2)]
    assert digests[0] == digests[1] and len(digests[0]) == 64


@pytest.mark.parametrize("seeds", [range(0, 20), range(20, 40)])
def test_every_random_path_is_feasible_and_followed_on_the_truth(seeds):
    params = LeaderParams()
    limit = RANDOM.random_path.curvature_margin * params.max_curvature
    steps = None
    for seed in seeds:
        track, path = random_track(RANDOM, np.random.default_rng(seed))
        s = np.linspace(0.0, path.length, 20001)
        assert np.abs(path.curvature(s)).max() < limit < params.max_curvature
        assert path.length == RANDOM.random_path.length
        reference, _, _ = speed_profile(track.time, path.length, RANDOM.hold_time,
                                        RANDOM.ramp_time, RANDOM.leader_speed)
        error = np.linalg.norm(track.position - path.position(reference), axis=-1)
        assert error.max() < TRUTH_TRACKING_ERROR, seed
        assert np.abs(track.steering).max() < params.max_steering   # never saturated
        steps = track.n_steps if steps is None else steps
        assert track.n_steps == steps      # the same episode length for every path
    # hold 30 s + ramp 2.5 s + 10 m at 0.1 m/s + tail 20 s
    assert steps == round((30.0 + 2.5 + 100.0 + 20.0) / 0.05)


def test_rejection_keeps_only_paths_below_the_curvature_bound():
    tight = RandomPaths(max_turn=math.radians(80.0), smoothing=0.0, curvature_margin=0.3,
                        max_redraws=3)
    with pytest.raises(RuntimeError, match="no random path with curvature below"):
        random_path(tight, LeaderParams().max_curvature, np.random.default_rng(0))


def test_the_random_world_follows_the_path():
    settings = SlamSettings()
    _, path = random_track(RANDOM, np.random.default_rng(5))
    world = band_world(path, settings, np.random.default_rng(0))
    samples = path.position(np.linspace(0.0, path.length, 4001))
    distance = np.linalg.norm(world[:, None] - samples[None], axis=-1).min(axis=1)
    assert distance.max() <= settings.landmark_margin + 1e-9
    margin = settings.landmark_margin
    area = 2 * margin * path.length + math.pi * margin**2
    assert len(world) == round(settings.landmark_density * area)
    gaps = np.linalg.norm(world[:, None] - world[None], axis=-1) + np.eye(len(world)) * 1e9
    assert gaps.min() >= settings.landmark_spacing


def test_followers_start_behind_the_random_path_start():
    env = fleet_env.parallel_env(task="random_paths", localization="truth", max_cycles=3)
    obs, _ = env.reset(seed=8)
    track = env.simulator.track_of(0)
    center = env.simulator.follower_states[0, :, :2].mean(axis=0)
    behind = track.position[0] - np.array([math.cos(track.heading[0]),
                                           math.sin(track.heading[0])])
    assert np.linalg.norm(center - behind) < 0.1


# ---------------------------------------------------------------- a user's own path
def test_leader_path_with_s2_waypoints_reproduces_s2_exactly():
    custom = make_config(scenario="custom", leader_path=S2_WAYPOINTS, leader_path_smoothing=0.1)
    ours, s2 = build_leader_track(custom), build_leader_track(FleetConfig())
    for name in TRACK_FIELDS:
        np.testing.assert_array_equal(getattr(ours, name), getattr(s2, name), err_msg=name)
    assert (ours.moving_start, ours.moving_end) == (s2.moving_start, s2.moving_end)


def test_leader_path_accepts_lists_and_drives_them():
    waypoints = [[0.0, 0.0], [2.0, 0.0], [4.0, 0.5], [6.0, 0.5], [8.0, 0.0]]
    env = fleet_env.parallel_env(scenario="custom", leader_path=waypoints, max_cycles=4,
                                 localization="truth")
    env.reset(seed=0)
    assert env.config.leader_path == tuple(map(tuple, waypoints))
    assert np.allclose(env.simulator.track.position[-1], (8.0, 0.0), atol=1e-3)


@pytest.mark.parametrize("waypoints, message", [
    ([[0, 0], [1, 0], [2, np.nan], [3, 0]], "finite"),
    ([[0, 0], [1, 0], [2, np.inf], [3, 0]], "finite"),
    ([[0, 0], [1, 0], [2, 0]], "at least 4"),
    ([[0, 0], [1, 0], [1, 0], [2, 0], [3, 0]], "repeats waypoint 1"),
    ([0.0, 1.0, 2.0, 3.0], r"\(m, 2\)"),
    ([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]], r"\(m, 2\)"),
    ([["a", "b"]] * 4, r"\(m, 2\)"),
    # a 90 degree corner every 0.3 m: far tighter than the car's 1.17 1/m
    ([[0, 0], [0.3, 0], [0.3, 0.3], [0.6, 0.3], [0.6, 0.6]], "too tight for the car"),
])
def test_bad_leader_path_raises_naming_the_field(waypoints, message):
    with pytest.raises(ValueError, match=f"invalid leader_path: .*{message}"):
        FleetConfig(scenario="custom", leader_path=waypoints)


def test_leader_path_fields_are_checked_against_the_scenario():
    with pytest.raises(ValueError, match="invalid leader_path: is required"):
        FleetConfig(scenario="custom")
    with pytest.raises(ValueError, match="invalid leader_path: .*scenario='custom'"):
        FleetConfig(leader_path=S2_WAYPOINTS)
    with pytest.raises(ValueError, match="invalid leader_path_smoothing"):
        FleetConfig(scenario="custom", leader_path=S2_WAYPOINTS, leader_path_smoothing=-1.0)
    with pytest.raises(ValueError, match="invalid leader_navigation"):
        FleetConfig(leader_navigation="estimate", localization="truth")
    with pytest.raises(ValueError, match="invalid leader_navigation"):
        FleetConfig(leader_navigation="gps")
    with pytest.raises(ValueError, match="invalid random_path.max_turn"):
        RandomPaths(max_turn=2.0)


def test_the_smoothing_of_a_tight_path_makes_it_feasible():
    # S2's waypoints interpolated reach 4.8 1/m (SPEC §7.1): refused; smoothed (s = 0.1) fine
    bound = LeaderParams().max_curvature
    with pytest.raises(ValueError, match="too tight"):
        check_leader_path(S2_WAYPOINTS, 0.0, bound)
    assert check_leader_path(S2_WAYPOINTS, 0.1, bound).shape == S2_WAYPOINTS.shape


# ---------------------------------------------------------------- estimate navigation
def test_estimate_navigation_moves_the_leader_by_its_estimate_error():
    spec = TrackSpec.of(FleetConfig())
    planned = track_for(spec)
    track, estimate = navigated_realisation(spec, scenario_path(spec), SlamSettings(),
                                            np.random.default_rng(0))
    deviation = np.linalg.norm(track.position - planned.position, axis=-1)
    moving = (track.time > track.moving_start) & (track.time < track.moving_end)
    error = estimate.position_error[moving]
    # the car puts its *estimate* on the path, so the truth is off by about the error
    assert np.corrcoef(deviation[moving], error)[0, 1] > 0.8
    rms_dev, rms_err = (np.sqrt(np.mean(x**2)) for x in (deviation[moving], error))
    assert 0.5 < rms_dev / rms_err < 2.0 and rms_dev > 5e-3
    # the estimate error itself is the followers' view: leader estimate vs this true track
    axle = estimate.position
    np.testing.assert_allclose(estimate.position_error,
                               np.linalg.norm(axle - track.position, axis=1))
    assert np.abs(track.steering).max() <= LeaderParams().max_steering


def test_truth_navigation_leaves_the_leader_exactly_on_its_plan():
    spec = TrackSpec.of(FleetConfig())
    sim = FleetSimulator(FleetConfig(slam=SlamSettings(pool_size=None)), num_envs=2)
    for b in range(2):
        sim.reset_env(b, np.random.default_rng(b))
    for b in range(2):
        deviation = sim.track_of(b).position - track_for(spec).position
        assert np.abs(deviation).max() == 0.0
        assert sim.estimates[sim.estimate_index[b]].position_error.max() > 0.0


def test_estimate_navigation_pools_track_and_estimate_pairs():
    config = FleetConfig(leader_navigation="estimate", slam=SlamSettings(pool_size=2),
                         max_cycles=5)
    sim = FleetSimulator(config, num_envs=4)
    for b in range(4):
        sim.reset_env(b, np.random.default_rng(b))
    rows = sim.estimate_index.tolist()
    assert len(set(rows)) == 2      # seeds 0..3 draw both pool rows
    planned = build_leader_track(config)
    for b in range(4):
        track = sim.track_of(b)
        assert np.abs(track.position - planned.position).max() > 1e-3
        np.testing.assert_array_equal(sim.bank.true_position[rows[b]], track.position)
        same = [c for c in range(4) if rows[c] == rows[b]]
        assert all(sim.track_of(c) is track for c in same)
    assert sim.bank.true_position.shape[0] == 2


# ---------------------------------------------------------------- simulator and views
def test_kernel_and_numpy_reference_read_each_rows_own_true_leader():
    """Follower 0 of each env sits on its own env's true leader at a mid-episode step: both
    backends count the leader contact in every env (a shared track would miss the others)."""
    config = make_config(task="random_paths", localization="truth", max_cycles=3000)
    sims = [FleetSimulator(config, 3, backend=b) for b in ("numba", "numpy")]
    for sim in sims:
        for b in range(3):
            sim.reset_env(b, np.random.default_rng(b))
        sim.step_index[:] = 2000
        for b in range(3):
            sim.follower_states[b, 0, :2] = sim.track_of(b).position[2000]
    assert np.abs(sims[0].track_of(1).position[2000]
                  - sims[0].track_of(2).position[2000]).max() > 0.5
    fast, slow = (sim.observe() for sim in sims)
    np.testing.assert_allclose(fast.table, slow.table, rtol=1e-9, atol=1e-9)
    assert (fast.column("collisions")[:, 0] >= 1).all()
    np.testing.assert_allclose(sims[0].leader_poses()[:, :2],
                               [sims[0].track_of(b).position[2000] for b in range(3)])


def test_leader_pose_and_estimate_properties():
    env = fleet_env.parallel_env(task="random_paths", max_cycles=30)
    env.reset(seed=4)
    for k in range(30):
        sim = env.simulator
        track, row = sim.track_of(0), sim.estimate_index[0]
        np.testing.assert_array_equal(env.leader_pose, [*track.position[k], track.heading[k]])
        np.testing.assert_array_equal(env.leader_estimate,
                                      [*sim.estimate_bank["position"][row, k],
                                       sim.estimate_bank["heading"][row, k]])
        if k == 0:
            assert 0.0 < np.linalg.norm(env.leader_pose[:2] - env.leader_estimate[:2]) < 0.1
        env.step({a: np.zeros(2) for a in env.agents})
    truth = fleet_env.parallel_env(localization="truth", max_cycles=3)
    truth.reset(seed=0)
    np.testing.assert_array_equal(truth.leader_pose, truth.leader_estimate)
    assert truth.leader_pose.shape == (3,)


def test_parallel_api_on_random_paths():
    parallel_api_test(fleet_env.parallel_env(task="random_paths", max_cycles=40),
                      num_cycles=100)


def test_gymnasium_check_env_on_random_paths():
    from gymnasium.utils.env_checker import check_env
    env = gym.make("fleet_env/RandomPaths-v0", max_cycles=30)
    check_env(env.unwrapped)
    env.close()


def test_vector_env_equals_parallel_envs_on_random_paths():
    """Sub-env b of the vector env is ParallelEnv(seed + b) through an autoreset: each gets
    a new random path, and its own."""
    config = dict(task="random_paths", max_cycles=8)
    vec = fleet_env.vector_env(num_envs=3, **config)
    pars = [fleet_env.parallel_env(**config) for _ in range(3)]
    obs, _ = vec.reset(seed=20)
    p_obs = [par.reset(seed=20 + b)[0] for b, par in enumerate(pars)]
    agents = pars[0].possible_agents
    rng = np.random.default_rng(0)
    for step in range(12):
        for b, par in enumerate(pars):
            np.testing.assert_array_equal(obs[b], np.concatenate([p_obs[b][a] for a in agents]))
            np.testing.assert_array_equal(vec.unwrapped.simulator.track_of(b).position,
                                          par.simulator.track_of(0).position)
        action = rng.uniform(-5, 5, size=(3, 6)).astype(np.float32)
        obs, reward, *_ = vec.step(action)
        for b, par in enumerate(pars):
            if not par.agents:
                p_obs[b], _ = par.reset()
            else:
                p_obs[b], rew, *_ = par.step({a: action[b, 2 * i:2 * i + 2]
                                             for i, a in enumerate(agents)})
                assert reward[b] == pytest.approx(sum(rew.values()), rel=1e-12, abs=0)
    first = pars[0].simulator.track_of(0).position
    assert np.abs(first - pars[1].simulator.track_of(0).position).max() > 0.1


# ---------------------------------------------------------------- the defaults stay
#: Digests of the default tracks and of the default C1-FF rollout (ParallelEnv, S2,
#: seed 0, whole episode), recorded before issue 14's change of the leader's code.
S1_TRACK = "a332e7c55c121abf005e34951d3346f50e86d61ae7f64d0836984c6c0b031dcd"
S2_TRACK = "f2aa2069c39b459327d9108569f3a4f95843b7d597e12d1c4a2593baab22170f"
#: (re-pinned at issue 13 for the dependency versions `make setup` installs now: the code
#: before issue 13, commit c0bd361, gives this same value with them)
C1_FF_ROLLOUT = "be58145ca4ad275965962304b5b752119a47a4519bb4225b227c2b54547fabf4"


def test_thesis_tracks_are_bit_for_bit():
    assert track_digest(build_leader_track(FleetConfig(scenario="thesis_s1"))) == S1_TRACK
    assert track_digest(build_leader_track(FleetConfig())) == S2_TRACK


def test_default_c1_ff_rollout_is_bit_for_bit():
    import baselines
    env = fleet_env.parallel_env()
    obs, _ = env.reset(seed=0)
    policy = baselines.make_policy("pf_fbl_ff", env)
    policy.reset(seed=0)
    h, steps = hashlib.sha256(), 0
    while env.agents:
        obs, rewards, *_ = env.step(policy.act(obs))
        for a in sorted(obs):
            h.update(obs[a].tobytes())
            h.update(np.float64(rewards[a]).tobytes())
        steps += 1
    assert steps == 3145 and h.hexdigest() == C1_FF_ROLLOUT


def test_path_spline_is_still_importable_from_scenarios():
    from fleet_env import scenarios
    assert scenarios.PathSpline is PathSpline


# ---------------------------------------------------------------- the compiled car
def test_held_steering_drives_the_exact_circle():
    """drive_held with constant V and alpha: the kinematic car's exact solution is a circle of
    radius L_w / tan(alpha) (SPEC §5.6); RK4 at 0.01 s stays within 1e-9 m of it."""
    from fleet_env import car
    wheelbase, alpha, speed, dt = 0.6, 0.3, 0.1, 0.01
    pose = np.array([1.0, 2.0, 0.4])
    odometry = None
    for _ in range(400):   # 400 env steps of 5 substeps: 20 s
        pose, odometry = car.drive_held(pose, alpha, np.full(11, speed), dt, wheelbase)
    rate = speed * math.tan(alpha) / wheelbase
    t, radius = 20.0, wheelbase / math.tan(alpha)
    exact = (1.0 + radius * (math.sin(0.4 + rate * t) - math.sin(0.4)),
             2.0 - radius * (math.cos(0.4 + rate * t) - math.cos(0.4)), 0.4 + rate * t)
    np.testing.assert_allclose(pose, exact, atol=1e-9)
    np.testing.assert_array_equal(odometry, [speed, alpha])


def test_steering_wraps_the_heading_error_as_math_remainder():
    from fleet_env import car
    rng = np.random.default_rng(0)
    for x in np.concatenate((rng.uniform(-20.0, 20.0, 2000), [math.pi, -math.pi, 3 * math.pi])):
        assert car._remainder(x) == math.remainder(x, 2 * math.pi) or abs(x) % math.pi == 0
    # on the path with the curvature feedforward only: atan(L_w kappa), then saturation
    assert car.steering(0.0, 0.0, 0.1, 0.0, 0.0, 0.1, 0.5, 0.6, 0.61) == math.atan(0.3)
    assert car.steering(0.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.6, 0.61) == -0.61
