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
included; follower steps are ``n`` times as many. A runner's own rate (its steps over the
seconds inside its ``sample``) falls as runners share the cores; the call's rate also waits
for the slowest runner, as RLlib's synchronous sampling does in ``Algorithm.train``. Its rate
per CPU second (its process's CPU time inside ``sample``) stays put when the cores are the
bound; "cores in use" is the runners' CPU seconds over the call's wall seconds: what the
machine gave them.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from baselines.jobs import add_output_argument, emit_report, int_at_least
from baselines.training.ray_cluster import local_cluster, runner_node_id
from baselines.training.rllib_ppo import RLlibSettings, build_config

RUNNER_COUNTS = (1, 2, 4)
NODE_CPUS = (2, 2)


def runner_ids_spread(algo: Any) -> list[int]:
    """The remote env runner ids, interleaved over their nodes, the head (the driver's) node
    first: a prefix of k runners is spread."""
    group = algo.env_runner_group
    ids = group.healthy_worker_ids()
    nodes = group.foreach_env_runner(runner_node_id, remote_worker_ids=ids,
                                     local_env_runner=False)
    by_node: dict[str, list[int]] = {runner_node_id(): []}
    for runner_id, node in zip(ids, nodes, strict=True):
        by_node.setdefault(node, []).append(runner_id)
    columns = [column for column in by_node.values() if column]
    return [column[i] for i in range(max(map(len, columns))) for column in columns
            if i < len(column)]


@dataclass(frozen=True)
class Sample:
    """One timed call: its wall seconds, and each runner's env steps, wall seconds and CPU
    seconds (of its process) inside ``sample``."""

    seconds: float
    runner_steps: tuple[int, ...]
    runner_seconds: tuple[float, ...]
    runner_cpu: tuple[float, ...]

    @property
    def rate(self) -> float:
        """Env steps of all runners per wall second of the call."""
        return sum(self.runner_steps) / self.seconds

    @property
    def runner_rates(self) -> list[float]:
        return [n / t for n, t in zip(self.runner_steps, self.runner_seconds, strict=True)]

    @property
    def runner_cpu_rates(self) -> list[float]:
        return [n / t for n, t in zip(self.runner_steps, self.runner_cpu, strict=True)]

    @property
    def cores(self) -> float:
        """The CPU cores the runners used together during the call."""
        return sum(self.runner_cpu) / self.seconds


def timed_sample(algo: Any, runner_ids: list[int], steps: int) -> Sample:
    """``runner_ids`` sample ``steps`` env steps each, at once."""
    def sample(env_runner: Any) -> tuple[int, float, float]:
        start, start_cpu = time.perf_counter(), time.process_time()
        episodes = env_runner.sample(num_timesteps=steps)
        return (sum(episode.env_steps() for episode in episodes), time.perf_counter() - start,
                time.process_time() - start_cpu)

    start = time.perf_counter()
    counts = algo.env_runner_group.foreach_env_runner(sample, remote_worker_ids=runner_ids,
                                                      local_env_runner=False)
    seconds = time.perf_counter() - start
    return Sample(seconds, *(tuple(column) for column in zip(*counts, strict=True)))


def measure(steps: int, rounds: int) -> tuple[dict[int, list[Sample]], list[str]]:
    """The timed calls of each runner count, one per round, and the node of each runner."""
    settings = RLlibSettings(num_env_runners=max(RUNNER_COUNTS), spread_nodes=len(NODE_CPUS))
    samples: dict[int, list[Sample]] = {k: [] for k in RUNNER_COUNTS}
    with local_cluster(cpus_per_node=NODE_CPUS):
        algo = build_config(settings).build_algo()
        try:
            order = runner_ids_spread(algo)
            nodes = algo.env_runner_group.foreach_env_runner(
                runner_node_id, remote_worker_ids=order, local_env_runner=False)
            timed_sample(algo, order, steps)           # warm: first episodes, connectors
            for round_ in range(rounds):
                counts = RUNNER_COUNTS if round_ % 2 == 0 else RUNNER_COUNTS[::-1]
                for k in counts:
                    samples[k].append(timed_sample(algo, order[:k], steps))
                    print(f"round {round_ + 1}: {k} runner(s) {samples[k][-1].rate:.0f} env "
                          f"steps/s", flush=True)
        finally:
            algo.stop()
    return samples, nodes


def report(steps: int, rounds: int) -> str:
    load = os.getloadavg()[0]
    start = time.perf_counter()
    samples, nodes = measure(steps, rounds)
    n_followers = dict(RLlibSettings().env)["n_followers"]
    base = statistics.median(s.rate for s in samples[1])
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
             "| vs 1 runner | one runner: env steps/s | per CPU second | cores in use |",
             "|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for k in RUNNER_COUNTS:
        rates = [s.rate for s in samples[k]]
        own = statistics.median(r for s in samples[k] for r in s.runner_rates)
        cpu = statistics.median(r for s in samples[k] for r in s.runner_cpu_rates)
        cores = statistics.median(s.cores for s in samples[k])
        median = statistics.median(rates)
        lines.append(f"| {k} | {len(set(nodes[:k]))} | {median:.0f} | {max(rates):.0f} | "
                     f"{median * n_followers:.0f} | {median / base:.2f}x | {own:.0f} | {cpu:.0f} | "
                     f"{cores:.2f} |")
    lines += ["", (f"This machine's {os.cpu_count()} CPUs bound the scaling: however many "
                   "nodes and runners, at most that many runners sample at one time, and other "
                   "jobs take their share (the load average; \"cores in use\" is what was left "
                   "to the runners); on a real cluster each node adds its own cores."),
              "", (f"Wall time {time.perf_counter() - start:.0f} s (cluster start and algorithm "
                   f"build included); load average at the end {os.getloadavg()[0]:.2f}.")]
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.rllib_scaling",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int_at_least(1), default=1000,
                        help="env steps per runner per timed call")
    parser.add_argument("--rounds", type=int_at_least(1), default=4,
                        help="alternating rounds of the runner counts")
    add_output_argument(parser)
    args = parser.parse_args(argv)
    return emit_report(report(args.steps, args.rounds), args.output)


if __name__ == "__main__":
    sys.exit(main())
