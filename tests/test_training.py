"""Training with Stable-Baselines3: the shared-policy path learns, bundles reload exactly."""

import json

import numpy as np
import pytest

sb3 = pytest.importorskip("stable_baselines3", reason="needs the 'rl' extra (stable-baselines3)")

import baselines  # noqa: E402
import fleet_env  # noqa: E402
from baselines.policies.features import FeatureMap  # noqa: E402
from baselines.policies.learned import BundleInfo, load_policy, read_info, save_bundle  # noqa: E402
from baselines.training.stable_baselines import (  # noqa: E402
    PPOSettings,
    SACSettings,
    TrainConfig,
    main,
    make_shared_env,
    plot_learning_curve,
    train,
)
from fleet_env.config import make_config  # noqa: E402

QUICK = make_config(scenario="thesis_s2", max_cycles=50, localization="truth")


class EpisodeReturns(sb3.common.callbacks.BaseCallback):
    """Collects the VecMonitor episode returns seen while learning."""

    def __init__(self):
        super().__init__()
        self.returns = []

    def _on_step(self) -> bool:
        self.returns += [info["episode"]["r"] for info in self.locals["infos"]
                         if "episode" in info]
        return True


def assert_ppo_learns(vec, steps):
    """PPO on ``vec`` for ``steps``: the last quarter of the training episodes earned clearly
    more than the first. The initial exploration of log_std 0 (5 N m of torque noise) spins
    the robots up: learning shows within a few thousand steps, as PPO turns the noise down
    and starts to brake."""
    model = sb3.PPO("MlpPolicy", vec, n_steps=50, batch_size=200, n_epochs=10,
                    learning_rate=1e-3, seed=0, device="cpu",
                    policy_kwargs=dict(log_std_init=0.0, net_arch=[64, 64]))
    recorder = EpisodeReturns()
    model.learn(steps, callback=recorder)
    returns = np.asarray(recorder.returns)
    k = len(returns) // 4
    assert k >= 10, f"too few episodes ({len(returns)})"
    first, last = returns[:k].mean(), returns[-k:].mean()
    assert last > 0.75 * first, (first, last)        # returns are negative


@pytest.fixture
def one_thread():
    torch = pytest.importorskip("torch")
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def test_ppo_learns_through_the_shared_policy_vec_env(one_thread):
    assert_ppo_learns(make_shared_env(QUICK, n_fleets=4, seed=0), 12_000)


def test_ppo_learns_on_the_mixed_team_id(one_thread):
    import gymnasium as gym
    from stable_baselines3.common.env_util import make_vec_env

    def build():
        env = gym.make("baselines:baselines/MixedTeam-v0", teammates="pf_fbl_ff",
                       config=QUICK)
        unit = np.ones(2, dtype=np.float32)
        return gym.wrappers.RescaleAction(env, -unit, unit)

    assert_ppo_learns(make_vec_env(build, n_envs=4, seed=0), 8_000)


def test_train_writes_bundles_checkpoints_logs_and_a_curve(tmp_path, one_thread):
    config = TrainConfig(total_timesteps=3_000, curriculum=((0.5, 30), (0.5, 60)),
                         eval_task=(("scenario", "thesis_s2"), ("max_cycles", 80)),
                         eval_freq=1_500, checkpoint_freq=1_500, progress_bar=False,
                         ppo=PPOSettings(n_fleets=2, n_steps=64, batch_size=128, n_epochs=2))
    result = train(config, tmp_path)
    # whole rollouts of 2 fleets x 3 followers x 64 steps: 3,000 -> 3,072
    assert result.timesteps == config.planned_timesteps == 3_072 and result.wall_time > 0
    # evaluations: untrained, the callback's every 1,500 steps, the end (x 2 fleets x 3)
    assert result.eval_returns.shape == (4, 6)
    np.testing.assert_array_equal(result.eval_timesteps, [0, 1_500, 3_000, 3_072])
    assert sorted(p.name for p in (tmp_path / "checkpoints").iterdir()) == [
        "ppo_1500_steps.zip", "ppo_3000_steps.zip", "ppo_vecnormalize_1500_steps.pkl",
        "ppo_vecnormalize_3000_steps.pkl"]
    assert any((tmp_path / "tb").rglob("events.out.tfevents.*"))
    assert result.curve is not None and result.curve.stat().st_size > 1000
    assert read_info(result.final) == BundleInfo(algorithm="ppo", view="shared",
                                                 action_scale=5.0, observation_size=24,
                                                 n_followers=3, observation_frame="body",
                                                 env={"max_cycles": 80})
    assert (result.best / "vecnormalize.pkl").is_file()
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["timesteps"] == result.timesteps
    assert summary["config"]["curriculum"] == [[0.5, 30], [0.5, 60]]


