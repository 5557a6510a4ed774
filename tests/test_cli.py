"""The ``fleet-env`` command as users run it: help, tiny runs of every subcommand (the files
each announces exist and read back), bad arguments (exit 2, one line naming the argument)."""

import csv
import importlib
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from baselines.cli import COMMANDS, load_job, main
from baselines.policies.registry import LABELS, POLICIES
from fleet_env.datasets import DATA_DIR_ENV, dataset_dir

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = Path(sys.executable).with_name("fleet-env")   # the venv's console script


def announced(stdout: str, cwd: Path | None = None) -> list[Path]:
    """The paths a job lists after its closing ``wrote:`` line (each must exist, relative
    ones in the job's working folder ``cwd``)."""
    assert "wrote:\n" in stdout, stdout
    paths = [Path(line.strip()) for line in stdout.split("wrote:\n")[-1].splitlines()]
    assert paths and all(((cwd or Path()) / path).is_file() for path in paths), paths
    return paths


def run_cli(*args: str, script: bool = False, **kwargs) -> subprocess.CompletedProcess:
    command = [str(SCRIPT)] if script else [sys.executable, "-m", "baselines.cli"]
    return subprocess.run(command + list(args), capture_output=True, text=True, timeout=600,
                          **kwargs)


def error_line(stderr: str) -> str:
    lines = stderr.strip().splitlines()
    assert lines, "no error message"
    return lines[-1]


# ---------------------------------------------------------------------- help
def test_installed_script_is_on_the_venv_path_and_lists_every_command():
    assert SCRIPT.is_file(), "fleet-env is not installed: pip install -e . --no-deps"
    result = run_cli("--help", script=True)
    assert result.returncode == 0 and result.stderr == ""
    assert result.stdout.startswith("usage: fleet-env")
    for name in COMMANDS:
        assert f"    {name}" in result.stdout
    assert "examples:" in result.stdout


def test_every_command_is_a_job_named_as_its_subcommand():
    for name in COMMANDS:
        job = load_job(name)
        assert job is not None and job.name == name and job.summary


@pytest.mark.parametrize("name", list(COMMANDS))
def test_job_help_has_description_options_and_examples(name, capsys):
    with pytest.raises(SystemExit) as exit_:
        main([name, "--help"])
    assert exit_.value.code == 0
    text = capsys.readouterr().out
    assert text.startswith(f"usage: fleet-env {name}")
    assert "options:" in text and f"examples:\n  fleet-env {name}" in text


@pytest.mark.parametrize("name, module", [("evaluate", "baselines.evaluation.harness"),
                                          ("train", "baselines.training.stable_baselines")])
def test_library_modules_run_the_same_job_on_their_own(name, module):
    result = subprocess.run([sys.executable, "-m", module, "--help"], capture_output=True,
                            text=True, cwd=ROOT)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith(f"usage: python -m {module}") and "--out" in result.stdout


# ---------------------------------------------------------------------- bad arguments
@pytest.mark.parametrize("argv, argument", [
    (["demo", "--scenario", "mars"], "--scenario"),
    (["demo", "-n", "1"], "--n-followers"),
    (["demo", "--controller", "pid"], "--controller"),
    (["demo", "--seed", "-1"], "--seed"),
    (["demo", "--max-cycles", "0"], "--max-cycles"),
    (["demo", "--fps", "nan"], "--fps"),
    (["demo", "--set", "no_such_field=1"], "--set"),
    (["demo", "--set", "hold_time=-1"], "--set"),
    (["demo", "--set", "scenario=static"], "--set"),
    (["demo", "--controller", "pf_fbl", "--video-controller", "nn_pd"], "--video-controller"),
    (["demo", "--no-such-option"], "--no-such-option"),
    (["reproduce", "--set", "n_followers=4"], "--set"),
    (["reproduce", "--seeds", "0"], "--seeds"),
    (["bench", "--threads", "1,x"], "--threads"),
    (["slam", "--sensitivity", "--duration", "10"], "--sensitivity"),
    (["slam-overhead", "-n", "1"], "--n-followers"),
    (["no-such-command"], "COMMAND"),
])
def test_bad_arguments_exit_2_with_one_line_naming_the_argument(argv, argument, capsys,
                                                                tmp_path):
    with pytest.raises(SystemExit) as exit_:
        main(argv + (["--out", str(tmp_path)] if argv[0] in ("demo", "reproduce") else []))
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    line = error_line(err)
    assert line.startswith("fleet-env") and ": error: " in line and argument in line
    assert not any(tmp_path.iterdir())                   # nothing ran


