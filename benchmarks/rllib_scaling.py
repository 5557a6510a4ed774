"""RLlib sampling throughput against the number of env runners on a local 2-node Ray cluster
(issue 15, item 4)::

    python -m benchmarks.rllib_scaling                     # prints the table
    python -m benchmarks.rllib_scaling --output benchmarks/results/rllib_scaling.md

One PPO algorithm of :mod:`baselines.training.rllib_ppo` (its default env: S2, n = 3, 600-step
episodes) with 4 env runners spread over the two nodes of
:func:`baselines.training.ray_cluster.local_cluster` (2 logical CPUs each), two per node. Each
timed call has 1, 2 or 4 of them sample ``--steps`` env steps at once (``EnvRunner.sample``,
exploring, the module's weights as built): 1 runner on the head node, 2 on one node each, 4 on
two each. Idle runners cost nothing, so a subset samples as an algorithm with that many runners
would. The runner counts alternate in each round (forward, then backward) since the machine is
shared; the table gives the median and best of the rounds. Throughput counts env steps (one
step of every follower at once) per second of wall time of the call, the driver's round trip
included; follower steps are ``n`` times as many.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from baselines.jobs import int_at_least, print_written, write_text
from baselines.training.ray_cluster import local_cluster
from baselines.training.rllib_ppo import RLlibSettings, build_config

RUNNER_COUNTS = (1, 2, 4)
NODE_CPUS = (2, 2)


def _node_id(env_runner: Any) -> str:
    import ray

    return ray.get_runtime_context().get_node_id()


def runner_ids_spread(algo: Any) -> list[int]:
    """The remote env runner ids, interleaved over their nodes, the head (the driver's) node
    first: a prefix of k runners is spread."""
    group = algo.env_runner_group
    ids = group.healthy_worker_ids()
    nodes = group.foreach_env_runner(_node_id, remote_worker_ids=ids, local_env_runner=False)
    by_node: dict[str, list[int]] = {_node_id(None): []}
    for runner_id, node in zip(ids, nodes, strict=True):
        by_node.setdefault(node, []).append(runner_id)
    columns = [column for column in by_node.values() if column]
    return [column[i] for i in range(max(map(len, columns))) for column in columns
            if i < len(column)]


def timed_sample(algo: Any, runner_ids: list[int], steps: int) -> tuple[int, float]:
    """Env steps sampled by ``runner_ids`` at once, ``steps`` each, and the wall seconds."""
    def sample(env_runner: Any) -> int:
        return sum(episode.env_steps() for episode in env_runner.sample(num_timesteps=steps))

    start = time.perf_counter()
    counts = algo.env_runner_group.foreach_env_runner(sample, remote_worker_ids=runner_ids,
                                                      local_env_runner=False)
    return sum(counts), time.perf_counter() - start


def measure(steps: int, rounds: int) -> tuple[dict[int, list[float]], list[str]]:
    """Env steps/s of each runner count per round, and the node of each runner."""
    settings = RLlibSettings(num_env_runners=max(RUNNER_COUNTS), spread_nodes=len(NODE_CPUS))
    rates: dict[int, list[float]] = {k: [] for k in RUNNER_COUNTS}
    with local_cluster(cpus_per_node=NODE_CPUS):
        algo = build_config(settings).build_algo()
        try:
            order = runner_ids_spread(algo)
            nodes = algo.env_runner_group.foreach_env_runner(
                _node_id, remote_worker_ids=order, local_env_runner=False)
            timed_sample(algo, order, steps)           # warm: first episodes, connectors
            for round_ in range(rounds):
                counts = RUNNER_COUNTS if round_ % 2 == 0 else RUNNER_COUNTS[::-1]
                for k in counts:
                    sampled, seconds = timed_sample(algo, order[:k], steps)
                    rates[k].append(sampled / seconds)
                    print(f"round {round_ + 1}: {k} runner(s) {sampled / seconds:.0f} env "
                          f"steps/s", flush=True)
        finally:
            algo.stop()
    return rates, nodes


def report(steps: int, rounds: int) -> str:
    load = os.getloadavg()[0]
    start = time.perf_counter()
    rates, nodes = measure(steps, rounds)
    n_followers = dict(RLlibSettings().env)["n_followers"]
    base = statistics.median(rates[1])
    lines = ["# RLlib sampling throughput against env runners, local 2-node Ray cluster "
             "(issue 15)", "",
             (f"- machine: **{os.cpu_count()} CPUs** (physical cores bound the scaling: the "
              f"two nodes' {sum(NODE_CPUS)} logical CPUs share them), "
              f"{platform.processor() or platform.machine()}, python "
              f"{platform.python_version()}; load average {load:.2f} at the start"),
             (f"- `python -m benchmarks.rllib_scaling --steps {steps} --rounds {rounds}`: "
              f"{steps} env steps per runner per call, {rounds} alternating rounds; the env "
              f"runners' nodes, in the order used: "
              f"{', '.join(node[:8] for node in nodes)} (the first is the head node)"),
             "- shared machine: other jobs run; compare the rows of one run", "",
             "| env runners | nodes | env steps/s (median) | best | follower steps/s (median) "
             "| vs 1 runner |", "|---:|---:|---:|---:|---:|---:|"]
    for k in RUNNER_COUNTS:
        median = statistics.median(rates[k])
        lines.append(f"| {k} | {len(set(nodes[:k]))} | {median:.0f} | {max(rates[k]):.0f} | "
                     f"{median * n_followers:.0f} | {median / base:.2f}x |")
    lines += ["", (f"Wall time {time.perf_counter() - start:.0f} s (cluster start and algorithm "
                   f"build included); load average at the end {os.getloadavg()[0]:.2f}.")]
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.rllib_scaling",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int_at_least(1), default=1000,
                        help="env steps per runner per timed call")
    parser.add_argument("--rounds", type=int_at_least(1), default=4,
                        help="alternating rounds of the runner counts")
    parser.add_argument("--output", type=Path, help="also write the table to this file")
    args = parser.parse_args(argv)
    text = report(args.steps, args.rounds)
    print(text, end="")
    if args.output is not None:
        print_written([write_text(args.output, text)])
    return 0


if __name__ == "__main__":
    sys.exit(main())
