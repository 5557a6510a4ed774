"""Process/observation models of the SLAM module against finite differences and identities (SPEC §5.1–5.3)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fleet_env.geometry import wrap_angle
from fleet_env.slam import CarLikeModel, LaserConfig, SensorLimits, UnicycleModel, WorldConfig, random_world
from fleet_env.slam.association import AssociationConfig
from fleet_env.slam.models import (
    inverse_observation_jacobians,
    inverse_observe,
    observation_jacobians,
    observe,
)

VP_LIKE = CarLikeModel(wheelbase=2.83, laser_forward=3.78, laser_left=0.5, encoder_offset=0.76)
MODELS = [UnicycleModel(), CarLikeModel(wheelbase=0.6, laser_forward=0.3, laser_left=0.1), VP_LIKE]
EPS = 1e-6


def numeric_jacobian(f, x: np.ndarray, wrap_rows: tuple[int, ...] = ()) -> np.ndarray:
    """Central differences of f at x; output rows in ``wrap_rows`` are angle differences."""
    cols = []
    for i in range(x.size):
        dx = np.zeros_like(x)
        dx[i] = EPS
        diff = f(x + dx) - f(x - dx)
        for r in wrap_rows:
            diff[r] = wrap_angle(diff[r])
        cols.append(diff / (2 * EPS))
    return np.stack(cols, axis=-1)


@pytest.mark.parametrize("model", MODELS, ids=["unicycle", "small_car", "vp_car"])
def test_motion_jacobians_match_finite_differences(model) -> None:
    rng = np.random.default_rng(1)
    for _ in range(5):
        x = np.array([rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-np.pi, np.pi)])
        u = np.array([rng.uniform(0.1, 5.0), rng.uniform(-0.5, 0.5)])
        dt = 0.05
        F_x, F_u = model.jacobians(x, u, dt)
        np.testing.assert_allclose(F_x, numeric_jacobian(lambda s: model.step(s, u, dt), x, (2,)), atol=1e-7)
        np.testing.assert_allclose(F_u, numeric_jacobian(lambda v: model.step(x, v, dt), u, (2,)), atol=1e-7)


def test_car_model_matches_spec_formula() -> None:
    """SPEC §5.1 (3.46) corrected, written out, with the encoder conversion V = V_e/(1 − (H/L) tan α)."""
    L, H, a, b = 2.83, 0.76, 3.78, 0.5
    x, y, phi, v_e, alpha, T = 1.0, -2.0, 0.7, 3.0, 0.3, 0.025
    V = v_e / (1 - math.tan(alpha) * H / L)
    s, c = math.sin(phi), math.cos(phi)
    expected = [
        x + T * (V * c - V / L * math.tan(alpha) * (a * s + b * c)),
        y + T * (V * s + V / L * math.tan(alpha) * (a * c - b * s)),
        phi + T * V / L * math.tan(alpha),
    ]
    np.testing.assert_allclose(VP_LIKE.step(np.array([x, y, phi]), np.array([v_e, alpha]), T), expected, rtol=1e-12)


def test_car_jacobian_with_zero_encoder_offset_is_spec_F_u() -> None:
    model = MODELS[1]
    L, a, b = 0.6, 0.3, 0.1
    phi, V, alpha, T = 0.4, 0.2, -0.3, 0.05
    s, c, t = math.sin(phi), math.cos(phi), math.tan(alpha)
    sec2 = 1 / math.cos(alpha) ** 2
    spec = T * np.array(
        [
            [c - t * (a * s + b * c) / L, -V * sec2 * (a * s + b * c) / L],
            [s + t * (a * c - b * s) / L, V * sec2 * (a * c - b * s) / L],
            [t / L, V * sec2 / L],
        ]
    )
    _, F_u = model.jacobians(np.array([0.0, 0.0, phi]), np.array([V, alpha]), T)
    np.testing.assert_allclose(F_u, spec, rtol=1e-12)


def test_models_are_vectorised_over_leading_dims() -> None:
    rng = np.random.default_rng(2)
    x = rng.normal(size=(4, 5, 3))
    u = np.abs(rng.normal(size=(4, 5, 2))) * 0.3
    F_x, F_u = VP_LIKE.jacobians(x, u, 0.1)
    assert F_x.shape == (4, 5, 3, 3) and F_u.shape == (4, 5, 3, 2)
    one_x, one_u = VP_LIKE.jacobians(x[2, 3], u[2, 3], 0.1)
    np.testing.assert_allclose(F_x[2, 3], one_x)
    np.testing.assert_allclose(F_u[2, 3], one_u)


def test_laser_and_axle_poses_are_inverse() -> None:
    model = MODELS[1]
    axle = np.array([1.0, 2.0, 0.5])
    laser = model.laser_pose(axle)
    assert np.hypot(*(laser[:2] - axle[:2])) == pytest.approx(math.hypot(0.3, 0.1))
    np.testing.assert_allclose(model.axle_pose(laser), axle)


@pytest.mark.parametrize("beta0", [0.0, math.pi / 2])
def test_observation_and_initialisation_jacobians(beta0: float) -> None:
    rng = np.random.default_rng(3)
    for _ in range(5):
        x = np.array([rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-np.pi, np.pi)])
        m = x[:2] + rng.uniform(0.5, 5.0) * np.array([math.cos(a := rng.uniform(-np.pi, np.pi)), math.sin(a)])
        H_v, H_m = observation_jacobians(x, m)
        np.testing.assert_allclose(H_v, numeric_jacobian(lambda s: observe(s, m, beta0), x, (1,)), atol=1e-7)
        np.testing.assert_allclose(H_m, numeric_jacobian(lambda p: observe(x, p, beta0), m, (1,)), atol=1e-7)
        z = observe(x, m, beta0)
        G_v, G_z = inverse_observation_jacobians(x, z, beta0)
        np.testing.assert_allclose(G_v, numeric_jacobian(lambda s: inverse_observe(s, z, beta0), x), atol=1e-7)
        np.testing.assert_allclose(G_z, numeric_jacobian(lambda q: inverse_observe(x, q, beta0), z), atol=1e-7)


def test_bearing_uses_atan2_quadrant() -> None:
    """SPEC [5.4]: a landmark at (−3, −1) seen from the origin has bearing −2.82 rad, not atan's 0.32."""
    z = observe(np.zeros(3), np.array([-3.0, -1.0]))
    assert z[1] == pytest.approx(math.atan2(-1, -3))


