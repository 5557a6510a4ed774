"""The reactive leader (issue 14 item 4, docs/reactive_leader.md): its step cost against the
scripted leader, and how long the reference controllers' fleets take to finish S2 with it.

``python -m benchmarks.reactive_leader [--rounds 3] [--steps 400] [--vector-envs 4096]
[--seeds 5]`` measures, in one run:

* **cost**: the PettingZoo ParallelEnv (N = 5) and the Gymnasium vector env (N = 5, B = 4,096)
  with ``leader_mode="scripted"`` and ``"reactive"`` (the ``reactive_leader`` task's settings
  otherwise), ``--steps`` steps of alternating torques per slice, slices alternating
  scripted, reactive, reactive, scripted, ... so that a drift in the machine's load hits both
  alike; the median wall-clock and CPU time per step and the reactive/scripted ratio;
* **completion**: C1-FF (``pf_fbl_ff``), C2 (``nn_adaptive``) and zero-torque followers on
  the ``reactive_leader`` task, seeds ``0 .. seeds-1``: the steps until the leader reaches the
  end of S2 (or the time limit), against the scripted episode's, and how far along S2 the
  leader got.

Writes ``benchmarks/results/reactive_leader.md`` (``--no-write``: print only).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from benchmarks import throughput_cases
from benchmarks.ab_step import _fill_slam_pool
from benchmarks.throughput_cases import alternated_medians, alternating

RESULTS = Path(__file__).resolve().parent / "results" / "reactive_leader.md"
N = 5
MODES = ("scripted", "reactive")
CONTROLLERS = (("C1-FF", "pf_fbl_ff"), ("C2", "nn_adaptive"), ("zero torque", None))


def parallel_stepper(mode: str) -> Callable[[], None]:
    """One ParallelEnv step of the task with ``leader_mode=mode`` (reset when it ends)."""
    return throughput_cases.parallel_stepper(task="reactive_leader", leader_mode=mode)


def vector_stepper(mode: str, num_envs: int) -> Callable[[], None]:
    """One vector-env step (autoreset) of the task with ``leader_mode=mode``."""
    import fleet_env

    env = fleet_env.vector_env(num_envs=num_envs, task="reactive_leader", leader_mode=mode)
    env.reset(seed=0)
    torques = np.random.default_rng(0).uniform(-1, 1, (num_envs, 2 * N)).astype(np.float32)
    actions = alternating([torques, -torques])
    return lambda: env.step(actions())


def measure_cost(rounds: int, steps: int, num_envs: int) -> list[dict]:
    """Per view: the median (wall, CPU) per step of each mode, alternating."""
    _fill_slam_pool({"n_followers": N})
    views = [("ParallelEnv N=5", parallel_stepper),
             (f"vector env N=5 B={num_envs}", lambda m: vector_stepper(m, num_envs))]
    return [{"view": label, **alternated_medians({mode: build(mode) for mode in MODES},
                                                 rounds, steps)}
            for label, build in views]


def completion(policy_name: str | None, seed: int) -> tuple[int, float, int]:
    """One reactive_leader episode: (steps, the leader's progress along S2 at the end, the
    scripted episode's steps)."""
    import fleet_env
    from baselines import make_policy

    env = fleet_env.parallel_env(task="reactive_leader")
    obs, _ = env.reset(seed=seed)
    policy = None if policy_name is None else make_policy(policy_name, env)
    if policy is not None:
        policy.reset(seed=seed)
    steps, info = 0, {}
    while env.agents:
        actions = (policy.act(obs) if policy is not None
                   else {a: np.zeros(2, np.float32) for a in env.agents})
        obs, _, _, _, infos = env.step(actions)
        info = next(iter(infos.values()))
        steps += 1
    return steps, info["leader_progress"], env.simulator.track.n_steps


def measure_completion(seeds: int) -> list[dict]:
    rows = []
    for label, name in CONTROLLERS:
        runs = [completion(name, seed) for seed in range(seeds)]
        rows.append({"controller": label, "steps": [s for s, _, _ in runs],
                     "progress": [p for _, p, _ in runs], "scripted": runs[0][2]})
    return rows


def markdown(cost: Sequence[dict], done: Sequence[dict], args: argparse.Namespace) -> str:
    lines = ["# The reactive leader (issue 14 item 4)", "",
             "`python -m benchmarks.reactive_leader` (docs/reactive_leader.md). The "
             "`reactive_leader` task: five followers on S2, `reactive_resume_error` 0.25 m, "
             "`reactive_stop_error` 0.5 m, rate limit `control_dt / ramp_time` = 0.01 per step, "
             "time limit 2x.", "",
             "## Step cost, reactive against scripted", "",
             f"Median of {args.rounds} slices of {args.steps} steps per mode, alternating in one "
             f"run (alternating torques; the vector env autoresets). Ratio > 1: reactive is "
             f"slower.", "",
             "| view | scripted wall [us] | reactive wall [us] | wall ratio | scripted CPU [us] | "
             "reactive CPU [us] | CPU ratio |", "|---|---|---|---|---|---|---|"]
    for row in cost:
        (sw, sc), (rw, rc) = row["scripted"], row["reactive"]
        lines.append(f"| {row['view']} | {sw * 1e6:.1f} | {rw * 1e6:.1f} | {rw / sw:.3f} | "
                     f"{sc * 1e6:.1f} | {rc * 1e6:.1f} | {rc / sc:.3f} |")
    lines += ["", "## Completion of S2", "",
              f"Seeds 0-{args.seeds - 1}; the scripted S2 episode is {done[0]['scripted']} steps "
              f"({done[0]['scripted'] * 0.05:.2f} s). Steps until the leader reaches the end of "
              f"S2 (the episode then ends), or the time limit.", "",
              "| followers | steps (per seed) | mean time [s] | mean / scripted | "
              "leader progress at the end |", "|---|---|---|---|---|"]
    for row in done:
        mean = float(np.mean(row["steps"]))
        progress = ", ".join(f"{p:.3f}" for p in row["progress"])
        lines.append(f"| {row['controller']} | {', '.join(map(str, row['steps']))} | "
                     f"{mean * 0.05:.1f} | {mean / row['scripted']:.3f} | {progress} |")
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.reactive_leader",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=3, help="timed slices per mode")
    parser.add_argument("--steps", type=int, default=400, help="steps per slice")
    parser.add_argument("--vector-envs", type=int, default=4096, help="B of the vector env")
    parser.add_argument("--seeds", type=int, default=5, help="seeds of the completion runs")
    parser.add_argument("--no-write", action="store_true", help="print only")
    args = parser.parse_args(argv)
    if min(args.rounds, args.steps, args.vector_envs, args.seeds) < 1:
        parser.error("--rounds, --steps, --vector-envs and --seeds must be >= 1")
    text = markdown(measure_cost(args.rounds, args.steps, args.vector_envs),
                    measure_completion(args.seeds), args)
    print(text)
    if not args.no_write:
        RESULTS.write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
