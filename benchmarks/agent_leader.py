"""The agent leader (issue 14 item 4, docs/leader.md): its step cost against the scripted one.

``python -m benchmarks.agent_leader [--rounds 5] [--steps 400]`` steps the PettingZoo
ParallelEnv (N = 3, S2) with ``leader_mode="scripted"`` and ``"agent"`` (the
``learned_leader`` task), with ``localization="ekf_slam"`` (the scripted leader reads its
pooled realisation; the agent runs its EKF-SLAM online) and ``"truth"``, ``--steps`` steps of
alternating follower torques per slice (the agent leader commands half speed, straight
ahead), slices alternating scripted, agent, agent, scripted, ... in one run so that a drift in
the machine's load hits both alike; episodes reset when they end (the agent's resets draw its
SLAM world). Reports the median wall-clock and CPU time per step and the agent/scripted
ratio, and writes ``benchmarks/results/agent_leader.md`` (``--no-write``: print only).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from benchmarks import throughput_cases
from benchmarks.ab_step import _fill_slam_pool
from benchmarks.throughput_cases import alternated_medians

RESULTS = Path(__file__).resolve().parent / "results" / "agent_leader.md"
N = 3
MODES = ("scripted", "agent")
LOCALIZATIONS = ("ekf_slam", "truth")


def parallel_stepper(mode: str, localization: str) -> Callable[[], None]:
    """One ParallelEnv step with ``leader_mode=mode`` (reset when the episode ends); the
    agent leader commands half speed, straight ahead."""
    leader = {"leader": np.zeros(2, np.float32)} if mode == "agent" else {}
    return throughput_cases.parallel_stepper(leader, task="learned_leader", leader_mode=mode,
                                             localization=localization)


def measure(rounds: int, steps: int) -> list[dict]:
    """Per localization: the median (wall, CPU) per step of each mode, alternating."""
    _fill_slam_pool({"n_followers": N})
    return [{"localization": localization,
             **alternated_medians({mode: parallel_stepper(mode, localization)
                                   for mode in MODES}, rounds, steps)}
            for localization in LOCALIZATIONS]


def markdown(rows: Sequence[dict], args: argparse.Namespace) -> str:
    lines = ["# The agent leader: step cost (issue 14 item 4)", "",
             "`python -m benchmarks.agent_leader` (docs/leader.md, \"The leader as an agent\"). "
             f"PettingZoo ParallelEnv, N = {N}, S2; median of {args.rounds} slices of "
             f"{args.steps} steps per mode, alternating in one run. Ratio > 1: the agent "
             "leader is slower.", "",
             "| localization | scripted wall [us] | agent wall [us] | wall ratio | "
             "scripted CPU [us] | agent CPU [us] | CPU ratio |", "|---|---|---|---|---|---|---|"]
    for row in rows:
        (sw, sc), (aw, ac) = row["scripted"], row["agent"]
        lines.append(f"| {row['localization']} | {sw * 1e6:.1f} | {aw * 1e6:.1f} | "
                     f"{aw / sw:.2f} | {sc * 1e6:.1f} | {ac * 1e6:.1f} | {ac / sc:.2f} |")
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.agent_leader",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=5, help="timed slices per mode")
    parser.add_argument("--steps", type=int, default=400, help="steps per slice")
    parser.add_argument("--no-write", action="store_true", help="print only")
    args = parser.parse_args(argv)
    text = markdown(measure(args.rounds, args.steps), args)
    print(text)
    if not args.no_write:
        RESULTS.write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