def test_a_saved_bundle_reloads_and_acts_identically(tmp_path):
    env = make_shared_env(QUICK, n_fleets=2, seed=1)
    model = sb3.PPO("MlpPolicy", env, n_steps=32, batch_size=64, n_epochs=1, seed=1,
                    device="cpu")
    model.learn(256)                                  # moves the VecNormalize statistics
    info = BundleInfo(algorithm="ppo", view="shared", action_scale=5.0, observation_size=24,
                      n_followers=3, observation_frame="body")
    save_bundle(tmp_path, model, info, env)
    import zipfile
    assert "tensorboard_log" not in zipfile.ZipFile(tmp_path / "model.zip").read("data").decode()
    policy = load_policy(tmp_path, QUICK)
    fleet = fleet_env.parallel_env(config=QUICK)
    raw = np.stack(list(fleet.reset(seed=0)[0].values()))[None]        # (1, 3, 24), world
    # the in-memory model through the training preprocessing: body frame, then VecNormalize
    expected, _ = model.predict(env.normalize_obs(FeatureMap("body", 4)(raw[0])),
                                deterministic=True)
    np.testing.assert_allclose(policy.act_batch(raw)[0], np.clip(5.0 * expected, -5, 5),
                               rtol=1e-6, atol=1e-6)
    again = load_policy(tmp_path, QUICK)
    np.testing.assert_array_equal(again.act_batch(raw), policy.act_batch(raw))
    # and in an evaluation, twice: identical tables
    first = baselines.evaluate({"ppo": tmp_path}, dynamics="known", seeds=[0, 1],
                               max_cycles=40).markdown()
    assert first == baselines.evaluate({"ppo": tmp_path}, dynamics="known", seeds=[0, 1],
                                       max_cycles=40).markdown()


def test_bundles_refuse_envs_they_were_not_trained_for(tmp_path):
    env = make_shared_env(QUICK, n_fleets=1, seed=0)
    model = sb3.PPO("MlpPolicy", env, n_steps=16, batch_size=16, n_epochs=1, device="cpu")
    info = BundleInfo(algorithm="ppo", view="shared", action_scale=5.0, observation_size=24,
                      n_followers=3)
    save_bundle(tmp_path, model, info, None)
    with pytest.raises(ValueError, match="size 24"):
        load_policy(tmp_path, make_config(n_neighbors=2))
    with pytest.raises(FileNotFoundError, match="not a policy bundle"):
        load_policy(tmp_path / "missing", QUICK)
    with pytest.raises(ValueError, match="view"):
        BundleInfo(algorithm="ppo", view="both", action_scale=5.0, observation_size=24,
                   n_followers=3)


@pytest.mark.slow
def test_sac_trains_on_the_centralized_id(tmp_path, one_thread):
    config = TrainConfig(algorithm="sac", total_timesteps=600, curriculum=((1.0, 50),),
                         eval_task=(("scenario", "thesis_s2"), ("max_cycles", 50)),
                         eval_freq=300, checkpoint_freq=600, progress_bar=False,
                         tensorboard=False,
                         sac=SACSettings(learning_starts=100, batch_size=64, net_arch=(32,)))
    result = train(config, tmp_path)
    assert result.eval_returns.shape == (3, 2)        # untrained, 300, 600 x 2 fleet episodes
    policy = load_policy(result.final, QUICK)
    assert policy.centralized and not policy.decentralized
    torques = policy.act_batch(np.zeros((2, 3, 24), dtype=np.float32) + 0.1)
    assert torques.shape == (2, 3, 2) and np.all(np.abs(torques) <= 5.0)


