"""EKFSLAM against a deliberately naive dense EKF, plus bad-data and API contracts (SPEC §5.1–5.5)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fleet_env.slam import (
    EKFSLAM,
    SMALL_CAR,
    AssociationConfig,
    CarLikeModel,
    ObsStatus,
    SensorLimits,
    UnicycleModel,
)
from fleet_env.geometry import wrap_angle
from fleet_env.slam.models import inverse_observation_jacobians, inverse_observe, observation_jacobians, observe
from fleet_env.slam.prediction import predict_steps, preintegrate

Q = np.diag([0.02**2, math.radians(2.0) ** 2])
R = np.diag([0.05**2, math.radians(1.0) ** 2])


def make(association: str = "known", **kw) -> EKFSLAM:
    kw.setdefault("P0", np.diag([1e-4, 1e-4, 1e-5]))
    return EKFSLAM(motion=SMALL_CAR, x0=np.array([0.5, -0.2, 0.3]), Q=Q, R=R, association=association, **kw)


# ---------------------------------------------------------------- naive references (dense, loops)
def dense_predict(model, x, P, u, dt):
    F_x, F_u = model.jacobians(x[:3], u, dt)
    D = x.size
    F = np.eye(D)
    F[:3, :3] = F_x
    G = np.zeros((D, 2))
    G[:3] = F_u
    x = x.copy()
    x[:3] = model.step(x[:3], u, dt)
    return x, F @ P @ F.T + G @ Q @ G.T


def dense_update(x, P, z, slots):
    """Batch EKF update with full dense H and the textbook Joseph form."""
    D, k = x.size, len(slots)
    H = np.zeros((2 * k, D))
    nu = np.zeros(2 * k)
    for a, s in enumerate(slots):
        m = x[3 + 2 * s : 5 + 2 * s]
        H_v, H_m = observation_jacobians(x[:3], m)
        H[2 * a : 2 * a + 2, :3] = H_v
        H[2 * a : 2 * a + 2, 3 + 2 * s : 5 + 2 * s] = H_m
        d = z[a] - observe(x[:3], m)
        d[1] = wrap_angle(d[1])
        nu[2 * a : 2 * a + 2] = d
    Rb = np.kron(np.eye(k), R)
    S = H @ P @ H.T + Rb
    K = P @ H.T @ np.linalg.inv(S)
    I_KH = np.eye(D) - K @ H
    x = x + K @ nu
    x[2] = wrap_angle(x[2])
    return x, I_KH @ P @ I_KH.T + K @ Rb @ K.T


def dense_augment(x, P, z):
    for zi in z:
        G_v, G_z = inverse_observation_jacobians(x[:3], zi)
        D = x.size
        Pn = np.zeros((D + 2, D + 2))
        Pn[:D, :D] = P
        Pn[D:, :D] = G_v @ P[:3, :]
        Pn[:D, D:] = Pn[D:, :D].T
        Pn[D:, D:] = G_v @ P[:3, :3] @ G_v.T + G_z @ R @ G_z.T
        x, P = np.concatenate([x, inverse_observe(x[:3], zi)]), Pn
    return x, P


# ---------------------------------------------------------------- equivalence with the reference
def test_predict_update_augment_match_dense_reference() -> None:
    rng = np.random.default_rng(0)
    slam = make()
    x, P = slam.state, slam.covariance
    z0 = np.array([[2.0, 0.3], [3.0, -0.4], [1.5, 1.0], [2.5, -1.2]])
    slam.update(z0, np.arange(4))
    x, P = dense_augment(x, P, z0)
    np.testing.assert_allclose(slam.state, x, atol=1e-12)
    np.testing.assert_allclose(slam.covariance, P, atol=1e-12)
    for step in range(12):
        u = np.array([0.2 + 0.05 * rng.normal(), 0.3 * rng.normal()])
        slam.predict(u, 0.05)
        x, P = dense_predict(SMALL_CAR, x, P, u, 0.05)
        if step % 4 == 3:
            z_true = observe(x[:3], x[3:].reshape(-1, 2)[[0, 2, 3]])
            z = z_true + rng.normal(size=z_true.shape) * [0.05, 0.017]
            slam.update(z, np.array([0, 2, 3]))
            x, P = dense_update(x, P, z, [0, 2, 3])
    np.testing.assert_allclose(slam.state, x, atol=1e-10)
    np.testing.assert_allclose(slam.covariance, P, atol=1e-10)
    assert_symmetric_pd(slam.covariance, 1e-15)


def assert_symmetric_pd(C: np.ndarray, rtol: float) -> None:
    assert np.max(np.abs(C - C.T)) <= rtol * np.max(np.abs(C))
    assert np.linalg.eigvalsh(C).min() > 0


def test_covariance_stays_symmetric_over_many_updates() -> None:
    rng = np.random.default_rng(9)
    slam = make("known")
    lm = rng.uniform(-3, 3, (12, 2))
    x = slam.pose
    for k in range(200):
        slam.predict(np.array([0.2, 0.1]), 0.05)
        x = SMALL_CAR.step(x, np.array([0.2, 0.1]), 0.05)
        z = observe(x, lm) + rng.normal(size=(12, 2)) * [0.05, 0.017]
        slam.update(z, np.arange(12))
        C = slam.covariance
        if k > 0 and k % 16 == 0:  # the 1st scan only creates; P is re-symmetrised every 16 updates
            np.testing.assert_array_equal(C, C.T)
        assert_symmetric_pd(C, 1e-15)


def test_predict_many_equals_repeated_predict_and_preintegration() -> None:
    rng = np.random.default_rng(1)
    u = np.column_stack([rng.uniform(0, 0.3, 150), rng.uniform(-0.5, 0.5, 150)])
    a, b, c = make(), make(), make()
    for s in (a, b, c):
        s.update(np.array([[2.0, 0.3], [3.0, -0.4]]), np.arange(2))
    for k in range(150):
        a.predict(u[k], 0.05)
    poses, covs = b.predict_many(u, 0.05)
    inc = preintegrate(SMALL_CAR, u.reshape(3, 50, 2), np.full((3, 50), 0.05), Q)
    for blk in range(3):
        c.predict_increment(inc[blk])
    for other in (b, c):
        np.testing.assert_allclose(other.state, a.state, atol=1e-12)
        np.testing.assert_allclose(other.covariance, a.covariance, atol=1e-13)
    np.testing.assert_allclose(poses[-1], a.pose, atol=1e-12)
    np.testing.assert_allclose(covs[-1], a.pose_cov, atol=1e-13)


def test_closed_form_prediction_matches_loop_with_model_noise() -> None:
    """The cumulative-sum vehicle covariance equals iterating F P Fᵀ + F_u Q F_uᵀ + R₃ Q_f R₃ᵀ T (long block)."""
    rng = np.random.default_rng(2)
    model = CarLikeModel(wheelbase=2.83, laser_forward=3.78, laser_left=0.5, encoder_offset=0.76)
    n = 300
    u = np.column_stack([rng.uniform(0, 6, n), rng.uniform(-0.5, 0.5, n)])
    dt = rng.uniform(0, 0.03, n)
    Q_f = np.diag([0.01, 0.02, 0.001])
    x, P = np.array([100.0, -50.0, 2.9]), np.array([[0.1, 0, 0.01], [0, 0.2, 0], [0.01, 0, 0.01]])
    poses, covs, disp = predict_steps(model, x, P, u, dt, Q, Q_f)
    for k in range(n):
        F_x, F_u = model.jacobians(x, u[k], dt[k])
        c, s = math.cos(x[2]), math.sin(x[2])
        R3 = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        P = F_x @ P @ F_x.T + F_u @ Q @ F_u.T + R3 @ Q_f @ R3.T * dt[k]
        x = model.step(x, u[k], dt[k])
        np.testing.assert_allclose(covs[k], P, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(poses[k], x, atol=1e-9)
    np.testing.assert_allclose(disp, poses[-1, :2] - np.array([100.0, -50.0]), atol=1e-9)


def test_prediction_touches_only_vehicle_block_until_update() -> None:
    slam = make()
    slam.update(np.array([[2.0, 0.3], [3.0, -0.4]]), np.arange(2))
    P_mm = slam.covariance[3:, 3:]
    slam.predict_many(np.tile([0.2, 0.1], (40, 1)), 0.05)
    np.testing.assert_array_equal(slam.covariance[3:, 3:], P_mm)


def test_landmark_storage_grows_geometrically() -> None:
    slam = make(capacity=1)
    caps = set()
    for i in range(100):
        slam.update(np.array([[1.0 + 0.03 * i, 0.01 * i - 0.5]]), np.array([i]))
        caps.add(slam._x.size)
    assert slam.n_landmarks == 100
    assert len(caps) <= 8  # doubling: 5, 7, 11, 19, 35, 67, 131, 259 entries at most
    np.testing.assert_array_equal(slam.landmark_ids, np.arange(100))


# ---------------------------------------------------------------- association and map management
def test_nearest_neighbour_reassociates_and_creates() -> None:
    slam = make("nearest", gates=AssociationConfig(probation_scans=0))
    z = np.array([[2.0, 0.3], [3.0, -0.4]])
    info = slam.update(z)
    assert info.n_new == 2 and slam.n_landmarks == 2
    info = slam.update(z + [[0.01, 0.002], [-0.01, 0.0]])
    assert info.n_associated == 2 and info.n_new == 0
    np.testing.assert_array_equal(info.landmark_id, [0, 1])
    info = slam.update(np.array([[3.5, 1.2]]))
    assert info.n_new == 1 and slam.n_landmarks == 3
    assert info.nis.size == 0 and slam.last_update is info


def test_one_to_one_assignment_within_a_scan() -> None:
    slam = make("nearest", gates=AssociationConfig(probation_scans=0))
    slam.update(np.array([[2.0, 0.3]]))
    info = slam.update(np.array([[2.005, 0.301], [2.0, 0.3]]))
    # both gate with the one landmark; the closer (second) takes it, the other is not new: discarded
    assert info.status.tolist() == [ObsStatus.AMBIGUOUS, ObsStatus.ASSOCIATED]
    assert slam.n_landmarks == 1


def test_tentative_landmark_is_pruned_and_confirmed_one_kept() -> None:
    slam = make("nearest", gates=AssociationConfig(probation_scans=3, min_hits=2), sensor=SensorLimits(max_range=4.0))
    real, spurious = np.array([2.0, 0.3]), np.array([3.0, -0.6])
    slam.update(np.array([real, spurious]))
    pruned = []
    for _ in range(4):
        slam.predict(np.array([0.0, 0.0]), 0.05)
        pruned.append(slam.update(np.array([real])).n_pruned)
    assert pruned == [0, 1, 0, 0]  # the spurious one fails at its 3rd visit; the real one is confirmed
    assert slam.n_landmarks == 1
    np.testing.assert_allclose(observe(slam.pose, slam.landmarks[0]), real, atol=0.05)


def test_removal_is_exact_marginalisation() -> None:
    """Deleting a landmark equals dropping its rows and columns from a filter that kept it."""
    pruning = make("nearest", gates=AssociationConfig(probation_scans=2, min_hits=2), sensor=SensorLimits(max_range=5.0))
    keeping = make("nearest", gates=AssociationConfig(probation_scans=0))
    z = np.array([[2.0, 0.3], [3.0, -0.6], [1.5, 1.0], [4.0, 0.2]])
    for slam in (pruning, keeping):
        slam.update(z)
        slam.predict(np.array([0.1, 0.0]), 0.05)
    z2 = observe(keeping.pose, keeping.landmarks[[0, 2, 3]])  # landmark 1 misses its second visit
    for slam in (pruning, keeping):
        slam.update(z2)
    assert pruning.last_update.n_pruned == 1 and sorted(pruning.landmark_ids.tolist()) == [0, 2, 3]
    idx = np.concatenate([np.arange(3), (3 + 2 * pruning.landmark_ids[:, None] + np.arange(2)).ravel()])
    np.testing.assert_allclose(pruning.state, keeping.state[idx], atol=1e-14)
    np.testing.assert_allclose(pruning.covariance, keeping.covariance[np.ix_(idx, idx)], atol=1e-14)


# ---------------------------------------------------------------- bad data
@pytest.mark.parametrize(
    ("row", "status"),
    [
        ([math.nan, 0.1], ObsStatus.INVALID),
        ([2.0, math.inf], ObsStatus.INVALID),
        ([-1.0, 0.1], ObsStatus.INVALID),
        ([0.0, 0.1], ObsStatus.INVALID),
        ([2.0, 2.5], ObsStatus.OUT_OF_VIEW),  # behind: |β| > 90°
        ([9.0, 0.1], ObsStatus.OUT_OF_VIEW),  # beyond max range
    ],
)
@pytest.mark.parametrize("association", ["known", "nearest"])
def test_bad_rows_are_dropped_and_counted(row, status, association: str) -> None:
    slam = make(association, sensor=SensorLimits(max_range=4.0, half_fov=math.pi / 2))
    z = np.array([[2.0, 0.3], row])
    ids = np.array([0, 1]) if association == "known" else None
    info = slam.update(z, ids)
    assert info.status.tolist() == [ObsStatus.NEW, status]
    assert info.landmark_id[1] == -1 and slam.n_landmarks == 1
    slam.predict(np.array([0.1, 0.0]), 0.05)
    info = slam.update(z, ids)
    assert info.status.tolist() == [ObsStatus.ASSOCIATED, status]
    assert np.all(np.isfinite(slam.covariance)) and np.all(np.isfinite(slam.state))
    assert info.n_rejected == 1


def test_invalid_raise_mode() -> None:
    slam = make(invalid="raise")
    with pytest.raises(ValueError, match="range <= 0"):
        slam.update(np.array([[-1.0, 0.0]]), np.array([0]))
    assert slam.n_landmarks == 0


@pytest.mark.parametrize("empty", [np.zeros((0, 2)), [], np.zeros(0)])
def test_empty_scan_changes_nothing(empty) -> None:
    slam = make("nearest")
    slam.update(np.array([[2.0, 0.3]]))
    x, P = slam.state, slam.covariance
    info = slam.update(empty)
    assert info.status.size == 0 and info.n_associated == 0
    np.testing.assert_array_equal(slam.state, x)
    np.testing.assert_array_equal(slam.covariance, P)


def test_bearings_outside_pi_are_wrapped() -> None:
    slam = make("known")
    slam.update(np.array([[2.0, 0.3 + 2 * math.pi]]), np.array([5]))
    np.testing.assert_allclose(observe(slam.pose, slam.landmarks[0]), [2.0, 0.3], atol=1e-12)


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda s: s.update(np.zeros((3, 3)), np.arange(3)), "z must have shape"),
        (lambda s: s.update(np.zeros((2, 2)) + 1.0), "ids are required"),
        (lambda s: s.update(np.ones((2, 2)), np.arange(3)), "ids must be"),
        (lambda s: s.update(np.ones((2, 2)), np.array([0.5, 1.5])), "ids must be"),
        (lambda s: s.update(np.ones((2, 2)), np.array([1, 1])), "unique"),
        (lambda s: s.predict(np.array([math.nan, 0.0]), 0.05), "finite"),
        (lambda s: s.predict(np.array([0.1, 0.0]), -0.05), "dt"),
        (lambda s: s.predict(np.array([0.1, 0.0, 1.0]), 0.05), "u must have shape"),
        (lambda s: s.predict(np.array([0.1, 1.4]), 0.05), "steering"),
    ],
)
def test_malformed_calls_raise(call, match: str) -> None:
    slam = make()
    with pytest.raises(ValueError, match=match):
        call(slam)
    assert np.all(np.isfinite(slam.state))


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda s: s.predict(np.array([1e200, 0.1]), 0.05), r"u = \[1e\+200"),
        (lambda s: s.predict(np.array([0.1, 0.1]), 1e300), r"dt = 1e\+300"),
        (lambda s: s.predict_many(np.array([[0.1, 0.1], [1e200, 0.1]]), 0.05), "step 1"),
        (lambda s: s.update(np.array([[1e5, 0.2]]), np.array([3])), "none was added"),
    ],
)
def test_absurd_finite_inputs_raise_and_leave_the_filter_unchanged(call, match: str) -> None:
    """Finite inputs whose result overflows (``u = 1e200``, ``dt = 1e300``, a huge range with a
    huge pose covariance) name the input and leave state and covariance as they were."""
    slam = make(P0=np.diag([1e300, 1e300, 1e300]))
    slam.update(np.array([[2.0, 0.3]]), np.array([0]))
    x, P = slam.state, slam.covariance
    with np.errstate(all="raise"), pytest.raises(ValueError, match=match):
        call(slam)
    np.testing.assert_array_equal(slam.state, x)
    np.testing.assert_array_equal(slam.covariance, P)
    assert slam.n_landmarks == 1


@pytest.mark.parametrize("association", ["known", "nearest"])
def test_ranges_beyond_max_range_are_invalid(association: str) -> None:
    """A range of 1e200 would square to inf in the new landmark's covariance: it is INVALID."""
    slam = make(association)
    info = slam.update(np.array([[1e200, 0.1]]), np.array([0]) if association == "known" else None)
    assert info.status.tolist() == [ObsStatus.INVALID] and slam.n_landmarks == 0
    with pytest.raises(ValueError, match="MAX_RANGE"):
        make(association, invalid="raise").update(
            np.array([[1e200, 0.1]]), np.array([0]) if association == "known" else None)


