"""Moving objects in the leader's EKF-SLAM world and the track-and-reject rule (issue 13 item 5).

The Monte Carlo runs the standard simulated episode of ``tests/test_slam_simulate.py`` (157 s
like S2, 40 landmarks in 14 m x 8 m) with nearest-neighbour association, with and without 5
movers at 0.3 m/s. The movers' returns are drawn after the static world's, so a seed's static
and mover runs share their odometry and landmark noise (a paired comparison).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import fleet_env
from benchmarks.slam_episode import DT, wandering_episode
from fleet_env.config import FleetConfig, SlamSettings
from fleet_env.leader_slam import episode_estimate, pooled_estimate
from fleet_env.scenarios import TrackSpec, build_leader_track
from fleet_env.slam import LaserConfig, OdometryNoise, WorldConfig, random_world, run_simulated_slam
from fleet_env.slam.movers import MovingObjects, random_movers
from fleet_env.slam.simulate import merge_scans
from fleet_env.slam.tentative import MoverRejection, TentativeTracks

SEEDS = range(6)
N_MOVERS = 5
SPEED = 0.3  # [m/s]
#: Documented bound (docs/slam_moving.md) on the fraction of movers the rule lets into the map.
MAPPED_FRACTION_BOUND = 0.1
FAST = dict(scenario="thesis_s2", hold_time=5.0, tail_time=2.0, leader_speed=0.3)


def _run(seed: int, n_movers: int, rule: MoverRejection | None, backend: str = "numpy"):
    poses, inputs = wandering_episode()
    rng = np.random.default_rng(seed)
    area = WorldConfig()
    world = random_world(area, rng)
    movers = random_movers(n_movers, np.array([area.x_range[0], area.y_range[0]]),
                           np.array([area.x_range[1], area.y_range[1]]), SPEED, rng.spawn(1)[0])
    run = run_simulated_slam(poses, inputs, DT, world, LaserConfig(), OdometryNoise(), rng,
                             association="nearest", backend=backend, movers=movers,
                             mover_rejection=rule)
    rms = float(np.sqrt(np.mean(np.sum((run.poses[:, :2] - poses[:, :2]) ** 2, axis=1))))
    return rms, run


@pytest.fixture(scope="module")
def monte_carlo() -> dict[str, list]:
    return {
        "static": [_run(s, 0, None) for s in SEEDS],
        "movers_rule": [_run(s, N_MOVERS, MoverRejection()) for s in SEEDS],
        "movers_plain": [_run(s, N_MOVERS, None) for s in SEEDS[:3]],
    }


def test_pose_error_with_movers_stays_within_1_5x_of_the_static_world(monte_carlo):
    static = np.mean([rms for rms, _ in monte_carlo["static"]])
    movers = np.mean([rms for rms, _ in monte_carlo["movers_rule"]])
    assert movers <= 1.5 * static, (movers, static)


def test_the_rule_maps_at_most_the_documented_fraction_of_movers(monte_carlo):
    runs = [run for _, run in monte_carlo["movers_rule"]]
    mapped = sum(run.n_mapped_movers for run in runs)
    assert mapped <= MAPPED_FRACTION_BOUND * N_MOVERS * len(runs), mapped
    assert all(run.n_rejected_tracks >= 1 for run in runs)  # it saw and rejected movers


def test_without_the_rule_nearest_neighbour_maps_the_movers(monte_carlo):
    runs = [run for _, run in monte_carlo["movers_plain"]]
    assert sum(run.n_mapped_movers for run in runs) >= 0.8 * N_MOVERS * len(runs)
    assert all(run.n_rejected_tracks == 0 for run in runs)
    static_maps = [run.landmarks.shape[0] for _, run in monte_carlo["static"][:3]]
    assert np.mean([run.landmarks.shape[0] for run in runs]) > 2 * np.mean(static_maps)


def test_a_static_world_has_no_mapped_movers(monte_carlo):
    assert all(run.n_mapped_movers == 0 for _, run in monte_carlo["static"])


def test_compiled_and_numpy_backends_agree_with_the_rule():
    rms_np, numpy_run = _run(3, N_MOVERS, MoverRejection(), backend="numpy")
    rms_c, compiled_run = _run(3, N_MOVERS, MoverRejection(), backend="compiled")
    np.testing.assert_allclose(compiled_run.poses, numpy_run.poses, atol=1e-9)
    assert compiled_run.n_mapped_movers == numpy_run.n_mapped_movers
    assert compiled_run.n_rejected_tracks == numpy_run.n_rejected_tracks
    assert compiled_run.landmark_truth.tolist() == numpy_run.landmark_truth.tolist()


def test_unseen_movers_leave_the_static_run_bit_for_bit():
    """Movers far outside the laser's reach: their draws come after the static world's, so
    the filter (rule off) sees exactly the static scans."""
    poses, inputs = wandering_episode(800)
    far = MovingObjects(start=np.array([[500.0, 500.0]]), velocity=np.array([[0.3, 0.0]]),
                        low=np.array([400.0, 400.0]), high=np.array([600.0, 600.0]))
    runs = []
    for movers in (None, far):
        rng = np.random.default_rng(4)
        world = random_world(WorldConfig(), rng)
        runs.append(run_simulated_slam(poses, inputs, DT, world, LaserConfig(), OdometryNoise(), rng,
                                       association="nearest", backend="numpy", movers=movers))
    np.testing.assert_array_equal(runs[0].poses, runs[1].poses)
    np.testing.assert_array_equal(runs[0].landmarks, runs[1].landmarks)


def test_merge_scans_keeps_each_scans_rows_in_order():
    first = (np.arange(10.0).reshape(5, 2), np.array([0, 1, 2, -1, 3]), np.array([0, 2, 2, 5]))
    second = (np.full((2, 2), 9.0), np.array([0, 1]), np.array([0, 1, 1, 2]))
    z, ids, offsets = merge_scans(first, second, 10)
    assert offsets.tolist() == [0, 3, 3, 7]
    assert ids.tolist() == [0, 1, 10, 2, -1, 3, 11]
    np.testing.assert_array_equal(z[[0, 1, 3, 4, 5]], first[0])


def test_movers_bounce_inside_their_box_at_their_speed():
    rng = np.random.default_rng(0)
    movers = random_movers(6, np.array([0.0, 0.0]), np.array([4.0, 2.0]), 0.4, rng)
    t = np.arange(0.0, 60.0, 0.05)
    p = movers.positions(t)
    assert p.shape == (t.size, 6, 2)
    assert (p >= 0.0).all() and (p[..., 0] <= 4.0).all() and (p[..., 1] <= 2.0).all()
    speed = np.linalg.norm(np.diff(p, axis=0), axis=-1) / 0.05
    assert np.median(speed) == pytest.approx(0.4, rel=1e-9)  # constant but at the bounces
    assert (speed <= 0.4 + 1e-9).all()
    np.testing.assert_allclose(p[0], movers.start)


def test_the_rule_promotes_a_still_feature_and_rejects_a_drifting_one():
    R = np.diag([0.05**2, np.radians(1.0) ** 2])
    rule = MoverRejection()
    rng = np.random.default_rng(1)
    tracks = TentativeTracks(rule)
    pose = np.zeros(3)
    promoted = []
    for scan in range(rule.confirm_sightings):
        still = np.array([2.0, 0.3])
        moving = np.array([2.0 + 0.06 * scan, -1.0])  # 0.3 m/s at 5 Hz
        points = np.array([still, moving])
        z = np.column_stack([np.linalg.norm(points, axis=1), np.arctan2(points[:, 1], points[:, 0])])
        z += rng.standard_normal(z.shape) * np.sqrt(np.diag(R))
        promoted.append(tracks.screen(z, pose, R).tolist())
    assert promoted[-1] == [True, False] and not any(any(p) for p in promoted[:-1])
    assert tracks.n_promoted == 1 and tracks.n_rejected == 1
    assert len(tracks.tracks) == 1 and tracks.tracks[0].moving  # still following the mover


def test_env_reports_the_estimate_error_and_the_mapped_movers():
    cfg = FleetConfig(**FAST, slam=SlamSettings(pool_size=1, moving_landmarks=N_MOVERS))
    env = fleet_env.parallel_env(config=cfg)
    env.reset(seed=0)
    _, _, _, _, infos = env.step({a: np.zeros(2) for a in env.agents})
    assert np.isfinite(infos["follower_0"]["leader_estimate_error"])
    spec = TrackSpec.of(cfg)
    with_movers = pooled_estimate(spec, cfg.slam, 0)
    static = pooled_estimate(spec, dataclasses.replace(cfg.slam, moving_landmarks=0), 0)
    assert isinstance(with_movers.mapped_movers, int) and static.mapped_movers == 0
    assert not np.array_equal(with_movers.position, static.position)  # the movers were seen
    plain = pooled_estimate(spec, dataclasses.replace(cfg.slam, mover_rejection=None), 0)
    assert plain.mapped_movers > with_movers.mapped_movers


def test_a_fresh_episode_and_the_navigated_leader_run_with_movers():
    cfg = FleetConfig(**FAST, slam=SlamSettings(pool_size=None, moving_landmarks=N_MOVERS))
    track = build_leader_track(cfg)
    est = episode_estimate(track, cfg.slam, cfg.control_dt, np.random.default_rng(2))
    assert est.position_error.max() < 0.5
    nav = fleet_env.parallel_env(config=dataclasses.replace(cfg, leader_navigation="estimate"))
    nav.reset(seed=3)
    _, _, _, _, infos = nav.step({a: np.zeros(2) for a in nav.agents})
    assert np.isfinite(infos["follower_0"]["leader_estimate_error"])


@pytest.mark.parametrize("kwargs, field", [
    (dict(moving_landmarks=-1), "slam.moving_landmarks"),
    (dict(moving_landmarks=2.5), "slam.moving_landmarks"),
    (dict(moving_landmarks=3, association="known"), "slam.moving_landmarks"),
    (dict(mover_speed=0.0), "slam.mover_speed"),
    (dict(mover_rejection="on"), "slam.mover_rejection"),
])
def test_slam_settings_validate_the_mover_fields(kwargs, field):
    with pytest.raises(ValueError, match=field):
        SlamSettings(**kwargs)


@pytest.mark.parametrize("kwargs, field", [
    (dict(confirm_sightings=1), "confirm_sightings"),
    (dict(follow_radius=-0.1), "follow_radius"),
    (dict(static_quantile=1.0), "static_quantile"),
    (dict(forget_scans=0), "forget_scans"),
])
def test_mover_rejection_validates_its_thresholds(kwargs, field):
    with pytest.raises(ValueError, match=field):
        MoverRejection(**kwargs)


def test_the_rule_needs_nearest_neighbour_association():
    from fleet_env.slam import EKFSLAM, UnicycleModel

    with pytest.raises(ValueError, match="mover_rejection"):
        EKFSLAM(motion=UnicycleModel(), x0=np.zeros(3), P0=np.zeros((3, 3)), Q=np.eye(2) * 1e-4,
                R=np.eye(2) * 1e-3, association="known", mover_rejection=MoverRejection())