def test_config_validation_names_the_field():
    with pytest.raises(ValueError, match="algorithm"):
        TrainConfig(algorithm="dqn")
    with pytest.raises(ValueError, match="curriculum"):
        TrainConfig(curriculum=((0.5, 100),))
    with pytest.raises(ValueError, match="ppo.gamma"):
        PPOSettings(gamma=1.5)
    with pytest.raises(ValueError, match="observation_frame"):
        TrainConfig(observation_frame="polar")
    with pytest.raises(TypeError, match="unknown config"):
        TrainConfig(train_task=(("no_such_field", 1),))
    # 50,000 requested: 5 whole rollouts of 16 x 3 x 256 = 12,288, spread over the stages
    config = TrainConfig(total_timesteps=50_000)
    assert config.rollout_timesteps == 12_288 and config.planned_timesteps == 61_440
    assert config.stage_timesteps() == [0, 12_288, 12_288, 12_288, 24_576]
    assert "50,000 requested, 61,440 trained" in config.rounding_note()
    assert TrainConfig(total_timesteps=12_288).rounding_note() == ""
    assert TrainConfig(algorithm="sac", total_timesteps=5).planned_timesteps == 6   # 2 envs


def test_a_short_run_trains_what_it_says_and_still_evaluates(tmp_path, capsys, one_thread):
    """Shorter than eval_freq: an evaluation of the untrained and of the final policy, a
    learning curve, and one progress bar over the whole run that ends at what was trained
    (it used to restart per curriculum stage and read e.g. 12,288/5,000)."""
    config = TrainConfig(total_timesteps=1_000, eval_task=(("scenario", "thesis_s2"),
                                                           ("max_cycles", 40)),
                         tensorboard=False, progress_bar=True,
                         ppo=PPOSettings(n_fleets=2, n_steps=64, batch_size=128, n_epochs=1))
    result = train(config, tmp_path)
    assert result.timesteps == config.planned_timesteps == 1_152           # 3 x 384
    np.testing.assert_array_equal(result.eval_timesteps, [0, 1_152])
    assert result.curve is not None and result.curve.is_file() and result.best is not None
    bars = capsys.readouterr().err
    assert "1.15k/1.15k" in bars and "/1.00k" not in bars
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert (summary["requested_timesteps"], summary["timesteps"]) == (1_000, 1_152)


def test_command_line_scenario_and_set_reach_the_config(tmp_path, capsys):
    import argparse

    from baselines.cli import main as cli
    from baselines.training.stable_baselines import JOB, config_from_args

    parser = JOB.configure(argparse.ArgumentParser())
    args = parser.parse_args(["--out", str(tmp_path), "--scenario", "thesis_s1", "--scenario",
                              "static", "--set", "hold_time=1", "--set", "formation_side=2.0"])
    config = config_from_args(args)
    assert [c.scenario for c in config.train_configs()] == ["thesis_s1", "static"]
    assert all(c.hold_time == 1 and c.formation_side == 2.0 for c in config.train_configs())
    assert all(c.tail_time == 10.0 for c in config.train_configs())   # the training default
    evaluation = config.eval_config()
    assert (evaluation.scenario, evaluation.hold_time, evaluation.formation_side) == ("thesis_s1", 1, 2.0)
    for bad, argument in ((["--set", "n_followers=4"], "--n-followers"),
                          (["--set", "hold_time=-1"], "hold_time")):
        with pytest.raises(SystemExit) as exit_:
            cli(["train", "--out", str(tmp_path)] + bad)
        assert exit_.value.code == 2
        assert argument in capsys.readouterr().err.strip().splitlines()[-1]


def test_learning_curve_plot_checks_shapes():
    fig = plot_learning_curve(np.array([1, 2]), np.array([[-3.0, -2.0], [-1.0, -1.5]]),
                              baselines={"C1": -1.0})
    assert len(fig.axes) == 1
    with pytest.raises(ValueError, match="returns"):
        plot_learning_curve(np.array([1, 2]), np.array([1.0, 2.0]))


def test_command_line_trains(tmp_path, capsys, one_thread):
    assert main(["--out", str(tmp_path), "--timesteps", "600", "--n-fleets", "2",
                 "--eval-freq", "100000", "--checkpoint-freq", "100000", "--no-progress",
                 "--no-tensorboard"]) == 0
    assert "trained" in capsys.readouterr().out
    assert (tmp_path / "final" / "model.zip").is_file()


