"""Env steps/s and agent-steps/s of the single PettingZoo ParallelEnv for n = 3, 5, 10.

A thin entry to :mod:`benchmarks.throughput` (same measurement: interleaved rounds, median
slice)::

    python -m benchmarks.step_throughput
"""

from __future__ import annotations

import sys

from benchmarks import throughput


def main(argv: list[str] | None = None) -> str:
    cases = throughput.parallel_env_cases()
    throughput.measure([cases], rounds=5, slice_s=0.3, min_steps=3, log=lambda _: None)
    table = throughput.parallel_table(cases)
    print(table)
    return table


if __name__ == "__main__":
    main(sys.argv[1:])
