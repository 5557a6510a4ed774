"""``fleet-env warmup``: it compiles the kernels into numba's cache, so a later process loads
them instead of compiling (issue 11, cold start)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from baselines.cli import main
from baselines.warmup import PHASES

ROOT = Path(__file__).resolve().parents[1]

# a fresh process's first reset and step of the default env: what the step kernel's
# dispatcher loaded from the cache and what it had to compile
FIRST_USE = """
import json
import numpy as np
import fleet_env
from fleet_env import kernel
env = fleet_env.parallel_env()
env.reset(seed=0)
env.step({a: np.zeros(2, dtype=np.float32) for a in env.agents})
stats = kernel.run_serial.stats
print(json.dumps({"hits": sum(stats.cache_hits.values()),
                  "misses": sum(stats.cache_misses.values())}))
"""


def test_warmup_runs_the_default_phases_and_reports_each(capsys):
    assert main(["warmup"]) == 0
    lines = capsys.readouterr().out.splitlines()
    default = [name for name, _, _, optional in PHASES if not optional]
    assert [line.split("  ")[0].strip() for line in lines[:-1]] == default
    assert lines[-1].startswith("total")


def _run(code_or_args: list[str], cache: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    return subprocess.run([sys.executable, *code_or_args], env=env, cwd=ROOT,
                          capture_output=True, text=True, check=True, timeout=1200)


@pytest.mark.slow
def test_after_warmup_a_new_process_loads_the_kernel_instead_of_compiling(tmp_path):
    """An empty cache compiles (a miss); after ``fleet-env warmup`` into another empty cache,
    a new process's first reset only loads (a hit, no miss)."""
    cold = json.loads(_run(["-c", FIRST_USE], tmp_path / "cold").stdout)
    assert cold == {"hits": 0, "misses": 1}
    _run(["-m", "baselines.warmup"], tmp_path / "warm")
    warm = json.loads(_run(["-c", FIRST_USE], tmp_path / "warm").stdout)
    assert warm == {"hits": 1, "misses": 0}