def test_library_config_errors_are_one_line_usage_errors(tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["evaluate", "--n-followers", "1", "--out", str(tmp_path)])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    line = error_line(err)
    assert line.startswith("fleet-env evaluate: error: ") and "n_followers" in line
    with pytest.raises(ValueError, match="n_followers"):    # --debug: the real traceback
        main(["--debug", "evaluate", "--n-followers", "1", "--out", str(tmp_path)])


def test_missing_data_set_says_how_to_point_at_it(tmp_path):
    result = run_cli("slam", "--out", str(tmp_path / "out"),
                     env={**os.environ, DATA_DIR_ENV: str(tmp_path)})
    assert result.returncode == 2 and "Traceback" not in result.stderr
    line = error_line(result.stderr)
    assert line.startswith("fleet-env slam: error: the Victoria Park data set is not available")
    assert DATA_DIR_ENV in line and "--data" in line
    assert not (tmp_path / "out").exists()


# ---------------------------------------------------------------------- tiny runs
def test_demo_writes_metrics_plots_and_a_gif(tmp_path):
    """Every controller on a shortened S2 (fast leader, short hold): the table it prints is
    the one it writes, the CSV holds the same numbers, the figures and the GIF read back."""
    import imageio.v3 as iio
    from matplotlib.image import imread

    result = run_cli("demo", "--out", str(tmp_path), "--no-progress", "--frame-every", "25",
                     "--set", "hold_time=2", "--set", "leader_speed=1", "--set", "tail_time=1")
    assert result.returncode == 0, result.stderr
    files = announced(result.stdout)
    names = {p.name for p in files}
    assert {"metrics.md", "metrics.csv", "comparison.png", "pf_fbl_ff.gif"} <= names
    assert {f"episode_{c}.png" for c in POLICIES} <= names
    table = [line for line in result.stdout.splitlines() if line.startswith("| C")]
    assert len(table) == len(POLICIES)
    assert "\n".join(table) in (tmp_path / "metrics.md").read_text()
    with (tmp_path / "metrics.csv").open() as handle:
        rows = {row["controller"]: row for row in csv.DictReader(handle)}
    assert list(rows) == list(POLICIES)
    for line, name in zip(table, POLICIES):
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert cells[0] == f"{LABELS[name]} ({name})"
        # e_c in the moving window, printed in mm, is the CSV's value in m
        assert float(cells[1]) == pytest.approx(
            1e3 * float(rows[name]["radius_rms_moving_mean"]), abs=0.006)
        effort = float(rows[name]["effort_mean"])
        assert np.isfinite(effort) and effort > 0 and rows[name]["effort_count"] == "1"
    for png in ("comparison.png", "episode_nn_adaptive.png"):
        image = imread(tmp_path / png)
        assert image.ndim == 3 and image.shape[0] > 200 and image.std() > 0
    frames = iio.imread(tmp_path / "pf_fbl_ff.gif", index=None)
    steps = int(result.stdout.split(" steps of ")[0].rsplit(" ", 1)[-1])
    assert frames.shape[0] == steps // 25 + 1 and frames.shape[-1] in (3, 4)


def test_demo_simulates_each_controller_once(tmp_path, monkeypatch):
    """Metrics, figures and the video of a controller come from one recorded episode: the
    simulator steps exactly n_steps times per controller (not twice, as a separate rollout
    for the metrics would)."""
    from baselines.evaluation.reports.demo import run_demo
    from fleet_env.config import make_config
    from fleet_env.sim import FleetSimulator

    calls = []
    step = FleetSimulator.step
    monkeypatch.setattr(FleetSimulator, "step",
                        lambda self, *a, **k: calls.append(self.num_envs) or step(self, *a, **k))
    config = make_config(max_cycles=12, localization="truth")
    result = run_demo(config, ["pf_fbl", "nn_pd"], seed=0, out=tmp_path, video="gif",
                      video_controller="nn_pd", frame_every=4, progress=False)
    assert calls == [1] * (2 * 12)
    assert (tmp_path / "nn_pd.gif").is_file()
    record = result.records["nn_pd"]
    assert record.n_steps == 12 and "max_output_weight_norm" in result.metrics["nn_pd"]
    assert result.metrics["pf_fbl"]["effort"] == pytest.approx(
        result.records["pf_fbl"].control_cost()[0])


