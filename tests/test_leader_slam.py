"""The leader's EKF-SLAM in the loop (SPEC §5.6): what the followers see of the leader."""

import dataclasses

import numpy as np
import pytest
from scipy import stats

import fleet_env
from fleet_env.config import FleetConfig, SlamSettings
from fleet_env.leader_slam import (episode_estimate, landmark_world, leader_model, low_pass,
                                   pooled_estimate)
from fleet_env.slam import AssociationConfig, LaserConfig, OdometryNoise, run_simulated_slam
from fleet_env.scenarios import TrackSpec, build_leader_track, scenario_path, speed_profile

FAST = dict(scenario="thesis_s2", hold_time=5.0, tail_time=2.0, leader_speed=0.3)


def test_thesis_scenarios_default_to_ekf_slam_and_report_it():
    env = fleet_env.parallel_env(n_followers=3)
    assert env.config.localization == "ekf_slam"
    env.reset(seed=0)
    errors, nees, map_size = [], [], []
    while env.agents:
        _, _, _, _, infos = env.step({a: np.zeros(2) for a in env.agents})
        errors.append(infos["follower_0"]["leader_estimate_error"])
        nees.append(infos["follower_2"]["leader_nees"])
        map_size.append(infos["follower_1"]["map_size"])
    errors = np.array(errors)
    assert errors.max() > 1e-3             # the followers see an estimate, not the truth
    assert errors.max() < 0.5              # and a good one (SPEC §5.6 small leader)
    estimate = env.simulator.estimates[env.simulator.estimate_index[0]]
    assert estimate.map_size[-1] > 10 and len(estimate.true_landmarks) > 30
    assert np.isfinite(estimate.nees).all()
    # infos report the leader's NEES and map size every step, as the estimate has them
    np.testing.assert_allclose(nees, estimate.nees[1:])
    assert map_size == estimate.map_size[1:].astype(float).tolist()
    assert 0 < np.mean(nees) < 10 and map_size[-1] > 10


def test_truth_localization_sees_the_true_leader():
    env = fleet_env.parallel_env(n_followers=3, localization="truth", max_cycles=20)
    env.reset(seed=0)
    _, _, _, _, infos = env.step({a: np.zeros(2) for a in env.agents})
    assert infos["follower_0"]["leader_estimate_error"] == 0.0
    assert infos["follower_0"]["leader_nees"] == 0.0 and infos["follower_0"]["map_size"] == 0.0


def test_pooled_realisations_are_seeded_and_shared():
    cfg = FleetConfig(**FAST)
    first = fleet_env.parallel_env(config=cfg)
    second = fleet_env.parallel_env(config=cfg)
    first.reset(seed=11)
    second.reset(seed=11)
    a, b = first.simulator, second.simulator
    assert a.estimate_index[0] == b.estimate_index[0]
    np.testing.assert_array_equal(a.estimate_bank["position"][a.estimate_index[0]],
                                  b.estimate_bank["position"][b.estimate_index[0]])
    rows = set()
    for seed in range(12):
        first.reset(seed=seed)
        rows.add(int(a.estimate_index[0]))
    assert len(rows) > 3                    # episodes draw different realisations
    single = fleet_env.parallel_env(config=dataclasses.replace(
        cfg, slam=SlamSettings(pool_size=1)))
    single.reset(seed=5)
    assert single.simulator.estimate_index[0] == 0


def test_fresh_slam_per_episode_without_a_pool():
    cfg = dataclasses.replace(FleetConfig(**FAST), slam=SlamSettings(pool_size=None))
    env = fleet_env.parallel_env(config=cfg)
    env.reset(seed=1)
    one = env.simulator.estimate_bank["position"][0].copy()
    env.reset(seed=2)
    two = env.simulator.estimate_bank["position"][0].copy()
    env.reset(seed=1)
    again = env.simulator.estimate_bank["position"][0]
    np.testing.assert_array_equal(one, again)
    assert not np.array_equal(one, two)


def test_axle_centre_estimate_is_consistent():
    """NEES of the formation centre x_c_hat (2 dof, covariance G P G^T of the laser-to-axle
    offset) averaged over Monte-Carlo realisations: inside the chi^2 band while the leader
    explores its first stretch, then the EKF's known linearisation optimism (SPEC §5.5) lets
    it grow, but boundedly.

    In SLAM the initial pose error is never observed again, so it persists through a run and
    the average over few runs is dominated by those draws: use enough runs (48)."""
    cfg = FleetConfig(**FAST, slam=SlamSettings(association="known", pool_size=48))
    spec = TrackSpec.of(cfg)
    track = build_leader_track(cfg)
    runs = 48
    nees = []
    for k in range(runs):
        est = pooled_estimate(spec, cfg.slam, k)
        err = track.position - est.position
        cov = est.pose_covariance[:, :2, :2]
        nees.append(np.einsum("ti,tij,tj->t", err, np.linalg.inv(cov), err))
    average = np.mean(nees, axis=0)
    low, high = stats.chi2.ppf([0.025, 0.975], 2 * runs) / runs
    early = average[: int(0.4 * len(average))]
    assert np.mean((early > low) & (early < high)) > 0.9, early.mean()
    assert average.max() < 2 * 2.0                     # optimistic by less than 2x later


