"""The evaluation harness: paired over seeds, reproducible, and able to tell policies apart."""

import csv

import numpy as np
import pytest

import baselines
from baselines.evaluation.catalog import headers
from baselines.evaluation.harness import COLUMNS, main, paired_difference
from baselines.evaluation.metrics import episode_values
from baselines.evaluation.rollout import rollout
from baselines.policies.protocol import BatchedPolicy, EnvSpec
from fleet_env.config import make_config

SHORT = dict(hold_time=15.0, max_cycles=400)     # 20 s of S2: settle, then start moving


class ZeroTorque(BatchedPolicy):
    """A deliberately bad policy: never moves."""

    name = "zero"

    def _torques(self, view):
        return np.zeros(view["relative_position"].shape[:-1] + (2,))


class Diverging(BatchedPolicy):
    """Produces NaN after a few steps, like an adaptive law whose weights blew up."""

    name = "nan"

    def _allocate(self, num_envs):
        self.calls = 0

    def _torques(self, view):
        self.calls += 1
        value = np.nan if self.calls > 3 else 0.0
        return np.full(view["relative_position"].shape[:-1] + (2,), value)


def zero(config):
    return ZeroTorque(EnvSpec.from_env(config))


def test_same_seeds_give_identical_tables(tmp_path):
    kwargs = dict(scenarios="thesis_s2", dynamics=["known", "unknown"], seeds=[3, 4, 5],
                  **SHORT)
    first = baselines.evaluate(["pf_fbl", "nn_adaptive"], **kwargs)
    second = baselines.evaluate(["pf_fbl", "nn_adaptive"], **kwargs)
    assert first.markdown() == second.markdown()
    first.write_csv(tmp_path / "a.csv")
    second.write_csv(tmp_path / "b.csv")
    assert (tmp_path / "a.csv").read_text() == (tmp_path / "b.csv").read_text()
    other = baselines.evaluate(["pf_fbl", "nn_adaptive"], **{**kwargs, "seeds": [6, 7, 8]})
    assert other.markdown() != first.markdown()


def test_cells_are_paired_rollouts_of_the_same_episodes():
    seeds, truth = [0, 1, 2, 3], dict(SHORT, localization="truth")
    result = baselines.evaluate({"C1": "pf_fbl", "C1-FF": "pf_fbl_ff"}, dynamics="known",
                                seeds=seeds, **truth)
    case = result.cases[0]
    config = make_config(scenario="thesis_s2", dynamics="known", **truth)
    direct = episode_values(rollout(config, baselines.make_policy("pf_fbl_ff", config), seeds))
    for key in ("return", "shape_rms_hold", "effort"):
        np.testing.assert_array_equal(result.result(case, "C1-FF").values[key], direct[key])
    # C1 and C1-FF share the hold (no feedforward while the true leader stands still): paired
    # differences of the hold metrics are exactly zero, whatever the seed-to-seed spread
    diff = result.paired(case, "C1-FF", "shape_rms_hold")
    assert diff.mean == pytest.approx(0.0, abs=1e-12)
    assert result.result(case, "C1").summary["shape_rms_hold"].half_width > 0


def test_a_bad_policy_scores_worse_than_c1_on_the_formation_metrics(tmp_path):
    result = baselines.evaluate({"C1": "pf_fbl", "zero torque": zero}, dynamics="known",
                                seeds=range(4), **SHORT)
    case = result.cases[0]
    good, bad = result.result(case, "C1").summary, result.result(case, "zero torque").summary
    for key in ("radius_rms_moving", "spacing_rms_moving", "shape_rms_moving"):
        assert bad[key].mean > 5 * good[key].mean, key
    assert bad["shape_rms_hold"].mean > good["shape_rms_hold"].mean   # both start the same
    assert bad["return"].mean < good["return"].mean
    assert good["settling_time"].count == 4 and bad["settling_time"].count == 0
    worse = result.paired(case, "zero torque", "return")
    assert worse.mean + worse.half_width < 0          # significantly worse, paired
    written = result.write(tmp_path)
    names = sorted(p.name for p in written)
    assert names == ["comparison_thesis_s2_n3_known.png", "evaluation.csv", "evaluation.md"]
    text = (tmp_path / "evaluation.md").read_text()
    assert "| zero torque |" in text and "## thesis_s2, n = 3, known" in text
    for header in headers(COLUMNS):
        assert header in text
    rows = list(csv.DictReader((tmp_path / "evaluation.csv").open()))
    assert [r["policy"] for r in rows] == ["C1", "zero torque"]
    assert float(rows[1]["return_paired_mean"]) == pytest.approx(worse.mean, rel=1e-5)
    assert rows[0]["return_paired_mean"] == ""        # the reference has no difference


