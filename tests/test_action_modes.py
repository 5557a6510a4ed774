"""Action interfaces (config ``action_mode``, docs/action_modes.md): the velocity loop's
tracking, the residual's zero, every view's action space, the reference controllers in every
mode, the vector env's ``state()``, training and the command line."""

import json

import gymnasium as gym
import numpy as np
import pytest

import baselines
import fleet_env
from baselines.evaluation.rollout import rollout
from fleet_env.config import RobotParams, make_config
from fleet_env.control import (
    equivalent_velocity_command,
    linearized_acceleration,
    linearizing_torques,
    velocity_loop_torques,
)
from fleet_env.control.velocity import VelocityLoop

MODES = ("torque", "velocity", "residual")
QUICK = dict(localization="truth", max_cycles=60)
COMMAND = np.array([0.2, 0.25], dtype=np.float32)     # v = 0.3 m/s, omega = 0.5 rad/s


# ---------------------------------------------------------------------- the math
def test_the_velocity_loop_inverts_exactly_and_is_fbl_of_a_proportional_law():
    rng = np.random.default_rng(0)
    robot = RobotParams()
    nu, command = rng.normal(size=(2, 7, 3, 2))
    tau = velocity_loop_torques(command, nu, 20.0, robot)
    np.testing.assert_allclose(tau, linearizing_torques(20.0 * (command - nu), nu, robot))
    limits = (1.5, 2.0)
    action = np.clip(command / limits, -1.0, 1.0)
    clipped = action * limits
    for gain in (20.0, 7.0):
        got, bad = VelocityLoop(gain, robot, limits)(action, nu)
        assert bad is None
        np.testing.assert_allclose(got, velocity_loop_torques(clipped, nu, gain, robot),
                                   atol=1e-12)
    wild = 3.0 * action                               # clipped to [-1, 1]
    np.testing.assert_allclose(VelocityLoop(7.0, robot, limits)(wild, nu)[0],
                               velocity_loop_torques(np.clip(wild, -1, 1) * limits, nu, 7.0,
                                                     robot), atol=1e-12)
    wild[3, 1, 1] = np.nan
    assert VelocityLoop(7.0, robot, limits)(wild, nu)[1] == (3, 1, 1)
    skip = np.ones(7, dtype=bool)
    skip[3] = False                                   # not advancing: its NaN is ignored
    assert VelocityLoop(7.0, robot, limits)(wild, nu, skip)[1] is None
    np.testing.assert_allclose(equivalent_velocity_command(tau, nu, 20.0, robot), command,
                               atol=1e-12)
    u = rng.normal(size=(7, 3, 2))
    np.testing.assert_allclose(linearized_acceleration(linearizing_torques(u, nu, robot), nu,
                                                       robot), u, atol=1e-12)


def _track(dynamics):
    env = fleet_env.parallel_env(action_mode="velocity", dynamics=dynamics,
                                 scenario="static", localization="truth", max_cycles=100)
    env.reset(seed=0)
    errors = []
    for _ in range(60):
        env.step({agent: COMMAND for agent in env.agents})
        nu = env.simulator.follower_states[0, :, 3:]
        errors.append(np.abs(nu - COMMAND * np.array(env.config.velocity_limits)).max())
    return np.array(errors)


def test_a_constant_velocity_command_is_tracked_on_the_known_plant_not_on_the_unknown():
    """Documented (docs/action_modes.md): on the nominal plant the loop (K dt = 1) reaches a
    constant command to 1e-6 within 5 control periods (the first is torque-saturated) and
    holds it; the unknown plant's friction and extra mass leave ~1e-2."""
    known, unknown = _track("known"), _track("unknown")
    assert known[0] > 0.05                               # it starts at rest
    assert known[4:].max() < 1e-6
    assert unknown[10:].mean() > 1e-3 > 1e3 * known[10:].mean()


