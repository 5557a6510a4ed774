"""The control math of ``fleet_env.control`` against the equations it implements (SPEC §2-§6)."""

import warnings

import numpy as np
import pytest
from scipy.special import expit

import fleet_env
from fleet_env.config import RobotParams, make_config
from fleet_env.control import (INPUT_SIZE, FormationGains, NeuralGains, ReferenceGains,
                               apply_filter, apply_filter_inverse,
                               apply_filter_inverse_derivative, apply_filter_transpose,
                               bandwidth_ratio, body_acceleration, check_bandwidth,
                               feedforward_velocity, filter_drift, filter_inverse,
                               filter_inverse_derivative, filter_matrix, formation_acceleration,
                               linearizing_torques, local_potential_gradient, network_input,
                               network_output, nominal_inertia, reference_acceleration,
                               reference_energy, sigmoid_derivative, tracking_reference,
                               tuning_rates, wheel_torques)
from fleet_env.dynamics import PlantParams, generalized_forces, sample_plant, state_derivative
from fleet_env.formation import formation_potential, potential_gradient
from fleet_env.tasks import ObservationLayout

D = RobotParams().offset


def random_states(rng, shape):
    state = np.empty(shape + (5,))
    state[..., :2] = rng.uniform(-3, 3, shape + (2,))
    state[..., 2] = rng.uniform(-np.pi, np.pi, shape)
    state[..., 3:] = rng.normal(0, 0.5, shape + (2,))
    return state


# ---------------------------------------------------------------- feedback linearisation
def test_fbl_gives_nu_dot_equal_u_on_the_nominal_plant(rng):
    config = make_config(n_followers=4)
    state = random_states(rng, (3, 4))
    u = rng.normal(0, 1, (3, 4, 2))
    tau = linearizing_torques(u, state[..., 3:], config.robot)
    forces = generalized_forces(tau, config.robot.wheel_radius, config.robot.half_axle)
    nominal = PlantParams.nominal(config, (3, 4))
    np.testing.assert_allclose(state_derivative(state, forces, 0.0, nominal)[..., 3:], u,
                               atol=1e-12)
    # the mismatched plant of SPEC §1.4 is not linearised by the nominal model
    unknown = sample_plant(make_config(n_followers=4, dynamics="unknown"), (3, 4), None)
    assert not np.allclose(state_derivative(state, forces, 0.0, unknown)[..., 3:], u, atol=1e-3)


def test_fbl_written_out_matches_spec_numbers(rng):
    nu, u = rng.normal(size=2), rng.normal(size=2)
    v, w = nu
    tau = linearizing_torques(u, nu, RobotParams())
    # SPEC §2: tau_1,2 = 0.25 u1 - 0.2 w^2 +- (0.57 u2 + 0.4 v w)
    expected = 0.25 * u[0] - 0.2 * w**2 + np.array([1, -1]) * (0.57 * u[1] + 0.4 * v * w)
    np.testing.assert_allclose(tau, expected, atol=1e-12)
    np.testing.assert_allclose(nominal_inertia(RobotParams()), [10.0, 11.4])


def test_wheel_torques_invert_b_bar(rng):
    tau = rng.normal(size=(5, 2))
    forces = generalized_forces(tau, 0.05, 0.5)
    np.testing.assert_allclose(wheel_torques(forces, 0.05, 0.5), tau, atol=1e-12)


