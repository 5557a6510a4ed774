"""The throughput benchmark runs (smoke test: what it prints, never how fast)."""

import importlib.util
import sys
from pathlib import Path

BENCHMARKS = Path(__file__).resolve().parent.parent / "benchmarks"


def load(name):
    spec = importlib.util.spec_from_file_location(name, BENCHMARKS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def test_quick_throughput_report_has_every_case(tmp_path, capsys):
    throughput = load("throughput")
    out = tmp_path / "report.md"
    text = throughput.main(["--quick", "--no-peers", "--no-rss", "--rounds", "1",
                            "--slice", "0.01", "--min-steps", "1", "--output", str(out)])
    assert out.read_text().strip() == text.strip()
    rows = [line for line in text.splitlines() if line.startswith("| fleet_env |")]
    assert {(r.split("|")[2].strip(), r.split("|")[4].strip()) for r in rows} == {
        ("ParallelEnv", "1"), ("vector_env", "1"), ("vector_env", "64"), ("vector_env", "1,024")}
    assert "nanoseconds per agent-step" in text and "Single ParallelEnv" in text


def test_grid_pruning_is_reported():
    throughput = load("throughput")
    groups, notes = throughput.make_cases(quick=False, max_agents=5000, peers=False)
    cells = {(c.n, c.b) for g in groups for c in g if c.api == "vector_env"}
    assert (50, 64) in cells and (50, 1024) not in cells
    assert any("N=50 B=1024 left out" in note for note in notes)
    groups, _ = throughput.make_cases(quick=False, max_agents=5000, peers=True, threads=(1, 2))
    cases = [c for g in groups for c in g]
    assert all(c.spec["kind"] and c.threads in (1, 2) for c in cases)
    assert {c.threads for c in cases if c.b > 1} == {1, 2}


def test_rss_child_prints_peak_memory(capsys):
    throughput = load("throughput")
    throughput.child_rss({"kind": "fleet_vector", "n": 3, "b": 4})
    assert float(capsys.readouterr().out.strip()) > 10.0