def test_demo_through_the_installed_script_writes_an_mp4(tmp_path):
    import imageio.v3 as iio

    result = run_cli("demo", "--controller", "nn_pd", "--localization", "truth",
                     "--max-cycles", "40", "--frame-every", "4", "--video-format", "mp4",
                     "--no-progress", "--out", str(tmp_path), script=True)
    assert result.returncode == 0, result.stderr
    assert tmp_path / "nn_pd.mp4" in announced(result.stdout)
    assert "40 steps of 0.05 s" in result.stdout
    frames = iio.imread(tmp_path / "nn_pd.mp4", index=None)
    assert frames.shape[0] == 40 // 4 + 1 and frames.ndim == 4 and frames.std() > 0


def test_evaluate_tiny_run(tmp_path, capsys):
    assert main(["evaluate", "--policy", "pf_fbl", "--dynamics", "known", "--seeds", "2",
                 "--out", str(tmp_path), "--no-figures"]) == 0
    assert "| C1 |" in capsys.readouterr().out
    assert (tmp_path / "evaluation.md").is_file() and (tmp_path / "evaluation.csv").is_file()


@pytest.mark.slow
def test_train_tiny_run(tmp_path):
    result = run_cli("train", "--out", str(tmp_path), "--timesteps", "600", "--n-fleets", "2",
                     "--eval-freq", "100000", "--checkpoint-freq", "100000", "--no-progress",
                     "--no-tensorboard", script=True)
    assert result.returncode == 0, result.stderr
    assert "trained" in result.stdout and (tmp_path / "final" / "model.zip").is_file()


def test_slam_overhead_tiny_run(tmp_path, capsys):
    out = tmp_path / "overhead.md"
    assert main(["slam-overhead", "-n", "2", "--episodes", "1", "--max-cycles", "20",
                 "--no-progress", "--output", str(out)]) == 0
    text = out.read_text()
    assert "20 steps per episode" in text
    rows = [line for line in text.splitlines() if line.startswith("| truth") or
            line.startswith("| ekf_slam")]
    assert len(rows) == 3 and rows[0].endswith("| 100 % |")
    assert announced(capsys.readouterr().out) == [out]


@pytest.fixture
def victoria_park():
    try:
        return dataset_dir("victoria_park")
    except FileNotFoundError as exc:
        pytest.skip(f"Victoria Park data set not available: {exc}")


def test_slam_first_minute_report_map_and_trajectory(victoria_park, tmp_path):
    from matplotlib.image import imread

    result = run_cli("slam", "--duration", "60", "--no-progress", "--out", str(tmp_path),
                     "--trajectory", str(tmp_path / "trajectory.csv"))
    assert result.returncode == 0, result.stderr
    files = announced(result.stdout)
    assert {p.name for p in files} == {"trajectory.csv", "victoria_park_map.png",
                                       "victoria_park.md"}
    report = (tmp_path / "victoria_park.md").read_text()
    assert report.startswith("# Victoria Park EKF-SLAM benchmark (first 1.0 min of the run)")
    assert "fleet-env slam --duration 60" in report and "](victoria_park_map.png)" in report
    rms = float(report.split("| RMS error vs GPS (GPS frame, no alignment) | ")[1].split(" m")[0])
    assert 0.1 < rms < 5.0                  # the first minute: ~1.6 m; dead reckoning drifts
    trajectory = np.loadtxt(tmp_path / "trajectory.csv", delimiter=",", skiprows=1)
    assert trajectory.shape[1] == 3 and np.all(np.diff(trajectory[:, 0]) > 0)
    assert 55.0 < trajectory[-1, 0] - trajectory[0, 0] <= 60.0
    assert imread(tmp_path / "victoria_park_map.png").ndim == 3


# ---------------------------------------------------------------------- benchmarks/ scripts
@pytest.mark.parametrize("script, default", [
    ("reproduce_thesis.py", "benchmarks/results"), ("victoria_park.py", "benchmarks/results"),
    ("slam_overhead.py", None)])
