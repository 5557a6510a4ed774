"""What the action interfaces cost: torque, velocity and residual mode side by side in one run.

``python -m benchmarks.action_cost [--rounds 5] [--vector-envs 1024] [--steps 1000]`` times
episodes of ``--steps`` env steps of the thesis path S2 (EKF-SLAM leader, pooled) of

* the PettingZoo ParallelEnv, N = 5, and
* the Gymnasium vector env, N = 5, B = ``--vector-envs``,

in each ``action_mode``, with the same alternating actions in [-1, 1] (torques of 1 N m at
most in torque mode, commands or residuals in the others; the residual mode with its default
reference C2 (its compiled law), with C2 on its numpy reference law (``backend="numpy"``, the
cost before the compiled law) and with C1-FF). Rounds rotate the order of the modes so that a
drift in the machine's load hits all alike; the table gives the median wall-clock and CPU time
per step and each mode's ratio to torque mode (the issue's target: at most 1.2). Writes the
section between the ``action-cost`` markers of ``benchmarks/results/throughput.md``.
"""

from __future__ import annotations

import argparse
import functools
import statistics
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

from benchmarks.ab_step import _fill_slam_pool
from benchmarks.fleet_cost import parallel_episode, timed, vector_episode, write_section

RESULTS = Path(__file__).resolve().parent / "results" / "throughput.md"
BEGIN, END = "<!-- action-cost:begin -->", "<!-- action-cost:end -->"
N = 5
#: label -> FleetConfig overrides; the residual mode with C2 (its default reference) and with
#: the memoryless C1-FF
MODES = {"torque": {"action_mode": "torque"}, "velocity": {"action_mode": "velocity"},
         "residual (C2)": {"action_mode": "residual"},
         "residual (C2, numpy)": {"action_mode": "residual"},
         "residual (C1-FF)": {"action_mode": "residual", "residual_policy": "pf_fbl_ff"}}
#: the modes whose env's reference controller runs on the numpy backend
NUMPY_BACKEND = ("residual (C2, numpy)",)


@contextmanager
def reference_backend(backend: str) -> Iterator[None]:
    """Envs made inside build their residual reference with ``make_policy(...,
    backend=backend)`` (the config has no such field: the backend is not part of the task)."""
    import fleet_env.actions as actions

    original = actions.make_policy
    actions.make_policy = functools.partial(original, backend=backend)
    try:
        yield
    finally:
        actions.make_policy = original


def build_mode(build: Callable[[dict], Callable[[], int]], mode: str, steps: int
               ) -> Callable[[], int]:
    """The episode closure of one mode (its reference on the backend of :data:`MODES`)."""
    with reference_backend("numpy" if mode in NUMPY_BACKEND else "auto"):
        return build({**MODES[mode], "max_cycles": steps})


def measure(rounds: int, num_envs: int, steps: int) -> list[dict]:
    """Per view and mode: the median (wall, CPU) seconds per step, modes rotated per round."""
    _fill_slam_pool({"n_followers": N})
    views = [("ParallelEnv N=5", parallel_episode),
             (f"vector env N=5 B={num_envs}", lambda o: vector_episode(o, num_envs))]
    rows = []
    for label, build in views:
        episodes = {mode: build_mode(build, mode, steps) for mode in MODES}
        for episode in episodes.values():
            episode()                              # compile and warm up, untimed
        times: dict[str, list] = {mode: [] for mode in MODES}
        names = list(MODES)
        for r in range(rounds):
            shift = r % len(names)
            for mode in names[shift:] + names[:shift]:
                times[mode].append(timed(episodes[mode]))
        rows.append({"view": label, **{mode: tuple(statistics.median(v[k] for v in values)
                                                   for k in range(2))
                                       for mode, values in times.items()}})
    return rows


def markdown(rows: Sequence[dict], rounds: int, steps: int) -> str:
    lines = [BEGIN, "## The action interfaces' cost (issue 15)", "",
             f"Episodes of {steps} steps of S2, each `action_mode` with the same alternating "
             f"actions in [-1, 1]; median of {rounds} rounds rotating the modes in one run "
             f"(`python -m benchmarks.action_cost`). Per step: wall-clock and CPU time, and the "
             f"ratio to torque mode (> 1: slower; the issue's target is <= 1.2).", "",
             "| view | mode | wall [us] | wall ratio | CPU [us] | CPU ratio |",
             "|---|---|---|---|---|---|"]
    for row in rows:
        base_wall, base_cpu = row["torque"]
        for mode in MODES:
            wall, cpu = row[mode]
            lines.append(f"| {row['view']} | {mode} | {wall * 1e6:.1f} | "
                         f"{wall / base_wall:.3f} | {cpu * 1e6:.1f} | {cpu / base_cpu:.3f} |")
    return "\n".join(lines + ["", END])


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.action_cost",
                                     description=__doc__.split("\n\n")[0])
    for flag, default, what in (("--rounds", 5, "timed episodes per mode"),
                                ("--vector-envs", 1024, "B of the vector env"),
                                ("--steps", 1000, "env steps per episode")):
        parser.add_argument(flag, type=int, default=default, help=f"{what} (>= 1)")
    parser.add_argument("--no-write", action="store_true", help="print only")
    args = parser.parse_args(argv)
    if min(args.rounds, args.vector_envs, args.steps) < 1:
        parser.error("--rounds, --vector-envs and --steps must be >= 1")
    rows = measure(args.rounds, args.vector_envs, args.steps)
    text = markdown(rows, args.rounds, args.steps)
    print(text)
    if not args.no_write:
        write_section(text, RESULTS, BEGIN, END)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