# ---------------------------------------------------------------------- residual
@pytest.mark.parametrize("dynamics", ["known", "unknown"])
def test_a_zero_residual_is_the_reference_controller_bit_for_bit(dynamics):
    runs = []
    for mode in ("torque", "residual"):
        env = fleet_env.parallel_env(action_mode=mode, dynamics=dynamics, max_cycles=120)
        obs, _ = env.reset(seed=3)
        policy = baselines.make_policy("nn_adaptive", env)
        policy.reset(seed=3)
        trace = []
        while env.agents:
            actions = policy.act(obs)
            if mode == "residual":
                assert all(not a.any() for a in actions.values())   # same law: zero
            obs, rewards, *_ = env.step(actions)
            trace.append(np.concatenate([np.stack(list(obs.values())).ravel(),
                                         list(rewards.values())]))
        runs.append(np.array(trace))
    np.testing.assert_array_equal(runs[0], runs[1])


def test_a_residual_adds_scale_times_the_action_to_the_reference_torque():
    env = fleet_env.parallel_env(action_mode="residual", residual_policy="pf_fbl",
                                 residual_scale=0.5, **QUICK)
    reference = baselines.make_policy("pf_fbl", make_config(**QUICK))
    obs, _ = env.reset(seed=1)
    reference.reset(seed=1)
    tau_ref = reference.act_batch(np.stack(list(obs.values()))[None])[0]
    before = env.simulator.follower_states.copy()
    with pytest.raises(ValueError, match="follower_1.*residual_left"):
        env.step({a: np.array([0.0, np.nan if a == "follower_1" else 0.0]) for a in env.agents})
    np.testing.assert_array_equal(env.simulator.follower_states, before)   # unchanged
    action = np.array([0.4, -2.0])                    # -2 is clipped to -1
    torque = env._episode._batch.actions.torques(np.tile(action, (1, 3, 1)),
                                                 env.simulator.follower_states[..., 3:])
    np.testing.assert_allclose(torque[0], tau_ref.astype(np.float32) + 0.5 * np.array([0.4, -1]))


def test_another_controller_emits_its_difference_to_the_reference():
    config = make_config(action_mode="residual", residual_policy="nn_pd", residual_scale=5.0,
                         **QUICK)
    env = fleet_env.parallel_env(config=config)
    obs, _ = env.reset(seed=2)
    policy, own = baselines.make_policy("pf_fbl_ff", env), baselines.make_policy(
        "pf_fbl_ff", make_config(**QUICK))
    reference = baselines.make_policy("nn_pd", make_config(**QUICK))
    for p in (policy, own, reference):
        p.reset(seed=2)
    batch = np.stack(list(obs.values()))[None]
    expected = (own.act_batch(batch) - reference.act_batch(batch)) / 5.0
    assert np.abs(expected).max() > 1e-3
    np.testing.assert_allclose(policy.act_batch(batch), expected)