def test_benchmark_scripts_run_the_same_jobs(script, default):
    result = subprocess.run([sys.executable, f"benchmarks/{script}", "--help"], cwd=ROOT,
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith(f"usage: python benchmarks/{script}")
    if default:
        assert f"(default: {default})" in " ".join(result.stdout.split())


def test_throughput_benchmark_runs_as_a_module_of_the_checkout():
    result = subprocess.run([sys.executable, "-m", "benchmarks.throughput", "--help"], cwd=ROOT,
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("usage: python -m benchmarks.throughput")


def test_victoria_park_script_writes_into_benchmarks_results_of_the_working_folder(
        victoria_park, tmp_path):
    result = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "victoria_park.py"),
                             "--duration", "20", "--no-progress", "--no-figure"], cwd=tmp_path,
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert announced(result.stdout, tmp_path) == [Path("benchmarks/results/victoria_park.md")]
    assert (tmp_path / "benchmarks" / "results" / "victoria_park.md").is_file()


def test_set_values_are_python_literals_or_strings():
    import argparse

    from baselines.jobs import assignment
    assert assignment("hold_time=3") == ("hold_time", 3)
    assert assignment("victoria_park_window=(0, 30.5)") == ("victoria_park_window", (0, 30.5))
    assert assignment("terminate_on_collision=True") == ("terminate_on_collision", True)
    assert assignment(" scenario = static") == ("scenario", "static")
    with pytest.raises(argparse.ArgumentTypeError, match="FIELD=VALUE"):
        assignment("hold_time")


# ---------------------------------------------------------------------- output locations
def _unwritable_folder() -> Path:
    """A folder nobody can create files in, root included (sysfs)."""
    return Path("/sys/fleet-env-output-check")


#: the function each job's run hands its work to
WORK = {"evaluate": "evaluate", "demo": "run_demo", "train": "train"}


@pytest.mark.parametrize("argv", [
    ["evaluate", "--policy", "pf_fbl", "--seeds", "1"],
    ["demo", "--controller", "pf_fbl", "--max-cycles", "5", "--no-video", "--no-progress"],
    ["train", "--timesteps", "10", "--no-progress", "--no-tensorboard"],
])
@pytest.mark.parametrize("where", ["under_a_file", "a_file", "unwritable"])
def test_output_location_is_checked_before_the_work_starts(argv, where, tmp_path, capsys,
                                                           monkeypatch):
    blocker = tmp_path / "notes.txt"
    blocker.write_text("a file, not a folder\n")
    out = {"under_a_file": blocker / "out", "a_file": blocker,
           "unwritable": _unwritable_folder() / "out"}[where]
    if where == "unwritable" and os.access("/sys", os.W_OK) and os.getuid() != 0:
        pytest.skip("/sys is writable here")
    started = []
    module = importlib.import_module(COMMANDS[argv[0]])
    work = WORK[argv[0]]
    monkeypatch.setattr(module, work, lambda *a, **k: started.append(work))
    with pytest.raises(SystemExit) as exit_:
        main(argv + ["--out", str(out)])
    assert exit_.value.code == 2 and not started                # the work never started
    err = capsys.readouterr().err
    assert "Traceback" not in err
    line = error_line(err)
    assert line.startswith(f"fleet-env {argv[0]}: error: argument --out: "), line
    assert str(out) in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]   # no probe left


def test_output_check_accepts_new_and_existing_folders_and_files(tmp_path):
    from baselines.jobs import check_output_location

    assert check_output_location(tmp_path / "a" / "b") == tmp_path / "a" / "b"
    assert not (tmp_path / "a").exists()                      # checking creates nothing
    assert check_output_location(tmp_path) == tmp_path
    assert check_output_location(tmp_path / "a" / "table.md", folder=False)
    with pytest.raises(ValueError, match="is a folder, not a file"):
        check_output_location(tmp_path, folder=False)
    assert list(tmp_path.iterdir()) == []


def test_ctrl_c_stops_a_job_with_one_line_and_no_video_left(tmp_path, capsys, monkeypatch):
    """Ctrl-C while the demo films: exit 130, one line, no traceback, no truncated GIF."""
    from fleet_env.sim import FleetSimulator

    step, calls = FleetSimulator.step, [0]

    def interrupted(self, *args, **kwargs):
        calls[0] += 1
        if calls[0] == 30:
            raise KeyboardInterrupt
        return step(self, *args, **kwargs)

    monkeypatch.setattr(FleetSimulator, "step", interrupted)
    assert main(["demo", "--controller", "pf_fbl", "--max-cycles", "60", "--frame-every", "2",
                 "--no-progress", "--out", str(tmp_path)]) == 130
    err = capsys.readouterr().err
    assert "Traceback" not in err and error_line(err) == "fleet-env demo: interrupted"
    assert not list(tmp_path.glob("*.gif")) and not list(tmp_path.glob(".*"))