def test_concat_vec_env_is_its_parts_side_by_side():
    import fleet_env as fe
    from baselines.training.vec_wrappers import ConcatVecEnv

    s1 = make_config(scenario="thesis_s1", max_cycles=7, localization="truth")
    s2 = make_config(scenario="thesis_s2", max_cycles=5, localization="truth")
    both = ConcatVecEnv([fe.sb3_vec_env(num_envs=1, config=s1),
                         fe.sb3_vec_env(num_envs=2, config=s2)])
    alone = [fe.sb3_vec_env(num_envs=1, config=s1), fe.sb3_vec_env(num_envs=2, config=s2)]
    assert both.num_envs == 9
    both.seed(3)
    alone[0].seed(3)
    alone[1].seed(1003)
    np.testing.assert_array_equal(both.reset(), np.concatenate([a.reset() for a in alone]))
    rng = np.random.default_rng(0)
    for _ in range(8):                       # through both parts' episode ends
        actions = rng.uniform(-1, 1, (9, 2)).astype(np.float32)
        obs, rewards, dones, infos = both.step(actions)
        parts = [alone[0].step(actions[:3]), alone[1].step(actions[3:])]
        np.testing.assert_array_equal(obs, np.concatenate([p[0] for p in parts]))
        np.testing.assert_array_equal(rewards, np.concatenate([p[1] for p in parts]))
        np.testing.assert_array_equal(dones, np.concatenate([p[2] for p in parts]))
        assert len(infos) == 9
    assert both.get_attr("num_fleets") == [1] * 3 + [2] * 6
    with pytest.raises(ValueError, match="same spaces"):
        ConcatVecEnv([fe.sb3_vec_env(num_envs=1, config=s1),
                      fe.sb3_vec_env(num_envs=1, n_neighbors=2, max_cycles=5)])


def test_training_fleets_are_split_over_the_scenarios():
    config = TrainConfig()
    assert [c.scenario for c in config.train_configs(0)] == ["thesis_s1", "thesis_s2"]
    assert all(c.max_cycles == 100 and c.hold_time == 3.0 for c in config.train_configs(0))
    assert all(c.max_cycles == 1600 for c in config.train_configs(-1))
    env = make_shared_env(config.train_configs(0), n_fleets=3, seed=0)
    assert env.num_envs == 9
    with pytest.raises(ValueError, match="n_fleets"):
        make_shared_env(config.train_configs(0), n_fleets=1, seed=0)
    with pytest.raises(ValueError, match="train_scenarios"):
        TrainConfig(train_scenarios=())


def test_evaluate_takes_a_plain_sb3_zip(tmp_path):
    """``fleet-env evaluate --policy LABEL=model.zip``: a model saved by SB3 itself (no
    bundle, no VecNormalize) on the env's own spaces, PPO shared or SAC centralized."""
    import gymnasium as gym

    from baselines.policies.learned import load_model

    shared = sb3.PPO("MlpPolicy", fleet_env.sb3_vec_env(num_envs=1, config=QUICK), n_steps=16,
                     batch_size=16, n_epochs=1, seed=0, device="cpu")
    shared.save(tmp_path / "shared.zip")
    central = sb3.SAC("MlpPolicy", gym.make("fleet_env/LeaderFollower-v0", config=QUICK),
                      learning_starts=10_000, seed=0, device="cpu")
    central.save(tmp_path / "central.zip")
    policy = load_model(tmp_path / "shared.zip", QUICK)
    assert not policy.centralized and policy.action_scale == 1.0     # actions are torques
    assert load_model(tmp_path / "central.zip", QUICK).centralized
    obs = np.random.default_rng(0).normal(size=(2, 3, 24)).astype(np.float32)
    expected = shared.predict(obs.reshape(6, 24), deterministic=True)[0].reshape(2, 3, 2)
    np.testing.assert_allclose(policy.act_batch(obs), expected, rtol=1e-6)
    # what `fleet-env evaluate --policy ppo-raw=shared.zip` hands to evaluate (short episodes)
    result = baselines.evaluate({"ppo-raw": str(tmp_path / "shared.zip"),
                                 "sac-raw": tmp_path / "central.zip"}, dynamics="known",
                                seeds=[0], keep_records=0, config=QUICK, max_cycles=20)
    assert not any(cell.failure for cell in result.results.values())
    assert "| ppo-raw |" in result.markdown() and "| sac-raw |" in result.markdown()
    with pytest.raises(ValueError, match="size 24"):
        load_model(tmp_path / "shared.zip", make_config(QUICK, n_neighbors=1))
    (tmp_path / "junk.zip").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="not a Stable-Baselines3 model"):
        load_model(tmp_path / "junk.zip", QUICK)
