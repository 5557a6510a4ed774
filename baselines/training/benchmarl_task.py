"""The fleet as a BenchMARL task: MAPPO, IPPO and MASAC with BenchMARL's own algorithms.

:class:`FleetTask` is a BenchMARL ``Task`` enum (one member, ``FLEET``) whose
:class:`FleetTaskClass` builds TorchRL's ``PettingZooWrapper`` over
``fleet_env.parallel_env`` (:func:`~baselines.training.torchrl_env.make_torchrl_env`): one
group ``"follower"``, continuous actions, and the ParallelEnv's ``state()`` (6N + 12 numbers)
as BenchMARL's global ``"state"``, the input of the centralized critics (MAPPO's value net,
MASAC's Q nets). The task config is ``FleetConfig`` fields plus ``task`` (a named task of
``fleet_env.presets``); :func:`fleet_task` defaults it to ``action_mode="velocity"``, so the
policies act in [-1, 1] (BenchMARL's tanh-normal policies squash into the action bounds; the
velocity mode's inner loop keeps even a random policy's torques sane).

>>> result = run_benchmarl("mappo", max_frames=2_000, max_cycles=100)     # doctest: +SKIP
>>> result.frames_per_second, result.losses                            # doctest: +SKIP

or ``python -m baselines.training.benchmarl_task --algorithm mappo --frames 6000``. Needs the
``benchmarl`` extra. One BenchMARL frame is one step of the whole fleet (N follower steps).
"""

from __future__ import annotations

import argparse
import copy
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from benchmarl.algorithms import IppoConfig, MappoConfig, MasacConfig
from benchmarl.environments import Task
from benchmarl.environments.pettingzoo.common import PettingZooClass
from benchmarl.experiment import Experiment, ExperimentConfig
from benchmarl.experiment.callback import Callback
from benchmarl.models.mlp import MlpConfig
from tensordict import TensorDictBase
from torchrl.envs import EnvBase

from baselines.training.torchrl_env import make_torchrl_env
from fleet_env.validation import check_choice, check_count

#: the BenchMARL algorithm configs :func:`run_benchmarl` runs, by name
ALGORITHMS = {"mappo": MappoConfig, "ippo": IppoConfig, "masac": MasacConfig}
#: what :func:`fleet_task` sets unless told otherwise: normalised actions
DEFAULT_FLEET_CONFIG: dict[str, Any] = {"action_mode": "velocity"}


class FleetTaskClass(PettingZooClass):
    """A fleet task: BenchMARL's PettingZoo task logic (specs of the ``"follower"`` group,
    ``"state"``) on our own env; ``config``: ``FleetConfig`` fields and ``task``."""

    def get_env_fun(self, num_envs: int, continuous_actions: bool, seed: int | None,
                    device: Any) -> Callable[[], EnvBase]:
        """One fleet (BenchMARL batches ``num_envs`` of them in a ``SerialEnv``)."""
        config = copy.deepcopy(self.config)
        return lambda: make_torchrl_env(seed=seed, device=device, **config)

    def supports_continuous_actions(self) -> bool:
        return True

    def supports_discrete_actions(self) -> bool:
        return False

    def has_state(self) -> bool:
        return True

    def has_render(self, env: EnvBase) -> bool:
        return False

    def max_steps(self, env: EnvBase) -> int:
        """The episode length in env steps (``max_cycles`` or the scenario's end)."""
        return int(env.simulator.n_steps)   # TorchRL's wrappers forward to the ParallelEnv

    @staticmethod
    def env_name() -> str:
        return "fleet_env"


class FleetTask(Task):
    """BenchMARL's enum of the fleet's tasks: ``FleetTask.FLEET.get_task({...})``."""

    FLEET = None

    @staticmethod
    def associated_class() -> type[FleetTaskClass]:
        return FleetTaskClass

    def get_task(self, config: dict[str, Any] | None = None) -> FleetTaskClass:
        """The task with ``config`` (no yaml of ours in BenchMARL's conf: ``None`` is
        :data:`DEFAULT_FLEET_CONFIG`)."""
        return FleetTaskClass(name=self.name,
                              config=dict(DEFAULT_FLEET_CONFIG if config is None else config))


def fleet_task(task: str | None = None, **fields: Any) -> FleetTaskClass:
    """The BenchMARL task of ``fleet_env.parallel_env(task=task, **fields)``, velocity actions
    unless ``action_mode`` is given."""
    config = {**DEFAULT_FLEET_CONFIG, **fields}
    if task is not None:
        config["task"] = task
    return FleetTask.FLEET.get_task(config)


