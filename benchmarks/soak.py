"""Reliability soak: many agent-steps of random and saturating torques through every view.

Each view (PettingZoo ParallelEnv and AEC, the centralized Gymnasium env, the Gymnasium vector
env with autoreset, the SB3 VecEnv) gets an equal share of the agent-steps. Actions cycle every
``PHASE`` steps through uniform random torques within the limit, saturating torques (+-tau_max
with signs held for the phase: robots run away and the episode terminates, so resets are
exercised too) and torques up to twice the limit (clipped by the env). Reported per view:
non-finite observation or reward values, exceptions (the env is reset and the soak goes on),
resident memory growth after the first window (which holds the warm-up), and microseconds per
agent-step in each of ``WINDOWS`` windows, timing the env calls only (resets within them
included; the median call shows the steady state, the mean includes resets)::

    python -m benchmarks.soak                      # 10^6 agent-steps, writes the report
    python -m benchmarks.soak --quick --output /tmp/soak.md
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
import traceback
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import gymnasium as gym
import numpy as np

import fleet_env
from baselines.jobs import int_at_least, print_written, write_text
from benchmarks.throughput_cases import proc_status_mib

WINDOWS = 10
PHASE = 40          # fleet steps (step calls) per action kind
KINDS = ("random", "saturating", "beyond the limit")
DEFAULT_OUTPUT = Path("benchmarks/results/soak.md")


def rss_mib() -> float:
    """This process's resident set now [MiB] (VmRSS of /proc/self/status; 0 where absent)."""
    return proc_status_mib("VmRSS") or 0.0


class Torques:
    """Torque arrays of a given shape for the current action kind, from one generator."""

    def __init__(self, limit: float, seed: int) -> None:
        self.limit = limit
        self.rng = np.random.default_rng(seed)
        self.kind = KINDS[0]
        self._signs: dict[tuple[int, ...], np.ndarray] = {}

    def start_phase(self, kind: str) -> None:
        """Switch to ``kind``; saturating signs are drawn afresh and held for the phase."""
        self.kind = kind
        self._signs.clear()

    def __call__(self, shape: tuple[int, ...]) -> np.ndarray:
        if self.kind == "saturating":
            if shape not in self._signs:
                self._signs[shape] = self.rng.choice((-1.0, 1.0), size=shape)
            values = self.limit * self._signs[shape]
        else:
            scale = 2.0 if self.kind == "beyond the limit" else 1.0
            values = self.rng.uniform(-scale * self.limit, scale * self.limit, size=shape)
        return values.astype(np.float32)


@dataclass
class Outcome:
    """What one step call did: agent-steps taken, values to check, episodes that ended."""

    agent_steps: int
    values: list[np.ndarray]
    ended: int


class View:
    """One API view under soak: ``build`` makes its env, ``step`` takes one fleet step."""

    name = ""

    def __init__(self, config: dict, envs: int, torques: Torques) -> None:
        self.env = self.build(config, envs)
        self.torques = torques

    @staticmethod
    def build(config: dict, envs: int):
        raise NotImplementedError

    def reset(self, seed: int | None) -> None:
        self.env.reset(seed=seed)

    def step(self) -> Outcome:
        raise NotImplementedError


class ParallelView(View):
    name = "ParallelEnv"

    @staticmethod
    def build(config: dict, envs: int):
        return fleet_env.parallel_env(**config)

    def step(self) -> Outcome:
        agents = self.env.agents
        values = self.torques((len(agents), 2))
        obs, rewards, _, _, _ = self.env.step(dict(zip(agents, values)))
        ended = not self.env.agents
        if ended:
            self.env.reset()
        return Outcome(len(agents), [np.stack(list(obs.values())),
                                     np.fromiter(rewards.values(), float)], int(ended))


class AECView(View):
    name = "AEC"

    @staticmethod
    def build(config: dict, envs: int):
        return fleet_env.env(**config)

    def step(self) -> Outcome:
        """One fleet step: a turn of every agent (at an episode's end, the done agents' None
        steps, uncounted, and the reset)."""
        env, values, taken = self.env, [], 0
        for _ in range(len(env.possible_agents)):
            obs, reward, terminated, truncated, _ = env.last()
            values += [obs, np.array([reward])]
            if terminated or truncated:
                while env.agents:
                    env.step(None)
                env.reset()
                return Outcome(taken, values, 1)
            env.step(self.torques((2,)))
            taken += 1
        return Outcome(taken, values, 0)


