"""Body-frame observation features: rotation invariance and the inverse map."""

import numpy as np
import pytest

import fleet_env
from baselines.policies.features import FeatureMap, to_body_frame
from fleet_env.tasks import ObservationLayout


def _rotate_world(obs: np.ndarray, layout: ObservationLayout, angle: float) -> np.ndarray:
    """The same scene with the world rotated by ``angle``: every world-frame vector and the
    heading rotate, body velocities and the rest stay."""
    c, s = np.cos(angle), np.sin(angle)
    rot = np.array([[c, -s], [s, c]])
    out = obs.astype(np.float64).copy()
    parts = [layout.relative_position, layout.heading, layout.leader_velocity,
             layout.leader_acceleration]
    parts += [slice(layout.neighbors.start + 2 * k, layout.neighbors.start + 2 * k + 2)
              for k in range(layout.n_neighbors)]
    parts += [slice(start, start + 2)
              for start in range(layout.obstacles.start, layout.obstacles.stop, 2)]
    for part in parts:
        out[..., part] = obs[..., part] @ rot.T
    return out


def test_body_frame_is_invariant_to_world_rotations():
    env = fleet_env.parallel_env(n_followers=4, scenario="thesis_s2", localization="truth")
    obs, _ = env.reset(seed=3)
    for _ in range(30):   # moving robots: velocities and neighbours are not trivial
        obs, *_ = env.step({a: np.array([1.0, 0.5], dtype=np.float32) for a in env.agents})
    stacked = np.stack(list(obs.values()))
    layout = ObservationLayout(env.config.n_neighbors)
    body = to_body_frame(stacked, layout)
    for angle in (0.3, -2.0, np.pi):
        rotated = to_body_frame(_rotate_world(stacked, layout, angle), layout)
        keep = np.r_[0:2, 4:layout.size]          # all but the (world) heading itself
        np.testing.assert_allclose(rotated[:, keep], body[:, keep], atol=1e-5)


@pytest.mark.parametrize("sensor", ["nearest", "lidar"])
def test_body_frame_rotates_obstacle_offsets_and_keeps_the_lidar(sensor):
    layout = ObservationLayout(2, sensor=sensor, nearest_obstacles=3, lidar_beams=5)
    rng = np.random.default_rng(1)
    obs = rng.normal(size=(4, layout.size)).astype(np.float32)
    obs[:, layout.heading] /= np.linalg.norm(obs[:, layout.heading], axis=-1, keepdims=True)
    body = to_body_frame(obs, layout)
    keep = np.r_[0:2, 4:layout.size]
    for angle in (0.7, -2.5):
        rotated = to_body_frame(_rotate_world(obs, layout, angle), layout)
        np.testing.assert_allclose(rotated[:, keep], body[:, keep], atol=1e-5)
    np.testing.assert_array_equal(body[:, layout.lidar], obs[:, layout.lidar])
    np.testing.assert_array_equal(body[:, layout.obstacle_mask], obs[:, layout.obstacle_mask])


def test_body_frame_components_point_forward_and_left():
    layout = ObservationLayout(1)
    obs = np.zeros(layout.size, dtype=np.float32)
    obs[layout.heading] = (0.0, 1.0)                     # facing +y
    obs[layout.relative_position] = (0.0, 2.0)           # 2 m along +y: straight ahead
    obs[layout.leader_velocity] = (-1.0, 0.0)            # -x: to the robot's left
    body = to_body_frame(obs, layout)
    np.testing.assert_allclose(body[layout.relative_position], (2.0, 0.0), atol=1e-6)
    np.testing.assert_allclose(body[layout.leader_velocity], (0.0, 1.0), atol=1e-6)


def test_feature_map_takes_concatenated_fleet_observations_and_checks_sizes():
    layout = ObservationLayout(2)
    rng = np.random.default_rng(0)
    fleet = rng.normal(size=(5, 3, layout.size)).astype(np.float32)
    fleet[..., layout.heading] /= np.linalg.norm(fleet[..., layout.heading], axis=-1,
                                                 keepdims=True)
    features = FeatureMap("body", 2)
    np.testing.assert_allclose(features(fleet.reshape(5, -1)).reshape(fleet.shape),
                               to_body_frame(fleet, layout), atol=1e-6)
    np.testing.assert_array_equal(FeatureMap("world", 2)(fleet), fleet)
    with pytest.raises(ValueError, match="multiple"):
        features(fleet[..., :-1])
    with pytest.raises(ValueError, match="frame"):
        FeatureMap("polar", 2)
