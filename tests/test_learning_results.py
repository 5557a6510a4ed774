"""The committed learned policies (benchmarks/results/learning) load, act, and have learned."""

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3", reason="needs the 'rl' extra (stable-baselines3)")

import baselines  # noqa: E402
from baselines.policies.learned import read_info  # noqa: E402
from baselines.policies.protocol import BatchedPolicy, EnvSpec  # noqa: E402
from fleet_env.config import make_config  # noqa: E402

RESULTS = Path(__file__).resolve().parents[1] / "benchmarks" / "results" / "learning"
BUNDLES = sorted(p for p in RESULTS.glob("ppo_*") if p.is_dir())


class ZeroTorque(BatchedPolicy):
    name = "zero"

    def _torques(self, view):
        return np.zeros(view["relative_position"].shape[:-1] + (2,))


def test_the_six_bundles_are_there():
    assert [p.name for p in BUNDLES] == [f"ppo_{d}_s{s}" for d in ("known", "unknown")
                                         for s in range(3)]


@pytest.mark.parametrize("bundle", BUNDLES, ids=lambda p: p.name)
def test_bundle_loads_and_acts_within_the_torque_limit(bundle):
    info = read_info(bundle)
    assert info.view == "shared" and info.observation_frame == "body"
    config = make_config(scenario="thesis_s2")
    policy = baselines.load_policy(bundle, config)
    env = baselines.MixedTeamEnv(teammates="pf_fbl_ff", config=config).fleet
    obs, _ = env.reset(seed=0)
    actions = policy.act(obs)
    assert all(np.isfinite(a).all() and np.abs(a).max() <= 5.0 for a in actions.values())


def test_the_best_known_policy_holds_a_formation_a_do_nothing_policy_does_not():
    result = baselines.evaluate(
        {"ppo": RESULTS / "ppo_known_s0", "zero": lambda c: ZeroTorque(EnvSpec.from_env(c))},
        dynamics="known", seeds=[5, 6], reference="zero", max_cycles=800)   # 40 s, moving
    case = result.cases[0]
    ppo = result.result(case, "ppo").summary
    zero = result.result(case, "zero").summary
    assert ppo["shape_rms_moving"].mean < 0.2 < zero["shape_rms_moving"].mean     # [m]
    assert result.paired(case, "ppo", "return").mean > 0


@pytest.mark.slow
def test_the_study_job_evaluates_bundles_and_draws_the_curves(tmp_path, capsys):
    import shutil

    from baselines.training.learning_study import main

    for bundle in BUNDLES:
        shutil.copytree(bundle, tmp_path / bundle.name)
    assert main(["--out", str(tmp_path), "--skip-training", "--seeds", "2"]) == 0
    assert "| PPO known-trained s0 |" in capsys.readouterr().out
    for name in ("evaluation.md", "evaluation.csv", "learning_curves.png",
                 "comparison_thesis_s2_n3_known.png", "comparison_thesis_s2_n3_unknown.png"):
        assert (tmp_path / name).stat().st_size > 0, name
