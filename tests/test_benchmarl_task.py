"""BenchMARL on the fleet: the task's specs and global state, MAPPO, IPPO and MASAC training."""

import math
import shlex
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("benchmarl", reason="needs the 'benchmarl' extra")
torch = pytest.importorskip("torch", reason="needs the 'benchmarl' extra (torch)")

from baselines.training.benchmarl_task import (  # noqa: E402
    FleetTask,
    build_parser,
    fleet_task,
    main,
    run_benchmarl,
)

ROOT = Path(__file__).resolve().parents[1]

#: one BenchMARL iteration: 200 fleet steps from 2 fleets (two 50-step episodes each)
SMALL = dict(frames_per_batch=200, n_envs=2, minibatch_size=100, minibatch_iters=2,
             optimizer_steps=5)


def build_env(task):
    return task.get_env_fun(num_envs=1, continuous_actions=True, seed=0, device="cpu")()


def test_the_task_exposes_the_parallel_envs_global_state():
    task = fleet_task(n_followers=4, max_cycles=20)
    env = build_env(task)
    assert env.observation_spec["state"].shape == (6 * 4 + 12,)
    assert task.state_spec(env)["state"].shape == (36,)
    assert "state" not in task.observation_spec(env).keys()
    assert task.group_map(env) == {"follower": [f"follower_{i}" for i in range(4)]}
    assert task.max_steps(env) == 20
    td = env.rollout(7)
    assert td["next", "state"].shape == (7, 36)
    np.testing.assert_array_equal(td["next", "state"][-1].numpy(),
                                  np.asarray(env.state(), dtype=np.float32))


def test_the_task_config_takes_a_named_task_and_config_fields():
    task = fleet_task("shape_switching", max_cycles=10)       # five followers on S2
    env = build_env(task)
    assert env.observation_spec["state"].shape == (6 * 5 + 12,)
    assert env.config.action_mode == "velocity"                # the default: actions in [-1, 1]
    spec = task.action_spec(env)["follower", "action"]
    assert spec.shape == (5, 2)
    assert torch.equal(spec.space.high, torch.ones(5, 2))
    torque = build_env(fleet_task(n_followers=2, max_cycles=5, action_mode="torque"))
    assert torque.config.action_mode == "torque"
    assert FleetTask.FLEET.get_task().config == {"action_mode": "velocity"}


@pytest.fixture(scope="module")
def mappo(tmp_path_factory):
    return run_benchmarl("mappo", max_frames=400, seed=0, n_followers=3, max_cycles=50,
                         save_folder=tmp_path_factory.mktemp("mappo"), experiment=SMALL)


def test_mappo_trains_two_iterations_with_finite_losses(mappo):
    assert mappo.frames == 400
    assert len(mappo.losses) == 2
    for losses in mappo.losses:
        assert {"loss_objective", "loss_critic", "loss_entropy"} <= set(losses)
        assert all(math.isfinite(value) for value in losses.values()), losses
    assert mappo.losses[0]["loss_critic"] > 0
    assert mappo.finite and mappo.frames_per_second > 0


def test_mappos_centralized_critic_reads_the_global_state(mappo):
    critic = mappo.experiment.losses["follower"].critic_network
    assert critic.in_keys == ["state"]
    assert mappo.experiment.state_spec["state"].shape == (30,)


def test_mappo_logs_its_losses_to_csv(mappo):
    scalars = list(mappo.experiment.folder_name.rglob("train_follower_loss_critic.csv"))
    assert len(scalars) == 1
    rows = scalars[0].read_text().strip().splitlines()
    assert len(rows) == 2


@pytest.mark.parametrize("algorithm, loss", [("ippo", "loss_critic"), ("masac", "loss_qvalue")])
def test_one_iteration_of(algorithm, loss, tmp_path):
    result = run_benchmarl(algorithm, max_frames=200, seed=1, n_followers=2, max_cycles=50,
                           save_folder=tmp_path, experiment=SMALL)
    assert result.frames == 200 and len(result.losses) == 1
    assert math.isfinite(result.losses[0][loss]), result.losses
    if algorithm == "ippo":   # a decentralized critic: each follower's own observation
        critic = result.experiment.losses["follower"].critic_network
        assert critic.in_keys == [("follower", "observation")]


def test_an_unknown_algorithm_and_no_frames_are_refused(tmp_path):
    with pytest.raises(ValueError, match="algorithm: must be one of"):
        run_benchmarl("qmix", save_folder=tmp_path)
    with pytest.raises(ValueError, match="max_frames: must be an integer >= 1"):
        run_benchmarl("mappo", max_frames=0, save_folder=tmp_path)


def test_the_command_line_rejects_an_unknown_algorithm():
    with pytest.raises(SystemExit):
        main(["--algorithm", "dqn"])


def test_the_documented_commands_are_options_of_the_module():
    lines = [line for path in (ROOT / "README.md", ROOT / "docs" / "tutorials" / "benchmarl.md")
             for line in path.read_text().splitlines()
             if line.startswith("python -m baselines.training.benchmarl_task")]
    assert len(lines) >= 3, lines
    for line in lines:
        args = build_parser().parse_args(shlex.split(line)[3:])
        assert args.frames == 6_000, line
