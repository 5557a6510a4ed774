"""The throughput benchmark runs (smoke test: what it prints, never how fast)."""

import subprocess
import sys

import pytest

from benchmarks import throughput, throughput_cases


def test_quick_throughput_report_has_every_case(tmp_path, capsys):
    out = tmp_path / "report.md"
    assert throughput.JOB.main(["--quick", "--no-peers", "--no-rss", "--rounds", "1", "--slice",
                                "0.01", "--min-steps", "1", "--no-progress", "--output",
                                str(out)]) == 0
    printed = capsys.readouterr().out
    text = out.read_text().strip()
    assert text in printed and printed.rstrip().endswith(f"wrote:\n  {out}")
    rows = [line for line in text.splitlines() if line.startswith("| fleet_env |")]
    assert {(r.split("|")[2].strip(), r.split("|")[4].strip()) for r in rows} == {
        ("ParallelEnv", "1"), ("vector_env", "1"), ("vector_env", "64"), ("vector_env", "1,024")}
    assert "nanoseconds per agent-step" in text and "Single ParallelEnv" in text


def test_grid_pruning_is_reported():
    groups, notes = throughput.make_cases(quick=False, max_agents=5000, peers=False)
    cells = {(c.n, c.b) for g in groups for c in g if c.api == "vector_env"}
    assert (50, 64) in cells and (50, 1024) not in cells
    assert any("N=50 B=1024 left out" in note for note in notes)
    groups, _ = throughput.make_cases(quick=False, max_agents=5000, peers=True, threads=(1, 2))
    cases = [c for g in groups for c in g]
    assert all(c.spec["kind"] and c.threads in (1, 2) for c in cases)
    assert {c.threads for c in cases if c.b > 1} == {1, 2}


def test_rss_child_prints_peak_memory(capsys):
    throughput_cases.child_rss({"kind": "fleet_vector", "n": 3, "b": 4})
    assert float(capsys.readouterr().out.strip()) > 10.0


def test_rss_child_loads_neither_the_package_nor_fleet_env():
    """A peer's memory must not include fleet_env and numba (~140 MB)."""
    code = ("import runpy, sys; runpy.run_path(sys.argv[1]); "
            "print(sorted(m for m in ('baselines', 'fleet_env', 'numba') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code, throughput_cases.__file__],
                         capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_peak_rss_is_measured_in_a_fresh_process():
    """The child is ``python -m benchmarks.throughput --rss-child`` (an installed module)."""
    case = throughput.Case("fleet_env", "vector_env", 3, 4, build=lambda: None,
                           spec={"kind": "fleet_vector", "n": 3, "b": 4})
    throughput.measure_rss([case], log=pytest.fail)
    assert case.rss_mib > 10.0