class CentralizedView(View):
    name = "centralized env"

    @staticmethod
    def build(config: dict, envs: int):
        return gym.make("fleet_env/LeaderFollower-v0", **config)

    def step(self) -> Outcome:
        shape = self.env.action_space.shape
        obs, reward, terminated, truncated, _ = self.env.step(self.torques(shape))
        ended = terminated or truncated
        if ended:
            self.env.reset()
        return Outcome(shape[0] // 2, [obs, np.array([reward])], int(ended))


class VectorView(View):
    name = "vector env (autoreset)"

    @staticmethod
    def build(config: dict, envs: int):
        return fleet_env.vector_env(num_envs=envs, **config)

    def step(self) -> Outcome:
        shape = self.env.action_space.shape
        obs, rewards, terminated, truncated, _ = self.env.step(self.torques(shape))
        return Outcome(shape[0] * shape[1] // 2, [obs, rewards],
                       int((terminated | truncated).sum()))


class SB3View(View):
    name = "SB3 VecEnv"

    @staticmethod
    def build(config: dict, envs: int):
        return fleet_env.sb3_vec_env(num_envs=envs, **config)

    def reset(self, seed: int | None) -> None:
        self.env.seed(seed)
        self.env.reset()

    def step(self) -> Outcome:
        obs, rewards, dones, _ = self.env.step(self.torques((self.env.num_envs, 2)))
        return Outcome(self.env.num_envs, [obs, rewards], int(dones.sum()) // self.env.n)


VIEWS = (ParallelView, AECView, CentralizedView, VectorView, SB3View)


@dataclass
class Soak:
    """The record of one view's soak."""

    name: str
    agent_steps: int = 0
    calls: int = 0
    episodes: int = 0
    nonfinite: int = 0
    exceptions: Counter = field(default_factory=Counter)
    first_errors: list[str] = field(default_factory=list)
    window_us: list[float] = field(default_factory=list)     # per agent-step, each window
    window_median_us: list[float] = field(default_factory=list)   # of the window's calls
    window_rss: list[float] = field(default_factory=list)    # MiB at each window's end


def soak_view(make: type[View], config: dict, envs: int, agent_steps: int, seed: int) -> Soak:
    """Run one view for ``agent_steps`` agent-steps (at least), in ``WINDOWS`` windows."""
    limit = 5.0
    torques = Torques(limit, seed)
    view = make(config, envs, torques)
    record = Soak(view.name)
    view.reset(seed)
    per_window = max(1, agent_steps // WINDOWS)
    for _ in range(WINDOWS):
        taken, elapsed, calls = 0, 0.0, []
        while taken < per_window:
            if record.calls % PHASE == 0:
                torques.start_phase(KINDS[(record.calls // PHASE) % len(KINDS)])
            record.calls += 1
            start = time.perf_counter()
            try:
                outcome = view.step()
            except Exception as error:  # noqa: BLE001 -- counted and reported; the soak goes on
                elapsed += time.perf_counter() - start
                record.exceptions[type(error).__name__] += 1
                if len(record.first_errors) < 3:
                    record.first_errors.append(
                        "".join(traceback.format_exception_only(error)).strip())
                view.reset(None)
                continue
            seconds = time.perf_counter() - start
            elapsed += seconds
            if outcome.agent_steps:
                calls.append(seconds / outcome.agent_steps)
            taken += outcome.agent_steps
            record.episodes += outcome.ended
            record.nonfinite += sum(int(np.size(v) - np.isfinite(v).sum())
                                    for v in outcome.values)
        record.agent_steps += taken
        record.window_us.append(1e6 * elapsed / max(taken, 1))
        record.window_median_us.append(1e6 * float(np.median(calls)) if calls else 0.0)
        record.window_rss.append(rss_mib())
    return record


def total_us(record: Soak) -> float:
    """Mean microseconds per agent-step over the whole soak of a view."""
    per_window = record.agent_steps / WINDOWS
    return sum(u * per_window for u in record.window_us) / max(record.agent_steps, 1)


def markdown(records: list[Soak], config: dict, envs: int, seconds: float) -> str:
    """The report: a summary row per view, then time per agent-step and memory over time."""
    total = sum(r.agent_steps for r in records)
    lines = [
        "# Soak: random and saturating torques through every view",
        "",
        (f"- {total:,} agent-steps in {seconds:.0f} s; config {config}; vector views with "
         f"{envs} envs; actions cycle every {PHASE} fleet steps through: {', '.join(KINDS)}"),
        (f"- machine: {os.cpu_count()} CPUs, python {platform.python_version()}, numpy "
         f"{np.__version__}, gymnasium {gym.__version__}; load average "
         f"{os.getloadavg()[0]:.2f} at the end"),
        ("- RSS growth: resident memory at the end minus at the end of the first window "
         "(which holds the warm-up: compilation, first allocations)"),
        "",
        ("| view | agent-steps | step calls | episodes ended | non-finite values | exceptions "
         "| RSS growth [MiB] | us per agent-step, mean | median call, first / last window |"),
        "|---|---:|---:|---:|---:|---|---:|---:|---:|",
    ]
    for r in records:
        errors = ", ".join(f"{k}: {v}" for k, v in r.exceptions.items()) or "0"
        lines.append(f"| {r.name} | {r.agent_steps:,} | {r.calls:,} | {r.episodes:,} | "
                     f"{r.nonfinite} | {errors} | {r.window_rss[-1] - r.window_rss[0]:+.1f} | "
                     f"{total_us(r):.2f} | {r.window_median_us[0]:.2f} / "
                     f"{r.window_median_us[-1]:.2f} |")
    header = " | ".join(str(k + 1) for k in range(WINDOWS))
    lines += ["", "us per agent-step in each window, median call (env calls only):", "",
              f"| view | {header} |", "|---|" + "---:|" * WINDOWS]
    lines += [f"| {r.name} | " + " | ".join(f"{u:.2f}" for u in r.window_median_us) + " |"
              for r in records]
    lines += ["", "us per agent-step in each window, mean (resets within the calls included):",
              "", f"| view | {header} |", "|---|" + "---:|" * WINDOWS]
    lines += [f"| {r.name} | " + " | ".join(f"{u:.2f}" for u in r.window_us) + " |"
              for r in records]
    lines += ["", "RSS [MiB] at the end of each window:", "",
              f"| view | {header} |", "|---|" + "---:|" * WINDOWS]
    lines += [f"| {r.name} | " + " | ".join(f"{m:.0f}" for m in r.window_rss) + " |"
              for r in records]
    errors = [f"- {r.name}: {e}" for r in records for e in r.first_errors]
    if errors:
        lines += ["", "First exceptions:", "", *errors]
    return "\n".join(lines) + "\n"


def run(agent_steps: int, n_followers: int, envs: int, seed: int) -> tuple[list[Soak], float]:
    """Soak every view with an equal share of ``agent_steps``; also the wall time [s]."""
    config = {"n_followers": n_followers}
    start = time.perf_counter()
    records = [soak_view(view, config, envs, agent_steps // len(VIEWS), seed) for view in VIEWS]
    return records, time.perf_counter() - start


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.soak",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--agent-steps", type=int_at_least(len(VIEWS) * WINDOWS),
                        default=10**6, help="agent-steps over all views (default 10^6)")
    parser.add_argument("--quick", action="store_true",
                        help="a smoke test: 2,500 agent-steps, 3 followers, 2 envs")
    parser.add_argument("--n-followers", type=int_at_least(2), default=5)
    parser.add_argument("--envs", type=int_at_least(1), default=16,
                        help="envs of the vector views")
    parser.add_argument("--seed", type=int_at_least(0), default=0)
    parser.add_argument("--output", type=Path, default=DEFAULT_OUTPUT)
    args = parser.parse_args(argv)
    if args.quick:
        args.agent_steps, args.n_followers, args.envs = 2500, 3, 2
    records, seconds = run(args.agent_steps, args.n_followers, args.envs, args.seed)
    text = markdown(records, {"n_followers": args.n_followers}, args.envs, seconds)
    print(text, end="")
    print_written([write_text(args.output, text)])
    return 0


if __name__ == "__main__":
    sys.exit(main())