# ---------------------------------------------------------------- transformation filter
def test_filter_inverse_and_vector_forms(rng):
    theta = rng.uniform(-np.pi, np.pi, (4, 3))
    a = rng.normal(size=(4, 3, 2))
    J, J_inv = filter_matrix(theta, D), filter_inverse(theta, D)
    np.testing.assert_allclose(J @ J_inv, np.broadcast_to(np.eye(2), J.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(J), D)
    mv = lambda M, x: np.einsum("...ij,...j->...i", M, x)  # noqa: E731
    np.testing.assert_allclose(apply_filter(theta, a, D), mv(J, a), atol=1e-12)
    np.testing.assert_allclose(apply_filter_inverse(theta, a, D), mv(J_inv, a), atol=1e-12)
    np.testing.assert_allclose(apply_filter_transpose(theta, a, D),
                               mv(np.swapaxes(J, -1, -2), a), atol=1e-12)
    np.testing.assert_allclose(apply_filter_inverse_derivative(theta, a, D),
                               mv(filter_inverse_derivative(theta, D), a), atol=1e-12)
    with pytest.raises(ValueError, match="d != 0"):
        filter_inverse(theta, 0.0)


def test_filter_inverse_derivative_is_the_theta_derivative(rng):
    theta, h = rng.uniform(-np.pi, np.pi, 6), 1e-6
    numeric = (filter_inverse(theta + h, D) - filter_inverse(theta - h, D)) / (2 * h)
    np.testing.assert_allclose(filter_inverse_derivative(theta, D), numeric, atol=1e-8)


def test_corrected_4_10_and_4_11_give_p_ddot_equal_u_bar(rng):
    """p_ddot = d/dt (J(theta) nu) = J nu_dot + Lambda S_dot nu, and (4.11) inverts it."""
    theta, nu, nu_dot = rng.uniform(-3, 3), rng.normal(size=2), rng.normal(size=2)
    h = 1e-6
    p_dot = lambda t: apply_filter(theta + nu[1] * t, nu + nu_dot * t, D)  # noqa: E731
    numeric = (p_dot(h) - p_dot(-h)) / (2 * h)
    np.testing.assert_allclose(apply_filter(theta, nu_dot, D) + filter_drift(theta, nu, D),
                               numeric, atol=1e-7)
    u_bar = rng.normal(size=2)
    u = body_acceleration(u_bar, theta, nu, D)
    np.testing.assert_allclose(apply_filter(theta, u, D) + filter_drift(theta, nu, D), u_bar,
                               atol=1e-12)


# ---------------------------------------------------------------- local potential gradient
def spread_points(rng, n, scale=1.5, min_distance=0.3):
    points = []
    while len(points) < n:
        c = rng.uniform(-scale, scale, 2)
        if all(np.linalg.norm(c - q) > min_distance for q in points):
            points.append(c)
    return np.array(points)


KW = dict(radius=0.9, side=1.5, center_gain=10.0, agent_gain=30.0)


def test_local_gradient_equals_global_gradient_with_every_neighbour(rng):
    for n in (2, 3, 6):
        p, x_c = spread_points(rng, n), rng.normal(0, 0.3, 2)
        offsets = p[None, :, :] - p[:, None, :]                      # [i, j] = p_j - p_i
        mask = ~np.eye(n, dtype=bool)
        local = local_potential_gradient(p - x_c, offsets, mask, **KW)
        np.testing.assert_allclose(local, potential_gradient(p, x_c, **KW), atol=1e-12)


def test_local_gradient_is_the_derivative_of_u(rng):
    p, x_c, h = spread_points(rng, 4), np.zeros(2), 1e-6
    offsets = p[None, :, :] - p[:, None, :]
    local = local_potential_gradient(p - x_c, offsets, ~np.eye(4, dtype=bool), **KW)
    for i in range(4):
        for k in range(2):
            step = np.zeros_like(p)
            step[i, k] = h
            numeric = (formation_potential(p + step, x_c, **KW)
                       - formation_potential(p - step, x_c, **KW)) / (2 * h)
            assert local[i, k] == pytest.approx(numeric, abs=1e-6)


@pytest.mark.parametrize("k", [2, 7])
def test_local_gradient_from_env_observations(rng, k):
    """Through the env's own observations: equal to the global gradient when every repelling
    neighbour fits in the k slots; different when more than k neighbours repel."""
    n = 8
    env = fleet_env.parallel_env(n_followers=n, scenario="static", n_neighbors=k,
                                 localization="truth")   # x_c_hat = x_c = 0
    p = 0.55 * spread_points(rng, n, scale=1.2, min_distance=0.5)
    obs, _ = env.reset(seed=0, options={"follower_poses": np.column_stack((p, np.zeros(n)))})
    layout = ObservationLayout(k)
    view = layout.unpack(np.stack([obs[a] for a in env.agents]))
    kw = dict(radius=env.config.circumradius, side=env.config.formation_side,
              center_gain=10.0, agent_gain=30.0)
    local = local_potential_gradient(view["relative_position"], view["neighbors"],
                                     view["neighbor_mask"], **kw)
    exact = potential_gradient(p, np.zeros(2), **kw)
    repelling = ((np.linalg.norm(p[:, None] - p[None], axis=-1) < 1.5).sum(axis=1) - 1).max()
    assert (repelling > k) == (k == 2)      # the cluster is tight enough for both branches
    if repelling <= k:
        np.testing.assert_allclose(local, exact, atol=1e-4)
    else:
        assert not np.allclose(local, exact, atol=1e-2)


# ---------------------------------------------------------------- formation laws (C1, C1-FF)
def fleet_state(rng, n):
    p = spread_points(rng, n)
    theta = rng.uniform(-np.pi, np.pi, n)
    nu = rng.normal(0, 0.3, (n, 2))
    return p, theta, nu


def test_law_4_79_dissipates_v_tilde_for_a_static_leader(rng):
    """SPEC check 4.1 on the implemented functions: V~_dot = -sum nu^T K_v nu."""
    inertia, damping = nominal_inertia(RobotParams()), np.array([10.0, 6.0])
    p, theta, nu = fleet_state(rng, 5)
    grad = potential_gradient(p, np.zeros(2), **KW)
    u = formation_acceleration(grad, theta, nu, inertia, damping, D)
    v_dot = np.sum(grad * apply_filter(theta, nu, D)) + np.sum(nu * inertia * u)
    assert v_dot == pytest.approx(-np.sum(nu * damping * nu), rel=1e-10)


def test_feedforward_law_dissipates_w_for_a_moving_leader(rng):
    """SPEC §4.3 / check 4.5 with nu_ff_dot checked against a finite difference."""
    inertia, damping, h = nominal_inertia(RobotParams()), np.array([10.0, 6.0]), 1e-6
    p, theta, nu = fleet_state(rng, 4)
    x_c, xc_dot, xc_ddot = rng.normal(size=2), rng.normal(0, 0.2, 2), rng.normal(0, 0.1, 2)
    grad = potential_gradient(p, x_c, **KW)
    nu_ff, nu_ff_dot = feedforward_velocity(theta, nu[:, 1], xc_dot, xc_ddot, D)
    plus = apply_filter_inverse(theta + h * nu[:, 1], xc_dot + h * xc_ddot, D)
    minus = apply_filter_inverse(theta - h * nu[:, 1], xc_dot - h * xc_ddot, D)
    np.testing.assert_allclose(nu_ff_dot, (plus - minus) / (2 * h), atol=1e-7)
    u = formation_acceleration(grad, theta, nu, inertia, damping, D, xc_dot, xc_ddot)
    e = nu - nu_ff
    # W_dot = sum grad U . (p_i_dot - x_c_dot) + sum e^T M (u - nu_ff_dot)  (translation inv.)
    w_dot = (np.sum(grad * (apply_filter(theta, nu, D) - xc_dot))
             + np.sum(e * inertia * (u - nu_ff_dot)))
    assert w_dot == pytest.approx(-np.sum(e * damping * e), rel=1e-9)
    # static leader: the feedforward law is exactly (4.79)
    zero = np.zeros(2)
    np.testing.assert_allclose(
        formation_acceleration(grad, theta, nu, inertia, damping, D, zero, zero),
        formation_acceleration(grad, theta, nu, inertia, damping, D), atol=1e-12)
    with pytest.raises(ValueError, match="both"):
        formation_acceleration(grad, theta, nu, inertia, damping, D, xc_dot, None)


# ---------------------------------------------------------------- reference model (§6.4)
def test_reference_model_energy_dissipates(rng):
    gains = ReferenceGains()
    delta, delta_dot = spread_points(rng, 4), rng.normal(0, 0.3, (4, 2))
    grad = potential_gradient(delta, np.zeros(2), **KW)
    acc = reference_acceleration(grad, delta_dot, rng.normal(size=2), rng.normal(size=2), gains)
    w_dot = np.sum(grad * delta_dot) + gains.mass * np.sum(delta_dot * acc)
    assert w_dot == pytest.approx(-gains.damping * np.sum(delta_dot**2), rel=1e-10)
    u = formation_potential(delta, np.zeros(2), **KW)
    assert reference_energy(u, delta_dot, gains.mass) == pytest.approx(
        u + 0.5 * gains.mass * np.sum(delta_dot**2))


def test_thesis_reference_model_damps_absolute_velocity(rng):
    gains = ReferenceGains(feedforward=False)
    grad, delta_dot = rng.normal(size=(3, 2)), rng.normal(size=(3, 2))
    xc_dot, xc_ddot = rng.normal(size=2), rng.normal(size=2)
    acc = reference_acceleration(grad, delta_dot, xc_dot, xc_ddot, gains)
    # thesis (3.49): p_d_ddot = -(grad U + K_v1 p_d_dot) / m
    np.testing.assert_allclose(acc + xc_ddot,
                               -(grad + gains.damping * (delta_dot + xc_dot)) / gains.mass)


# ---------------------------------------------------------------- NN law (§6.2-§6.3)
def test_nu_space_filtered_error(rng):
    """r_nu = J^-1 r (check 6.3b) and nu_r_dot is the time derivative of nu_r."""
    theta0, nu = rng.uniform(-3, 3), np.array([0.3, 0.4])
    v, w = nu
    lam = 2.0

    def robot_point(t):   # reference point of a robot with constant nu (exact arc)
        th = theta0 + w * t
        dc, ds = np.cos(th) - np.cos(theta0), np.sin(th) - np.sin(theta0)
        return np.array([v / w * ds + D * dc, -v / w * dc + D * ds])

    p_d = lambda t: np.array([0.5 * np.sin(t) + 0.2, 0.4 * np.cos(2 * t)])  # noqa: E731
    p_d_dot = lambda t: np.array([0.5 * np.cos(t), -0.8 * np.sin(2 * t)])  # noqa: E731
    p_d_ddot = lambda t: np.array([-0.5 * np.sin(t), -1.6 * np.cos(2 * t)])  # noqa: E731

    def reference(t):
        return tracking_reference(theta0 + w * t, nu, p_d(t) - robot_point(t), p_d_dot(t),
                                  p_d_ddot(t), lam, D)

    t, h = 0.3, 1e-5
    nu_r, nu_r_dot, r_nu = reference(t)
    e_dot = p_d_dot(t) - apply_filter(theta0 + w * t, nu, D)
    r = e_dot + lam * (p_d(t) - robot_point(t))
    np.testing.assert_allclose(apply_filter(theta0 + w * t, r_nu, D), r, atol=1e-12)
    np.testing.assert_allclose(nu_r_dot, (reference(t + h)[0] - reference(t - h)[0]) / (2 * h),
                               atol=1e-7)


def test_sigmoid_derivative():
    z, h = np.linspace(-6, 6, 25), 1e-6
    numeric = (expit(z + h) - expit(z - h)) / (2 * h)
    np.testing.assert_allclose(sigmoid_derivative(expit(z)), numeric, atol=1e-9)


def test_network_and_tuning_law_shapes_and_gradients(rng):
    b, n, h = 2, 3, 10
    W, V = rng.normal(0, 0.3, (b, n, h + 1, 2)), rng.uniform(-0.5, 0.5, (b, n, INPUT_SIZE, h))
    x = network_input(*rng.normal(size=(3, b, n, 2)))
    assert x.shape == (b, n, INPUT_SIZE) and np.all(x[..., 0] == 1.0)
    f_hat, z, sigma = network_output(W, V, x)
    assert f_hat.shape == (b, n, 2) and z.shape == sigma.shape == (b, n, h)
    r_nu = rng.normal(size=(b, n, 2))
    W_dot, V_dot = tuning_rates(W, V, x, z, sigma, r_nu, output_rate=1.0, hidden_rate=1.0,
                                e_modification=0.0)
    assert W_dot.shape == W.shape and V_dot.shape == V.shape
    # with kappa = 0, G x (sigma'^T W r)^T is the gradient of r . f_hat with respect to V,
    # and F sigma_bar r^T (minus the sigma' V^T x r^T correction) that with respect to W
    objective = lambda W_, V_: np.sum(r_nu * network_output(W_, V_, x)[0])  # noqa: E731
    eps = 1e-6
    for index in [(0, 0, 0, 3), (1, 2, 6, 9), (1, 1, 3, 0)]:
        step = np.zeros_like(V)
        step[index] = eps
        numeric = (objective(W, V + step) - objective(W, V - step)) / (2 * eps)
        assert V_dot[index] == pytest.approx(numeric, rel=1e-6, abs=1e-9)
    slope = sigma * (1 - sigma)
    correction = np.concatenate((np.zeros((b, n, 1)), slope * z), axis=-1)
    for index in [(0, 0, 0, 1), (1, 2, 4, 0)]:
        step = np.zeros_like(W)
        step[index] = eps
        numeric = (objective(W + step, V) - objective(W - step, V)) / (2 * eps)
        expected = numeric - correction[index[:3]] * r_nu[index[:2] + (index[3],)]
        assert W_dot[index] == pytest.approx(expected, rel=1e-6, abs=1e-9)


def test_e_modification_term(rng):
    W, V = rng.normal(size=(11, 2)), rng.normal(size=(7, 10))
    x = network_input(*rng.normal(size=(3, 2)))
    f_hat, z, sigma = network_output(W, V, x)
    r_nu = rng.normal(size=2)
    kw = dict(output_rate=20.0, hidden_rate=20.0)
    W0, V0 = tuning_rates(W, V, x, z, sigma, r_nu, e_modification=0.0, **kw)
    W1, V1 = tuning_rates(W, V, x, z, sigma, r_nu, e_modification=0.5, **kw)
    norm = np.linalg.norm(r_nu)
    np.testing.assert_allclose(W1 - W0, -0.5 * 20.0 * norm * W)
    np.testing.assert_allclose(V1 - V0, -0.5 * 20.0 * norm * V)
    Wz, Vz = tuning_rates(W, V, x, z, sigma, np.zeros(2), e_modification=0.5, **kw)
    assert not Wz.any() and not Vz.any()


@pytest.mark.parametrize("scale", [0.01, 50.0])
def test_capped_leakage_is_euler_below_the_cap_and_never_flips_the_weights(rng, scale):
    """An Euler step of h = 0.05 s: for a small ||r_nu|| (below 1 / (h F kappa) = 0.1) the
    capped rates are the plain ones bit for bit; for a large one the uncapped leakage step
    flips the weights' signs (and amplifies them), the capped one only shrinks them."""
    W, V = rng.normal(size=(11, 2)), rng.normal(size=(7, 10))
    x = network_input(*rng.normal(size=(3, 2)))
    f_hat, z, sigma = network_output(W, V, x)
    r_nu = scale * rng.normal(size=2)
    h, kw = 0.05, dict(output_rate=20.0, hidden_rate=20.0)
    plain = tuning_rates(W, V, x, z, sigma, r_nu, e_modification=0.5, **kw)
    capped = tuning_rates(W, V, x, z, sigma, r_nu, e_modification=0.5, step=h, **kw)
    driving = tuning_rates(W, V, x, z, sigma, r_nu, e_modification=0.0, **kw)
    if scale < 1.0:
        for a, b in zip(plain, capped):
            np.testing.assert_array_equal(a, b)
        return
    for weights, rate, leak_free in zip((W, V), capped, driving):
        after = weights + h * (rate - leak_free)          # the leakage part of the step
        # at the cap the step takes them to 0 (to the rounding of the rates' difference)
        assert np.all(after * weights >= -1e-12)
        assert np.all(np.abs(after) <= np.abs(weights) + 1e-12)
    flipped = W + h * (plain[0] - driving[0])
    assert np.any(flipped * W < 0.0)


# ---------------------------------------------------------------- gains and the bandwidth rule
def test_gain_validation_names_the_field():
    with pytest.raises(ValueError, match="FormationGains.damping"):
        FormationGains(damping=(10.0, -1.0))
    with pytest.raises(ValueError, match="NeuralGains.hidden_units"):
        NeuralGains(hidden_units=0)
    with pytest.raises(ValueError, match="NeuralGains.error_gain"):
        NeuralGains(error_gain=(40.0, float("nan")))
    with pytest.raises(ValueError, match="ReferenceGains.variant"):
        ReferenceGains(variant="sideways")
    with pytest.raises(ValueError, match="ReferenceGains.mass"):
        ReferenceGains(mass=0.0)


def test_bandwidth_rule():
    inertia = nominal_inertia(RobotParams())
    defaults = (ReferenceGains(), NeuralGains())
    # SPEC §6.4: min(2, 40/10, 20/11.4) / sqrt(10/10) = 1.75
    assert bandwidth_ratio(*defaults, inertia) == pytest.approx(20.0 / 11.4)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_bandwidth(*defaults, inertia)                      # default: silent
        check_bandwidth(ReferenceGains(center_gain=40.0),
                        NeuralGains(error_gain=(80.0, 80.0), error_slope=4.0), inertia)
    with pytest.raises(ValueError, match="center_gain"):
        check_bandwidth(ReferenceGains(center_gain=20.0, variant="closed"), NeuralGains(),
                        inertia)
    with pytest.warns(UserWarning, match="1.75"):  # closed: warn below 2
        check_bandwidth(ReferenceGains(variant="closed"), NeuralGains(), inertia)
    with pytest.warns(UserWarning, match="stays stable"):
        check_bandwidth(ReferenceGains(center_gain=20.0), NeuralGains(), inertia)
