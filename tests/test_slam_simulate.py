"""Whole simulated episodes: consistency (SPEC §5.5), association quality, loop closure (SPEC §5.6).

Their speed is measured by ``python -m benchmarks.slam_episode``, not asserted here."""

from __future__ import annotations

import math

import numpy as np
import pytest

from benchmarks.slam_episode import wandering_episode
from fleet_env.slam import (
    SMALL_CAR,
    LaserConfig,
    OdometryNoise,
    WorldConfig,
    average_nees_band,
    random_world,
    run_simulated_slam,
    simulate_scans,
    simulate_trajectory,
    slam_metrics,
)
from fleet_env.slam.models import observe

DT = 0.05  # 20 Hz odometry, SPEC §5.6
N_RUNS = 20


@pytest.fixture(scope="module")
def episode() -> tuple[np.ndarray, np.ndarray]:
    """A 157 s episode like S2: 30 s hold, 5 s ramp to 0.1 m/s, then a weaving drive across the
    map (the one whose speed ``benchmarks.slam_episode`` measures)."""
    return wandering_episode()


def monte_carlo(episode, association: str, backend: str = "compiled") -> tuple[list, list]:
    poses, inputs = episode
    runs, worlds = [], []
    for seed in range(N_RUNS):
        rng = np.random.default_rng(seed)
        worlds.append(random_world(WorldConfig(), rng))
        runs.append(run_simulated_slam(poses, inputs, DT, worlds[-1], LaserConfig(), OdometryNoise(), rng,
                                       association=association, backend=backend))
    return runs, worlds


@pytest.mark.parametrize("backend", ["compiled", "numpy"])
@pytest.mark.parametrize("association", ["known", "nearest"])
def test_monte_carlo_consistency(episode, association: str, backend: str) -> None:
    """ANEES of 20 runs inside the χ² 95 % band [2.024, 4.165] for most steps; mean NIS ≈ 2 (SPEC §5.5, §7.4);
    on both filter backends (the compiled core and the numpy reference)."""
    runs, worlds = monte_carlo(episode, association, backend)
    m = slam_metrics(runs, episode[0], worlds)
    assert average_nees_band(N_RUNS) == pytest.approx((2.024, 4.165), abs=1e-3)
    # SPEC §7.4 prototype: 94 % (known) and 93 % (NN) of the steps inside the band
    assert m.anees_in_band >= 0.85, f"ANEES inside the band for only {m.anees_in_band:.1%} of the steps"
    assert np.isclose(m.anees_in_band, np.mean((m.anees >= 2.024) & (m.anees <= 4.165)), atol=1e-3)
    assert sum(r.nis.size for r in runs) > 10_000
    # χ²₂ mean is 2; the EKF's linearisation biases it by a few per cent, hence the ±10 % tolerance
    assert 1.8 <= m.mean_nis <= 2.2
    assert all(np.all(np.isfinite(r.poses)) and np.all(np.isfinite(r.nees)) for r in runs)
    final = [np.hypot(*(r.poses[-1, :2] - episode[0][-1, :2])) for r in runs]
    assert np.median(final) < 0.1, final  # the path ends at the edge of the map: errors of a few cm
    assert m.pose_rmse < 0.1 and m.map_rmse < 0.1
    if association == "nearest":
        assert m.n_wrong_associations == 0
    else:
        assert all(r.n_duplicate_landmarks == 0 for r in runs)


def test_nearest_neighbour_makes_wrong_associations_without_spacing(episode) -> None:
    """The wrong-association counter can fire: landmarks 5 cm apart are confused (SPEC §7.4, last row)."""
    poses, inputs = episode
    rng = np.random.default_rng(3)
    world = random_world(WorldConfig(min_spacing=0.0), rng)
    world = np.concatenate([world, world + [0.05, 0.0]])
    run = run_simulated_slam(poses, inputs, DT, world, LaserConfig(), OdometryNoise(), rng, association="nearest")
    assert run.n_wrong_associations > 0


def test_clutter_is_survived_by_nearest_neighbour(episode) -> None:
    poses, inputs = episode
    rng = np.random.default_rng(4)
    world = random_world(WorldConfig(), rng)
    laser = LaserConfig(clutter_rate=0.5, detection_prob=0.9)
    run = run_simulated_slam(poses, inputs, DT, world, laser, OdometryNoise(), rng, association="nearest")
    assert np.all(np.isfinite(run.poses))
    assert np.hypot(*(run.poses[-1, :2] - poses[-1, :2])) < 0.3
    assert run.n_wrong_associations < 0.05 * run.nis.size


