"""Obstacle layouts along the leader's path and moving obstacles (fleet_env.world.layouts,
docs/obstacles.md "Layouts")."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fleet_env.world import ObstacleWorld
from fleet_env.world.layouts import (
    GATE_ARM,
    MOVER_ANGLE,
    MOVER_HALF_BEAT,
    PADDING,
    MoverPaths,
    current_discs,
    layout_capacity,
    max_obstacle_radius,
    mover_discs,
    mover_paths,
    mover_positions,
    static_obstacles,
)

HOLD = 15      # the leader stands still for the first HOLD samples (repeated points)


def arc_track(radius=12.0, sweep=math.pi, samples=600):
    """A half circle about the origin, counter-clockwise from (radius, 0), after a hold."""
    a = np.linspace(0.0, sweep, samples)
    track = radius * np.stack((np.cos(a), np.sin(a)), axis=1)
    return np.concatenate((np.repeat(track[:1], HOLD, axis=0), track))


def straight_track(length=30.0, samples=301):
    return np.stack((np.linspace(0.0, length, samples), np.zeros(samples)), axis=1)


def path_distance(points, track):
    """Distance from points to the densely sampled track's points."""
    return np.linalg.norm(points[:, None, :] - track[None], axis=-1).min(axis=1)


def real(discs):
    return discs[discs[:, 2] > 0.0]


def test_forest_keeps_clear_of_the_path_and_does_not_overlap():
    world = ObstacleWorld(obstacles="forest", forest_density=1.5, path_clearance=0.6)
    track = arc_track()
    discs = static_obstacles(world, track, np.random.default_rng(4))
    length = 12.0 * math.pi
    assert len(discs) == layout_capacity(world, length) == round(1.5 * length)
    trees = real(discs)
    assert len(trees) == len(discs)
    clearance = path_distance(trees[:, :2], track) - trees[:, 2]
    assert clearance.min() >= world.path_clearance - 1e-9
    offset = path_distance(trees[:, :2], track)
    assert offset.min() >= 0.5 - 1e-6 and offset.max() <= 2.5 + 0.05
    gaps = (np.linalg.norm(trees[:, None, :2] - trees[None, :, :2], axis=-1)
            - trees[:, None, 2] - trees[None, :, 2])
    np.fill_diagonal(gaps, np.inf)
    assert gaps.min() >= 0.0
    assert np.all((trees[:, 2] >= 0.1) & (trees[:, 2] <= 0.3))
    # both sides of the path (inside and outside the half circle)
    centre_distance = np.linalg.norm(trees[:, :2], axis=1)
    assert np.any(centre_distance < 12.0) and np.any(centre_distance > 12.0)


def test_forest_is_reproducible_from_the_seed():
    world = ObstacleWorld(obstacles="forest")
    track = arc_track()
    one = static_obstacles(world, track, np.random.default_rng(7))
    assert np.array_equal(one, static_obstacles(world, track, np.random.default_rng(7)))
    assert not np.array_equal(one, static_obstacles(world, track, np.random.default_rng(8)))


def test_a_band_inside_the_clearance_is_refused():
    with pytest.raises(ValueError, match="forest_band"):
        ObstacleWorld(obstacles="forest", forest_band=(0.3, 0.6), path_clearance=0.5,
                      forest_radius=(0.1, 0.2))
    ObstacleWorld(obstacles="forest", forest_band=(0.3, 0.7), path_clearance=0.5,
                  forest_radius=(0.1, 0.2))
    ObstacleWorld(obstacles="gate", forest_band=(0.3, 0.6), path_clearance=0.5)   # no forest


def test_a_forest_too_dense_for_its_band_is_padded():
    world = ObstacleWorld(obstacles="forest", forest_density=10.0, forest_band=(0.8, 0.9),
                          forest_radius=(0.25, 0.3))
    discs = static_obstacles(world, straight_track(5.0, 51), np.random.default_rng(0))
    assert len(discs) == 50
    pad = discs[:, 2] == 0.0
    assert 0 < np.count_nonzero(~pad) < 50
    assert np.all(discs[pad] == PADDING)


