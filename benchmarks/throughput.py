"""Throughput of fleet_env against its peers, measured side by side in one process.

Usage::

    fleet-env bench --quick                         # CI smoke: a few small cases, two rounds
    python -m benchmarks.throughput                 # full grid, prints the tables
    python -m benchmarks.throughput --output benchmarks/results/throughput.md

Cases (each a ``step()`` closure over an env built once): fleet_env's PettingZoo ParallelEnv
(one env; dict actions, per-agent python-float infos), its Gymnasium vector env at B envs x N
followers, its SB3 VecEnv, mpe2 ``simple_spread_v3`` (one ParallelEnv) and VMAS ``navigation``
and a VMAS differential-drive formation scenario (:mod:`benchmarks.vmas_formation`) when those
packages are installed (``pip install -e .[bench]``). Every case is run for a short slice in each of
``--rounds`` rounds, the cases interleaved, and the median slice is reported, so that load from
other processes on a shared machine hits all cases alike; compare ratios from the same run.
Batched cases run at each of ``--threads`` (numba's and torch's thread counts alike): on a
loaded machine two spinning OpenMP threads can be many times slower than one, so each library
is credited with its best setting; one-env cases run on one thread.

Reported per case: agent-steps/s (envs x agents stepped per second), microseconds per step call,
peak RSS of a fresh process that builds the case and steps it (``--no-rss`` skips), and the
ratios to mpe2 (one env), to VMAS navigation at the same B and to the best VMAS figure.
The fleet_env grid drops cells beyond ``--max-agents`` agents per step (B x N) and says so.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path

from baselines.jobs import (
    Job,
    int_at_least,
    positive_float,
    print_written,
    progress_bar,
    write_text,
)
from benchmarks import throughput_cases
from benchmarks.throughput_cases import (
    build_fleet_parallel,
    build_fleet_sb3,
    build_fleet_vector,
    build_mpe2,
    build_vmas,
)

FLEET_B = (1, 64, 1024, 4096, 16384)
FLEET_N = (3, 5, 10, 20, 50)
PEER_B = (1, 64, 1024, 4096, 16384)
PEER_N = 5
PARALLEL_N = (3, 5, 10)


@dataclass
class Case:
    """One measured configuration; ``build()`` returns a ``step()`` callable."""

    library: str
    api: str
    n: int
    b: int
    build: Callable[[], Callable[[], None]] = field(repr=False)
    spec: dict = field(default_factory=dict)     # for the RSS child process
    threads: int = 1
    per_step_s: list[float] = field(default_factory=list)       # wall clock, per slice
    cpu_per_step_s: list[float] = field(default_factory=list)   # process CPU (all threads)
    rss_mib: float | None = None

    @property
    def agents_per_step(self) -> int:
        return self.b * self.n

    @property
    def seconds(self) -> float:
        return statistics.median(self.per_step_s)

    @property
    def cpu_seconds(self) -> float:
        return statistics.median(self.cpu_per_step_s)

    @property
    def agent_steps_per_s(self) -> float:
        return self.agents_per_step / self.seconds

    @property
    def label(self) -> str:
        return f"{self.library} {self.api} N={self.n} B={self.b} threads={self.threads}"


def installed(module: str) -> bool:
    import importlib.util
    return importlib.util.find_spec(module) is not None


def with_threads(cases: list[Case], threads: tuple[int, ...]) -> list[Case]:
    """Each batched case once per thread count (one-env cases stay on one thread)."""
    out = []
    for case in cases:
        for t in (threads if case.b > 1 else (1,)):
            out.append(Case(case.library, case.api, case.n, case.b, case.build, threads=t,
                            spec=case.spec))
    return out


def set_threads(count: int) -> None:
    import numba
    numba.set_num_threads(min(count, numba.config.NUMBA_NUM_THREADS))
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(count)


def make_cases(quick: bool, max_agents: int, peers: bool, threads: tuple[int, ...] = (1,)
               ) -> tuple[list[list[Case]], list[str]]:
    """Groups of cases measured together (interleaved), and notes on what was left out."""
    notes: list[str] = []
    one_env = parallel_env_cases((PEER_N,) if quick else PARALLEL_N)
    batch_b = (1, 64, 1024) if quick else FLEET_B
    fleet_n = (PEER_N,) if quick else FLEET_N
    grid = []
    for n in fleet_n:
        for b in batch_b:
            if b * n > max_agents:
                notes.append(f"fleet_env vector N={n} B={b} left out: {b * n:,} agents per "
                             f"step > --max-agents {max_agents:,}")
                continue
            grid.append(Case("fleet_env", "vector_env", n, b,
                             lambda n=n, b=b: build_fleet_vector(n, b),
                             {"kind": "fleet_vector", "n": n, "b": b}))
    sb3_b = () if quick else (64, 4096)
    if installed("stable_baselines3"):
        grid += [Case("fleet_env", "sb3_vec_env", PEER_N, b, lambda b=b: build_fleet_sb3(PEER_N, b),
                      {"kind": "fleet_sb3", "n": PEER_N, "b": b}) for b in sb3_b]
    peer_cases: list[Case] = []
    if peers and installed("mpe2"):
        one_env.append(Case("mpe2", "simple_spread_v3", PEER_N, 1, lambda: build_mpe2(PEER_N),
                            {"kind": "mpe2", "n": PEER_N}))
    elif peers:
        notes.append("mpe2 not installed: no mpe2 case (pip install -e .[bench])")
    if peers and installed("vmas"):
        for scenario in ("navigation", "formation"):
            for b in ((1, 1024) if quick else PEER_B):
                peer_cases.append(Case("vmas", scenario, PEER_N, b,
                                       lambda s=scenario, b=b: build_vmas(s, PEER_N, b),
                                       {"kind": "vmas", "scenario": scenario, "n": PEER_N, "b": b}))
    elif peers:
        notes.append("vmas not installed: no VMAS cases (pip install -e .[bench])")
    one_env += [c for c in peer_cases if c.b == 1]
    batched_peers = [c for c in peer_cases if c.b > 1]
    # group 1: one env; group 2: N = 5 batched, fleet_env against VMAS; group 3: the N grid
    n5 = [c for c in grid if c.n == PEER_N and c.b > 1]
    rest = [c for c in grid if c not in n5]
    groups = [one_env, n5 + batched_peers, rest]
    return [with_threads(g, threads) for g in groups if g], notes


# ---------------------------------------------------------------- measuring
def measure(groups: list[list[Case]], rounds: int, slice_s: float, min_steps: int,
            log: Callable[[str], None], progress: bool = False) -> None:
    """Time every case: per group, build its envs, then ``rounds`` interleaved slices."""
    bar = progress_bar(total=len(groups) * rounds, enabled=progress, desc="rounds",
                       unit="round")
    if progress:                                     # the bar says what the log lines said
        log = bar.set_postfix_str
    for group in groups:
        steppers = []
        built: dict[tuple, Callable[[], None]] = {}
        for case in group:                           # one env per configuration
            key = (case.library, case.api, case.n, case.b)
            if key not in built:
                log(f"building {case.library} {case.api} N={case.n} B={case.b}")
                built[key] = case.build()
                built[key]()                         # compile / warm caches
            steppers.append(built[key])
        for r in range(rounds):
            for case, step in zip(group, steppers):
                set_threads(case.threads)
                time.sleep(0.02)                     # let the other pool's threads go idle
                count, start, cpu = 0, time.perf_counter(), time.process_time()
                while True:
                    step()
                    count += 1
                    elapsed = time.perf_counter() - start
                    if count >= min_steps and elapsed >= slice_s:
                        break
                case.per_step_s.append(elapsed / count)
                case.cpu_per_step_s.append((time.process_time() - cpu) / count)
            if not progress:
                log(f"  round {r + 1}/{rounds} of a group of {len(group)} done")
            bar.update()
        del steppers, built
    bar.close()


def measure_rss(cases: list[Case], log: Callable[[str], None], progress: bool = False
                ) -> None:
    """Peak RSS of each case in a fresh process that imports only what the case needs."""
    child = [sys.executable, str(Path(throughput_cases.__file__).resolve())]
    with progress_bar(cases, enabled=progress, desc="peak RSS", unit="case") as bar:
        for case in bar:
            out = subprocess.run(child + [json.dumps(case.spec)], capture_output=True,
                                 text=True)
            if out.returncode == 0:
                case.rss_mib = float(out.stdout.strip().splitlines()[-1])
            else:
                (bar.write if progress else log)(
                    f"  RSS of {case.label} failed: {out.stderr.strip().splitlines()[-1:]}")


# ---------------------------------------------------------------- reporting
def _fmt_rate(x: float) -> str:
    return f"{x:,.0f}"


def _ratio(x: float | None) -> str:
    return "" if x is None else f"{x:,.1f}x"


def report(cases: list[Case], notes: list[str], header: list[str]) -> str:
    mpe = next((c for c in cases if c.library == "mpe2"), None)
    vmas = [c for c in cases if c.library == "vmas"]
    best_vmas = max(vmas, key=lambda c: c.agent_steps_per_s, default=None)
    nav: dict[int, Case] = {}                       # best thread setting per B
    for c in vmas:
        if c.api == "navigation" and (c.b not in nav or
                                      c.agent_steps_per_s > nav[c.b].agent_steps_per_s):
            nav[c.b] = c
    lines = header + ["", "| library | API | N | B | threads | agent-steps/s | us/step | "
                          "CPU us/step | peak RSS [MiB] | x mpe2 | x VMAS nav (same B) | "
                          "x best VMAS |",
                      "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    order = {"fleet_env": 0, "mpe2": 1, "vmas": 2}
    for c in sorted(cases, key=lambda c: (order[c.library], c.api, c.n, c.b, c.threads)):
        rate = c.agent_steps_per_s
        x_mpe = rate / mpe.agent_steps_per_s if mpe and c is not mpe else None
        x_nav = (rate / nav[c.b].agent_steps_per_s
                 if c.b in nav and c.library != "vmas" and c.n == PEER_N else None)
        x_best = (rate / best_vmas.agent_steps_per_s
                  if best_vmas and c.library != "vmas" else None)
        rss = "" if c.rss_mib is None else f"{c.rss_mib:,.0f}"
        lines.append(f"| {c.library} | {c.api} | {c.n} | {c.b:,} | {c.threads} | {_fmt_rate(rate)} | "
                     f"{c.seconds * 1e6:,.1f} | {c.cpu_seconds * 1e6:,.1f} | {rss} | "
                     f"{_ratio(x_mpe)} | {_ratio(x_nav)} | "
                     f"{_ratio(x_best)} |")
    if best_vmas:
        lines.append(f"\nBest VMAS figure: {best_vmas.label}, "
                     f"{_fmt_rate(best_vmas.agent_steps_per_s)} agent-steps/s.")
    grid: dict[tuple[int, int], Case] = {}          # best thread setting per cell
    for c in cases:
        if c.api == "vector_env" and ((c.n, c.b) not in grid or
                                      c.seconds < grid[c.n, c.b].seconds):
            grid[c.n, c.b] = c
    if grid:
        bs = sorted({b for _, b in grid})
        lines += ["", "fleet_env vector env: nanoseconds per agent-step (rows N, columns B; "
                      "best thread setting); a constant row means cost linear in B, a constant "
                      "column linear in N.",
                  "", "| N | " + " | ".join(f"B={b:,}" for b in bs) + " |",
                  "|---:|" + "---:|" * len(bs)]
        for n in sorted({n for n, _ in grid}):
            cells = [f"{grid[n, b].seconds / (n * b) * 1e9:,.0f}" if (n, b) in grid else "-"
                     for b in bs]
            lines.append(f"| {n} | " + " | ".join(cells) + " |")
    parallel = [c for c in cases if c.api == "ParallelEnv"]
    if parallel:
        lines += ["", "Single ParallelEnv (dict API):", "", parallel_table(parallel)]
    if notes:
        lines += [""] + [f"- {note}" for note in notes]
    return "\n".join(lines)


def parallel_table(cases: list[Case]) -> str:
    """Env steps/s and agent-steps/s of single-env cases, one row per N."""
    rows = ["| n | env steps/s | agent-steps/s | us/step |", "|---:|---:|---:|---:|"]
    for c in sorted(cases, key=lambda c: c.n):
        rows.append(f"| {c.n} | {1 / c.seconds:,.0f} | {_fmt_rate(c.agent_steps_per_s)} | "
                    f"{c.seconds * 1e6:,.1f} |")
    return "\n".join(rows)


def parallel_env_cases(ns: tuple[int, ...] = PARALLEL_N) -> list[Case]:
    """fleet_env's single ParallelEnv for each N."""
    return [Case("fleet_env", "ParallelEnv", n, 1, lambda n=n: build_fleet_parallel(n),
                 {"kind": "fleet_parallel", "n": n}) for n in ns]


