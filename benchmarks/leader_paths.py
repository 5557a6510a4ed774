"""The leader on any path (issue 14): what a fresh track per episode costs, and what estimate
navigation costs the thesis reproduction::

    python -m benchmarks.leader_paths                       # prints the tables
    python -m benchmarks.leader_paths --output benchmarks/results/leader_paths.md

1. Per-episode track cost: drawing a random path (:func:`fleet_env.paths.random_path`), its
   reference, and the car's drive, compiled (:func:`fleet_env.car.drive_on_truth`) against
   the same loop in Python (its ``py_func``, what ``scenarios._drive`` ran before), the two
   alternated in one run; set against an episode's step time in the vector env (N = 5,
   B = 4,096, whole batched steps divided by B, times the episode's 3,050 steps).
2. The thesis reproduction with the leader steering on its estimate: C1-FF on S2 (known
   dynamics, the evaluation seeds) with ``leader_navigation="truth"`` and ``"estimate"``, and
   the estimate-navigated leader's deviation from the planned (truth-navigated) track.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

from baselines.jobs import print_written, write_text
from fleet_env import car
from fleet_env.config import FleetConfig
from fleet_env.paths import random_path
from fleet_env.scenarios import LeaderParams, TrackSpec, drive, path_reference, track_for

REPEATS = 7


def _best(f, repeats: int = REPEATS) -> float:
    """Best wall time [s] of ``repeats`` calls (the least disturbed on a shared machine)."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        f()
        times.append(time.perf_counter() - start)
    return min(times)


def track_costs() -> dict[str, float]:
    """Seconds per episode of each part of a fresh random-path track (compiled and Python
    drives alternated)."""
    spec, params = TrackSpec.of(FleetConfig(scenario="random")), LeaderParams()
    rng = np.random.default_rng(0)
    path = random_path(spec.random_path, params.max_curvature, rng)
    ref = path_reference(spec, path)
    args = (ref.ref, ref.speed, spec.physics_dt, spec.control_substeps, params.wheelbase,
            params.max_steering)
    car.drive_on_truth(*args)   # load the compiled drive
    compiled, python = [], []
    for _ in range(3):          # alternate: the machine's load hits both alike
        compiled.append(_best(lambda: car.drive_on_truth(*args)))
        python.append(_best(lambda: car.drive_on_truth.py_func(*args), 1))
    return {"random_path": _best(lambda: random_path(spec.random_path, params.max_curvature,
                                                     rng)),
            "reference": _best(lambda: path_reference(spec, path)),
            "drive_compiled": min(compiled), "drive_python": min(python),
            "track_total": _best(lambda: drive(spec, params, random_path(
                spec.random_path, params.max_curvature, rng))),
            "episode_steps": ref.n_steps}


def slam_costs() -> dict[str, float]:
    """Seconds of one leader SLAM realisation on a random path: open loop on the truth-navigated
    track (:func:`fleet_env.leader_slam.episode_estimate`, what ``"truth"`` runs per episode)
    and the closed loop of ``"estimate"`` (:func:`fleet_env.leader_slam.navigated_realisation`,
    one ``EKFSLAM.predict`` per step), alternated, best of 2 each."""
    from fleet_env.config import SlamSettings
    from fleet_env.leader_slam import band_world, episode_estimate, navigated_realisation
    from fleet_env.scenarios import random_track

    spec, settings = TrackSpec.of(FleetConfig(scenario="random")), SlamSettings()
    track, path = random_track(spec, np.random.default_rng(0))
    open_loop, closed_loop = [], []
    for seed in range(2):
        open_loop.append(_best(lambda: episode_estimate(
            track, settings, spec.control_dt, np.random.default_rng(seed),
            band_world(path, settings, np.random.default_rng(seed))), 1))
        closed_loop.append(_best(lambda: navigated_realisation(
            spec, path, settings, np.random.default_rng(seed)), 1))
    return {"open_loop": min(open_loop), "closed_loop": min(closed_loop)}


def vector_step_seconds(num_envs: int = 4096, n_followers: int = 5, steps: int = 40) -> float:
    """Best wall time [s] of one batched vector-env step (the thesis task, truth localization:
    the step's cost does not depend on the path)."""
    import fleet_env

    vec = fleet_env.vector_env(num_envs=num_envs, n_followers=n_followers,
                               localization="truth")
    vec.reset(seed=0)
    action = np.zeros((num_envs, 2 * n_followers), dtype=np.float32)
    for _ in range(5):
        vec.step(action)
    times = []
    for _ in range(steps):
        start = time.perf_counter()
        vec.step(action)
        times.append(time.perf_counter() - start)
    vec.close()
    return float(np.median(times))