@pytest.mark.parametrize("track", [straight_track(), arc_track()], ids=["straight", "arc"])
def test_corridor_walls_are_corridor_width_apart_along_the_middle_third(track):
    world = ObstacleWorld(obstacles="corridor", corridor_width=1.6, wall_radius=0.15)
    discs = static_obstacles(world, track, np.random.default_rng(0))
    step = np.linalg.norm(np.diff(track, axis=0), axis=1)
    length = step.sum()
    assert len(discs) == layout_capacity(world, length)
    walls = real(discs)
    assert len(walls) == len(discs) and np.all(walls[:, 2] == 0.15)
    # each disc's inner surface sits corridor_width / 2 from the path (dense track)
    inner = path_distance(walls[:, :2], track) - 0.15
    np.testing.assert_allclose(inner, 0.8, atol=0.01)
    left, right = np.split(walls, 2)
    gap = (np.linalg.norm(left[:, None, :2] - right[None, :, :2], axis=-1) - 0.3).min()
    assert gap == pytest.approx(1.6, abs=0.15 * (2 - math.sqrt(3)) + 0.01)
    # the walls are closed: neighbouring discs overlap
    for wall in (left, right):
        spacing = np.linalg.norm(np.diff(wall[:, :2], axis=0), axis=1)
        assert spacing.max() < 2 * 0.15
    # along the middle third of the arc length
    arc = np.concatenate(([0.0], np.cumsum(step)))
    nearest = np.linalg.norm(walls[:, None, :2] - track[None], axis=-1).argmin(axis=1)
    along = arc[nearest]
    assert along.min() == pytest.approx(length / 3, abs=0.1)
    assert along.max() == pytest.approx(2 * length / 3, abs=0.1)


def test_gate_gap_is_gate_width_centred_on_the_path():
    world = ObstacleWorld(obstacles="gate", gate_width=1.2, wall_radius=0.15)
    track = arc_track()
    discs = static_obstacles(world, track, np.random.default_rng(0))
    assert len(discs) == layout_capacity(world, 12.0 * math.pi)
    wall = real(discs)
    assert len(wall) == len(discs)
    middle = 12.0 * np.array([0.0, 1.0])       # the half circle's middle, tangent -x
    side = np.sign(wall[:, 1] - middle[1])
    one, other = wall[side > 0], wall[side < 0]
    a = one[np.argmin(np.linalg.norm(one[:, :2] - middle, axis=1))]
    b = other[np.argmin(np.linalg.norm(other[:, :2] - middle, axis=1))]
    assert np.linalg.norm(a[:2] - b[:2]) - a[2] - b[2] == pytest.approx(1.2, abs=1e-6)
    np.testing.assert_allclose((a[:2] + b[:2]) / 2, middle, atol=1e-3)
    # straight across the path: every centre on the normal line x = 0 there
    np.testing.assert_allclose(wall[:, 0], 0.0, atol=1e-3)
    reach = np.abs(wall[:, 1] - middle[1]).max() + 0.15
    assert GATE_ARM <= reach <= GATE_ARM + 0.3
    spacing = np.diff(np.sort(one[:, 1]))
    assert spacing.max() < 0.3


def test_array_capacity_is_its_length_and_none_is_empty():
    rows = ((1.0, 2.0, 0.5), (3.0, -1.0, 0.2), (0.0, 5.0, 1.0))
    world = ObstacleWorld(obstacles=rows)
    assert layout_capacity(world, 123.0) == 3
    np.testing.assert_array_equal(static_obstacles(world, arc_track(), None), rows)
    assert max_obstacle_radius(world) == 1.0
    none = ObstacleWorld()
    assert layout_capacity(none, 50.0) == 0
    assert static_obstacles(none, arc_track(), None).shape == (0, 3)


def _movers(count=5, seed=3, speed=0.4):
    world = ObstacleWorld(moving_obstacles=count, mover_speed=speed, mover_radius=0.2)
    track = arc_track()
    times = 0.05 * np.arange(len(track))
    return world, track, times, mover_paths(world, track, times, np.random.default_rng(seed))


