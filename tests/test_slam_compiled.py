"""The compiled EKF-SLAM core (:mod:`fleet_env.slam.compiled`) against the numpy reference.

Both backends of :class:`EKFSLAM` and of :func:`run_simulated_slam` must give the same pose,
covariance, map and associations to 1e-9 (they differ only in summation order), raise on the
same bad input without touching the state, and the pooled leader realisations of the default
env must stay those of the code before the compiled core, bit for bit.
Speed is measured by ``python -m benchmarks.slam_speed``, not asserted here.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math

import numpy as np
import pytest

import fleet_env
from benchmarks.slam_episode import wandering_episode
from fleet_env.leader_slam import episode_estimate, pooled_estimate
from fleet_env.scenarios import TrackSpec, build_leader_track
from fleet_env.slam import (
    EKFSLAM,
    SMALL_CAR,
    AssociationConfig,
    CarLikeModel,
    LaserConfig,
    OdometryNoise,
    SensorLimits,
    UnicycleModel,
    WorldConfig,
    random_world,
    run_simulated_slam,
    simulate_scans,
)
from fleet_env.slam.laser import simulate_scans_flat
from fleet_env.slam.models import observe
from fleet_env.slam.prediction import preintegrate

DT = 0.05
Q = np.diag([0.02**2, math.radians(2.0) ** 2])
R = np.diag([0.05**2, math.radians(1.0) ** 2])
BACKENDS = ("compiled", "numpy")


def pair(**kw) -> tuple[EKFSLAM, EKFSLAM]:
    """The same filter on both backends."""
    kw.setdefault("motion", SMALL_CAR)
    kw.setdefault("x0", np.array([0.5, -0.2, 0.3]))
    kw.setdefault("P0", np.diag([1e-4, 1e-4, 1e-5]))
    kw.setdefault("Q", Q)
    kw.setdefault("R", R)
    return tuple(EKFSLAM(backend=b, **kw) for b in BACKENDS)


def assert_same_filter(a: EKFSLAM, b: EKFSLAM, atol: float = 1e-9) -> None:
    np.testing.assert_array_equal(a.landmark_ids, b.landmark_ids)
    np.testing.assert_array_equal(a.landmark_hits, b.landmark_hits)
    np.testing.assert_allclose(a.state, b.state, rtol=0, atol=atol)
    np.testing.assert_allclose(a.covariance, b.covariance, rtol=0, atol=atol)


def assert_same_info(a, b) -> None:
    np.testing.assert_array_equal(a.status, b.status)
    np.testing.assert_array_equal(a.landmark_id, b.landmark_id)
    np.testing.assert_allclose(a.nis, b.nis, rtol=1e-9, atol=1e-12)
    assert a.joint_nis == pytest.approx(b.joint_nis, rel=1e-9, abs=1e-12)
    assert a.n_pruned == b.n_pruned


# ---------------------------------------------------------------- call by call
@pytest.mark.parametrize("association", ["known", "nearest"])
@pytest.mark.parametrize("motion", [SMALL_CAR, UnicycleModel(),
                                    CarLikeModel(wheelbase=2.83, laser_forward=3.78,
                                                 laser_left=0.5, encoder_offset=0.76)])
def test_every_call_matches_the_numpy_reference(association: str, motion) -> None:
    """predict, predict_many, predict_increment and update (with model noise, clutter, out-of-view
    and invalid rows, tentative-landmark pruning) give the same filter after every call."""
    rng = np.random.default_rng(3)
    Q_f = np.diag([1e-4, 2e-4, 1e-5])
    a, b = pair(motion=motion, association=association, model_noise=Q_f, capacity=2,
                sensor=SensorLimits(max_range=4.0, half_fov=math.pi / 2))
    world = rng.uniform(-4, 4, (25, 2))
    x = a.pose
    pruned = 0
    for step in range(240):
        u = np.array([0.3 + 0.05 * rng.normal(), 0.2 * np.sin(step / 9)])
        kind = step % 3
        if kind == 0:
            a.predict(u, DT), b.predict(u, DT)
        elif kind == 1:
            us = np.tile(u, (3, 1))
            pa, ca = a.predict_many(us, DT)
            pb, cb = b.predict_many(us, DT)
            np.testing.assert_allclose(pa, pb, atol=1e-9)
            np.testing.assert_allclose(ca, cb, atol=1e-12)
        else:
            inc = preintegrate(motion, np.tile(u, (1, 4, 1)), np.full((1, 4), DT), Q, Q_f)[0]
            pa, ca = a.predict_increment(inc)
            pb, cb = b.predict_increment(inc)
            np.testing.assert_allclose(pa, pb, atol=1e-9)
            np.testing.assert_allclose(ca, cb, atol=1e-12)
        x = a.pose
        if step % 2:
            z = observe(x, world) + rng.normal(size=(len(world), 2)) * [0.05, 0.017]
            ids = np.arange(len(world))
            clutter = np.column_stack([rng.uniform(0.5, 4.0, 2), rng.uniform(-1.5, 1.5, 2)])
            z = np.vstack([z, clutter, [[math.nan, 0.0], [-1.0, 0.2]]])
            ids = np.concatenate([ids, [100 + step, 200 + step, 300 + step, 400 + step]])
            if association == "known":
                ia, ib = a.update(z, ids), b.update(z, ids)
            else:
                ia, ib = a.update(z), b.update(z)
            assert_same_info(ia, ib)
            pruned += ia.n_pruned
        assert_same_filter(a, b)
    assert a.n_landmarks > 20
    if association == "nearest":
        assert pruned > 0  # clutter-born landmarks failed probation on both backends alike


def test_large_maps_grow_and_correct_alike() -> None:
    """150 landmarks (a 303-entry state: several row blocks of the covariance update), mapped
    one by one from capacity 1, then corrected by scans of 12 of them."""
    rng = np.random.default_rng(8)
    a, b = pair(capacity=1)
    world = np.column_stack([rng.uniform(0.5, 3.5, 150), rng.uniform(-1.4, 1.4, 150)])
    for i in range(150):
        z = world[i : i + 1]
        a.update(z, np.array([i])), b.update(z, np.array([i]))
    assert_same_filter(a, b, atol=1e-12)
    for _ in range(10):
        a.predict(np.array([0.05, 0.1]), DT), b.predict(np.array([0.05, 0.1]), DT)
        ids = rng.choice(150, 12, replace=False)
        z = observe(a.pose, a.landmarks[ids]) + rng.normal(size=(12, 2)) * [0.05, 0.017]
        assert_same_info(a.update(z, ids), b.update(z, ids))
        assert_same_filter(a, b, atol=1e-9)
    np.testing.assert_allclose(a.landmark_covs, b.landmark_covs, atol=1e-12)
    C = a.covariance
    np.testing.assert_array_equal(C, C.T)


def test_compiled_covariance_is_exactly_symmetric() -> None:
    a, _ = pair(association="known")
    rng = np.random.default_rng(5)
    lm = rng.uniform(-3, 3, (12, 2))
    for k in range(50):
        a.predict(np.array([0.2, 0.1]), DT)
        a.update(observe(a.pose, lm) + rng.normal(size=(12, 2)) * [0.05, 0.017], np.arange(12))
        C = a.covariance
        np.testing.assert_array_equal(C, C.T)
    assert np.linalg.eigvalsh(C).min() > 0


# ---------------------------------------------------------------- bad input, both backends
BAD_CALLS = [
    (lambda s: s.update(np.zeros((3, 3)), np.arange(3)), "z must have shape"),
    (lambda s: s.update(np.ones((2, 2)), np.array([1, 1])), "unique"),
    (lambda s: s.update(np.ones((1, 2)), np.array([-1])), "got -1"),
    (lambda s: s.predict(np.array([math.nan, 0.0]), 0.05), "finite"),
    (lambda s: s.predict(np.array([0.1, 0.0]), -0.05), "dt"),
    (lambda s: s.predict(np.array([0.1, 0.0]), math.inf), "dt"),
    (lambda s: s.predict(np.array([0.1, 1.4]), 0.05), "steering"),
    (lambda s: s.predict(np.array([0.1, 0.0, 1.0]), 0.05), "u must have shape"),
    (lambda s: s.predict_many(np.array([[0.1, 0.0], [0.1, 1.4]]), 0.05), "steering"),
    (lambda s: s.predict(np.array([1e200, 0.1]), 0.05), r"u = \[1e\+200"),
    (lambda s: s.predict(np.array([0.1, 0.1]), 1e300), r"dt = 1e\+300"),
    (lambda s: s.predict_many(np.array([[0.1, 0.1], [1e200, 0.1]]), 0.05), "step 1"),
    (lambda s: s.update(np.array([[1e5, 0.2]]), np.array([3])), "none was added"),
]


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize(("call", "match"), BAD_CALLS)
def test_bad_input_raises_and_leaves_the_filter_unchanged(backend: str, call, match: str) -> None:
    slam = EKFSLAM(motion=SMALL_CAR, x0=np.array([0.5, -0.2, 0.3]), P0=np.diag([1e300] * 3), Q=Q,
                   R=R, backend=backend)
    slam.update(np.array([[2.0, 0.3]]), np.array([0]))
    x, P, P_vv = slam.state, slam.covariance, slam.pose_cov
    with np.errstate(all="raise"), pytest.raises(ValueError, match=match):
        call(slam)
    np.testing.assert_array_equal(slam.state, x)
    np.testing.assert_array_equal(slam.covariance, P)
    np.testing.assert_array_equal(slam.pose_cov, P_vv)
    assert slam.n_landmarks == 1


@pytest.mark.parametrize("backend", BACKENDS)
def test_invalid_rows_raise_in_raise_mode(backend: str) -> None:
    slam = EKFSLAM(motion=SMALL_CAR, x0=np.zeros(3), P0=np.eye(3) * 1e-4, Q=Q, R=R,
                   association="nearest", invalid="raise", backend=backend)
    with pytest.raises(ValueError, match=r"first: \[nan, 0.1\]"):
        slam.update(np.array([[2.0, 0.3], [math.nan, 0.1]]))
    assert slam.n_landmarks == 0


def test_unknown_backend_is_refused() -> None:
    with pytest.raises(ValueError, match="backend"):
        EKFSLAM(motion=SMALL_CAR, x0=np.zeros(3), P0=np.zeros((3, 3)), Q=Q, R=R, backend="jax")
    poses, inputs = wandering_episode(16)
    with pytest.raises(ValueError, match="backend"):
        run_simulated_slam(poses, inputs, DT, np.zeros((1, 2)), LaserConfig(), OdometryNoise(),
                           np.random.default_rng(0), backend="jax")


# ---------------------------------------------------------------- whole episodes
def episodes(association: str, laser: LaserConfig, seeds=(0, 1)):
    poses, inputs = wandering_episode()
    for seed in seeds:
        runs = []
        for backend in BACKENDS:
            rng = np.random.default_rng(seed)
            world = random_world(WorldConfig(), rng)
            runs.append(run_simulated_slam(poses, inputs, DT, world, laser, OdometryNoise(), rng,
                                           association=association, backend=backend))
        yield runs


@pytest.mark.parametrize(("association", "laser"), [
    ("known", LaserConfig()),
    ("known", LaserConfig(clutter_rate=1.0, detection_prob=0.8)),
    ("nearest", LaserConfig()),
    ("nearest", LaserConfig(clutter_rate=1.0, detection_prob=0.8)),
])
def test_whole_episodes_match_the_numpy_reference(association: str, laser: LaserConfig) -> None:
    """3,140 steps, 785 scans: pose, covariance and map to 1e-9; the same associations."""
    for fast, ref in episodes(association, laser):
        np.testing.assert_allclose(fast.poses, ref.poses, rtol=0, atol=1e-9)
        np.testing.assert_allclose(fast.pose_covs, ref.pose_covs, rtol=0, atol=1e-9)
        np.testing.assert_allclose(fast.landmarks, ref.landmarks, rtol=0, atol=1e-9)
        np.testing.assert_allclose(fast.nees, ref.nees, rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(fast.nis, ref.nis, rtol=1e-6, atol=1e-9)
        for name in ("landmark_ids", "landmark_truth", "n_landmarks", "scan_steps",
                     "measured_inputs"):
            np.testing.assert_array_equal(getattr(fast, name), getattr(ref, name), err_msg=name)
        assert fast.n_wrong_associations == ref.n_wrong_associations
        assert fast.landmarks.shape[0] > 20


def test_stacked_scans_are_the_listed_scans_with_the_same_stream() -> None:
    laser = LaserConfig(clutter_rate=1.5, detection_prob=0.7)
    poses = np.column_stack([np.linspace(0, 10, 300), np.zeros(300), np.linspace(0, 3, 300)])
    world = random_world(WorldConfig(), np.random.default_rng(0))
    r1, r2 = np.random.default_rng(4), np.random.default_rng(4)
    listed = simulate_scans(poses, world, laser, r1)
    z, ids, offsets = simulate_scans_flat(poses, world, laser, r2)
    assert r1.random() == r2.random()
    assert len(listed) == offsets.size - 1 and (ids == -1).any()
    for s, (zs, ids_s) in enumerate(listed):
        np.testing.assert_array_equal(zs, z[offsets[s] : offsets[s + 1]])
        np.testing.assert_array_equal(ids_s, ids[offsets[s] : offsets[s + 1]])


# ---------------------------------------------------------------- the leader of the env
#: sha256 of the pooled realisation 0 of the default config (S2), computed by the code before
#: the compiled core (commit 800d4c2): the default env's leader estimates stay bit for bit
#: Re-pinned at issue 13 for the dependency versions `make setup` installs now (the filter's
#: last bits follow the linear algebra): the code before issue 13, commit c0bd361, gives this
#: same value with them.
POOLED_S2_SHA256 = "7358602a120b455f4f91df40a33af090dc8cf1127f2104700b592c68a85265a0"


def estimate_digest(estimate) -> str:
    h = hashlib.sha256()
    for f in dataclasses.fields(estimate):
        value = getattr(estimate, f.name)
        if isinstance(value, np.ndarray):
            h.update(f.name.encode())
            h.update(np.ascontiguousarray(value, dtype=np.float64).tobytes())
    return h.hexdigest()


def test_pooled_leader_realisations_are_todays_bit_for_bit() -> None:
    config = fleet_env.make_config(n_followers=3)
    estimate = pooled_estimate(TrackSpec.of(config), config.slam, 0)
    assert estimate_digest(estimate) == POOLED_S2_SHA256


def test_fresh_leader_realisation_matches_the_numpy_one() -> None:
    config = fleet_env.make_config(n_followers=5)
    track = build_leader_track(config)
    fast, ref = (episode_estimate(track, config.slam, config.control_dt, np.random.default_rng(9),
                                  backend=b) for b in BACKENDS)
    for f in dataclasses.fields(ref):
        np.testing.assert_allclose(getattr(fast, f.name), getattr(ref, f.name), rtol=1e-9,
                                   atol=1e-9, err_msg=f.name)


# ---------------------------------------------------------------- consistency, both backends
@pytest.mark.parametrize("backend", BACKENDS)
def test_gates_and_pruning_follow_the_config(backend: str) -> None:
    """A landmark seen once is pruned after probation; without pruning it stays (both backends)."""
    for gates, kept in ((AssociationConfig(probation_scans=3, min_hits=2), 0),
                        (AssociationConfig(probation_scans=0), 1)):
        slam = EKFSLAM(motion=UnicycleModel(), x0=np.zeros(3), P0=np.eye(3) * 1e-6, Q=Q, R=R,
                       association="nearest", gates=gates, backend=backend,
                       sensor=SensorLimits(max_range=5.0))
        slam.update(np.array([[2.0, 0.1]]))
        for _ in range(4):
            info = slam.update(np.zeros((0, 2)))
        assert slam.n_landmarks == kept
        assert info.status.size == 0 and slam.last_update is info


def test_speed_benchmark_reports_every_case(tmp_path, capsys) -> None:
    from benchmarks import slam_speed

    out = tmp_path / "slam_speed.md"
    assert slam_speed.main(["--calls", "2", "--rounds", "1", "--vector-steps", "0",
                            "--skip-compile", "--output", str(out)]) == 0
    rows = [line for line in out.read_text().splitlines()
            if line.startswith("| ") and not line.startswith("| case")]
    assert len(rows) == 7 and all(line.count("|") == 6 for line in rows)
    assert out.read_text() in capsys.readouterr().out


@pytest.mark.slow
def test_victoria_park_same_associations_and_rms() -> None:
    """The real data set with nearest-neighbour association: the same association counts and
    per-landmark hits on both backends, the same RMS against GPS within 1 cm."""
    from fleet_env.datasets import dataset_dir
    from fleet_env.slam.victoria_park import (
        VictoriaParkConfig,
        initial_heading_from_gps,
        load_victoria_park,
        run_victoria_park,
        score_against_gps,
    )
    try:
        dataset_dir("victoria_park")
    except FileNotFoundError as exc:
        pytest.skip(f"Victoria Park data set not available: {exc}")
    data = load_victoria_park()
    config = VictoriaParkConfig(initial_heading=initial_heading_from_gps(data))
    fast, ref = (run_victoria_park(data, config, backend=b) for b in BACKENDS)
    assert (fast.n_associated, fast.n_new, fast.n_rejected, fast.n_scans) == (
        ref.n_associated, ref.n_new, ref.n_rejected, ref.n_scans)
    np.testing.assert_array_equal(fast.landmark_hits, ref.landmark_hits)
    np.testing.assert_allclose(fast.landmarks, ref.landmarks, atol=1e-6)
    rms = [score_against_gps(r, data).rms for r in (fast, ref)]
    assert abs(rms[0] - rms[1]) < 0.01 and rms[0] < 3.0


def test_the_core_refuses_an_update_without_room() -> None:
    """njit callers must reserve room for k new landmarks; without it nothing is written."""
    from fleet_env.slam import compiled as core

    x, P, work = np.zeros(5), np.eye(5), np.empty(25)
    lm, pending, meta = np.zeros((3, 1), dtype=np.int64), np.zeros(2), np.array([3, 0, 0])
    z = np.array([[1.0, 0.1], [2.0, -0.1]])
    out = core.update(x, P, work, lm, pending, meta, z, np.array([0, 1]), True, R,
                      np.array([0.0, 4.0, 1.5]), np.array([9.21, 13.82, 5.0, 2.0]), 0.0, False, False,
                      np.empty(2, np.int8), np.empty(2, np.int64), np.empty(2))
    assert out[0] == core.NO_ROOM and meta[0] == 3 and not x.any()
    x, P, work, lm = core.reserve(x, P, work, lm, 3, 3 + 2 * 2)
    out = core.update(x, P, work, lm, pending, meta, z, np.array([0, 1]), True, R,
                      np.array([0.0, 4.0, 1.5]), np.array([9.21, 13.82, 5.0, 2.0]), 0.0, False, False,
                      np.empty(2, np.int8), np.empty(2, np.int64), np.empty(2))
    assert out[0] == core.OK and meta[0] == 7 and lm[core.IDS, :2].tolist() == [0, 1]


def test_the_default_env_never_compiles_the_slam_core() -> None:
    """Its pooled leader realisations run the numpy filter: no SLAM compile on a cold start."""
    import subprocess
    import sys

    script = ("import fleet_env\n"
              "from fleet_env.slam import compiled, compiled_run\n"
              "env = fleet_env.parallel_env(n_followers=3, max_cycles=5)\n"
              "env.reset(seed=0)\n"
              "funcs = (compiled.update, compiled.predict_steps, compiled.apply_increment,\n"
              "         compiled_run.run_episode)\n"
              "print(sum(len(f.signatures) for f in funcs))\n")
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         check=True).stdout.split()
    assert out[-1] == "0"
