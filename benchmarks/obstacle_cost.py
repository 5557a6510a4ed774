"""What obstacles, contact and the follower lidar cost: the plain task against obstacle worlds,
side by side in one run (issue 13).

``python -m benchmarks.obstacle_cost [--rounds 3] [--steps 200] [--vector-envs 4096]`` steps
the Gymnasium vector env at N = 5 with alternating torques (prepared outside the timing) in

* the plain task (no obstacles: the step the thesis task had before issue 13),
* the forest on S2 (16 static discs, solid bodies) with the 16-beam lidar: the issue's
  reference case, whose agent-steps/s must stay at least 60 % of the plain task's,
* the forest without a sensor, and the lidar alone in an empty world (rays still hit the
  other followers), to split the cost,
* 64 discs (``forest_density=6``) with the lidar, and the forest with 8 and 32 beams: how
  the cost grows with the obstacle count and the beams.

The slices alternate (then reversed) so that a drift in the machine's load hits every case
alike; the table gives the median wall-clock and CPU time per step and the agent-steps/s of
each case relative to the plain task. Writes the section between the ``obstacle-cost``
markers of ``benchmarks/results/throughput.md``.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence

import numpy as np

from benchmarks.fleet_cost import RESULTS, write_section
from benchmarks.throughput_cases import alternated_medians, alternating

BEGIN, END = "<!-- obstacle-cost:begin -->", "<!-- obstacle-cost:end -->"
N = 5
_FOREST = {"obstacles": "forest"}
#: the cases measured: label -> FleetConfig keywords (all on S2, truth localization: the
#: leader's localization is a bank lookup in the step and costs the same in every case)
CASES = {
    "plain": {},
    "forest 16 + lidar 16": {**_FOREST, "follower_sensor": "lidar", "lidar_beams": 16},
    "forest 16, no sensor": dict(_FOREST),
    "lidar 16, no obstacles": {"follower_sensor": "lidar", "lidar_beams": 16},
    "nearest 4, forest 16": {**_FOREST, "follower_sensor": "nearest"},
    "forest 64 + lidar 16": {**_FOREST, "forest_density": 6.0, "forest_gap": 0.0,
                             "follower_sensor": "lidar"},
    "forest 16 + lidar 8": {**_FOREST, "follower_sensor": "lidar", "lidar_beams": 8},
    "forest 16 + lidar 32": {**_FOREST, "follower_sensor": "lidar", "lidar_beams": 32},
}


def vector_stepper(overrides: dict, num_envs: int) -> Callable[[], None]:
    """One step of a vector env of ``num_envs`` S2 episodes with alternating torques."""
    import fleet_env

    env = fleet_env.vector_env(num_envs=num_envs, n_followers=N, localization="truth",
                               **overrides)
    env.reset(seed=0)
    torques = np.random.default_rng(0).uniform(-1, 1, (num_envs, 2 * N)).astype(np.float32)
    actions = alternating([torques, -torques])
    return lambda: env.step(actions())


def measure(rounds: int, steps: int, num_envs: int) -> dict[str, tuple[float, float]]:
    steppers = {label: vector_stepper(overrides, num_envs) for label, overrides in CASES.items()}
    return alternated_medians(steppers, rounds, steps)


def markdown(times: dict[str, tuple[float, float]], args: argparse.Namespace) -> str:
    plain_wall, plain_cpu = times["plain"]
    lines = [BEGIN, "## Obstacles' cost (issue 13)", "",
             f"Vector env, N = {N}, B = {args.vector_envs}, S2, alternating torques; median of "
             f"{args.rounds} slices of {args.steps} steps per case, alternating in one run "
             "(`python -m benchmarks.obstacle_cost`). Relative throughput: the case's "
             "agent-steps/s over the plain task's (the target for the forest with the lidar "
             "is at least 0.60).", "",
             "| case | wall/step [ms] | CPU/step [ms] | throughput vs plain (wall) | (CPU) |",
             "|---|---|---|---|---|"]
    for label, (wall, cpu) in times.items():
        lines.append(f"| {label} | {wall * 1e3:.2f} | {cpu * 1e3:.2f} | "
                     f"{plain_wall / wall:.2f} | {plain_cpu / cpu:.2f} |")
    return "\n".join(lines + ["", END])


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.obstacle_cost",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=3, help="timed slices per case")
    parser.add_argument("--steps", type=int, default=200, help="steps per slice")
    parser.add_argument("--vector-envs", type=int, default=4096, help="B of the vector env")
    parser.add_argument("--no-write", action="store_true", help="print only")
    args = parser.parse_args(argv)
    if min(args.rounds, args.steps, args.vector_envs) < 1:
        parser.error("--rounds, --steps and --vector-envs must be >= 1")
    text = markdown(measure(args.rounds, args.steps, args.vector_envs), args)
    print(text)
    if not args.no_write:
        write_section(text, RESULTS, BEGIN, END)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