# ---------------------------------------------------------------------- reference controllers
@pytest.mark.parametrize("name", baselines.POLICIES)
def test_each_reference_controller_completes_the_default_task_in_each_mode(name):
    """The documented behaviour (docs/action_modes.md) on the default task (S2, EKF-SLAM),
    one whole episode per mode: velocity mode is the torque-mode run within rounding (the
    commands stay inside the velocity limits); residual mode is C2 exactly for C2 (the env's
    reference) and for the others their own law while it is within residual_scale of C2, then
    pulled towards C2: never more than 1 cm worse (C1's lag behind the moving leader, 0.12 m,
    shrinks to 0.07 m)."""
    errors = {}
    for mode in MODES:
        config = make_config(action_mode=mode)
        record = rollout(config, baselines.make_policy(name, config), [0])
        assert not record.terminated.any(), mode
        errors[mode] = record.metrics["radius_error"][0]          # (T, N)
    late = {mode: np.abs(e[len(e) // 2:]).mean() for mode, e in errors.items()}
    assert late["torque"] < 0.15
    np.testing.assert_allclose(errors["velocity"], errors["torque"], atol=1e-4)
    assert late["residual"] < late["torque"] + 0.01, late
    if name == "nn_adaptive":
        np.testing.assert_array_equal(errors["residual"], errors["torque"])


# ---------------------------------------------------------------------- views
@pytest.mark.parametrize("mode", MODES)
def test_every_view_has_the_modes_action_space_and_passes_the_api_checks(mode):
    from gymnasium.utils.env_checker import check_env
    from pettingzoo.test import parallel_api_test
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    high = 5.0 if mode == "torque" else 1.0
    parallel = fleet_env.parallel_env(action_mode=mode, **QUICK)
    assert parallel.action_space("follower_0") == gym.spaces.Box(-high, high, (2,), np.float32)
    parallel_api_test(parallel, num_cycles=30)
    aec = fleet_env.env(action_mode=mode, **QUICK)
    assert aec.action_space("follower_2").high.tolist() == [high, high]
    single = gym.make("fleet_env/LeaderFollower-v0", action_mode=mode, **QUICK)
    assert single.action_space.high.tolist() == [high] * 6
    check_env(single.unwrapped, skip_render_check=True)
    sb3_check_env(gym.make("fleet_env/LeaderFollower-v0", action_mode=mode, **QUICK))
    vector = fleet_env.vector_env(num_envs=2, action_mode=mode, **QUICK)
    assert vector.single_action_space.high.tolist() == [high] * 6
    vector.reset(seed=0)
    for _ in range(3):
        vector.step(vector.action_space.sample())
    sb3 = fleet_env.sb3_vec_env(num_envs=2, action_mode=mode, **QUICK)
    assert sb3.action_space == gym.spaces.Box(-high, high, (2,), np.float32)
    sb3.seed(0)
    sb3.reset()
    sb3.step_async(np.stack([sb3.action_space.sample() for _ in range(6)]))
    obs, rewards, dones, infos = sb3.step_wait()
    assert obs.shape == (6, 24) and rewards.shape == dones.shape == (6,)
    bad = np.zeros((6, 2))
    bad[4, 0] = np.inf
    with pytest.raises(ValueError, match="follower_1|sub-env 4"):
        sb3.step_async(bad)
        sb3.step_wait()
    with pytest.raises(ValueError, match="shape"):
        parallel.reset(seed=0)
        parallel.step({a: np.zeros(3) for a in parallel.agents})


def test_a_bad_velocity_action_names_the_agent_and_field_and_changes_nothing():
    env = fleet_env.parallel_env(action_mode="velocity", **QUICK)
    env.reset(seed=0)
    before = env.simulator.follower_states.copy()
    with pytest.raises(ValueError, match="follower_2.*omega"):
        env.step({"follower_0": COMMAND, "follower_1": COMMAND,
                  "follower_2": np.array([0.1, np.nan])})
    np.testing.assert_array_equal(env.simulator.follower_states, before)
    vector = fleet_env.vector_env(num_envs=3, action_mode="velocity", **QUICK)
    vector.reset(seed=0)
    actions = np.zeros((3, 6))
    actions[2, 3] = np.nan
    with pytest.raises(ValueError, match="follower_1.*env 2.*omega"):
        vector.step(actions)


def test_the_action_fields_are_validated_naming_the_field():
    with pytest.raises(ValueError, match="action_mode"):
        make_config(action_mode="speed")
    with pytest.raises(ValueError, match="residual_policy"):
        make_config(residual_policy="ppo")
    with pytest.raises(ValueError, match="velocity_gain"):
        make_config(action_mode="velocity", velocity_gain=30.0)    # K dt = 1.5
    make_config(velocity_gain=30.0)                  # only the velocity loop needs K dt <= 1
    with pytest.raises(ValueError, match="velocity_limits"):
        make_config(velocity_limits=(1.0, 0.0))
    with pytest.raises(ValueError, match="residual_scale"):
        make_config(residual_scale=-1.0)


# ---------------------------------------------------------------------- state()
def test_the_vector_envs_state_is_each_parallel_envs_state():
    b = 3
    vector = fleet_env.vector_env(num_envs=b, max_cycles=30)
    singles = [fleet_env.parallel_env(max_cycles=30) for _ in range(b)]
    vector.reset(seed=5)
    for k, env in enumerate(singles):
        env.reset(seed=5 + k)
    rng = np.random.default_rng(0)
    assert vector.state_space.shape == (b, 6 * 3 + 12)
    for _ in range(10):
        state = vector.state()
        assert state.dtype == np.float32 and state.shape == (b, 30)
        for k, env in enumerate(singles):
            np.testing.assert_array_equal(state[k], env.state())
        actions = rng.uniform(-5, 5, size=(b, 6)).astype(np.float32)
        vector.step(actions)
        for k, env in enumerate(singles):
            env.step({a: actions[k, 2 * i:2 * i + 2] for i, a in enumerate(env.agents)})
    assert not np.array_equal(vector.state()[0], vector.state()[1])


# ---------------------------------------------------------------------- training, bundles, CLI
def test_ppo_trains_a_few_steps_in_velocity_mode():
    sb3 = pytest.importorskip("stable_baselines3")
    env = fleet_env.sb3_vec_env(num_envs=2, action_mode="velocity", **QUICK)
    model = sb3.PPO("MlpPolicy", env, n_steps=32, batch_size=64, n_epochs=1, seed=0,
                    device="cpu")
    before = [p.detach().clone() for p in model.policy.parameters()]
    model.learn(192)
    assert model.num_timesteps == 192
    assert any(not (a == b.detach()).all() for a, b in zip(before, model.policy.parameters()))


def test_train_command_takes_task_action_mode_and_set_and_the_bundle_rebuilds_its_env(
        tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    from baselines.cli import main

    out = tmp_path / "run"
    assert main(["train", "--out", str(out), "--task", "lossy_link", "--action-mode",
                 "velocity", "--set", "hold_time=1", "--set", "velocity_limits=(0.5, 1.0)",
                 "--timesteps", "300", "--n-fleets", "1", "--eval-freq", "100000",
                 "--checkpoint-freq", "100000", "--no-progress", "--no-tensorboard"]) == 0
    info = json.loads((out / "final" / "policy.json").read_text())
    assert info["action_scale"] == 1.0
    assert info["env"]["action_mode"] == "velocity" and info["env"]["n_followers"] == 5
    assert info["env"]["hold_time"] == 1 and info["env"]["broadcast_dropout"] == 0.2
    assert info["env"]["velocity_limits"] == [0.5, 1.0]
    config = baselines.bundle_config(out / "final", max_cycles=20)
    assert (config.action_mode, config.n_followers, config.velocity_limits) == (
        "velocity", 5, (0.5, 1.0))
    env = fleet_env.parallel_env(config=config)
    policy = baselines.load_policy(out / "final", env)
    obs, _ = env.reset(seed=0)
    while env.agents:
        actions = policy.act(obs)
        assert all(np.abs(a).max() <= 1.0 for a in actions.values())
        obs, *_ = env.step(actions)
    with pytest.raises(ValueError, match="action_mode"):
        baselines.load_policy(out / "final", make_config(task="lossy_link", max_cycles=20))
    capsys.readouterr()
    for bad in (["--set", "no_such_field=1"], ["--set", "action_mode=velocity"],
                ["--action-mode", "speed"], ["--task", "no_task"]):
        with pytest.raises(SystemExit) as exit_:
            main(["train", "--out", str(tmp_path / "bad")] + bad)
        assert exit_.value.code == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert err and ("no_such_field" in err[-1] or "action" in err[-1]
                        or "task" in err[-1]), err


def test_a_recorded_episode_keeps_the_torques_the_interface_applied():
    from fleet_env.recording import record_episode

    records = {}
    for mode in ("torque", "velocity", "residual"):
        env = fleet_env.parallel_env(action_mode=mode, **QUICK)
        records[mode] = record_episode(env, baselines.make_policy("nn_adaptive", env), seed=0)
    torques = records["torque"].torques
    assert np.abs(torques).max() > 1.0
    np.testing.assert_allclose(records["velocity"].torques, torques, atol=1e-4)
    np.testing.assert_array_equal(records["residual"].torques, torques)


def test_the_vector_envs_residual_reference_restarts_with_each_autoreset_episode():
    """NEXT_STEP autoreset: the step that resets an ended sub-env leaves its reference's
    state alone, and its next episodes are a ParallelEnv's consecutive unseeded episodes."""
    vector = fleet_env.vector_env(num_envs=2, action_mode="residual", max_cycles=15)
    vector.reset(seed=0)
    got = [vector.step(np.zeros((2, 6)))[1][0] for _ in range(47)]
    del got[15], got[30]                              # the autoreset steps: reward 0
    env = fleet_env.parallel_env(action_mode="residual", max_cycles=15)
    expected = []
    for seed in (0, None, None):
        env.reset(seed=seed)
        while env.agents:
            expected.append(sum(env.step({a: np.zeros(2) for a in env.agents})[1].values()))
    np.testing.assert_allclose(got, expected, rtol=1e-12)