@settings(max_examples=200, deadline=None)
@given(
    st.floats(-1e3, 1e3), st.floats(-1e3, 1e3), st.floats(-50, 50), st.floats(0.01, 100), st.floats(-10, 10),
    st.sampled_from([0.0, math.pi / 2]),
)
def test_observe_inverts_initialisation(x: float, y: float, phi: float, rho: float, beta: float, beta0: float) -> None:
    """SPEC [5.5]: h(g(x, z)) = z with the bearing modulo 2π."""
    pose = np.array([x, y, phi])
    z = observe(pose, inverse_observe(pose, np.array([rho, beta]), beta0), beta0)
    assert z[0] == pytest.approx(rho, rel=1e-9, abs=1e-9)
    assert abs(wrap_angle(z[1] - beta)) < 1e-6


@pytest.mark.parametrize(
    ("factory", "field"),
    [
        (lambda: CarLikeModel(wheelbase=0.0), "wheelbase"),
        (lambda: CarLikeModel(wheelbase=1.0, encoder_offset=1.5), "encoder_offset"),
        (lambda: CarLikeModel(wheelbase=1.0, laser_forward=math.nan), "laser_forward"),
        (lambda: CarLikeModel(wheelbase=1.0, max_steer=2.0), "max_steer"),
        (lambda: SensorLimits(max_range=-1.0), "max_range"),
        (lambda: SensorLimits(half_fov=4.0), "half_fov"),
        (lambda: SensorLimits(min_range=5.0, max_range=4.0), "min_range"),
        (lambda: LaserConfig(sigma_range=-0.1), "sigma_range"),
        (lambda: LaserConfig(detection_prob=1.5), "detection_prob"),
        (lambda: LaserConfig(clutter_rate=1.0, max_range=math.inf), "max_range"),
        (lambda: AssociationConfig(accept_gate=20.0, new_gate=13.82), "new_gate"),
        (lambda: AssociationConfig(min_hits=-1), "min_hits"),
        (lambda: WorldConfig(n_landmarks=2.5), "n_landmarks"),
        (lambda: WorldConfig(x_range=(3.0, 1.0)), "x_range"),
    ],
)
def test_bad_config_raises_value_error_naming_field(factory, field: str) -> None:
    with pytest.raises(ValueError, match=field):
        factory()


def test_configs_are_frozen_and_keyword_only() -> None:
    cfg = LaserConfig()
    with pytest.raises(AttributeError):
        cfg.max_range = 3.0  # type: ignore[misc]
    with pytest.raises(TypeError):
        LaserConfig(4.0)  # type: ignore[misc]


def test_steering_outside_domain_is_rejected() -> None:
    with pytest.raises(ValueError, match="steering"):
        VP_LIKE.check_input(np.array([[1.0, 1.3]]))
    with pytest.raises(ValueError, match="finite"):
        UnicycleModel().check_input(np.array([[math.nan, 0.0]]))


def test_random_world_spacing_bounds_and_seed() -> None:
    cfg = WorldConfig()
    w = random_world(cfg, np.random.default_rng(7))
    assert w.shape == (40, 2)
    assert np.all((w[:, 0] >= -1) & (w[:, 0] <= 13) & (w[:, 1] >= -3) & (w[:, 1] <= 5))
    d = np.hypot(*(w[:, None] - w[None]).transpose(2, 0, 1))
    assert d[np.triu_indices(40, 1)].min() >= 1.0
    np.testing.assert_array_equal(w, random_world(cfg, np.random.default_rng(7)))
    assert not np.array_equal(w, random_world(cfg, np.random.default_rng(8)))


def test_random_world_impossible_spacing_raises() -> None:
    with pytest.raises(ValueError, match="min_spacing"):
        random_world(WorldConfig(n_landmarks=40, min_spacing=5.0, max_draws=5000), np.random.default_rng(0))
