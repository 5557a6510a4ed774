"""What fleet management costs: the plain task against one with a schedule, a failure and a
lossy leader link, side by side in one run.

``python -m benchmarks.fleet_cost [--rounds 3] [--vector-envs 4096]`` times whole episodes
(3,145 steps of the thesis path S2, so the events' own work, a Hungarian assignment and a
re-evaluation per env at each event, is paid as often as in training) of

* the PettingZoo ParallelEnv, N = 5, and
* the Gymnasium vector env, N = 5, B = 4,096,

each as the plain task and as the *fleet* task: ``formation_schedule`` polygon -> line (60 s)
-> wedge (100 s), follower_2 failing at 120 s, ``broadcast_delay`` 0.5 s with 20 % of the
messages lost. Rounds alternate plain, fleet, fleet, plain, ... so a drift in the machine's
load hits both alike; the table gives the median wall-clock and CPU time per step and the
fleet/plain ratio of each. Writes the section between the ``fleet-cost`` markers of
``benchmarks/results/throughput.md``.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from benchmarks.ab_step import _fill_slam_pool
from benchmarks.throughput_cases import alternating

RESULTS = Path(__file__).resolve().parent / "results" / "throughput.md"
BEGIN, END = "<!-- fleet-cost:begin -->", "<!-- fleet-cost:end -->"
N = 5
#: the fleet-management settings measured (FleetConfig keywords)
FLEET = {"formation_schedule": ((60.0, "line"), (100.0, "wedge")), "failures": ((120.0, 2),),
         "broadcast_delay": 0.5, "broadcast_dropout": 0.2}


def parallel_episode(overrides: dict) -> Callable[[], int]:
    """A closure running one whole ParallelEnv episode with alternating torques; returns its
    number of steps."""
    import fleet_env

    env = fleet_env.parallel_env(n_followers=N, **overrides)
    torques = np.random.default_rng(0).uniform(-1, 1, (N, 2)).astype(np.float32)
    actions = alternating([{a: sign * torques[i] for i, a in enumerate(env.possible_agents)}
                           for sign in (1, -1)])

    def episode() -> int:
        env.reset(seed=0)
        steps = 0
        while env.agents:
            action = actions()
            env.step({a: action[a] for a in env.agents})
            steps += 1
        return steps
    return episode


def vector_episode(overrides: dict, num_envs: int) -> Callable[[], int]:
    """A closure running one episode of every sub-env of a vector env (they end together);
    returns the number of vector steps."""
    import fleet_env

    env = fleet_env.vector_env(num_envs=num_envs, n_followers=N, **overrides)
    torques = np.random.default_rng(0).uniform(-1, 1, (num_envs, 2 * N)).astype(np.float32)
    actions = alternating([torques, -torques])
    steps = env.unwrapped.simulator.n_steps

    def episode() -> int:
        env.reset(seed=0)
        for _ in range(steps):
            env.step(actions())
        return steps
    return episode


def timed(episode: Callable[[], int]) -> tuple[float, float]:
    """(wall, CPU) seconds per step of one episode."""
    wall, cpu = time.perf_counter(), time.process_time()
    steps = episode()
    return (time.perf_counter() - wall) / steps, (time.process_time() - cpu) / steps


def measure(rounds: int, num_envs: int) -> list[dict]:
    """Per view: the median (wall, CPU) per step of plain and fleet, alternating."""
    for overrides in ({}, FLEET):
        _fill_slam_pool({"n_followers": N, **overrides})
    views = [("ParallelEnv N=5", lambda o: parallel_episode(o)),
             (f"vector env N=5 B={num_envs}", lambda o: vector_episode(o, num_envs))]
    rows = []
    for label, build in views:
        episodes = {"plain": build({}), "fleet": build(FLEET)}
        for episode in episodes.values():
            episode()                              # compile and warm up, untimed
        times: dict[str, list] = {"plain": [], "fleet": []}
        for r in range(rounds):
            order = ("plain", "fleet") if r % 2 == 0 else ("fleet", "plain")
            for name in order:
                times[name].append(timed(episodes[name]))
        row = {"view": label}
        for name, values in times.items():
            row[name] = tuple(statistics.median(v[k] for v in values) for k in range(2))
        rows.append(row)
    return rows


def markdown(rows: Sequence[dict], rounds: int) -> str:
    settings = ", ".join(f"`{k}={v!r}`" for k, v in FLEET.items())
    lines = [BEGIN, "## Fleet management's cost (issue 12)", "",
             f"Whole S2 episodes, plain task against {settings}; median of {rounds} rounds "
             f"alternating the two in one run (`python -m benchmarks.fleet_cost`). Per step: "
             f"wall-clock and CPU time; ratio > 1: the fleet task is slower.", "",
             "| view | plain wall [us] | fleet wall [us] | wall ratio | plain CPU [us] | "
             "fleet CPU [us] | CPU ratio |", "|---|---|---|---|---|---|---|"]
    for row in rows:
        (pw, pc), (fw, fc) = row["plain"], row["fleet"]
        lines.append(f"| {row['view']} | {pw * 1e6:.1f} | {fw * 1e6:.1f} | {fw / pw:.3f} | "
                     f"{pc * 1e6:.1f} | {fc * 1e6:.1f} | {fc / pc:.3f} |")
    return "\n".join(lines + ["", END])


def write_section(text: str, path: Path = RESULTS, begin: str = BEGIN, end: str = END) -> None:
    """Replace (or append) the section between the ``begin`` and ``end`` markers of ``path``
    (the fleet-cost section by default)."""
    current = path.read_text() if path.exists() else ""
    if begin in current and end in current:
        head, rest = current.split(begin, 1)
        current = head + text + rest.split(end, 1)[1]
    else:
        current = current.rstrip("\n") + "\n\n" + text + "\n"
    path.write_text(current)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.fleet_cost",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=3, help="timed episodes per variant")
    parser.add_argument("--vector-envs", type=int, default=4096, help="B of the vector env")
    parser.add_argument("--no-write", action="store_true", help="print only")
    args = parser.parse_args(argv)
    if args.rounds < 1 or args.vector_envs < 1:
        parser.error("--rounds and --vector-envs must be >= 1")
    text = markdown(measure(args.rounds, args.vector_envs), args.rounds)
    print(text)
    if not args.no_write:
        write_section(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