def machine_header(args: argparse.Namespace, load_start: tuple, load_end: tuple) -> list[str]:
    def version(name: str) -> str:
        try:
            return metadata.version(name)
        except metadata.PackageNotFoundError:
            return "not installed"

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as handle:
            cpu = next(line.split(":", 1)[1].strip() for line in handle
                       if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    import numba
    packages = ", ".join(f"{p} {version(p)}" for p in
                         ("numpy", "numba", "gymnasium", "pettingzoo", "stable-baselines3",
                          "torch", "vmas", "mpe2"))
    return [f"# fleet_env throughput ({'quick' if args.quick else 'full'} run)", "",
            f"- machine: {cpu}, {os.cpu_count()} logical CPUs, {platform.system()} "
            f"{platform.release()}; Python {platform.python_version()}",
            f"- packages: {packages}",
            f"- threads: batched cases at {args.threads} numba/torch threads (numba's maximum "
            f"{numba.config.NUMBA_NUM_THREADS}, threading layer {numba.threading_layer()}); "
            f"load average at start {load_start[0]:.2f}, at end {load_end[0]:.2f} "
            f"(other jobs share this machine)",
            f"- method: {args.rounds} interleaved rounds, slices of >= {args.slice} s and "
            f">= {args.min_steps} steps, median slice; agent-steps/s, us/step and the ratios "
            f"from wall-clock time; CPU us/step is process CPU time (all threads), which "
            f"preemption by other jobs does not inflate",
            f"- fleet_env: {task_description()}; actions: one random array and its negative, "
            "alternating (mpe2: one random discrete action per agent)"]


def task_description() -> str:
    """The default task the fleet_env cases run, from its configuration."""
    from fleet_env.config import FleetConfig
    c = FleetConfig()
    leader = c.localization
    if c.localization == "ekf_slam":
        leader += (f" (a pool of {c.slam.pool_size} precomputed EKF-SLAM realisations, one bank "
                   f"row looked up per step)" if c.slam.pool_size else " (one run per reset)")
    return (f"default task: scenario {c.scenario}, {c.dynamics} dynamics, leader localization "
            f"{leader}, {c.control_substeps} RK4 substeps of {c.physics_dt} s per "
            f"{c.control_dt:.2f} s step, {c.n_neighbors} neighbours observed")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--quick", action="store_true", help="a few small cases (CI smoke)")
    parser.add_argument("--rounds", type=int_at_least(1), default=None, metavar="N",
                        help="interleaved rounds (default 15; quick 2)")
    parser.add_argument("--slice", type=positive_float, default=None, metavar="SECONDS",
                        help="seconds per case per round (default 0.1; quick 0.05)")
    parser.add_argument("--min-steps", type=int_at_least(1), default=3, metavar="N",
                        help="steps per case per round (default %(default)s)")
    parser.add_argument("--max-agents", type=int_at_least(1), default=1_000_000, metavar="N",
                        help="leave out fleet_env grid cells with more agents per step")
    parser.add_argument("--no-peers", action="store_true", help="fleet_env cases only")
    parser.add_argument("--no-rss", action="store_true", help="skip the peak-RSS processes")
    parser.add_argument("--threads", type=thread_counts, default=None, metavar="K[,K...]",
                        help="comma-separated thread counts for batched cases (default 1,2; "
                             "quick: 1)")
    parser.add_argument("--output", type=Path, metavar="FILE",
                        help="also write the report (markdown) here")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")


def thread_counts(text: str) -> tuple[int, ...]:
    """``--threads 1,2`` -> (1, 2)."""
    parse = int_at_least(1)
    return tuple(parse(part) for part in text.split(","))


def run(args: argparse.Namespace) -> int:
    args.rounds = args.rounds or (2 if args.quick else 15)
    args.threads = args.threads or ((1,) if args.quick else (1, 2))
    args.slice = args.slice or (0.05 if args.quick else 0.1)
    progress = not args.no_progress

    def log(message: str) -> None:
        print(message, file=sys.stderr, flush=True)

    load_start = os.getloadavg()
    groups, notes = make_cases(args.quick, args.max_agents, not args.no_peers, args.threads)
    measure(groups, args.rounds, args.slice, args.min_steps, log, progress=progress)
    cases = [c for g in groups for c in g]
    if not args.no_rss:
        measure_rss([c for c in cases if c.threads == args.threads[0]], log, progress=progress)
        rss = {(c.library, c.api, c.n, c.b): c.rss_mib for c in cases if c.rss_mib}
        for c in cases:
            c.rss_mib = rss.get((c.library, c.api, c.n, c.b))
    text = report(cases, notes, machine_header(args, load_start, os.getloadavg()))
    print(text)
    if args.output:
        print_written([write_text(args.output, text + "\n")])
    return 0


JOB = Job(
    name="bench",
    summary="step throughput against mpe2 and VMAS, side by side",
    description="Throughput of fleet_env against its peers, measured side by side in one "
                "process.\n\nCases: fleet_env's PettingZoo ParallelEnv, its Gymnasium vector "
                "env at B envs x N followers and its SB3 VecEnv; mpe2 simple_spread_v3 and VMAS "
                "navigation and formation when installed (pip install -e .[bench]). The cases "
                "run in interleaved rounds and the median slice is reported, so that load "
                "from other processes hits all cases alike; compare ratios from the same run. "
                "Reported: agent-steps/s, us per step, peak RSS and the ratios to the peers.",
    examples=["{prog} --quick                        # a few small cases, two rounds",
              "{prog} --quick --no-peers --no-rss     # fleet_env only, no extra processes",
              "{prog} --output throughput.md          # the full grid (several minutes)"],
    add_arguments=add_arguments, run=run)


if __name__ == "__main__":
    sys.exit(JOB.main(prog="python -m benchmarks.throughput"))
