"""Disc geometry of the obstacle world (fleet_env.world.geometry, docs/obstacles.md): lidar
ranges against hand-built ray-circle cases, the nearest-surface sensor, the observation's
sensor block, and the compiled sensor (fleet_env.world.kernel_sensor) against numpy."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fleet_env.config import make_config
from fleet_env.tasks import build_observations, observation_layout, pair_geometry
from fleet_env.world.geometry import (
    beam_angles,
    lidar_ranges,
    nearest_obstacle_points,
    surface_distances,
)
from fleet_env.world.layouts import PADDING

FAR = np.array([PADDING])


def scan(origin, heading, discs, beams=8, max_range=5.0, **kw):
    return lidar_ranges(np.array([origin], float), np.array([heading], float), beams,
                        np.asarray(discs, float), max_range, **kw)[0]


def test_disc_ahead_is_seen_on_beam_zero_at_d_minus_r():
    ranges = scan((0.0, 0.0), 0.0, [(2.0, 0.0, 0.5)])
    assert ranges[0] == pytest.approx(1.5)
    assert np.all(ranges[1:] == 5.0)


def test_disc_behind_is_seen_on_the_beam_at_pi():
    ranges = scan((1.0, 1.0), 0.0, [(-2.0, 1.0, 0.5)])
    assert beam_angles(8)[4] == pytest.approx(math.pi)
    assert ranges[4] == pytest.approx(2.5)
    assert np.count_nonzero(ranges < 5.0) == 1


def test_beams_are_in_the_body_frame():
    # heading pi/2: the disc at +x is at body angle -pi/2, i.e. beam 6 of 8
    ranges = scan((0.0, 0.0), math.pi / 2, [(2.0, 0.0, 0.5)])
    assert ranges[6] == pytest.approx(1.5)
    assert np.count_nonzero(ranges < 5.0) == 1


def test_off_axis_hit_matches_the_analytic_intersection():
    # beam 1 of 8 (45 deg) meets the disc centred at (2, 1.5), r = 0.6
    c, r = np.array([2.0, 1.5]), 0.6
    u = np.array([math.cos(math.pi / 4), math.sin(math.pi / 4)])
    b = -c @ u
    expected = -b - math.sqrt(b * b - (c @ c - r * r))
    assert scan((0.0, 0.0), 0.0, [(*c, r)])[1] == pytest.approx(expected, rel=1e-12)


def test_nearest_hit_wins_and_max_range_caps():
    ranges = scan((0.0, 0.0), 0.0, [(4.0, 0.0, 0.5), (2.0, 0.0, 0.5), (9.0, 0.0, 0.5)])
    assert ranges[0] == pytest.approx(1.5)
    assert scan((0.0, 0.0), 0.0, [(9.0, 0.0, 0.5)])[0] == 5.0


def test_origin_inside_a_disc_gives_zero():
    assert np.all(scan((0.1, 0.0), 0.3, [(0.0, 0.0, 0.5)]) == 0.0)


def test_padding_is_never_seen():
    # a padding row on the line of beam 0 and one exactly at the origin's distance
    discs = np.array([(1e6, 0.0, 0.0), (0.0, 0.0, 0.0), PADDING])
    assert np.all(scan((0.0, 0.0), 0.0, discs, max_range=2e6) == 2e6)


def test_robots_see_each_other_but_not_themselves():
    origins = np.array([[[0.0, 0.0], [2.0, 0.0]]])
    ranges = lidar_ranges(origins, np.zeros((1, 2)), 8, FAR[None], 5.0, robots=True,
                          robot_radius=0.3)[0]
    assert ranges[0, 0] == pytest.approx(1.7)
    assert ranges[1, 4] == pytest.approx(1.7)
    assert np.count_nonzero(ranges < 5.0) == 2      # a robot's own body disc would give 0s
    blind = lidar_ranges(origins, np.zeros((1, 2)), 8, FAR[None], 5.0, robots=False)[0]
    assert np.all(blind == 5.0)
    hidden = lidar_ranges(origins, np.zeros((1, 2)), 8, FAR[None], 5.0, robots=True,
                          robot_radius=0.3, visible=np.array([[[False, False], [True, False]]]))
    assert np.all(hidden[0, 0] == 5.0) and hidden[0, 1, 4] == pytest.approx(1.7)


def test_surface_distances():
    d = surface_distances(np.array([[0.0, 0.0], [3.0, 4.0]]),
                          np.array([[3.0, 4.0, 1.0], [0.0, 0.0, 0.5]]))
    np.testing.assert_allclose(d, [[4.0, -0.5], [-1.0, 4.5]])


def test_nearest_offsets_masks_and_order():
    discs = np.array([(3.0, 0.0, 1.0), (0.0, -1.5, 0.5), PADDING, (0.0, 10.0, 0.5)])
    offsets, mask = nearest_obstacle_points(np.array([[0.0, 0.0]]), discs, 4, 3.0)
    # both real discs at surface distance 1 and 2 ... the one below first (1.0), then +x (2.0)
    np.testing.assert_allclose(offsets[0, 0], [0.0, -1.0])
    np.testing.assert_allclose(offsets[0, 1], [2.0, 0.0])
    assert mask[0].tolist() == [True, True, False, False]   # far disc beyond 3 m, padding
    assert np.all(offsets[0, 2:] == 0.0)


def test_nearest_ties_are_stable_and_short_lists_padded():
    discs = np.array([(1.0, 0.0, 0.5), (-1.0, 0.0, 0.5)])
    offsets, mask = nearest_obstacle_points(np.zeros((1, 2)), discs, 3, 3.0)
    np.testing.assert_allclose(offsets[0], [[0.5, 0.0], [-0.5, 0.0], [0.0, 0.0]])
    assert mask[0].tolist() == [True, True, False]


def test_nearest_inside_a_disc_points_to_its_surface():
    offsets, mask = nearest_obstacle_points(np.array([[0.2, 0.0]]), np.array([(0, 0, 0.5)]),
                                            1, 3.0)
    np.testing.assert_allclose(offsets[0, 0], [0.3, 0.0])
    assert mask[0, 0]


def _states(rng, envs, n):
    x = np.zeros((envs, n, 5))
    x[..., :2] = rng.uniform(-3.0, 3.0, (envs, n, 2))
    x[..., 2] = rng.uniform(-7.0, 7.0, (envs, n))
    return x


def _discs(rng, envs, m, pad=3):
    discs = np.concatenate([rng.uniform(-4.0, 4.0, (envs, m, 2)),
                            rng.uniform(0.1, 0.5, (envs, m, 1))], axis=-1)
    discs[:, m - pad:] = PADDING
    return discs


def _observe(config, x, discs):
    layout = observation_layout(config)
    zeros = np.zeros((x.shape[0], 2))
    return layout, build_observations(layout, x, pair_geometry(x[..., :2]), zeros, zeros,
                                      zeros, layout.bounds(), discs)


def test_without_a_sensor_the_observation_is_unchanged():
    rng = np.random.default_rng(0)
    x, discs = _states(rng, 3, 4), _discs(rng, 3, 6)
    plain, obs = _observe(make_config(n_followers=4), x, discs)
    _, none = _observe(make_config(n_followers=4, follower_sensor="none", obstacles="forest"),
                       x, None)
    assert plain.size == none.shape[-1] == 24 and np.array_equal(obs, none)
    lidar, seen = _observe(make_config(n_followers=4, follower_sensor="lidar"), x, discs)
    assert lidar.size == plain.size + 16 and lidar.lidar == slice(24, 40)
    assert np.array_equal(seen[..., :plain.size], obs)      # the old indices stay put


def test_lidar_block_in_the_observation():
    rng = np.random.default_rng(1)
    x, discs = _states(rng, 3, 4), _discs(rng, 3, 8)
    cfg = make_config(n_followers=4, follower_sensor="lidar", lidar_beams=12, lidar_range=2.5,
                      collision_distance=0.6)
    layout, obs = _observe(cfg, x, discs)
    ranges = lidar_ranges(x[..., :2], x[..., 2], 12, discs, 2.5, robot_radius=0.3)
    np.testing.assert_array_equal(obs[..., layout.lidar], (ranges / 2.5).astype(np.float32))
    low, high = layout.bounds()
    assert np.all(low[layout.lidar] == 0.0) and np.all(high[layout.lidar] == 1.0)
    assert ("lidar", layout.lidar) in layout.fields()
    assert layout.unpack(obs)["lidar"].shape == (3, 4, 12)


def test_nearest_block_in_the_observation():
    rng = np.random.default_rng(2)
    x, discs = _states(rng, 2, 3), _discs(rng, 2, 7)
    cfg = make_config(n_followers=3, follower_sensor="nearest", nearest_obstacles=3,
                      obstacles="forest", forest_radius=(0.1, 0.5))
    layout, obs = _observe(cfg, x, discs)
    offsets, mask = nearest_obstacle_points(x[..., :2], discs, 3, cfg.world.lidar_range)
    fields = layout.unpack(obs)
    np.testing.assert_allclose(fields["obstacles"], offsets, atol=1e-6)
    assert np.array_equal(fields["obstacle_mask"], mask)
    low, high = layout.bounds()
    assert np.all(high[layout.obstacles] == pytest.approx(cfg.world.lidar_range + 0.5))
    assert np.all(low[layout.obstacle_mask] == 0.0) and layout.size == 24 + 9


@pytest.mark.parametrize("beams", [16, 7])
def test_compiled_lidar_matches_numpy(beams):
    from fleet_env.world.kernel_sensor import lidar_batch
    rng = np.random.default_rng(beams)
    x, discs = _states(rng, 64, 4), _discs(rng, 64, 16)
    dist = pair_geometry(x[..., :2])[1]
    dist[5, :, 2] = dist[5, 2, :] = np.inf                      # robot 2 of env 5 absent
    ref = lidar_ranges(x[..., :2], x[..., 2], beams, discs, 3.0, True, 0.25,
                       visible=np.isfinite(dist))
    got = lidar_batch(discs, x, dist, beams, 3.0, True, 0.25)
    assert 0.1 < np.mean(ref < 3.0) < 0.9                       # the case has hits and misses
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12)


def test_compiled_sensor_blocks_match_build_observations():
    from fleet_env.world.kernel_sensor import nearest_batch, write_lidar
    rng = np.random.default_rng(9)
    x, discs = _states(rng, 16, 4), _discs(rng, 16, 10)
    dist = pair_geometry(x[..., :2])[1]
    for sensor in ("lidar", "nearest"):
        layout, obs = _observe(make_config(n_followers=4, follower_sensor=sensor), x, discs)
        low, high = layout.bounds()
        got = np.zeros_like(obs)
        start = layout.sensor_block.start
        if sensor == "lidar":
            ranges = np.empty(3 * layout.lidar_beams)   # write_lidar's scratch
            for b in range(16):
                for i in range(4):
                    write_lidar(got, b, i, start, discs, x, dist[b], layout.lidar_beams,
                                layout.lidar_range, layout.body_radius, ranges, low, high)
        else:
            nearest_batch(got, start, discs, x, layout.nearest_obstacles, layout.lidar_range,
                          low, high)
        np.testing.assert_allclose(got[..., layout.sensor_block], obs[..., layout.sensor_block],
                                   rtol=0, atol=1e-6)