def test_leader_velocity_estimate_from_odometry():
    cfg = FleetConfig(**FAST)
    track = build_leader_track(cfg)
    est = episode_estimate(track, cfg.slam, cfg.control_dt, np.random.default_rng(0))
    error = np.linalg.norm(est.velocity - track.velocity, axis=1)
    # sigma_V = 0.02 m/s low-passed with tau = 0.5 s: ~0.005 m/s; the filter lags the ramp
    # (tau dV/dt = 0.03 m/s) and the abrupt stop at the end of the path
    cruise = (track.time > 12) & (track.time < track.moving_end - 0.5)
    assert np.sqrt(np.mean(error[cruise] ** 2)) < 0.01
    assert np.median(error) < 0.01
    moving = (track.time > 10) & (track.time < track.moving_end - 1)
    cos = np.sum(est.velocity[moving] * track.velocity[moving], axis=1) / (
        np.linalg.norm(est.velocity[moving], axis=1) * np.linalg.norm(track.velocity[moving], axis=1))
    assert cos.min() > 0.99


def test_slam_settings_hold_the_slam_packages_own_configs():
    """SlamSettings' sensor, odometry and gates are the SLAM's types with their defaults, and
    the env passes them through: its run equals run_simulated_slam called by hand."""
    assert SlamSettings().laser == LaserConfig() and SlamSettings().odometry == OdometryNoise()
    assert SlamSettings().gates == AssociationConfig()
    laser = LaserConfig(sigma_range=0.08, clutter_rate=0.5, detection_prob=0.9, half_fov=1.2)
    settings = SlamSettings(laser=laser, odometry=OdometryNoise(sigma_speed=0.03),
                            gates=AssociationConfig(accept_gate=8.0), laser_period=0.25)
    cfg = FleetConfig(**FAST, slam=settings)
    track = build_leader_track(cfg)
    dt = cfg.control_dt
    env_run = episode_estimate(track, settings, dt, np.random.default_rng(4))
    rng = np.random.default_rng(4)
    world = landmark_world(track, settings, rng)
    model = leader_model(track)
    by_hand = run_simulated_slam(
        model.laser_pose(np.column_stack((track.position, track.heading))), track.odometry, dt,
        world, laser, OdometryNoise(sigma_speed=0.03), rng, association="nearest",
        motion=model, scan_every=5, gates=AssociationConfig(accept_gate=8.0))
    np.testing.assert_array_equal(env_run.nees, by_hand.nees)
    np.testing.assert_array_equal(env_run.map_size, by_hand.n_landmarks)
    with pytest.raises(ValueError, match="slam.laser"):
        SlamSettings(laser=laser.limits)
    with pytest.raises(ValueError, match="sigma_range"):
        SlamSettings(laser=LaserConfig(sigma_range=-1.0))


def test_low_pass_is_first_order():
    t = np.arange(0, 5, 0.01)
    y, rate = low_pass(np.ones_like(t) * (t > 0), 0.01, 0.5)
    np.testing.assert_allclose(y[100], 1 - np.exp(-1.0 / 0.5), atol=1e-9)   # y(1 s)
    np.testing.assert_allclose(rate, (1.0 * (t > 0) - y) / 0.5)


def test_landmark_world_covers_the_path():
    cfg = FleetConfig(scenario="thesis_s2")
    track = build_leader_track(cfg)
    world = landmark_world(track, cfg.slam, np.random.default_rng(0))
    assert 35 <= len(world) <= 50                    # SPEC §5.6: about 40
    d = np.linalg.norm(world[:, None] - world[None], axis=-1) + np.eye(len(world)) * 9
    assert d.min() >= 1.0
    assert (world.min(0) <= track.position.min(0)).all()
    assert (world.max(0) >= track.position.max(0)).all()


def test_victoria_park_scenario_follows_the_scaled_real_path():
    cfg = FleetConfig(scenario="victoria_park", localization="truth")
    track = build_leader_track(cfg)
    path = scenario_path(TrackSpec.of(cfg))
    assert 20 < path.length < 60                      # 90 s of the run at scale 0.2
    s, _, _ = speed_profile(track.time, path.length, cfg.hold_time, cfg.ramp_time,
                            cfg.leader_speed)
    assert np.linalg.norm(track.position - path.position(s), axis=1).max() < 0.05
    env = fleet_env.parallel_env(n_followers=3, scenario="victoria_park", localization="truth",
                                 max_cycles=10)
    obs, _ = env.reset(seed=0)
    assert np.linalg.norm(obs["follower_0"][:2]) < 2.0   # starts near the leader
