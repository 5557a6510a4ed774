"""``fleet-env warmup``: compile fleet_env's numba code into its cache ahead of first use.

numba compiles the step kernel (and, where a config needs them, the car's drive, the velocity
loop and the EKF-SLAM core) the first time a process uses it on a machine and caches the
result (``cache=True``); every later process loads it in about a second. This command pays
that once, through the public API, so that the first ``reset()`` of a new user's program does
not (``make setup`` runs it; benchmarks/results/cold_start.md has the figures).

Usage::

    fleet-env warmup          # what the default env and the thesis tasks use
    fleet-env warmup --all    # also the multi-threaded kernel and the compiled EKF-SLAM core
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable

import numpy as np

from baselines.jobs import Job

#: batch size of the vector env that reaches the multi-threaded kernel (B x N >= 2048)
_THREADED_ENVS, _THREADED_FOLLOWERS = 410, 5


def _step_once(**overrides) -> None:
    """Reset a ParallelEnv of ``overrides`` and step it once with zero actions."""
    import fleet_env

    env = fleet_env.parallel_env(**overrides)
    env.reset(seed=0)
    env.step({agent: np.zeros(env.action_space(agent).shape, dtype=np.float32)
              for agent in env.agents})
    env.close()


def _threaded_kernel() -> None:
    """A vector env large enough for the multi-threaded kernel, reset and stepped once."""
    import fleet_env

    envs = fleet_env.vector_env(_THREADED_ENVS, n_followers=_THREADED_FOLLOWERS,
                                localization="truth")
    envs.reset(seed=0)
    envs.step(np.zeros(envs.action_space.shape, dtype=np.float32))
    envs.close()


def _slam_core() -> None:
    """One fresh EKF-SLAM realisation of the leader (the compiled filter's whole episode)."""
    from fleet_env.config import SlamSettings

    _step_once(slam=SlamSettings(pool_size=None), max_cycles=2)


#: (name, what it compiles, the call, optional), in the order they run
PHASES: tuple[tuple[str, str, Callable[[], None], bool], ...] = (
    ("default env", "the single-threaded step kernel", _step_once, False),
    ("velocity actions", "the velocity loop (action_mode='velocity')",
     lambda: _step_once(action_mode="velocity", localization="truth"), False),
    ("random paths", "the car's compiled drive (scenario='random')",
     lambda: _step_once(scenario="random", localization="truth", max_cycles=2), False),
    ("vector env, B x N >= 2048", "the multi-threaded step kernel", _threaded_kernel, True),
    ("fresh SLAM", "the compiled EKF-SLAM core (SlamSettings(pool_size=None))", _slam_core,
     True),
)


def warm(everything: bool = False, report: Callable[[str], None] = print
         ) -> list[tuple[str, float]]:
    """Run the phases (``everything``: also the optional ones) and return (name, seconds)."""
    times = []
    for name, what, call, optional in PHASES:
        if optional and not everything:
            continue
        start = time.perf_counter()
        call()
        seconds = time.perf_counter() - start
        times.append((name, seconds))
        report(f"{name:<28} {seconds:6.1f} s  {what}")
    return times


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--all", action="store_true", dest="everything",
                        help="also compile the multi-threaded kernel (vector envs of 2048 "
                             "agents and more) and the compiled EKF-SLAM core (a fresh leader "
                             "SLAM run per episode)")


def run(args: argparse.Namespace) -> int:
    times = warm(args.everything)
    print(f"{'total':<28} {sum(s for _, s in times):6.1f} s  (cached: later processes load "
          "it in about a second)")
    return 0


JOB = Job(
    name="warmup",
    summary="compile the numba kernels into their cache ahead of first use",
    description="numba compiles fleet_env's kernels the first time a process uses them on a "
                "machine (about 30 s for the step kernel, more on a loaded machine) and "
                "caches them; later processes load them in about a second. This pays the "
                "compilation now, through the public API, and prints what each phase took.",
    examples=["{prog}", "{prog} --all"],
    add_arguments=add_arguments, run=run)


if __name__ == "__main__":
    sys.exit(JOB.main(prog="python -m baselines.warmup"))