def test_a_diverging_policy_is_a_failed_cell_not_a_crash():
    spec_policy = lambda config: Diverging(EnvSpec.from_env(config))  # noqa: E731
    result = baselines.evaluate({"C1": "pf_fbl", "nan": spec_policy}, dynamics="known",
                                seeds=[0, 1], max_cycles=20)
    case = result.cases[0]
    assert result.result(case, "nan").failure.startswith("diverged")
    assert result.paired(case, "nan", "return") is None
    assert "diverged" in result.markdown()


def test_rollout_and_the_parallel_env_fill_the_same_record_bit_for_bit():
    """One record type, one recorder: env b of a batched rollout is the ParallelEnv's record
    of the same seed in every field, SLAM data and the policy's diagnostics included."""
    import dataclasses

    import fleet_env
    from fleet_env.recording import record_episode

    config = make_config(n_followers=3, dynamics="unknown", max_cycles=50,
                         localization="ekf_slam")
    batched = rollout(config, baselines.make_policy("nn_adaptive", config), [3, 11])
    env = fleet_env.parallel_env(config=config)
    single = record_episode(env, baselines.make_policy("nn_adaptive", env), 11,
                            label="nn_adaptive")
    one = batched.episode(1)
    assert np.isfinite(one.nees).any() and one.map_size[0, -1] > 0 and one.diagnostics
    for f in dataclasses.fields(one):
        if f.name in ("wall_time", "mapped_landmarks", "true_landmarks"):
            continue        # landmarks: padded to the batch's largest map, compared below
        a, b = getattr(one, f.name), getattr(single, f.name)
        if isinstance(a, dict):
            assert a.keys() == b.keys(), f.name
            for key in a:
                np.testing.assert_array_equal(a[key], b[key], err_msg=f"{f.name}/{key}")
        else:
            np.testing.assert_array_equal(a, b, err_msg=f.name)
    for mine, theirs in zip(one.landmarks(0), single.landmarks(0)):
        np.testing.assert_array_equal(mine, theirs)


def test_every_metric_has_one_catalog_entry_and_one_format():
    from baselines.evaluation.catalog import (
        CATALOG,
        FLEET_KEYS,
        Metric,
        format_cell,
        metric,
    )
    from baselines.evaluation.metrics import Interval

    config = make_config(scenario="thesis_s2", dynamics="unknown", max_cycles=40)
    record = rollout(config, baselines.make_policy("nn_adaptive", config), [0, 1])
    # NN entries included; the fleet keys only for fleet-managed records
    assert set(episode_values(record)) == set(CATALOG) - set(FLEET_KEYS)
    assert len({m.header for m in CATALOG.values()}) == len(CATALOG)
    assert all(record.window(m.window).shape == record.time.shape for m in CATALOG.values())
    interval = Interval(0.01234, 0.0005, 3, 4)
    assert format_cell("shape_rms_moving", interval) == "12.34 ± 0.50 (3/4)"   # mm
    assert format_cell("w_rise", interval) == "1.2e-02 ± 5.0e-04 (3/4)"
    assert format_cell("settling_time", Interval(np.nan, np.nan, 0, 5)) == ">hold (0/5 settled)"
    assert format_cell("effort", None) == "–"
    with pytest.raises(ValueError, match="no metric"):
        metric("speed")
    with pytest.raises(ValueError, match="window"):
        Metric(key="x", label="x", window="later")


def test_paired_difference_uses_the_per_seed_differences():
    a = np.array([10.0, 20.0, 30.0, np.nan])
    b = np.array([9.0, 19.5, 28.5, 5.0])
    d = paired_difference(a, b)
    assert d.count == 3 and d.mean == pytest.approx(1.0)
    assert d.half_width < np.std(a[:3], ddof=1)       # pairing removes the shared spread
    with pytest.raises(ValueError, match="same seeds"):
        paired_difference(a, b[:2])


def test_bad_arguments_name_the_problem(tmp_path):
    with pytest.raises(ValueError, match="neither a reference policy"):
        baselines.evaluate({"x": "no_such_policy"}, seeds=[0], max_cycles=5)
    with pytest.raises(ValueError, match="scenarios"):
        baselines.evaluate(["pf_fbl"], scenarios="mars", seeds=[0])
    with pytest.raises(ValueError, match="reference"):
        baselines.evaluate(["pf_fbl"], reference="C9", seeds=[0])
    with pytest.raises(ValueError, match="distinct"):
        baselines.evaluate(["pf_fbl"], seeds=[1, 1])
    with pytest.raises(TypeError, match="policies"):
        baselines.evaluate("pf_fbl", seeds=[0])
    with pytest.raises(TypeError, match="unknown config"):
        baselines.evaluate(["pf_fbl"], seeds=[0], no_such_field=1)


