"""Ray RLlib multi-agent PPO on the fleet's PettingZoo ParallelEnv, one policy shared by all
followers: runs on this machine, and unchanged on a Ray cluster.

``train_rllib(RLlibSettings(...))`` or ``python -m baselines.training.rllib_ppo --iterations 20``.
RLlib's own pieces do the work: ``ParallelPettingZooEnv`` wraps ``fleet_env.parallel_env``,
``multi_agent(policy_mapping_fn=...)`` maps every follower to the module ``"shared"``
(parameter sharing), ``normalize_actions`` lets the Gaussian act in [-1, 1] and rescales to
the torque bounds, and the ``MeanStdFilter`` connector normalises observations.

On a cluster: start Ray there (``ray start --head`` on the head node, ``ray start
--address=HEAD:6379`` on the others), then either run this module on a cluster node with
``--address auto``, or from a laptop through Ray Client with ``--address ray://HEAD:10001``,
and raise ``--env-runners`` to the number of CPUs to sample on. Every node needs this project
installed (``pip install -e '.[rllib]'``), since env runners build the env there. Without
``--address``, Ray starts a local instance with ``--num-cpus`` CPUs.

Spreading the env runners over the nodes: start every node with one unit of the custom
resource ``fleet_sampler`` (``ray start ... --resources='{"fleet_sampler": 1}'``) and pass
``--spread-nodes`` (the number of such nodes); each runner then asks for a share of it, so no
node holds more than ``ceil(runners / nodes)`` of them. ``--local-nodes 2`` starts such a
cluster on this machine (:func:`baselines.training.ray_cluster.local_cluster`: a head and a
worker node, separate Ray node processes, ``--num-cpus`` CPUs each) and spreads over it. The
result lists the Ray node id of every env runner (``RLlibResult.env_runner_nodes``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from baselines.training.ray_cluster import local_cluster, runner_node_id, spread_resources
from fleet_env.config import make_config
from fleet_env.validation import check_count, check_counts, check_probability

ENV_NAME = "fleet_env_parallel"
SHARED_MODULE = "shared"


def env_creator(env_config: dict[str, Any]):
    """The RLlib ``MultiAgentEnv`` of a fleet: ``FleetConfig`` fields in ``env_config``."""
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    import fleet_env

    return ParallelPettingZooEnv(fleet_env.parallel_env(**dict(env_config)))


def shared_policy(agent_id: str, *args: Any, **kwargs: Any) -> str:
    """RLlib policy mapping: every follower acts with the one shared module."""
    return SHARED_MODULE


@dataclass(frozen=True, kw_only=True)
class RLlibSettings:
    """An RLlib PPO run.

    Attributes
    ----------
    env : ``FleetConfig`` overrides (pairs) of the training episodes (default: S2, n = 3,
        30 s episodes: a sampling-speed compromise for an example).
    iterations : training iterations (each samples ``train_batch_size`` agent steps).
    num_env_runners : remote sampling actors (0: sample in the driver);
        ``envs_per_runner`` envs each.
    spread_nodes : 0, or spread the env runners over this many nodes, each started with one
        unit of the custom resource ``fleet_sampler``
        (:func:`baselines.training.ray_cluster.spread_resources`).
    train_batch_size, minibatch_size, num_epochs, lr, gamma, lambda_ : PPO (RLlib names).
    hidden : the shared module's MLP layer sizes. seed : RLlib's seed.
    """

    env: tuple[tuple[str, Any], ...] = (("n_followers", 3), ("scenario", "thesis_s2"),
                                        ("max_cycles", 600))
    iterations: int = 20
    num_env_runners: int = 1
    envs_per_runner: int = 1
    spread_nodes: int = 0
    train_batch_size: int = 8000
    minibatch_size: int = 512
    num_epochs: int = 10
    lr: float = 3e-4
    gamma: float = 0.99
    lambda_: float = 0.95
    hidden: tuple[int, ...] = (128, 128)
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("iterations", "envs_per_runner", "train_batch_size", "minibatch_size",
                     "num_epochs"):
            check_count(name, getattr(self, name), 1)
        check_count("num_env_runners", self.num_env_runners, 0)
        check_count("spread_nodes", self.spread_nodes, 0)
        if self.spread_nodes and not self.num_env_runners:
            raise ValueError("invalid field 'spread_nodes': there are no env runners to spread "
                             "(num_env_runners is 0)")
        if self.minibatch_size > self.train_batch_size:
            raise ValueError(f"invalid field 'minibatch_size': {self.minibatch_size} is larger "
                             f"than train_batch_size {self.train_batch_size}")
        for name in ("lr", "gamma", "lambda_"):
            check_probability(name, getattr(self, name), allow_zero=False)
        check_counts("hidden", self.hidden)
        make_config(**dict(self.env))   # validates the env overrides


def runner_resources(settings: RLlibSettings) -> dict[str, float]:
    """The custom Ray resources each env runner asks for (none unless spread over nodes)."""
    if not settings.spread_nodes:
        return {}
    return spread_resources(settings.num_env_runners, settings.spread_nodes)


def build_config(settings: RLlibSettings):
    """The RLlib ``PPOConfig`` of a run (new API stack: RLModule, Learner, EnvRunner)."""
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.connectors.env_to_module import MeanStdFilter
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig
    from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec
    from ray.tune.registry import register_env

    register_env(ENV_NAME, env_creator)
    return (
        PPOConfig()
        .environment(ENV_NAME, env_config=dict(settings.env), normalize_actions=True)
        .env_runners(num_env_runners=settings.num_env_runners,
                     num_envs_per_env_runner=settings.envs_per_runner,
                     custom_resources_per_env_runner=runner_resources(settings),
                     env_to_module_connector=lambda env, spaces=None, device=None:
                         MeanStdFilter(multi_agent=True))
        .multi_agent(policies={SHARED_MODULE}, policy_mapping_fn=shared_policy)
        .rl_module(rl_module_spec=MultiRLModuleSpec(rl_module_specs={
            SHARED_MODULE: RLModuleSpec(model_config=DefaultModelConfig(
                fcnet_hiddens=list(settings.hidden), fcnet_activation="tanh"))}))
        .training(train_batch_size_per_learner=settings.train_batch_size,
                  minibatch_size=settings.minibatch_size, num_epochs=settings.num_epochs,
                  lr=settings.lr, gamma=settings.gamma, lambda_=settings.lambda_)
        .debugging(seed=settings.seed)
    )


@dataclass
class RLlibResult:
    """Per-iteration summaries (mean episode return of all agents, timesteps, seconds) and
    the Ray node id each env runner ran on (the driver's, without remote runners)."""

    settings: RLlibSettings
    env_runner_nodes: list[str] = field(default_factory=list)
    returns: list[float] = field(default_factory=list)
    timesteps: list[int] = field(default_factory=list)
    seconds: list[float] = field(default_factory=list)
    checkpoint: Path | None = None


def _episode_return(result: dict[str, Any]) -> float:
    runners = result.get("env_runners", {})
    value = runners.get("episode_return_mean", float("nan"))
    return float(value) if value is not None else float("nan")


def env_runner_nodes(algo: Any) -> list[str]:
    """The Ray node id of each remote env runner of ``algo`` (of its local one if none)."""
    local = algo.config.num_env_runners == 0
    return list(algo.env_runner_group.foreach_env_runner(runner_node_id,
                                                             local_env_runner=local))


def train_rllib(settings: RLlibSettings, *, address: str | None = None, num_cpus: int | None = 2,
                out: str | Path | None = None, verbose: bool = True) -> RLlibResult:
    """Train for ``settings.iterations`` iterations. Connects to the Ray cluster at
    ``address`` (``"auto"``, ``"HOST:6379"`` or ``"ray://HOST:10001"``) or, when Ray is not
    running yet and ``address`` is None, starts a local instance with ``num_cpus`` CPUs (and
    shuts it down afterwards). With ``out``, saves the final checkpoint there."""
    import ray

    started = False
    if not ray.is_initialized():
        ray.init(address=address, num_cpus=None if address else num_cpus,
                 include_dashboard=False, log_to_driver=verbose)
        started = True
    algo = None
    result = RLlibResult(settings)
    try:
        algo = build_config(settings).build_algo()
        result.env_runner_nodes = env_runner_nodes(algo)
        if verbose:
            print(f"env runners on {len(set(result.env_runner_nodes))} node(s): "
                  f"{result.env_runner_nodes}", flush=True)
        for iteration in range(settings.iterations):
            start = time.perf_counter()
            stats = algo.train()
            result.seconds.append(time.perf_counter() - start)
            result.returns.append(_episode_return(stats))
            result.timesteps.append(int(stats.get("num_env_steps_sampled_lifetime", 0)))
            if verbose:
                print(f"iteration {iteration + 1}/{settings.iterations}: episode return "
                      f"{result.returns[-1]:.1f}, {result.seconds[-1]:.1f} s", flush=True)
        if out is not None:
            out = Path(out).resolve()
            out.mkdir(parents=True, exist_ok=True)
            result.checkpoint = Path(algo.save_to_path(str(out / "checkpoint")))
            (out / "summary.json").write_text(json.dumps(
                {"settings": asdict(settings), "env_runner_nodes": result.env_runner_nodes,
                 "returns": result.returns,
                 "timesteps": result.timesteps, "seconds": result.seconds}, indent=2) + "\n")
    finally:
        if algo is not None:
            algo.stop()
        if started:
            ray.shutdown()
    return result


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``python -m baselines.training.rllib_ppo``."""
    defaults = RLlibSettings()
    parser = argparse.ArgumentParser(prog="python -m baselines.training.rllib_ppo",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--address", default=None,
                        help="Ray cluster address: auto, HOST:6379 or ray://HOST:10001 "
                             "(default: start Ray locally)")
    parser.add_argument("--num-cpus", type=int, default=2,
                        help="CPUs of a local Ray (of each node with --local-nodes)")
    parser.add_argument("--local-nodes", type=int, default=0,
                        help="start a local Ray cluster of this many nodes and spread the env "
                             "runners over them (ray.cluster_utils.Cluster)")
    parser.add_argument("--spread-nodes", type=int, default=defaults.spread_nodes,
                        help="spread the env runners over this many nodes of the cluster at "
                             "--address, each started with --resources='{\"fleet_sampler\": 1}'")
    parser.add_argument("--iterations", type=int, default=defaults.iterations)
    parser.add_argument("--env-runners", type=int, default=defaults.num_env_runners)
    parser.add_argument("--envs-per-runner", type=int, default=defaults.envs_per_runner)
    parser.add_argument("--n-followers", type=int, default=3)
    parser.add_argument("--dynamics", choices=("known", "unknown"), default="known")
    parser.add_argument("--max-cycles", type=int, default=dict(defaults.env)["max_cycles"])
    parser.add_argument("--train-batch-size", type=int, default=defaults.train_batch_size)
    parser.add_argument("--seed", type=int, default=defaults.seed)
    parser.add_argument("--out", default=None, help="folder for the final checkpoint")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    settings = RLlibSettings(
        env=(("n_followers", args.n_followers), ("scenario", "thesis_s2"),
             ("dynamics", args.dynamics), ("max_cycles", args.max_cycles)),
        iterations=args.iterations, num_env_runners=args.env_runners,
        envs_per_runner=args.envs_per_runner, train_batch_size=args.train_batch_size,
        spread_nodes=args.local_nodes or args.spread_nodes, seed=args.seed)
    if args.local_nodes:
        if args.address:
            raise SystemExit("--local-nodes starts its own cluster: drop --address")
        with local_cluster(cpus_per_node=[args.num_cpus] * args.local_nodes):
            result = train_rllib(settings, out=args.out)
    else:
        result = train_rllib(settings, address=args.address, num_cpus=args.num_cpus,
                             out=args.out)
    print(f"episode return per iteration: {[round(r, 1) for r in result.returns]}"
          + (f"; checkpoint {result.checkpoint}" if result.checkpoint else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
