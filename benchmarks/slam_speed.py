"""The compiled EKF-SLAM core against the numpy reference, side by side in one run (issue 14)::

    python -m benchmarks.slam_speed                          # prints the table
    python -m benchmarks.slam_speed --output benchmarks/results/slam_speed.md
    python -m benchmarks.slam_speed --victoria-park 1        # also the real data set (minutes)
    python -m benchmarks.slam_speed --vector-steps 0         # no vector env (no kernel compile)

Rows, each timed for both backends in alternating rounds (the machine is shared: compare the
ratio of one run, best round of each):

* ``EKFSLAM.predict`` and ``EKFSLAM.update`` per call at 15 and 200 landmarks (the small car of
  SPEC §5.6; a scan of 8 observations of mapped landmarks, known and nearest-neighbour
  association; the filter state is the same for both backends);
* one whole simulated S2 realisation of the leader (:func:`fleet_env.leader_slam.episode_estimate`,
  3,145 steps, 786 scans), and its cost against the vector env's step time for one episode
  (``fleet_env.vector_env(n_followers=5, num_envs=4096)``: seconds per batch step × episode
  steps / 4,096 envs);
* optionally the whole Victoria Park run (:func:`fleet_env.slam.victoria_park.run_victoria_park`)
  with its RMS against GPS;
* the compile seconds of the SLAM core on an empty numba cache (a child process with a fresh
  ``NUMBA_CACHE_DIR``) and its load seconds from a warm cache.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable

# As tests/conftest.py and benchmarks/slam_episode.py: the numpy reference's small matrices only
# lose from BLAS threads on a shared machine.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

from baselines.jobs import add_output_argument, emit_report, int_at_least
from fleet_env.slam import EKFSLAM, SMALL_CAR

BACKENDS = ("numpy", "compiled")
Q = np.diag([0.02**2, math.radians(2.0) ** 2])
R = np.diag([0.05**2, math.radians(1.0) ** 2])
SCAN = 8  # observations per timed update

_COMPILE_CHILD = """
import time, numpy as np
t = time.perf_counter()
from fleet_env.slam import EKFSLAM, SMALL_CAR
for assoc in ("known", "nearest"):
    f = EKFSLAM(motion=SMALL_CAR, x0=np.zeros(3), P0=np.eye(3) * 1e-4, Q=np.eye(2) * 1e-4,
                R=np.eye(2) * 1e-3, association=assoc)
    f.predict(np.array([0.1, 0.0]), 0.05)
    f.update(np.array([[1.0, 0.1]]), np.array([0]) if assoc == "known" else None)
from fleet_env.slam.compiled_run import run_episode  # the whole-episode loop
import fleet_env.slam.simulate as sim
from fleet_env.slam import LaserConfig, OdometryNoise, simulate_trajectory
u = np.tile([0.1, 0.1], (8, 1))
p = simulate_trajectory(SMALL_CAR, np.zeros(3), u, 0.05)
sim.run_simulated_slam(p, u, 0.05, np.array([[1.0, 0.2]]), LaserConfig(), OdometryNoise(),
                       np.random.default_rng(0))
