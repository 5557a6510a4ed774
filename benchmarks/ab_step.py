"""A/B step throughput of two source trees of fleet_env, side by side in one run.

Usage::

    python benchmarks/ab_step.py OLD_ROOT NEW_ROOT [--rounds 5] [--slice 0.5] [--threads 1]

Each round starts one child process per tree (``PYTHONPATH=<root>``, so the child imports that
tree's ``fleet_env`` and ``baselines``), alternating old, new, new, old, ... so that a drift in
the machine's load hits both trees alike. A child builds every case with
:mod:`benchmarks.throughput_cases` (``baselines.throughput_cases`` in a tree from before
the layout of issue 10; the same closures as ``fleet-env bench``), warms it up, then
times ``--slices`` slices of ``--slice`` seconds of each case (interleaved) and reports the
median wall-clock and process CPU time per step. The table gives, per case, the median over
rounds of each tree's times per step and the ratios of the new tree's throughput to the old
one's (> 1: the new tree is faster). On a shared machine the CPU time is the steadier figure
(a process waiting for a core is not charged); with one numba thread the two agree when the
machine is idle.
Before the timed rounds each tree is run once untimed, so that numba's cache is filled; each
child computes the pooled leader-SLAM realisations of its configs before timing (a slice
crosses episode resets, which would otherwise time the first use of a realisation).

Cases: the PettingZoo ParallelEnv (one env) at N = 3, 5, 10 and the Gymnasium vector env at
N = 5, B = 4096.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

CASES = (("parallel_env", 3, 1), ("parallel_env", 5, 1), ("parallel_env", 10, 1),
         ("vector_env", 5, 4096))


def child(root: str, slices: int, slice_s: float) -> None:
    """Time every case in this process (run with PYTHONPATH=root); print JSON
    {case label: [median wall seconds per step, median CPU seconds per step]}."""
    import importlib

    import fleet_env
    try:                        # the cases' home since the layout of issue 10
        throughput_cases = importlib.import_module("benchmarks.throughput_cases")
    except ModuleNotFoundError:  # a tree from before it
        throughput_cases = importlib.import_module("baselines.throughput_cases")
    if not Path(fleet_env.__file__).resolve().is_relative_to(Path(root).resolve()):
        raise SystemExit(f"fleet_env imported from {fleet_env.__file__}, not from {root}")
    steppers = {}
    for n in sorted({n for api, n, _ in CASES if api == "parallel_env"}):
        _fill_slam_pool(throughput_cases.fleet_config(n))
    for api, n, b in CASES:
        step = (throughput_cases.build_fleet_parallel(n) if api == "parallel_env"
                else throughput_cases.build_fleet_vector(n, b))
        for _ in range(20):
            step()
        steppers[label(api, n, b)] = step
    times: dict[str, list[tuple[float, float]]] = {name: [] for name in steppers}
    for _ in range(slices):
        for name, step in steppers.items():
            count, start, cpu = 0, time.perf_counter(), time.process_time()
            while True:
                step()
                count += 1
                elapsed = time.perf_counter() - start
                if count >= 3 and elapsed >= slice_s:
                    break
            times[name].append((elapsed / count, (time.process_time() - cpu) / count))
    print(json.dumps({name: [statistics.median(w for w, _ in t), statistics.median(c for _, c in t)]
                      for name, t in times.items()}))


def _fill_slam_pool(overrides: dict) -> None:
    """Compute every pooled leader-SLAM realisation of a config once, untimed: the episodes a
    slice crosses then reset from the memo, so the figures are the step's and not a 0.5 s
    SLAM run's that a long training run pays once per realisation."""
    from fleet_env.config import make_config
    from fleet_env.leader_slam import pooled_estimate
    from fleet_env.scenarios import TrackSpec

    config = make_config(**overrides)
    if config.localization == "ekf_slam" and config.slam.pool_size is not None:
        for k in range(config.slam.pool_size):
            pooled_estimate(TrackSpec.of(config), config.slam, k)


def label(api: str, n: int, b: int) -> str:
    return f"{api} N={n} B={b}"


def run_child(root: str, args: argparse.Namespace) -> dict[str, list[float]]:
    env = dict(os.environ, PYTHONPATH=root, NUMBA_NUM_THREADS=str(args.threads),
               OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    out = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--child", root,
                          "--slices", str(args.slices), "--slice", str(args.slice)],
                         env=env, capture_output=True, text=True, check=False)
    if out.returncode != 0:
        raise SystemExit(f"child for {root} failed:\n{out.stderr}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def table(old: list[dict[str, list[float]]], new: list[dict[str, list[float]]]) -> str:
    """Markdown table: per case the median over rounds of each tree's wall and CPU time per
    step [us] and the throughput ratios new / old."""
    lines = ["| case | old wall | new wall | new/old (wall) | old CPU | new CPU | new/old (CPU) |",
             "|---|---:|---:|---:|---:|---:|---:|"]
    for api, n, b in CASES:
        name = label(api, n, b)
        cells = []
        for k in (0, 1):                              # wall, CPU
            t_old = statistics.median(r[name][k] for r in old)
            t_new = statistics.median(r[name][k] for r in new)
            cells += [f"{t_old * 1e6:,.1f}", f"{t_new * 1e6:,.1f}", f"{t_old / t_new:.3f}"]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> str:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("old", nargs="?", help="source root of the old tree")
    parser.add_argument("new", nargs="?", help="source root of the new tree")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--slices", type=int, default=3, help="timed slices per case and child")
    parser.add_argument("--slice", type=float, default=0.5, help="seconds per slice")
    parser.add_argument("--threads", type=int, default=1, help="numba threads of the children")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        child(args.child, args.slices, args.slice)
        return ""
    if not (args.old and args.new):
        parser.error("give the OLD and NEW source roots")
    for root in (args.old, args.new):            # fill numba's caches, untimed
        run_child(root, argparse.Namespace(**{**vars(args), "slices": 1, "slice": 0.05}))
    results: dict[str, list[dict[str, float]]] = {args.old: [], args.new: []}
    for r in range(args.rounds):
        order = (args.old, args.new) if r % 2 == 0 else (args.new, args.old)
        for root in order:
            results[root].append(run_child(root, args))
        print(f"round {r + 1}/{args.rounds} done", file=sys.stderr)
    text = table(results[args.old], results[args.new])
    print(f"old = {args.old}, new = {args.new}, {args.rounds} rounds, numba threads = "
          f"{args.threads}, times per step [us]\n\n{text}")
    return text


if __name__ == "__main__":
    main(sys.argv[1:])
