"""The cases of :mod:`benchmarks.throughput`: ``build_*`` functions that make one env and return
its ``step()`` closure, and the peak-RSS child process.

Nothing at the top of this module imports the package: the child runs as
``python path/to/throughput_cases.py SPEC_JSON`` (not ``-m baselines...``, which would load
``baselines`` and with it fleet_env and numba, ~140 MB, into the memory of every peer's case),
and each builder imports only its own library.
"""

from __future__ import annotations

import importlib
import importlib.util
import json
import pkgutil
import re
import resource
import statistics
import sys
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np


# ---------------------------------------------------------------- case builders
def fleet_config(n: int) -> dict:
    """Default task; the start ring is widened for large fleets (the config requires it)."""
    return {"n_followers": n, "start_radius": max(0.5, 0.05 * n)}


def alternating(actions: list) -> Callable[[], object]:
    """Cycle through ``actions`` (prepared outside the timing). Torques alternate in sign:
    a constant torque would spin the frictionless robots up without bound until RK4 diverges
    (and the simulator raises), which is not a step worth timing."""
    state = {"k": -1}

    def next_action():
        state["k"] = (state["k"] + 1) % len(actions)
        return actions[state["k"]]
    return next_action


def timed(step: Callable[[], None], steps: int) -> tuple[float, float]:
    """(wall, CPU) seconds per step over ``steps`` steps."""
    wall, cpu = time.perf_counter(), time.process_time()
    for _ in range(steps):
        step()
    return (time.perf_counter() - wall) / steps, (time.process_time() - cpu) / steps


def alternated_medians(steppers: Mapping[str, Callable[[], None]], rounds: int, steps: int
                       ) -> dict[str, tuple[float, float]]:
    """Per stepper (a mode): the median (wall, CPU) per step over ``rounds`` slices of
    ``steps`` steps, after 20 untimed steps each (compile, warm up); the slices alternate
    in order, then reversed, so that a drift in the machine's load hits every mode alike."""
    modes = list(steppers)
    for step in steppers.values():
        timed(step, 20)
    times: dict[str, list] = {mode: [] for mode in modes}
    for r in range(rounds):
        for mode in (modes if r % 2 == 0 else modes[::-1]):
            times[mode].append(timed(steppers[mode], steps))
    return {mode: tuple(statistics.median(v[k] for v in values) for k in range(2))
            for mode, values in times.items()}


def build_fleet_parallel(n: int) -> Callable[[], None]:
    return parallel_stepper(**fleet_config(n))


def parallel_stepper(fixed_actions: Mapping[str, np.ndarray] | None = None,
                     **overrides: Any) -> Callable[[], None]:
    """One step of ``fleet_env.parallel_env(**overrides)`` with alternating torques in
    [-1, 1] (reset when the episode ends); agents in ``fixed_actions`` (e.g. an agent
    leader) take those actions every step instead."""
    import fleet_env
    env = fleet_env.parallel_env(**overrides)
    env.reset(seed=0)
    fixed = dict(fixed_actions or {})
    driven = [a for a in env.possible_agents if a not in fixed]
    torques = np.random.default_rng(0).uniform(-1, 1, (len(driven), 2)).astype(np.float32)
    actions = alternating([{**{a: sign * torques[i] for i, a in enumerate(driven)}, **fixed}
                           for sign in (1, -1)])

    def step() -> None:
        if not env.agents:
            env.reset()
        env.step(actions())
    return step


def build_fleet_vector(n: int, b: int) -> Callable[[], None]:
    import fleet_env
    env = fleet_env.vector_env(num_envs=b, **fleet_config(n))
    env.reset(seed=0)
    torques = np.random.default_rng(0).uniform(-1, 1, (b, 2 * n)).astype(np.float32)
    actions = alternating([torques, -torques])
    return lambda: env.step(actions())


