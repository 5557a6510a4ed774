"""The fused numba kernel against the pure-numpy step (dynamics, tasks, formation).

The numpy step reads its parameters from the FleetConfig, so these comparisons also check how
fleet_env.sim packs the kernel's parameters.
"""

import inspect

import numpy as np
import pytest

from fleet_env import kernel, numpy_step, sim as sim_module
from fleet_env.config import FleetConfig, make_config
from fleet_env.envs.episode import INFO_KEYS
from fleet_env.leader_clock import CLOCK_SIZE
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
    # fleet management: slots, an arrival, a failure, a switch to the polygon, a lossy link
    dict(n_followers=5, formation="wedge", arrivals=((0.3, 4),), failures=((0.6, 1),),
         formation_schedule=((1.0, "polygon"),), broadcast_delay=0.2, broadcast_dropout=0.3,
         neighbor_noise=0.05),
    dict(n_followers=4, formation=((-1.5, 0.0), (-3.0, 0.0), (-1.5, 1.5), (-1.5, -1.5)),
         slot_assignment="fixed", broadcast_period=0.15, dynamics="unknown"),
])
def test_kernel_matches_numpy_reference(overrides):
    compare_backends(make_config(max_cycles=40, **overrides))


def compare_backends(config):
    """25 steps of 4 envs with both backends, asserting they agree."""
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


@pytest.mark.parametrize("swap", [("center_gain", "agent_gain"),
                                  ("at_body_velocity", "at_leader_velocity"),
                                  ("noise_std_v", "noise_std_w")])
def test_backend_comparison_catches_a_packing_swap(monkeypatch, swap):
    """Plant a swap of two parameters in sim's packing: the kernel then disagrees with the
    numpy step, which reads the config itself."""
    config = FleetConfig(max_cycles=40, n_followers=4, dynamics="unknown",
                         randomize_dynamics=True)
    compare_backends(config)                          # as packed: they agree
    packed = sim_module._kernel_params
    first, second = swap
    params = FleetSimulator(config, 1)._params
    names = kernel.KernelParams._fields
    assert params[names.index(first)] != params[names.index(second)]

    def swapped(*args):
        params = packed(*args)
        return params._replace(**{first: getattr(params, second),
                                  second: getattr(params, first)})
    monkeypatch.setattr(sim_module, "_kernel_params", swapped)
    with pytest.raises(AssertionError):
        compare_backends(config)


def test_params_survive_packing():
    """unpack_params(pack_params(p)) == p, with a different value in every scalar field, so
    a wrong position on either side shows."""
    config = FleetConfig(n_followers=4, n_neighbors=2)
    sim = FleetSimulator(config, 1)
    params = sim_module._kernel_params(config, sim.radius, sim.n_steps, sim.layout)
    scalars = {}
    for k, (name, value) in enumerate(zip(params._fields, params)):
        if isinstance(value, bool):
            scalars[name] = name == "plant_active"         # the two bools differ
        elif isinstance(value, int):
            scalars[name] = 1000 + k
        elif not isinstance(value, np.ndarray):
            scalars[name] = 0.25 + k
    # the sizes must match the tables, so keep them
    scalars.update(n_followers=params.n_followers, obs_size=params.obs_size)
    planted = params._replace(**scalars)
    back = kernel.unpack_params(kernel.pack_params(planted))
    assert back._fields == planted._fields
    for name, want, got in zip(planted._fields, planted, back):
        if isinstance(want, np.ndarray):
            np.testing.assert_array_equal(got, want, err_msg=name)
        else:
            assert got == want and type(got) is type(want), name
    with pytest.raises(ValueError, match="tables"):
        kernel.pack_params(params._replace(low=params.low[:-1]))


def test_entries_take_the_structures_fields_in_order():
    """The simulator splats the structures' fields into the entries, which rebuild the
    structures by position: their parameters must be the fields, in order."""
    for entry in (kernel.run_serial, kernel.run_parallel):
        assert tuple(inspect.signature(entry.py_func).parameters) == kernel.ENTRY_ARGUMENTS
    sim = FleetSimulator(FleetConfig(n_followers=3), 1)
    fields = (*sim.state, sim.world.discs, *sim._plant_arrays, *sim.bank)
    assert all(a is b for a, b in zip(sim._kernel_inputs, fields))
    assert len(sim._kernel_inputs) == len(fields) + 1


def test_input_checks_agree_between_backends():
    """The kernel's compiled input check and the numpy step's own give the same first
    problem on random batches with planted bad rows, steps and torques."""
    rng = np.random.default_rng(5)
    b, n, rows, steps = 6, 3, 2, 10
    bank = kernel.LeaderBank(np.zeros((rows, steps + 1, 2)), np.zeros((rows, steps + 1, 2)),
                             np.zeros((rows, steps + 1, 2)), np.zeros((rows, steps + 1, 3)),
                             np.zeros((rows, steps + 1, 2)), np.zeros((steps + 1, 2)))
    codes = set()
    for _ in range(400):
        state = kernel.KernelState(np.zeros((b, n, 5)), rng.integers(-1, steps + 2, b),
                                   np.zeros(b, dtype=np.uint64), rng.integers(-1, rows + 1, b),
                                   np.ones((b, n), dtype=np.int8), np.zeros((b, n, 2)),
                                   np.zeros((b, 2)), np.zeros((b, n), dtype=np.int64),
                                   np.zeros(b, dtype=np.int64), np.zeros((b, CLOCK_SIZE)))
        modes = rng.integers(0, 3, b).astype(np.int8)
        torques = rng.normal(size=(b, n, 2))
        torques[rng.random((b, n, 2)) < 0.05] = rng.choice([np.nan, np.inf, -np.inf])
        expected = kernel._check(state, bank, torques, modes)
        assert numpy_step.check_inputs(state, bank, torques, modes) == expected
        codes.add(expected[0])
    assert codes == {kernel.OK, kernel.NONFINITE_TORQUE, kernel.PAST_EPISODE_DATA,
                     kernel.BAD_ESTIMATE_INDEX}


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_non_finite_torque_is_rejected_before_any_change(backend):
    sim = FleetSimulator(FleetConfig(n_followers=3), 2, backend=backend)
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


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_stepping_past_the_leader_data_raises(backend):
    sim = FleetSimulator(FleetConfig(scenario="static", static_duration=0.1), 1, backend=backend)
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