print(time.perf_counter() - t)
"""


def mapped_filter(backend: str, n_landmarks: int, association: str) -> EKFSLAM:
    """A filter with ``n_landmarks`` mapped around the car (same state for every backend)."""
    slam = EKFSLAM(motion=SMALL_CAR, x0=np.zeros(3), P0=np.diag([1e-4, 1e-4, 1e-5]), Q=Q, R=R,
                   association="known", backend=backend, capacity=n_landmarks + SCAN)
    rng = np.random.default_rng(0)
    rho = rng.uniform(1.0, 3.5, n_landmarks)
    beta = rng.uniform(-1.4, 1.4, n_landmarks)
    for _ in range(2):  # seen twice: confirmed, never pruned as tentative with "nearest"
        for chunk in np.array_split(np.arange(n_landmarks), max(1, n_landmarks // SCAN)):
            slam.update(np.column_stack([rho[chunk], beta[chunk]]), chunk)
    slam.association = association  # switch after mapping: the same map for both modes
    slam._next_id = n_landmarks
    return slam


def scan_of(slam: EKFSLAM, rng: np.random.Generator) -> np.ndarray:
    """Readings (SCAN, 2) of SCAN mapped landmarks from the current estimate, with noise."""
    pose, lms = slam.pose, slam.landmarks
    pick = rng.choice(len(lms), SCAN, replace=False)
    d = lms[pick] - pose[:2]
    z = np.column_stack([np.hypot(d[:, 0], d[:, 1]),
                         np.arctan2(d[:, 1], d[:, 0]) - pose[2]])
    return z + rng.standard_normal(z.shape) * np.sqrt(np.diag(R)), slam.landmark_ids[pick]


def per_call(make: Callable[[str], Callable[[], None]], calls: int, rounds: int
             ) -> dict[str, float]:
    """Best seconds per call of each backend over ``rounds`` alternating rounds."""
    best = {b: math.inf for b in BACKENDS}
    for _ in range(rounds):
        for backend in BACKENDS:
            step = make(backend)
            step()  # warm (and compile) outside the timing
            start = time.perf_counter()
            for _ in range(calls):
                step()
            best[backend] = min(best[backend], (time.perf_counter() - start) / calls)
    return best


def predict_case(n_landmarks: int) -> Callable[[str], Callable[[], None]]:
    def make(backend: str) -> Callable[[], None]:
        slam = mapped_filter(backend, n_landmarks, "known")
        u = np.array([0.1, 0.05])
        return lambda: slam.predict(u, 0.05)
    return make


def update_case(n_landmarks: int, association: str) -> Callable[[str], Callable[[], None]]:
    """One update per call; the scans are drawn before, the same for both backends."""
    def make(backend: str) -> Callable[[], None]:
        slam = mapped_filter(backend, n_landmarks, association)
        rng = np.random.default_rng(1)
        scans = [scan_of(slam, rng) for _ in range(64)]
        k = iter(range(10**9))

        def step() -> None:
            z, ids = scans[next(k) % len(scans)]
            slam.update(z, ids if association == "known" else None)
        return step
    return make


def realisation_seconds(rounds: int) -> dict[str, float]:
    """Best seconds of one fresh S2 leader realisation (:func:`episode_estimate`) per backend."""
    import fleet_env
    from fleet_env.leader_slam import episode_estimate
    from fleet_env.scenarios import build_leader_track

    config = fleet_env.make_config(n_followers=5)
    track = build_leader_track(config)
    best = {b: math.inf for b in BACKENDS}
    for r in range(rounds + 1):  # round 0 warms up
        for backend in BACKENDS:
            start = time.perf_counter()
            episode_estimate(track, config.slam, config.control_dt, np.random.default_rng(r),
                             backend=backend)
            if r:
                best[backend] = min(best[backend], time.perf_counter() - start)
    return best


def vector_episode_seconds(steps: int, num_envs: int = 4096) -> tuple[float, int]:
    """Seconds of the vector env's step time per env-episode, and the episode's steps."""
    import fleet_env

    env = fleet_env.vector_env(n_followers=5, num_envs=num_envs)
    env.reset(seed=0)
    actions = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
    env.step(actions)  # compile / load the kernel outside the timing
    start = time.perf_counter()
    for _ in range(steps):
        env.step(actions)
    per_step = (time.perf_counter() - start) / steps
    episode = env.simulator.n_steps
    env.close()
    return per_step * episode / num_envs, int(episode)


def victoria_park_seconds(rounds: int) -> tuple[dict[str, float], dict[str, float]]:
    """Best seconds and the RMS against GPS [m] of the whole Victoria Park run per backend."""
    from fleet_env.slam.victoria_park import (
        VictoriaParkConfig,
        initial_heading_from_gps,
        load_victoria_park,
        run_victoria_park,
        score_against_gps,
    )

    data = load_victoria_park()
    config = VictoriaParkConfig(initial_heading=initial_heading_from_gps(data))
    best, rms = {b: math.inf for b in BACKENDS}, {}
    for _ in range(rounds):
        for backend in BACKENDS:
            run = run_victoria_park(data, config, backend=backend)
            best[backend] = min(best[backend], run.wall_time)
            rms[backend] = score_against_gps(run, data).rms
    return best, rms


def compile_seconds() -> tuple[float, float]:
    """Seconds of the SLAM core's first calls in a child on an empty and then a warm cache."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        times = [float(subprocess.run([sys.executable, "-c", _COMPILE_CHILD], env=env, check=True,
                                      capture_output=True, text=True).stdout.split()[-1])
                 for _ in range(2)]
    return times[0], times[1]


