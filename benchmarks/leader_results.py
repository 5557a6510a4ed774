"""The leader's results page (issue 14): the reference controllers on random paths against the
thesis paths S1/S2, the leader steering on its true pose against on its own EKF-SLAM estimate::

    python -m benchmarks.leader_results                     # 100 seeds: writes the page
    python -m benchmarks.leader_results --quick --seeds 2 --output /tmp/leader.md

Every row is one batched :func:`baselines.evaluation.harness.evaluate` cell (one env per seed
in one simulator, the evaluation seeds and SLAM pool), reduced by the project's metrics
(:func:`baselines.evaluation.metrics.episode_values`); the table shows mean ± std over the
seeds. The leader's deviation from its planned track is measured against the same seed's
truth-navigated leader (the random path is the first draw of a reset, so both navigations
drive the same path). The page also quotes the already-measured reactive-leader and SLAM
speed tables and states the random-path distribution. ``--quick`` runs C1-FF and C2 only.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

from baselines.evaluation.catalog import headers, metric
from baselines.evaluation.harness import EVALUATION_SLAM_SEED, FIRST_SEED, Case, evaluate
from baselines.jobs import print_written, write_text
from baselines.policies.registry import LABELS
from fleet_env.config import FleetConfig, SlamSettings, make_config
from fleet_env.recording import EpisodeRecord

RESULTS = Path(__file__).resolve().parent / "results"
OUTPUT = RESULTS / "leader.md"
CONTROLLERS = ("pf_fbl", "pf_fbl_ff", "nn_adaptive", "nn_pd")
QUICK_CONTROLLERS = ("pf_fbl_ff", "nn_adaptive")
PATHS = ("random", "thesis_s1", "thesis_s2")
NAVIGATIONS = ("truth", "estimate")
N_FOLLOWERS = 3
DYNAMICS = "known"
#: Metrics of the table (keys of :data:`baselines.evaluation.catalog.CATALOG`).
KEYS = ("shape_rms_moving", "radius_rms_moving", "effort")
#: The leader's columns [m], shown in mm.
LEADER_KEYS = ("deviation_rms", "deviation_max", "estimate_error_rms")
LEADER_HEADERS = ("leader dev. RMS [mm]", "leader dev. max [mm]", "leader est. err. RMS [mm]")


@dataclass
class Row:
    """One (path, navigation, controller) cell: per-seed values (B,) and its wall time [s]
    (the whole cell: env build, resets with their SLAM runs, stepping, metrics) and the
    stepping's alone."""

    path: str
    navigation: str
    controller: str
    values: dict[str, np.ndarray]
    wall_time: float
    step_time: float
    failure: str = ""


def base_config() -> FleetConfig:
    """The common configuration: EKF-SLAM localization with a fresh leader SLAM run (and
    world) per episode on every path, no pool (``slam.pool_size=None``): every row has one
    independent noise trace per seed, as a random path has anyway."""
    return make_config(localization="ekf_slam", slam=replace(
        SlamSettings(), seed=EVALUATION_SLAM_SEED, pool_size=None))


def case_of(path: str, navigation: str) -> Case:
    return Case(path, DYNAMICS, N_FOLLOWERS, overrides=(("leader_navigation", navigation),))


def leader_values(record: EpisodeRecord, planned: np.ndarray) -> dict[str, np.ndarray]:
    """Per episode (B,), over the moving window: the RMS and largest distance [m] of the true
    leader from its ``planned`` (B, T+1, 2) track, and the RMS of its estimate error [m]."""
    moving = record.window("moving")
    deviation = np.linalg.norm(record.leader_positions - planned, axis=-1)[:, moving]
    return {"deviation_rms": np.sqrt(np.mean(deviation**2, axis=1)),
            "deviation_max": deviation.max(axis=1),
            "estimate_error_rms": np.sqrt(np.mean(record.estimate_error[:, moving] ** 2,
                                                  axis=1))}


def run_row(path: str, navigation: str, controller: str, seeds: Sequence[int],
            planned: dict[str, np.ndarray]) -> Row:
    """One batched evaluation cell; a truth row sets ``planned[path]`` (each seed's
    truth-navigated leader, the plan the estimate rows are measured against; NaN deviations
    if no truth row of the path ran)."""
    case, label = case_of(path, navigation), LABELS[controller]
    start = time.perf_counter()
    cell = evaluate({label: controller}, cases=[case], seeds=seeds, config=base_config(),
                    keep_records=None).result(case, label)
    wall = time.perf_counter() - start
    values = dict(cell.values)
    if cell.record is not None:
        if navigation == "truth":
            planned.setdefault(path, cell.record.leader_positions.copy())
        plan = planned.get(path, np.full_like(cell.record.leader_positions, np.nan))
        values.update(leader_values(cell.record, plan))
        values["return_per_follower"] = values["return"] / cell.record.n_followers
    return Row(path, navigation, label, values, wall, cell.wall_time, cell.failure)


