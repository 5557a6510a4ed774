"""Cold start, measured: what a newcomer waits for before the first step.

``python -m benchmarks.cold_start`` runs, each in a fresh Python subprocess, ``import
fleet_env``, the first ``parallel_env(...).reset()`` and the first ``step()``, for the default
config (the leader's EKF-SLAM) and for ``localization="truth"``. The first round uses an
empty ``NUMBA_CACHE_DIR`` (a temporary folder: numba compiles the kernels and caches them),
the second the cache the first one filled (what every later run on the machine costs).
Prints a markdown table and writes ``benchmarks/results/cold_start.md``.

``--after-warmup`` times ``fleet-env warmup`` (what ``make setup`` ends with) into an empty
cache and then a fresh process's first default reset.

``--compare OLD_ROOT`` also times the default config's empty-cache first reset of another
source tree (e.g. a checkout of the previous commit) against this one, alternating
old, new, new, old, ... over ``--rounds`` rounds so that a drift in the machine's load hits
both alike, with the process CPU time of the reset (the steadier figure on a shared machine).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_OUTPUT = ROOT / "benchmarks" / "results" / "cold_start.md"
#: (label, keyword arguments of ``fleet_env.parallel_env``)
CASES: tuple[tuple[str, dict[str, str]], ...] = (("default (EKF-SLAM)", {}),
                                                 ('localization="truth"',
                                                  {"localization": "truth"}))
# the measured program: wall-clock times [s] of the three phases, as JSON on stdout
PROGRAM = """
import json, sys, time
start = time.perf_counter()
import numpy as np
import fleet_env
imported = time.perf_counter()
cpu = time.process_time()
env = fleet_env.parallel_env(**json.loads(sys.argv[1]))
observations, infos = env.reset(seed=0)
reset = time.perf_counter()
cpu = time.process_time() - cpu
env.step({agent: np.zeros(2, dtype=np.float32) for agent in env.agents})
stepped = time.perf_counter()
print(json.dumps({"import": imported - start, "reset": reset - imported,
                  "step": stepped - reset, "reset_cpu": cpu}))
"""


def measure(kwargs: dict[str, str], cache: Path, root: Path = ROOT) -> dict[str, float]:
    """Times [s] of import, first reset and first step (and the reset's CPU time) in a fresh
    interpreter that imports ``fleet_env`` from ``root`` with the numba cache ``cache``."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache),
           "PYTHONPATH": os.pathsep.join(filter(None, [str(root),
                                                       os.environ.get("PYTHONPATH")]))}
    result = subprocess.run([sys.executable, "-c", PROGRAM, json.dumps(kwargs)], env=env,
                            capture_output=True, text=True, check=True, cwd=root)
    return json.loads(result.stdout.strip().splitlines()[-1])


def run(rounds: Sequence[str] = ("empty cache", "warm cache")) -> list[tuple[str, str, dict]]:
    """Every case, first with an empty numba cache (one per case), then with the cache it
    filled; returns ``(case, round, times)`` rows."""
    rows = []
    for label, kwargs in CASES:
        with tempfile.TemporaryDirectory(prefix="fleet-env-numba-") as cache:
            for name in rounds:
                rows.append((label, name, measure(kwargs, Path(cache))))
    return rows


def after_warmup() -> str:
    """Markdown table: ``fleet-env warmup`` (as ``make setup`` runs it) into an empty numba
    cache, timed, then a fresh process's first default reset with that cache."""
    with tempfile.TemporaryDirectory(prefix="fleet-env-numba-") as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "baselines.warmup"], env=env, check=True,
                       cwd=ROOT, capture_output=True)
        warmup = time.perf_counter() - start
        t = measure({}, Path(cache))
    return ("| warmup into an empty cache [s] | then: import fleet_env [s] | first reset [s] | "
            "first step [s] |\n|---|---|---|---|\n"
            f"| {warmup:.1f} | {t['import']:.1f} | {t['reset']:.1f} | {t['step']:.2f} |")


def compare(old_root: Path, rounds: int) -> str:
    """Markdown table: median empty-cache first reset (wall, CPU) [s] of the default config
    for ``old_root`` and this tree, alternated over ``rounds`` rounds, and their ratio."""
    trees = {"old": Path(old_root).resolve(), "new": ROOT}
    times: dict[str, list[dict[str, float]]] = {"old": [], "new": []}
    for r in range(rounds):
        for name in ("old", "new") if r % 2 == 0 else ("new", "old"):
            with tempfile.TemporaryDirectory(prefix="fleet-env-numba-") as cache:
                times[name].append(measure({}, Path(cache), trees[name]))
    med = {name: {key: statistics.median(t[key] for t in rows) for key in ("reset", "reset_cpu")}
           for name, rows in times.items()}
    lines = ["| tree | first reset, empty cache [s] | its CPU time [s] |", "|---|---|---|"]
    lines += [f"| {name} ({trees[name].name}) | {med[name]['reset']:.1f} | "
              f"{med[name]['reset_cpu']:.1f} |" for name in ("old", "new")]
    lines.append(f"| new / old | {med['new']['reset'] / med['old']['reset']:.2f} | "
                 f"{med['new']['reset_cpu'] / med['old']['reset_cpu']:.2f} |")
    return "\n".join(lines)


def markdown(rows: Sequence[tuple[str, str, dict]]) -> str:
    """The table: one row per (case, round), seconds of each phase and their sum."""
    lines = [("| config | numba cache | import fleet_env [s] | first reset [s] | "
              "first step [s] | total [s] |"), "|---|---|---|---|---|---|"]
    for label, name, t in rows:
        total = t["import"] + t["reset"] + t["step"]
        lines.append(f"| {label} | {name} | {t['import']:.1f} | {t['reset']:.1f} | "
                     f"{t['step']:.2f} | {total:.1f} |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.cold_start",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--output", type=Path, default=DEFAULT_OUTPUT, metavar="FILE",
                        help="markdown file to write (default: %(default)s)")
    parser.add_argument("--compare", type=Path, metavar="OLD_ROOT",
                        help="also time this source tree's default cold reset against this one")
    parser.add_argument("--rounds", type=int, default=4, help="rounds of --compare")
    parser.add_argument("--after-warmup", action="store_true",
                        help="only time `fleet-env warmup` into an empty cache and the first "
                             "default reset after it (printed, nothing written)")
    args = parser.parse_args(argv)
    if args.after_warmup:
        print(after_warmup())
        return 0
    table = markdown(run())
    print(table)
    if args.compare is not None:
        comparison = compare(args.compare, args.rounds)
        print(comparison)
        table += (f"\n\nSide by side (median of {args.rounds} alternated fresh-cache runs of the "
                  f"default config):\n\n{comparison}")
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(
        "# Cold start\n\n"
        "Wall-clock seconds, each row a fresh Python process on this 2-core machine (other "
        "jobs may share it): `import fleet_env`, the first `parallel_env().reset(seed=0)` "
        "and the first `step()`. *Empty cache*: a new `NUMBA_CACHE_DIR`, so numba compiles "
        "the step kernel (what the very first run on a machine costs); *warm cache*: the "
        "same folder again, the compiled kernels loaded from it (every later run).\n\n"
        f"{table}\n\nRegenerate: `python -m benchmarks.cold_start`.\n")
    print(f"wrote:\n  {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