def _row(name: str, best: dict[str, float], unit: float, unit_name: str, target: str) -> str:
    ratio = best["numpy"] / best["compiled"]
    return (f"| {name} | {best['numpy'] * unit:.1f} {unit_name} | {best['compiled'] * unit:.1f} "
            f"{unit_name} | {ratio:.1f}x | {target} |")


def report(calls: int, rounds: int, vector_steps: int, vp_rounds: int, cold: bool = True) -> str:
    lines = ["# EKF-SLAM speed: compiled core vs numpy reference (issue 14)", "",
             (f"- machine: {os.cpu_count()} CPUs, {platform.processor() or platform.machine()}, "
              f"python {platform.python_version()}, numpy {np.__version__}; "
              f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}; "
              f"best of {rounds} alternating rounds, {calls} calls each; load average at the "
              f"start {os.getloadavg()[0]:.2f}"),
             "- shared machine: other jobs run; only the ratios of one run mean much",
             "",
             "| case | numpy | compiled | speed-up | target |", "|---|---:|---:|---:|---|"]
    for n in (15, 200):
        lines.append(_row(f"`predict` per call, {n} landmarks",
                          per_call(predict_case(n), calls, rounds), 1e6, "us",
                          ">= 20x" if n == 15 else ""))
    for n in (15, 200):
        for association in ("known", "nearest"):
            target = ">= 5x" if n == 15 else ">= 1x"
            lines.append(_row(f"`update` per call, {n} landmarks, {SCAN} obs, {association}",
                              per_call(update_case(n, association), max(1, calls // 10), rounds),
                              1e6, "us", target))
    real = realisation_seconds(rounds)
    lines.append(_row("one S2 leader realisation (`episode_estimate`, 3,145 steps)", real, 1e3,
                      "ms", ""))
    if vp_rounds:
        vp, rms = victoria_park_seconds(vp_rounds)
        lines.append(_row(f"Victoria Park run (RMS numpy {rms['numpy']:.3f} m, compiled "
                          f"{rms['compiled']:.3f} m)", vp, 1.0, "s", ">= 3x, same RMS"))
    if vector_steps:
        per_episode, steps = vector_episode_seconds(vector_steps)
        share = real["compiled"] / per_episode
        lines += ["", (f"Vector env (`vector_env(n_followers=5, num_envs=4096)`, {vector_steps} "
                       f"timed steps, zero actions): {1e3 * per_episode:.2f} ms of step time per "
                       f"env-episode ({steps} steps). A fresh compiled realisation costs "
                       f"{100 * share:.0f} % of that (numpy: "
                       f"{100 * real['numpy'] / per_episode:.0f} %); target <= 5 %.")]
    if not cold:
        return "\n".join(lines) + "\n"
    cold, warm = compile_seconds()
    lines += ["", (f"SLAM core compile on an empty numba cache: {cold:.1f} s (first predict and "
                   f"update of both associations and one simulated episode, import included); "
                   f"the same from the warm cache: {warm:.1f} s. Load average at the end "
                   f"{os.getloadavg()[0]:.2f}.")]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.slam_speed",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--calls", type=int_at_least(1), default=2000,
                        help="predict calls per round (update: a tenth)")
    parser.add_argument("--rounds", type=int_at_least(1), default=3,
                        help="alternating rounds per case")
    parser.add_argument("--vector-steps", type=int_at_least(0), default=100,
                        help="timed vector-env steps (0: skip)")
    parser.add_argument("--victoria-park", type=int_at_least(0), default=0, metavar="ROUNDS",
                        help="rounds of the whole Victoria Park run (0: skip; minutes each)")
    parser.add_argument("--skip-compile", action="store_true",
                        help="do not measure the empty-cache compile (a child process, ~30 s)")
    add_output_argument(parser)
    args = parser.parse_args(argv)
    return emit_report(report(args.calls, args.rounds, args.vector_steps, args.victoria_park,
                              not args.skip_compile), args.output)


if __name__ == "__main__":
    sys.exit(main())