def test_command_line_writes_the_table(tmp_path, capsys):
    assert main(["--policy", "pf_fbl", "--policy", "ff=pf_fbl_ff", "--dynamics", "known",
                 "--seeds", "2", "--out", str(tmp_path), "--no-figures"]) == 0
    assert (tmp_path / "evaluation.md").is_file() and (tmp_path / "evaluation.csv").is_file()
    out = capsys.readouterr().out
    assert "| C1 |" in out and "| ff |" in out


def test_a_policy_lacking_a_protocol_member_is_rejected_naming_it():
    import baselines
    from baselines.policies.protocol import POLICY_MEMBERS

    class NoDiagnostics:
        name = "mine"
        agents = ("follower_0", "follower_1", "follower_2")

        def reset(self, seed=None):
            pass

        def act(self, observations):
            return {a: np.zeros(2, np.float32) for a in self.agents}

        def act_batch(self, observations):
            return np.zeros(observations.shape[:2] + (2,))

    with pytest.raises(TypeError, match=r"'mine'.*lacks diagnostics"):
        baselines.evaluate({"mine": NoDiagnostics()}, dynamics="known", seeds=[0])
    with pytest.raises(TypeError, match=r"made by its factory.*lacks diagnostics"):
        baselines.evaluate({"mine": lambda config: NoDiagnostics()}, dynamics="known",
                           seeds=[0])
    assert POLICY_MEMBERS == ("name", "agents", "reset", "act", "act_batch", "diagnostics")
    for name in baselines.POLICIES:      # every reference policy has every member
        env = __import__("fleet_env").parallel_env(n_followers=3)
        assert isinstance(baselines.make_policy(name, env), baselines.Policy)


def test_a_default_evaluation_runs_off_the_training_seeds_and_slam_pool():
    """The cheap half of the check below: evaluation seeds and SLAM pool seed are not
    training's (before: seeds 0-9, slam.seed 0 in both)."""
    from baselines.training.stable_baselines import TrainConfig

    seen = []
    result = baselines.evaluate({"spy": lambda c: seen.append(c) or zero(c)}, dynamics="known",
                                max_cycles=2, localization="truth")
    training = TrainConfig()
    train_seeds = range(training.seed, training.seed + 20_000)   # fleets, eval callback
    assert not set(result.seeds) & set(train_seeds)
    slam_seeds = {c.slam.seed for c in training.train_configs() + [training.eval_config()]}
    assert seen[0].slam.seed not in slam_seeds
    kept = baselines.evaluate({"spy": lambda c: seen.append(c) or zero(c)}, dynamics="known",
                              max_cycles=2, localization="truth", slam_seed=None, seeds=[0])
    assert seen[-1].slam.seed == 0 and kept.seeds == [0]


@pytest.mark.slow
def test_a_default_evaluation_sees_no_training_realisation():
    """Before: evaluate() defaulted to seeds 0-9 and, like training, to the SLAM pool of
    slam.seed = 0, so its leader estimates were the training episodes' own."""
    from baselines.evaluation.harness import FIRST_SEED
    from baselines.training.stable_baselines import TrainConfig
    from fleet_env.leader_slam import pooled_estimate
    from fleet_env.scenarios import TrackSpec

    seen = []

    def spy(config):
        seen.append(config)
        return zero(config)

    steps = 20
    result = baselines.evaluate({"spy": spy}, dynamics="known", max_cycles=steps)
    assert result.seeds == list(range(FIRST_SEED, FIRST_SEED + 10))
    (config,) = seen
    assert config.localization == "ekf_slam" and config.slam.pool_size is not None
    estimates = result.result(result.cases[0], "spy").record.estimate_position[:, 1:steps + 1]
    training = TrainConfig()
    for train_config in training.train_configs() + [training.eval_config()]:
        spec = TrackSpec.of(train_config)
        if spec != TrackSpec.of(config):     # another track: other landmarks and odometry
            assert train_config.slam.seed != config.slam.seed
            continue
        for k in range(train_config.slam.pool_size):
            pool = pooled_estimate(spec, train_config.slam, k).position[1:steps + 1]
            assert not np.any(np.all(np.isclose(estimates, pool), axis=(1, 2))), k