def experiment_config(max_frames: int, save_folder: str | Path, frames_per_batch: int = 1_000,
                      n_envs: int = 2, minibatch_size: int = 250, minibatch_iters: int = 4,
                      optimizer_steps: int = 50, lr: float = 3e-4,
                      loggers: Sequence[str] = ("csv",)) -> ExperimentConfig:
    """BenchMARL's default ``ExperimentConfig`` made small and CPU-only: ``frames_per_batch``
    fleet steps per iteration from ``n_envs`` fleets; on-policy: ``minibatch_iters`` passes
    of ``minibatch_size``; off-policy: ``optimizer_steps`` steps of ``minibatch_size``; no
    evaluation, rendering or checkpoints; ``loggers`` (``"csv"`` or none) into
    ``save_folder``."""
    config = ExperimentConfig.get_from_yaml()
    config.sampling_device = config.train_device = config.buffer_device = "cpu"
    config.max_n_frames, config.max_n_iters, config.lr = max_frames, None, lr
    config.on_policy_collected_frames_per_batch = frames_per_batch
    config.on_policy_n_envs_per_worker = n_envs
    config.on_policy_minibatch_size = minibatch_size
    config.on_policy_n_minibatch_iters = minibatch_iters
    config.off_policy_collected_frames_per_batch = frames_per_batch
    config.off_policy_n_envs_per_worker = n_envs
    config.off_policy_train_batch_size = minibatch_size
    config.off_policy_n_optimizer_steps = optimizer_steps
    config.off_policy_memory_size = max(max_frames, frames_per_batch)
    config.evaluation = config.render = False
    config.loggers = list(loggers)
    config.create_json = False
    config.checkpoint_interval, config.checkpoint_at_end = 0, False
    Path(save_folder).mkdir(parents=True, exist_ok=True)
    config.save_folder = str(save_folder)
    return config


def mlp_config(num_cells: Sequence[int] = (64, 64)) -> MlpConfig:
    """A small tanh MLP (BenchMARL's default has 256 x 256) for the policy and the critic."""
    return MlpConfig(num_cells=list(num_cells), layer_class=torch.nn.Linear,
                     activation_class=torch.nn.Tanh)


class LossRecorder(Callback):
    """Keeps, per training iteration, the mean of every ``loss_*`` entry BenchMARL trained."""

    def __init__(self) -> None:
        super().__init__()
        self.losses: list[dict[str, float]] = []

    def on_train_end(self, training_td: TensorDictBase, group: str) -> None:
        self.losses.append({key: float(training_td[key].float().mean())
                            for key in training_td.keys() if key.startswith("loss_")})


@dataclass(frozen=True)
class BenchmarlResult:
    """A finished run: ``frames`` fleet steps in ``seconds`` (collection and training),
    ``losses`` per iteration, the ``experiment`` (its folder, policy and specs)."""

    frames: int
    seconds: float
    losses: list[dict[str, float]]
    experiment: Experiment

    @property
    def frames_per_second(self) -> float:
        return self.frames / self.seconds

    @property
    def finite(self) -> bool:
        """Every recorded loss is finite."""
        return all(math.isfinite(v) for losses in self.losses for v in losses.values())


def run_benchmarl(algorithm: str = "mappo", task: str | None = None, max_frames: int = 6_000,
                  seed: int = 0, save_folder: str | Path = "out/benchmarl",
                  experiment: dict[str, Any] | None = None,
                  **fields: Any) -> BenchmarlResult:
    """Train ``algorithm`` (:data:`ALGORITHMS`) on :func:`fleet_task` ``(task, **fields)`` for
    ``max_frames`` fleet steps (BenchMARL rounds them up to whole iterations);
    ``experiment``: keywords of :func:`experiment_config`."""
    check_choice("algorithm", algorithm, tuple(ALGORITHMS))
    check_count("max_frames", max_frames, 1)
    recorder = LossRecorder()
    run = Experiment(task=fleet_task(task, **fields),
                     algorithm_config=ALGORITHMS[algorithm].get_from_yaml(),
                     model_config=mlp_config(), critic_model_config=mlp_config(), seed=seed,
                     config=experiment_config(max_frames, save_folder, **(experiment or {})),
                     callbacks=[recorder])
    start = time.perf_counter()
    run.run()
    return BenchmarlResult(frames=run.total_frames, seconds=time.perf_counter() - start,
                           losses=recorder.losses, experiment=run)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m baselines.training.benchmarl_task",
                                     description="MAPPO/IPPO/MASAC on the fleet via BenchMARL.")
    parser.add_argument("--algorithm", choices=sorted(ALGORITHMS), default="mappo")
    parser.add_argument("--task", default=None, help="a named task of fleet_env.presets")
    parser.add_argument("--frames", type=int, default=6_000,
                        help="fleet steps to train (rounded up to iterations of 1,000)")
    parser.add_argument("--max-cycles", type=int, default=200, help="episode length [steps]")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="out/benchmarl", help="BenchMARL's save folder")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    result = run_benchmarl(args.algorithm, task=args.task, max_frames=args.frames,
                           seed=args.seed, save_folder=args.out, max_cycles=args.max_cycles)
    last = ", ".join(f"{k} {v:.4g}" for k, v in result.losses[-1].items())
    print(f"{args.algorithm}: {result.frames} frames in {result.seconds:.1f} s "
          f"({result.frames_per_second:.0f} frames/s); last iteration: {last}; "
          f"logs in {result.experiment.folder_name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
