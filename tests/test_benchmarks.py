"""The throughput benchmark runs (smoke test: what it prints, never how fast)."""

import importlib.util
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


def test_mpe2_case_runs_the_installed_simple_spread():
    pytest.importorskip("mpe2")
    name = throughput_cases.simple_spread_name()
    assert importlib.util.find_spec(f"mpe2.{name}") is not None
    step = throughput_cases.build_mpe2(3)
    step()
    step()
    groups, _ = throughput.make_cases(quick=True, max_agents=5000, peers=True)
    assert [c.api for g in groups for c in g if c.library == "mpe2"] == [name]


def test_slam_episode_benchmark_reports_both_associations(tmp_path, capsys):
    from benchmarks import slam_episode

    out = tmp_path / "slam_episode.md"
    assert slam_episode.main(["--seeds", "1", "--steps", "40", "--output", str(out)]) == 0
    rows = [line.split("|")[1].strip() for line in out.read_text().splitlines()
            if line.startswith("| ") and not line.startswith("| association")]
    assert rows == ["known", "nearest"]
    assert out.read_text() in capsys.readouterr().out


def test_quick_soak_covers_every_view_without_errors(tmp_path, capsys):
    from benchmarks import soak

    out = tmp_path / "soak.md"
    assert soak.main(["--quick", "--output", str(out)]) == 0
    text = out.read_text()
    assert text in capsys.readouterr().out
    summary = [line.split("|")[1:-1] for line in text.splitlines()
               if line.startswith("| ") and "agent-steps |" not in line][:len(soak.VIEWS)]
    assert [cells[0].strip() for cells in summary] == [v.name for v in soak.VIEWS]
    for cells in summary:
        assert int(cells[1].replace(",", "")) >= 2500 // len(soak.VIEWS)
        assert int(cells[3].replace(",", "")) > 0        # saturating torques end episodes
        assert cells[4].strip() == "0" and cells[5].strip() == "0"   # no NaN, no exception


def test_fleet_management_benchmark_writes_a_table_and_a_figure_per_task(tmp_path, capsys):
    from benchmarks import fleet_management

    out = tmp_path / "fleet.md"
    assert fleet_management.main(["--task", "follower_failure", "--controller", "pf_fbl_ff",
                                  "--seeds", "2", "--max-cycles", "1250", "--localization",
                                  "truth", "--output", str(out), "--figures",
                                  str(tmp_path / "figures")]) == 0
    text = out.read_text()
    assert text in capsys.readouterr().out
    header = next(line for line in text.splitlines() if line.startswith("| controller"))
    assert "t_r failure [s]" in header and "collisions in t_r" in header and "J_τ" in header
    row = next(line for line in text.splitlines() if line.startswith("| C1-FF |"))
    assert len(row.split("|")) == len(header.split("|")) and "±" in row
    figure = tmp_path / "figures" / "fleet_follower_failure.png"
    assert figure.stat().st_size > 10_000 and "figures/fleet_follower_failure.png" in text


def test_fleet_management_benchmark_rejects_a_cap_before_the_events(capsys):
    from benchmarks import fleet_management

    with pytest.raises(SystemExit) as exit_info:
        fleet_management.main(["--task", "follower_failure", "--max-cycles", "100",
                               "--no-figures"])
    err = capsys.readouterr().err
    assert exit_info.value.code == 2 and "--max-cycles 100 ends follower_failure" in err