def test_laser_model_limits_noise_and_ids() -> None:
    rng = np.random.default_rng(5)
    lm = np.array([[2.0, 0.0], [1.0, 3.0], [-1.0, 0.0], [10.0, 0.0]])  # ahead, left, behind, too far
    scans = simulate_scans(np.zeros((2000, 3)), lm, LaserConfig(), rng)
    ids = np.concatenate([s[1] for s in scans])
    z = np.concatenate([s[0] for s in scans])
    assert set(ids.tolist()) == {0, 1}
    assert np.std(z[ids == 0, 0]) == pytest.approx(0.05, rel=0.1)
    assert np.std(z[ids == 0, 1]) == pytest.approx(math.radians(1.0), rel=0.1)
    np.testing.assert_allclose(z[ids == 1].mean(axis=0), observe(np.zeros(3), lm[1]), atol=0.01)
    cluttered = simulate_scans(np.zeros((2000, 3)), lm, LaserConfig(clutter_rate=2.0, detection_prob=0.5), rng)
    n_false = np.mean([np.sum(s[1] == -1) for s in cluttered])
    assert n_false == pytest.approx(2.0, rel=0.1)
    assert np.mean([np.sum(s[1] == 0) for s in cluttered]) == pytest.approx(0.5, abs=0.05)


def test_loop_closure_shrinks_covariance_and_error() -> None:
    """Driving a circle through a landmark ring: re-seeing the first landmarks collapses the drift."""
    radius, speed = 4.0, 0.3
    alpha = math.atan(SMALL_CAR.wheelbase / radius)
    lap = 2 * math.pi * radius / speed
    T = int(1.25 * lap / DT)
    inputs = np.tile([speed, alpha], (T, 1))
    poses = simulate_trajectory(SMALL_CAR, np.array([0.0, -radius, 0.0]), inputs, DT)
    ang = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    world = np.column_stack([np.cos(ang), np.sin(ang)]) * (radius + 1.5)  # outside the circle, 1.6 m apart
    laser = LaserConfig(max_range=2.5)
    noise = OdometryNoise(sigma_speed=0.03, sigma_steer=math.radians(4.0))
    k_before, k_after = int(0.92 * lap / DT), int(1.05 * lap / DT)  # the first landmarks reappear at ~0.96 lap
    sd_before, sd_after, err_before, err_after = [], [], [], []
    for seed in range(5):
        rng = np.random.default_rng(seed)
        run = run_simulated_slam(poses, inputs, DT, world, laser, noise, rng, association="known")
        trace = np.trace(run.pose_covs[:, :2, :2], axis1=1, axis2=2)
        err = np.hypot(*(run.poses[:, :2] - poses[:, :2]).T)
        sd_before.append(math.sqrt(trace[k_before]))
        sd_after.append(math.sqrt(trace[k_after]))
        err_before.append(err[k_before - 100 : k_before].mean())
        err_after.append(err[k_after : k_after + 100].mean())
    assert max(sd_after) < 0.6 * min(sd_before), (sd_before, sd_after)
    assert np.mean(err_after) < 0.6 * np.mean(err_before), (err_before, err_after)


def test_run_validates_arguments(episode) -> None:
    poses, inputs = episode
    rng = np.random.default_rng(0)
    world = random_world(WorldConfig(), rng)
    with pytest.raises(ValueError, match="true_poses"):
        run_simulated_slam(poses[:-1], inputs, DT, world, LaserConfig(), OdometryNoise(), rng)
    with pytest.raises(ValueError, match="scan_every"):
        run_simulated_slam(poses, inputs, DT, world, LaserConfig(), OdometryNoise(), rng, scan_every=0)
    with pytest.raises(ValueError, match="initial_cov"):
        run_simulated_slam(poses, inputs, DT, world, LaserConfig(), OdometryNoise(), rng, initial_cov=np.zeros((3, 3)))
    with pytest.raises(ValueError, match="sigma_speed"):
        OdometryNoise(sigma_speed=-1.0)


def test_run_is_reproducible_per_seed(episode) -> None:
    poses, inputs = episode
    short = (poses[:801], inputs[:800])
    a, b = (
        run_simulated_slam(*short, DT, random_world(WorldConfig(), g), LaserConfig(), OdometryNoise(), g, association="nearest")
        for g in (np.random.default_rng(11), np.random.default_rng(11))
    )
    np.testing.assert_array_equal(a.poses, b.poses)
    assert a.n_landmarks.shape == (801,) and a.pose_covs.shape == (801, 3, 3)
