"""Leader scenarios of SPEC §7.1 and the kinematic car that drives them."""

import numpy as np
import pytest

import fleet_env
from fleet_env.config import FleetConfig
from fleet_env.scenarios import (S1_WAYPOINTS, S2_WAYPOINTS, SCENARIO_SPECS, PathSpline,
                                 build_leader_track, speed_profile, start_poses)


@pytest.mark.parametrize("waypoints, smoothing, length, kappa", [
    (S1_WAYPOINTS, 0.0, 8.58, 0.38), (S2_WAYPOINTS, 0.1, 10.47, 0.87)])
def test_paths_match_spec(waypoints, smoothing, length, kappa):
    path = PathSpline(waypoints, smoothing)
    s = np.linspace(0, path.length, 4000)
    assert path.length == pytest.approx(length, abs=0.01)
    assert np.abs(path.curvature(s)).max() == pytest.approx(kappa, abs=0.01)


def test_s2_smoothing_stays_near_waypoints():
    path = PathSpline(S2_WAYPOINTS, 0.1)
    pts = path.position(np.linspace(0, path.length, 20000))
    gaps = np.min(np.linalg.norm(pts[None] - S2_WAYPOINTS[:, None], axis=-1), axis=1)
    assert gaps.max() < 0.14      # SPEC §7.1: max deviation 0.13 m


@pytest.mark.parametrize("scenario, t_end", [("thesis_s1", 118.3), ("thesis_s2", 137.2)])
def test_timing(scenario, t_end):
    track = build_leader_track(FleetConfig(scenario=scenario))
    assert track.moving_end == pytest.approx(t_end, abs=0.05)
    assert track.time[-1] == pytest.approx(t_end + 20.0, abs=0.06)
    hold = track.time <= 30.0
    assert np.all(track.speed[hold] == 0.0)
    assert track.speed.max() == pytest.approx(0.1)
    assert np.all(track.speed[track.time > t_end + 0.05] == 0.0)


def test_speed_profile_integrates_to_arc_length():
    t = np.linspace(0, 200, 200001)
    s, v, _ = speed_profile(t, 10.0, 30.0, 5.0, 0.1)
    np.testing.assert_allclose(np.concatenate(([0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t)))),
                               s, atol=1e-3)


def test_leader_track_is_consistent_kinematics():
    """The car follows the spline; velocity and acceleration are the derivatives of x_c."""
    cfg = FleetConfig(scenario="thesis_s2")
    track = build_leader_track(cfg)
    path = PathSpline(S2_WAYPOINTS, 0.1)
    s, _, _ = speed_profile(track.time, path.length, 30.0, 5.0, 0.1)
    assert np.linalg.norm(track.position - path.position(s), axis=1).max() < 2e-3
    dt = cfg.control_dt
    fd_vel = np.gradient(track.position, dt, axis=0)
    moving = (track.time > 36) & (track.time < track.moving_end - 1)
    np.testing.assert_allclose(fd_vel[moving], track.velocity[moving], atol=2e-4)
    fd_acc = np.gradient(track.velocity, dt, axis=0)
    np.testing.assert_allclose(fd_acc[moving], track.acceleration[moving], atol=2e-3)
    steer_limit = np.radians(35.0)
    assert np.abs(track.steering).max() < steer_limit


def test_static_scenario_parks_the_leader():
    track = build_leader_track(FleetConfig(scenario="static", static_duration=4.0))
    assert track.n_steps == 80
    assert np.all(track.position == 0.0) and np.all(track.velocity == 0.0)


def test_start_ring_of_spec():
    cfg = FleetConfig(scenario="thesis_s2", n_followers=4)
    poses = start_poses(cfg, None)
    np.testing.assert_allclose(np.linalg.norm(poses[:, :2] - [0.0, 1.0], axis=1), 0.5)
    angle = np.arctan2(poses[0, 1] - 1.0, poses[0, 0])
    assert angle == pytest.approx(0.3)
    jittered = start_poses(cfg, np.random.default_rng(0))
    assert np.abs(jittered[:, :2] - poses[:, :2]).max() <= 0.05
    assert np.abs(jittered[:, 2]).max() <= 0.2


def _start_gaps(cfg, poses):
    """(smallest follower-follower, smallest follower-leader) start distance [m]."""
    xy = poses[:, :2]
    gaps = np.linalg.norm(xy[:, None] - xy[None], axis=-1)
    np.fill_diagonal(gaps, np.inf)
    leader = build_leader_track(cfg).position[0]
    return gaps.min(), np.linalg.norm(xy - leader, axis=-1).min()


@pytest.mark.parametrize("scenario", sorted(SCENARIO_SPECS))
def test_no_follower_starts_in_collision(scenario):
    # n >= 6 used to start neighbours inside collision_distance (ring spacing <= 0.5 m), and
    # ~3% of the seeds put the S2 front follower within it of the leader even at n = 3
    for n in range(3, 13):
        cfg = FleetConfig(n_followers=n, scenario=scenario, localization="truth")
        nominal_pair, nominal_leader = _start_gaps(cfg, start_poses(cfg, None))
        assert nominal_pair >= cfg.collision_distance + cfg.start_jitter - 1e-12
        assert nominal_leader >= cfg.collision_distance - 1e-12
        for seed in range(200):
            pair, leader = _start_gaps(cfg, start_poses(cfg, np.random.default_rng(seed)))
            assert pair >= cfg.collision_distance and leader >= cfg.collision_distance, (n, seed)


def test_start_ring_grows_only_when_needed():
    radii = [FleetConfig(n_followers=n).start_ring_radius for n in (3, 4, 5, 6, 12)]
    assert radii[:3] == [0.5, 0.5, 0.5]
    np.testing.assert_allclose(radii[3:], [0.55, 0.55 / (2 * np.sin(np.pi / 12))])
    assert FleetConfig(n_followers=4, start_radius=2.0).start_ring_radius == 2.0


def test_clear_starts_are_unchanged():
    # the starts of n = 3..5 that were already clear of collisions keep their values (and
    # the generator's state): seed 0 of the default config, as before the collision rules
    cfg = FleetConfig(localization="truth")
    rng = np.random.default_rng(0)
    expected = [[0.5173582095463357, 1.151896635442183, 0.042654310306871945],
                [-0.3567436444035452, 1.3158475494515378, 0.09179862439359937],
                [-0.10223210219022486, 0.5071727919045463, 0.017449996586169136]]
    np.testing.assert_array_equal(start_poses(cfg, rng), expected)
    rng_before = np.random.default_rng(0)
    rng_before.uniform(size=9)
    assert rng.uniform() == rng_before.uniform()


@pytest.mark.parametrize("n", [3, 6, 9, 12])
def test_no_collision_counted_at_the_start(n):
    env = fleet_env.parallel_env(n_followers=n, localization="truth")
    distance = FleetConfig().collision_distance
    for seed in range(5):
        _, infos = env.reset(seed=seed)
        assert min(i["min_pair_distance"] for i in infos.values()) >= distance
        _, _, _, _, infos = env.step({a: np.zeros(2, dtype=np.float32) for a in env.agents})
        assert sum(i["collisions"] for i in infos.values()) == 0, seed
