"""The fused numba kernel against the pure-numpy reference (dynamics, tasks, formation)."""

import numpy as np
import pytest

from fleet_env import kernel
from fleet_env.config import FleetConfig
from fleet_env.envs.episode import INFO_KEYS
from fleet_env.sim import PARALLEL_MIN_AGENTS, FleetSimulator, NonFiniteTorqueError
from fleet_env.tasks import TABLE_COLUMNS


def simulators(config, num_envs, seed=0):
    sims = [FleetSimulator(config, num_envs, backend=b) for b in ("numba", "numpy")]
    for sim in sims:
        for b in range(num_envs):
            sim.reset_env(b, np.random.default_rng(seed + b))
    return sims


def assert_results_close(a, b):
    np.testing.assert_allclose(a.observations, b.observations, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(a.table, b.table, rtol=1e-9, atol=1e-9)
    np.testing.assert_array_equal(a.ends, b.ends)


@pytest.mark.parametrize("overrides", [
    dict(n_followers=3),
    dict(n_followers=5, dynamics="unknown", randomize_dynamics=True),
    dict(n_followers=12, n_neighbors=4, start_radius=1.5, sensing_range=1.6),   # masked slots
    dict(n_followers=2, n_neighbors=3, terminate_on_collision=True, collision_distance=1.0),
])
def test_kernel_matches_numpy_reference(overrides):
    config = FleetConfig(max_cycles=40, **overrides)
    fast, slow = simulators(config, num_envs=4)
    fast.follower_states[1, :, 3:] = slow.follower_states[1, :, 3:] = [0.4, -1.5]
    assert_results_close(fast.observe(), slow.observe())
    rng = np.random.default_rng(1)
    for _ in range(25):
        torques = rng.uniform(-7.0, 7.0, size=(4, config.n_followers, 2))   # some clipped
        a, b = fast.step(torques), slow.step(torques)
        np.testing.assert_allclose(fast.follower_states, slow.follower_states,
                                   rtol=1e-11, atol=1e-11)
        np.testing.assert_array_equal(fast.step_index, slow.step_index)
        assert_results_close(a, b)
    assert a.column("clipped_torques").sum() > 0


def test_kernel_uses_libm_for_huge_headings_and_matches_reference():
    config = FleetConfig(n_followers=3, max_cycles=10)
    fast, slow = simulators(config, num_envs=2)
    for sim in (fast, slow):
        sim.follower_states[0, :, 2] += 3.0e6        # beyond REDUCED_TRIG_LIMIT
        sim.follower_states[:, :, 4] = 2.0
    for _ in range(5):
        torques = np.full((2, 3, 2), 1.0)
        assert_results_close(fast.step(torques), slow.step(torques))
    np.testing.assert_allclose(fast.follower_states, slow.follower_states, rtol=1e-12)


def test_env_results_do_not_depend_on_the_batch():
    """Env b of a large (multi-threaded) batch equals the same env simulated alone, exactly."""
    config = FleetConfig(n_followers=3, dynamics="unknown", randomize_dynamics=True,
                         max_cycles=30)
    big_b = PARALLEL_MIN_AGENTS // 3 + 5
    big = FleetSimulator(config, big_b)
    assert big._run_kernel is kernel.run_parallel
    for b in range(big_b):
        big.reset_env(b, np.random.default_rng(b))
    big.follower_states[7, :, 2] = 2.0e6                     # one env on the libm path
    singles = []
    for b in (0, 7, big_b - 1):
        single = FleetSimulator(config, 1)
        single.reset_env(0, np.random.default_rng(b))
        single.follower_states[0] = big.follower_states[b]
        singles.append((b, single))
    rng = np.random.default_rng(2)
    for _ in range(10):
        torques = rng.uniform(-5, 5, size=(big_b, 3, 2))
        result = big.step(torques)
        for b, single in singles:
            alone = single.step(torques[b:b + 1])
            np.testing.assert_array_equal(alone.observations[0], result.observations[b])
            np.testing.assert_array_equal(alone.table[0], result.table[b])
            np.testing.assert_array_equal(single.follower_states[0], big.follower_states[b])


def test_non_finite_torque_is_rejected_before_any_change():
    sim = FleetSimulator(FleetConfig(n_followers=3), 2)
    for b in range(2):
        sim.reset_env(b, np.random.default_rng(b))
    before, steps = sim.follower_states.copy(), sim.step_index.copy()
    torques = np.zeros((2, 3, 2))
    torques[1, 2, 1] = np.nan
    with pytest.raises(NonFiniteTorqueError, match="follower_2.*env 1.*tau_left") as caught:
        sim.step(torques)
    assert (caught.value.env, caught.value.agent, caught.value.component) == (1, 2, 1)
    np.testing.assert_array_equal(sim.follower_states, before)
    np.testing.assert_array_equal(sim.step_index, steps)
    # an env that is only evaluated (not advanced) ignores its torques
    result = sim.step(torques, advance=np.array([True, False]))
    assert sim.step_index.tolist() == [1, 0] and np.isfinite(result.table).all()


def test_stepping_past_the_leader_data_raises():
    sim = FleetSimulator(FleetConfig(scenario="static", static_duration=0.1), 1)
    sim.reset_env(0, np.random.default_rng(0))
    sim.step(np.zeros((1, 3, 2)))
    sim.step(np.zeros((1, 3, 2)))
    with pytest.raises(RuntimeError, match="end of its leader data"):
        sim.step(np.zeros((1, 3, 2)))


def test_refresh_re_evaluates_only_masked_envs():
    sim = FleetSimulator(FleetConfig(n_followers=3), 3)
    for b in range(3):
        sim.reset_env(b, np.random.default_rng(b))
    result = sim.step(np.ones((3, 3, 2)))
    kept = result.table[1].copy()
    sim.reset_env(0, np.random.default_rng(9))
    sim.refresh(result, np.array([True, False, False]))
    np.testing.assert_array_equal(result.table[1], kept)
    np.testing.assert_array_equal(result.table[0], sim.observe().table[0])


def test_sincos_within_two_ulp_of_numpy():
    x = np.concatenate((np.random.default_rng(0).uniform(-1e5, 1e5, 20000),
                        np.linspace(-10, 10, 20001), [0.0, -0.0, np.pi / 4, np.pi / 2]))
    out = np.array([kernel._sincos(v) for v in x])
    for k, reference in ((0, np.sin(x)), (1, np.cos(x))):
        ulp = np.spacing(np.abs(reference))
        # 2 ulp, or a negligible absolute error at a zero crossing (cos(pi/2) ~ 6e-17)
        assert (np.abs(out[:, k] - reference) <= np.maximum(2 * ulp, 1e-30)).all()


def test_angle_key_orders_like_atan2():
    rng = np.random.default_rng(3)
    points = np.concatenate((rng.normal(size=(5000, 2)),
                             [[1, 0], [-1, 0], [0, 1], [0, -1], [-1, 1e-300], [-1, -1e-300]]))
    keys = np.array([kernel._angle_key(dy, dx) for dx, dy in points])
    angles = np.arctan2(points[:, 1], points[:, 0])
    np.testing.assert_array_equal(np.argsort(keys, kind="stable"),
                                  np.argsort(angles, kind="stable"))
    assert kernel._angle_key(0.0, 0.0) == 0.0


def test_table_layout_puts_info_keys_first():
    assert TABLE_COLUMNS[:len(INFO_KEYS)] == INFO_KEYS
    assert TABLE_COLUMNS[-1] == "reward" and kernel.N_COLUMNS == len(TABLE_COLUMNS)