def navigation_cost(seeds: int) -> tuple[str, dict[str, float]]:
    """C1-FF on S2 with truth vs estimate navigation: the evaluation's markdown and the
    leader's deviation from its planned track (mean over the kept episodes)."""
    from baselines.evaluation.harness import FIRST_SEED, evaluate

    rows, deviation = [], {}
    for mode in ("truth", "estimate"):
        result = evaluate({"C1-FF": "pf_fbl_ff"}, scenarios="thesis_s2", dynamics="known",
                          seeds=list(range(FIRST_SEED, FIRST_SEED + seeds)),
                          keep_records=None, leader_navigation=mode)
        case = result.cases[0]
        cell = result.result(case, "C1-FF")
        record = cell.record
        planned = track_for(TrackSpec.of(FleetConfig())).position
        moving = record.window("moving")
        dev = np.linalg.norm(record.leader_positions - planned[None], axis=-1)[:, moving]
        err = record.estimate_error[:, moving]
        deviation[mode] = (float(np.sqrt(np.mean(dev**2))), float(dev.max()),
                           float(np.sqrt(np.mean(err**2))))
        rows.append((mode, {k: float(np.mean(cell.values[k])) for k in KEYS}))
    return _navigation_table(rows, deviation), deviation


KEYS = ("radius_rms_moving", "shape_rms_moving", "radius_rms_tail", "shape_rms_tail",
        "min_distance_fl")


def _navigation_table(rows, deviation) -> str:
    head = ("| leader_navigation | " + " | ".join(KEYS)
            + " | leader deviation RMS / max [m] | estimate error RMS [m] |")
    lines = [head, "|" + "---|" * (len(KEYS) + 3)]
    for mode, values in rows:
        rms, peak, err = deviation[mode]
        lines.append(f"| {mode} | " + " | ".join(f"{values[k]:.4f}" for k in KEYS)
                     + f" | {rms:.4f} / {peak:.4f} | {err:.4f} |")
    return "\n".join(lines)


def report(seeds: int) -> str:
    costs = track_costs()
    step = vector_step_seconds()
    per_env_episode = step / 4096 * costs["episode_steps"]
    python_track = costs["track_total"] - costs["drive_compiled"] + costs["drive_python"]
    slam = slam_costs()
    lines = [
        "# The leader on any path: costs (issue 14)", "",
        f"`python -m benchmarks.leader_paths`, {platform.machine()}, one run, best of "
        f"{REPEATS} per part (compiled and Python drives alternated).", "",
        "## A fresh random-path track per episode", "",
        "| part | ms per episode |", "|---|---|",
        f"| random path (waypoints, spline, curvature check, redraws) | "
        f"{1e3 * costs['random_path']:.2f} |",
        f"| reference at every RK4 stage (spline evaluations) | {1e3 * costs['reference']:.2f} |",
        f"| car drive, compiled (fleet_env.car) | {1e3 * costs['drive_compiled']:.2f} |",
        f"| car drive, the same loop in Python (before) | {1e3 * costs['drive_python']:.1f} |",
        f"| whole track (path + reference + compiled drive) | "
        f"{1e3 * costs['track_total']:.2f} |", "",
        f"Compiled drive: {costs['drive_python'] / costs['drive_compiled']:.0f}x faster than "
        f"the Python loop. Vector env step (N = 5, B = 4,096, thesis task): "
        f"{1e3 * step:.1f} ms, i.e. {1e3 * per_env_episode:.2f} ms per env-episode of "
        f"{costs['episode_steps']} steps; a fresh track costs "
        f"{costs['track_total'] / per_env_episode:.2f}x that (the Python drive would cost "
        f"{python_track / per_env_episode:.1f}x).",
        "", "The track is the smaller part of a fresh episode: one leader SLAM realisation "
        f"costs {slam['open_loop']:.2f} s on the truth-navigated track (`\"truth\"`, the "
        f"open-loop run with preintegrated prediction) and {slam['closed_loop']:.2f} s in the "
        "closed loop of `\"estimate\"` (one `EKFSLAM.predict` and a scan update every 4th "
        "step, through the public API), i.e. "
        f"{slam['open_loop'] / per_env_episode:.0f}x and "
        f"{slam['closed_loop'] / per_env_episode:.0f}x an env-episode's step time: that is "
        "what the compiled SLAM core (issue 14 item 3) has to cut. What is left of the track's "
        "own cost is the spline's evaluation at every RK4 stage time (scipy `splev`); a "
        "compiled spline evaluation inside the drive would remove most of it.",
        "", "## Estimate navigation: the cost to the thesis reproduction", "",
        f"C1-FF on S2, known dynamics, {seeds} evaluation seeds (means), pooled SLAM "
        f"(16 realisations):", "",
    ]
    print("\n".join(lines), flush=True)
    table, _ = navigation_cost(seeds)
    lines.append(table)
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--output", default=None)
    args = parser.parse_args(argv)
    text = report(args.seeds)
    if args.output:
        print_written([write_text(Path(args.output), text)])
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