def build_fleet_sb3(n: int, b: int) -> Callable[[], None]:
    import fleet_env
    env = fleet_env.sb3_vec_env(num_envs=b, **fleet_config(n))
    env.seed(0)
    env.reset()
    torques = np.random.default_rng(0).uniform(-1, 1, (b * n, 2)).astype(np.float32)
    actions = alternating([torques, -torques])
    return lambda: env.step(actions())


def simple_spread_name() -> str:
    """The newest ``simple_spread_vK`` module the installed mpe2 ships (``v3`` up to mpe2 1.1,
    ``v4`` from 1.2), found without importing mpe2."""
    spec = importlib.util.find_spec("mpe2")
    if spec is None or not spec.submodule_search_locations:
        raise ImportError("mpe2 is not installed (pip install -e .[bench])")
    versions = [int(match.group(1)) for module in pkgutil.iter_modules(
                    spec.submodule_search_locations)
                if (match := re.fullmatch(r"simple_spread_v(\d+)", module.name))]
    if not versions:
        raise ImportError(f"mpe2 at {list(spec.submodule_search_locations)} has no "
                          f"simple_spread_vK module")
    return f"simple_spread_v{max(versions)}"


def build_mpe2(n: int) -> Callable[[], None]:
    simple_spread = importlib.import_module(f"mpe2.{simple_spread_name()}")
    env = simple_spread.parallel_env(N=n, max_cycles=10**9)
    env.reset(seed=0)
    actions = {a: env.action_space(a).sample() for a in env.agents}

    def step() -> None:
        if not env.agents:
            env.reset()
        env.step(actions)
    return step


def build_vmas(scenario: str, n: int, b: int) -> Callable[[], None]:
    import torch
    import vmas
    if scenario == "formation":
        scenario_obj = _vmas_formation().FormationScenario()
    else:
        scenario_obj = scenario
    env = vmas.make_env(scenario_obj, num_envs=b, device="cpu", continuous_actions=True,
                        n_agents=n, seed=0)
    env.reset()
    generator = torch.Generator().manual_seed(0)
    commands = [torch.rand(b, 2, generator=generator) - 0.5 for _ in range(n)]
    actions = alternating([commands, [-c for c in commands]])
    return lambda: env.step(actions())


def child_rss(spec: dict) -> None:
    """Build one case in this fresh process, step it, print the peak RSS [MiB]."""
    kind = spec["kind"]
    builders = {"fleet_parallel": lambda: build_fleet_parallel(spec["n"]),
                "fleet_vector": lambda: build_fleet_vector(spec["n"], spec["b"]),
                "fleet_sb3": lambda: build_fleet_sb3(spec["n"], spec["b"]),
                "mpe2": lambda: build_mpe2(spec["n"]),
                "vmas": lambda: build_vmas(spec["scenario"], spec["n"], spec["b"])}
    step = builders[kind]()
    for _ in range(3):
        step()
    print(peak_rss_mib())


def peak_rss_mib() -> float:
    """This process's peak resident set [MiB]: VmHWM of /proc/self/status (ru_maxrss of an
    exec'd child would start at its forking parent's peak on Linux)."""
    peak = proc_status_mib("VmHWM")
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0 if peak is None else peak


def proc_status_mib(key: str) -> float | None:
    """A memory figure of /proc/self/status (``VmHWM``, ``VmRSS``...) [MiB]; None without it."""
    try:
        with open("/proc/self/status") as handle:
            for line in handle:
                if line.startswith(f"{key}:"):
                    return float(line.split()[1]) / 1024.0
    except OSError:
        pass
    return None


def _vmas_formation() -> ModuleType:
    """:mod:`benchmarks.vmas_formation` loaded by its file path (torch and vmas only)."""
    path = Path(__file__).with_name("vmas_formation.py")
    spec = importlib.util.spec_from_file_location("fleet_env_vmas_formation", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


if __name__ == "__main__":
    child_rss(json.loads(sys.argv[1]))
