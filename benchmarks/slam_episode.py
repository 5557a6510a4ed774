"""Seconds per whole simulated EKF-SLAM episode of SPEC §5.6 (3,140 predicts, 785 scans), per
data association: the figure the test suite used to assert and now leaves to this benchmark::

    python -m benchmarks.slam_episode                 # prints the table
    python -m benchmarks.slam_episode --output benchmarks/results/slam_episode.md

The episode (:func:`wandering_episode`, also the one of ``tests/test_slam_simulate.py``): 157 s
like S2 at 20 Hz odometry (a 30 s hold, a 5 s ramp to 0.1 m/s, then a weaving drive), a scan
every 4th step, a fresh random world per seed. Each association reports its best and median
over ``--seeds`` runs (the best is the least disturbed by other load on the machine).
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time

# Before numpy loads OpenBLAS (as in tests/conftest.py): the SLAM's small matrices only lose
# from BLAS threads on a shared machine.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

from baselines.jobs import add_output_argument, emit_report, int_at_least
from fleet_env.slam import (
    SMALL_CAR,
    LaserConfig,
    OdometryNoise,
    WorldConfig,
    random_world,
    run_simulated_slam,
    simulate_trajectory,
)

DT = 0.05   # 20 Hz odometry, SPEC §5.6
ASSOCIATIONS = ("known", "nearest")


def wandering_episode(steps: int = 3140) -> tuple[np.ndarray, np.ndarray]:
    """True poses (steps + 1, 3) and inputs (steps, 2) [v, steering] of the S2-like drive."""
    t = np.arange(steps) * DT
    v = np.clip((t - 30.0) / 5.0, 0.0, 1.0) * 0.1
    alpha = 0.35 * np.sin(2 * np.pi * (t - 30.0) / 40.0) * (t > 30.0)
    inputs = np.column_stack([v, alpha])
    return simulate_trajectory(SMALL_CAR, np.array([1.0, 1.0, 0.0]), inputs, DT), inputs


def episode_seconds(association: str, seeds: int, steps: int) -> list[float]:
    """Wall time [s] of one whole episode per seed (world drawn outside the timing)."""
    poses, inputs = wandering_episode(steps)
    times = []
    for seed in range(seeds):
        rng = np.random.default_rng(seed)
        world = random_world(WorldConfig(), rng)
        start = time.perf_counter()
        run_simulated_slam(poses, inputs, DT, world, LaserConfig(), OdometryNoise(), rng,
                           association=association)
        times.append(time.perf_counter() - start)
    return times


def report(seeds: int, steps: int) -> str:
    """The markdown table, one row per association."""
    run_simulated_slam(*wandering_episode(40), DT, random_world(WorldConfig(),
                       np.random.default_rng(0)), LaserConfig(), OdometryNoise(),
                       np.random.default_rng(0))          # warm-up, not timed
    lines = [f"# Simulated EKF-SLAM episode (SPEC §5.6): {steps} predicts, {steps // 4} scans",
             "",
             (f"- machine: {os.cpu_count()} CPUs, {platform.processor() or platform.machine()}, "
              f"python {platform.python_version()}, numpy {np.__version__}; "
              f"{seeds} seeds per association; OPENBLAS_NUM_THREADS="
              f"{os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}"),
             "",
             "| association | best s per episode | median s | us per odometry step (best) |",
             "|---|---:|---:|---:|"]
    for association in ASSOCIATIONS:
        times = episode_seconds(association, seeds, steps)
        best = min(times)
        lines.append(f"| {association} | {best:.3f} | {float(np.median(times)):.3f} | "
                     f"{1e6 * best / steps:.1f} |")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    lines += ["", f"Load average at the end: {load:.2f}."]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.slam_episode",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int_at_least(1), default=3,
                        help="episodes per association")
    parser.add_argument("--steps", type=int_at_least(8), default=3140,
                        help="odometry steps per episode (3140: SPEC §5.6)")
    add_output_argument(parser)
    args = parser.parse_args(argv)
    return emit_report(report(args.seeds, args.steps), args.output)


if __name__ == "__main__":
    sys.exit(main())