def test_movers_cross_the_path_within_thirty_degrees_of_its_normal():
    _, track, _, paths = _movers()
    assert paths.count == 5
    np.testing.assert_allclose(np.linalg.norm(paths.centre, axis=1), 12.0, atol=1e-3)
    normal = paths.centre / np.linalg.norm(paths.centre, axis=1, keepdims=True)   # radial
    angle = np.arccos(np.clip(np.abs(np.sum(normal * paths.direction, axis=1)), 0, 1))
    assert np.all(angle <= MOVER_ANGLE + 1e-9)
    assert np.all(paths.half_length == MOVER_HALF_BEAT) and np.all(paths.radius == 0.2)


def test_movers_follow_the_triangle_wave():
    _, _, _, paths = _movers(speed=0.4)
    h, v = MOVER_HALF_BEAT, 0.4
    t = np.linspace(0.0, 60.0, 6001)
    q = np.einsum("tkc,kc->tk", mover_positions(paths, t) - paths.centre, paths.direction)
    assert np.all(np.abs(q) <= h + 1e-9)
    off_beat = np.linalg.norm(mover_positions(paths, t) - paths.centre
                              - q[..., None] * paths.direction, axis=-1)
    assert off_beat.max() < 1e-9
    speed = np.abs(np.diff(q, axis=0)) / np.diff(t)[:, None]
    turning = np.abs(np.abs(q[1:]) - h) < 2 * v * 0.01
    np.testing.assert_allclose(speed[~turning], v, rtol=1e-9)
    period = 4 * h / v
    np.testing.assert_allclose(mover_positions(paths, t + period), mover_positions(paths, t),
                               atol=1e-9)
    # at t = 0 a mover has travelled `phase` from its +h end
    q0 = np.abs(np.mod(paths.phase, 4 * h) - 2 * h) - h
    np.testing.assert_allclose(q[0], q0, atol=1e-12)


def test_movers_are_at_the_end_of_their_beat_when_the_leader_passes():
    _, track, times, paths = _movers(count=8, seed=5)
    # when the leader is nearest the crossing point (first passage; the track is one arc)
    passing = np.array([times[np.argmin(np.linalg.norm(track - c, axis=1))]
                        for c in paths.centre])
    k = np.arange(paths.count)
    at_pass = mover_positions(paths, passing)[k, k]      # mover k at its own time
    q = np.einsum("kc,kc->k", at_pass - paths.centre, paths.direction)
    # the nearest sample is within half a sample (0.025 s) of the passage
    np.testing.assert_allclose(np.abs(q), MOVER_HALF_BEAT, atol=0.4 * 0.025 + 1e-9)
    assert np.all(passing >= HOLD * 0.05)        # the hold's repeated points are skipped


def test_mover_discs_batched_per_env_and_appended_to_the_static_rows():
    _, _, _, one = _movers(count=2, seed=1)
    _, _, _, two = _movers(count=2, seed=2)
    stacked = MoverPaths.stack([one, two])
    t = np.array([3.0, 7.5])
    discs = mover_discs(stacked, t)
    assert discs.shape == (2, 2, 3)
    np.testing.assert_allclose(discs[1, :, :2], mover_positions(two, 7.5))
    np.testing.assert_allclose(discs[..., 2], 0.2)
    static = np.array([[[1.0, 1.0, 0.5]], [[2.0, 2.0, 0.3]]])
    world = current_discs(static, stacked, t)
    assert world.shape == (2, 3, 3) and np.array_equal(world[:, 0], static[:, 0])
    np.testing.assert_array_equal(current_discs(static, None, t), static)


def test_layouts_pad_to_the_rows_of_a_vector_env():
    world = ObstacleWorld(obstacles="corridor")
    track = straight_track(30.0)
    natural = static_obstacles(world, track, None)
    padded = static_obstacles(world, track, None, rows=len(natural) + 5)
    assert np.array_equal(padded[:len(natural)], natural)
    assert np.all(padded[len(natural):] == PADDING)
    # the count follows the planned length given, not the sampled track's
    assert len(static_obstacles(world, track, None, path_length=45.0)) == layout_capacity(
        world, 45.0) > len(natural)
    with pytest.raises(ValueError, match="rows"):
        static_obstacles(world, track, None, rows=len(natural) - 1)