@pytest.mark.parametrize("bad", [np.array([2**64 - 1], dtype=np.uint64), np.array([-1]), np.array([-5])])
def test_ids_outside_the_int64_range_or_negative_are_refused(bad: np.ndarray) -> None:
    """2**64 − 1 would wrap to −1, the "no landmark" sentinel, and a later −1 would match it."""
    slam = make()
    with pytest.raises(ValueError, match=f"got {int(bad[0])}"):
        slam.update(np.array([[2.0, 0.1]]), bad)
    assert slam.n_landmarks == 0


def test_ids_refused_in_nearest_mode() -> None:
    with pytest.raises(ValueError, match="only accepted"):
        make("nearest").update(np.ones((1, 2)), np.array([0]))


@pytest.mark.parametrize(
    ("kw", "field"),
    [
        (dict(motion="car"), "motion"),
        (dict(x0=np.zeros(2)), "x0"),
        (dict(x0=np.array([0.0, math.nan, 0.0])), "x0"),
        (dict(P0=-np.eye(3)), "P0"),
        (dict(P0=np.array([[1.0, 0.5, 0], [0, 1, 0], [0, 0, 1]])), "P0"),
        (dict(Q=np.diag([1.0, -1.0])), "Q"),
        (dict(R=np.zeros((2, 2))), "R"),
        (dict(association="jcbb"), "association"),
        (dict(invalid="ignore"), "invalid"),
        (dict(bearing_offset=math.inf), "bearing_offset"),
        (dict(model_noise=np.eye(2)), "model_noise"),
        (dict(capacity=0), "capacity"),
    ],
)
def test_bad_constructor_args_name_the_field(kw, field: str) -> None:
    args = dict(motion=UnicycleModel(), x0=np.zeros(3), P0=np.zeros((3, 3)), Q=Q, R=R)
    args.update(kw)
    with pytest.raises(ValueError, match=field):
        EKFSLAM(**args)


def test_unicycle_filter_tracks_a_straight_line() -> None:
    slam = EKFSLAM(motion=UnicycleModel(), x0=np.zeros(3), P0=np.zeros((3, 3)), Q=Q, R=R, association="known")
    lm = np.array([[2.0, 1.0], [4.0, -1.0], [6.0, 1.0]])
    x = np.zeros(3)
    for k in range(100):
        slam.predict(np.array([1.0, 0.0]), 0.05)
        x = UnicycleModel().step(x, np.array([1.0, 0.0]), 0.05)
        vis = np.flatnonzero(np.abs(observe(x, lm)[:, 1]) < 1.5)
        slam.update(observe(x, lm[vis]), vis)
    np.testing.assert_allclose(slam.pose, x, atol=1e-9)