def run_rows(seeds: Sequence[int], controllers: Sequence[str],
             progress: Callable[[Row], None] | None = None) -> list[Row]:
    """Every (path, navigation, controller) row, truth before estimate on each path."""
    rows, planned = [], {}
    for path in PATHS:
        for navigation in NAVIGATIONS:
            for controller in controllers:
                rows.append(run_row(path, navigation, controller, seeds, planned))
                if progress is not None:
                    progress(rows[-1])
    return rows


# ---------------------------------------------------------------------- the page
def mean_std(values: np.ndarray, scale: float = 1.0, decimals: int | str = 2) -> str:
    """``mean ± std`` over the finite seeds (``(k/B)`` when only k were finite)."""
    finite = np.asarray(values, dtype=float)
    finite = finite[np.isfinite(finite)]
    if finite.size == 0:
        return "–"
    spec = decimals if isinstance(decimals, str) else f".{decimals}f"
    std = finite.std(ddof=1) if finite.size > 1 else 0.0
    text = f"{finite.mean() * scale:{spec}} ± {std * scale:{spec}}"
    return text if finite.size == np.size(values) else f"{text} ({finite.size}/{np.size(values)})"


def row_cells(row: Row) -> list[str]:
    """The table cells of one row after its labels."""
    if row.failure:
        return [row.failure.partition(" (")[0]] + [""] * (len(KEYS) + len(LEADER_KEYS) + 1)
    cells = [mean_std(row.values[k], metric(k).scale, metric(k).decimals) for k in KEYS]
    cells.append(mean_std(row.values["return_per_follower"], decimals=0))
    cells += [mean_std(row.values[k], 1e3, 1) for k in LEADER_KEYS]
    return cells + [f"{row.wall_time:.0f} ({row.step_time:.0f})"]


def results_table(rows: Sequence[Row]) -> str:
    header = (["path", "leader_navigation", "controller"] + headers(KEYS)
              + ["return / follower"] + list(LEADER_HEADERS) + ["wall [s] (stepping)"])
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += [f"| {r.path} | {r.navigation} | {r.controller} | " + " | ".join(row_cells(r))
              + " |" for r in rows]
    return "\n".join(lines) + "\n"


