"""What the leader's EKF-SLAM costs the fleet env: whole episodes (reset + every step) with
``localization="truth"``, ``"ekf_slam"`` (pooled realisations, the default) and
``"ekf_slam"`` with a fresh SLAM run per episode (``pool_size=None``), side by side.

    fleet-env slam-overhead                              # prints the table
    python benchmarks/slam_overhead.py --output benchmarks/results/slam_overhead.md

The episodes are interleaved across the three settings (this machine is shared), the
figure is the median episode. The pooled setting is measured warm (every realisation already
computed) and its one-off cost, filling the pool, is reported separately.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")   # small matrices: threads only cost

import numpy as np  # noqa: E402

import fleet_env  # noqa: E402
from baselines.jobs import Job, int_at_least, print_written, progress_bar, usage_errors, write_text  # noqa: E402
from fleet_env.config import SlamSettings  # noqa: E402
from fleet_env.leader_slam import pooled_estimate  # noqa: E402
from fleet_env.scenarios import TrackSpec  # noqa: E402

SETTINGS = {
    "truth": dict(localization="truth"),
    "ekf_slam, pooled (default)": dict(localization="ekf_slam"),
    "ekf_slam, fresh per episode": dict(localization="ekf_slam",
                                        slam=SlamSettings(pool_size=None)),
}


def episode_seconds(env, seed: int, actions: list[dict]) -> tuple[float, int]:
    """Wall time of one whole episode (reset included) and its number of steps."""
    start = time.perf_counter()
    env.reset(seed=seed)
    steps = 0
    while env.agents:
        env.step(actions[steps % 2])
        steps += 1
    return time.perf_counter() - start, steps


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("-n", "--n-followers", dest="n", type=int_at_least(2), default=5,
                        help="followers (default %(default)s)")
    parser.add_argument("--episodes", type=int_at_least(1), default=7,
                        help="episodes per setting (default %(default)s)")
    parser.add_argument("--max-cycles", type=int_at_least(1), default=None, metavar="STEPS",
                        help="cut the episodes to this many steps (default: whole episodes)")
    parser.add_argument("--output", type=Path, metavar="FILE",
                        help="also write the report (markdown) here")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    with usage_errors():
        envs = {name: fleet_env.parallel_env(n_followers=args.n, max_cycles=args.max_cycles, **kw)
                for name, kw in SETTINGS.items()}
    config = envs["ekf_slam, pooled (default)"].config
    rng = np.random.default_rng(0)
    torque = rng.uniform(-1, 1, size=(args.n, 2)).astype(np.float32)
    actions = [{a: torque[i] for i, a in enumerate(config.agents)},
               {a: -torque[i] for i, a in enumerate(config.agents)}]

    spec = TrackSpec.of(config)
    track_steps = envs["truth"].simulator.track.n_steps   # what one SLAM run covers
    times: dict[str, list[float]] = {name: [] for name in envs}
    steps = 0
    with progress_bar(total=config.slam.pool_size + (args.episodes + 1) * len(envs),
                      enabled=not args.no_progress, desc="SLAM pool, episodes",
                      unit="run") as bar:
        fill_start = time.perf_counter()
        for k in range(config.slam.pool_size):      # the pooled setting's one-off cost
            pooled_estimate(spec, config.slam, k)
            bar.update()
        fill = time.perf_counter() - fill_start
        for env in envs.values():                    # compile and warm every path
            episode_seconds(env, 0, actions)
            bar.update()
        for episode in range(args.episodes):
            for name, env in envs.items():
                seconds, steps = episode_seconds(env, 1000 + episode, actions)
                times[name].append(seconds)
                bar.update()

    truth = statistics.median(times["truth"])
    lines = [f"# EKF-SLAM overhead of the fleet env (ParallelEnv, N = {args.n}, "
             f"{config.scenario}, {steps} steps per episode)", "",
             f"- machine: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f} at the end; "
             f"median of {args.episodes} interleaved episodes per setting, reset included",
             f"- pool: {config.slam.pool_size} realisations computed once per track and "
             f"memoised; filling it took {fill:.1f} s ({fill / config.slam.pool_size:.2f} s per "
             f"SLAM run of {track_steps} odometry steps and {track_steps // 4} scans)",
             "", "| leader localization | s per episode | us per step (incl. reset) | "
             "agent-steps/s | vs truth |", "|---|---:|---:|---:|---:|"]
    for name, values in times.items():
        median = statistics.median(values)
        lines.append(f"| {name} | {median:.3f} | {1e6 * median / steps:.1f} | "
                     f"{args.n * steps / median:,.0f} | {100 * truth / median:.0f} % |")
    report = "\n".join(lines) + "\n"
    print(report)
    if args.output is not None:
        print_written([write_text(args.output, report)])
    return 0


JOB = Job(
    name="slam-overhead",
    summary="what the leader's EKF-SLAM costs per episode",
    description="What the leader's EKF-SLAM costs the fleet env: whole episodes (reset + every "
                "step) with truth localization, with EKF-SLAM from the pool of precomputed "
                "realisations (the default) and with a fresh SLAM run per episode, "
                "interleaved; the median episode is reported.",
    examples=["{prog}",
              "{prog} --episodes 3 --output slam_overhead.md"],
    add_arguments=add_arguments, run=run)


if __name__ == "__main__":
    sys.exit(JOB.main(prog="python -m baselines.evaluation.reports.slam_overhead"))