def ratio_table(rows: Sequence[Row]) -> str:
    """Per path: the estimate row's mean over the truth row's of each controller's
    ``shape_rms_moving`` and of the leader's estimate error (the first controller's rows)."""
    def ratio(path: str, controller: str, key: str) -> str:
        cells = {r.navigation: r for r in rows if (r.path, r.controller) == (path, controller)}
        if any(n not in cells or cells[n].failure for n in NAVIGATIONS):
            return "–"
        truth, estimate = (float(np.nanmean(cells[n].values[key])) for n in NAVIGATIONS)
        return f"{estimate / truth:.3f}"

    controllers = list(dict.fromkeys(r.controller for r in rows))
    header = ["path"] + [f"E_shape mov, {c}" for c in controllers] + ["leader est. err."]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for path in dict.fromkeys(r.path for r in rows):
        cells = [ratio(path, c, "shape_rms_moving") for c in controllers]
        cells.append(ratio(path, controllers[0], "estimate_error_rms"))
        lines.append(f"| {path} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def quoted_table(name: str, heading: str | None = None) -> str:
    """The first markdown table of ``benchmarks/results/<name>`` after the line starting with
    ``heading`` (the file's first table without one)."""
    lines = (RESULTS / name).read_text().splitlines()
    if heading is not None:
        lines = lines[next(i for i, line in enumerate(lines) if line.startswith(heading)):]
    first = next(i for i, line in enumerate(lines) if line.startswith("|"))
    end = next((i for i in range(first, len(lines)) if not lines[i].startswith("|")),
               len(lines))
    return "\n".join(lines[first:end]) + "\n"


def distribution_text(config: FleetConfig) -> str:
    """The random-path distribution (:class:`fleet_env.paths.RandomPaths`) in one paragraph,
    from the config's own settings."""
    from fleet_env.scenarios import LeaderParams

    paths, kappa = config.random_path, LeaderParams().max_curvature
    duration = (config.hold_time + config.ramp_time / 2 + paths.length / config.leader_speed
                + config.tail_time)
    return (f"A random path (`fleet_env.paths.RandomPaths`, docs/leader.md) is a random walk "
            f"of {paths.n_waypoints} waypoints {paths.spacing:g} m apart from S2's start "
            f"heading +x, each turning the heading by a uniform angle in "
            f"±{np.degrees(paths.max_turn):.0f}° (the first segment straight), smoothed by "
            f"S2's spline (smoothing {paths.smoothing:g} m² per waypoint) and cut at "
            f"{paths.length:g} m of arc length (S2: 10.47 m); a draw whose curvature anywhere "
            f"exceeds {paths.curvature_margin:.0%} of the car's tightest "
            f"{kappa:.2f} 1/m (i.e. {paths.curvature_margin * kappa:.2f} 1/m) is redrawn. "
            f"The leader's speed profile is S1/S2's: hold {config.hold_time:g} s, a "
            f"{config.ramp_time:g} s ramp to {config.leader_speed:g} m/s, cruise, stop at the "
            f"path's end, a {config.tail_time:g} s tail ({duration:g} s per episode). The "
            f"world's landmarks lie in a {config.slam.landmark_margin:g} m band about the path.")


def markdown(rows: Sequence[Row], seeds: Sequence[int], controllers: Sequence[str],
             total: float, command: str) -> str:
    labels = ", ".join(LABELS[c] for c in controllers)
    cut = ("" if tuple(controllers) == CONTROLLERS else
           f" Only {labels} ran (the quick mode); C1 and C2-PD are left out.")
    return "\n".join([
        "# The leader: results (issue 14)", "",
        f"`{command}`, {platform.machine()}, "
        f"one run, {total / 60:.1f} min in all on a shared 2-core machine (other jobs "
        f"running: wall times are this run's, comparable within the table only).{cut}", "",
        "## Reference controllers: random paths vs the thesis paths, truth vs estimate "
        "navigation", "",
        f"{labels}; {N_FOLLOWERS} followers, {DYNAMICS} dynamics, EKF-SLAM localization, "
        f"seeds {seeds[0]}-{seeds[-1]} (the evaluation seeds, {len(seeds)} episodes per row, "
        "the same seeds in every row). `random`: a fresh path, world and leader SLAM run per "
        "episode; `thesis_s1`/`thesis_s2`: the thesis path, and a fresh world and SLAM run "
        "per episode too (`slam.pool_size=None`, not the default pool of 16 realisations: "
        "every row then has one independent SLAM noise trace per seed; the pooled setting "
        "of the thesis reproduction is compared in [leader_paths.md](leader_paths.md)). "
        "Each row is one batched rollout "
        "(`baselines.evaluation.rollout`: one simulator, one env per seed, the core the vector "
        "env wraps). `leader_navigation=\"truth\"`: the leader steers on its true "
        "pose; `\"estimate\"`: on its own EKF-SLAM estimate (docs/leader.md).", "",
        "Mean ± std over the seeds. E_shape and e_c: the moving-window RMS shape and radius "
        "errors about the true leader (SPEC §7.3); return / follower: the episode's summed "
        "reward divided by the followers; J_τ: the control effort. Leader dev.: the true "
        "leader's distance from the same seed's truth-navigated leader (its planned track) "
        "over the moving window, RMS and largest per episode; leader est. err.: the RMS of "
        "its SLAM position error there. Wall: the whole row (one batched "
        "`baselines.evaluate` cell: env build, resets with their SLAM runs, stepping, "
        "metrics), in brackets the batched stepping alone.", "",
        results_table(rows),
        "Estimate over truth navigation, the ratio of the means (> 1: larger when the "
        "leader steers on its estimate):", "",
        ratio_table(rows),
        "## Reactive leader and SLAM speed (quoted)", "",
        "Copied from the committed pages, not re-run here.", "",
        "**Reactive leader: completion of S2** ([reactive_leader.md](reactive_leader.md), "
        "`python -m benchmarks.reactive_leader`, the `reactive_leader` task, five followers):",
        "", quoted_table("reactive_leader.md", "## Completion"),
        "**EKF-SLAM speed, compiled core vs the numpy reference, same run** "
        "([slam_speed.md](slam_speed.md), `python -m benchmarks.slam_speed`):", "",
        quoted_table("slam_speed.md"),
        "## The random-path distribution", "",
        distribution_text(base_config()), ""])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=100, help="episodes per row (default 100)")
    parser.add_argument("--quick", action="store_true", help="C1-FF and C2 only (smoke test)")
    parser.add_argument("--output", default=str(OUTPUT), help="the page (default: "
                        "benchmarks/results/leader.md)")
    args = parser.parse_args(argv)
    if args.seeds < 1:
        parser.error("--seeds must be >= 1")
    seeds = list(range(FIRST_SEED, FIRST_SEED + args.seeds))
    controllers = QUICK_CONTROLLERS if args.quick else CONTROLLERS
    start = time.perf_counter()
    rows = run_rows(seeds, controllers, lambda r: print(
        f"{r.path} {r.navigation} {r.controller}: {r.wall_time:.1f} s", flush=True))
    command = " ".join(["python -m benchmarks.leader_results", f"--seeds {args.seeds}"]
                       + (["--quick"] if args.quick else []))
    text = markdown(rows, seeds, controllers, time.perf_counter() - start, command)
    print_written([write_text(Path(args.output), text)])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
