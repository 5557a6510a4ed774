"""The obstacles' results page (issue 13): every reference controller on every obstacle task,
knowing the obstacle map or sensing with its own lidar::

    python -m benchmarks.obstacle_results                  # 20 seeds: writes the page
    python -m benchmarks.obstacle_results --seeds 2 --tasks forest3 --output /tmp/obstacles.md

Every row is one batched :func:`baselines.evaluation.harness.evaluate` cell (one env per seed
in one simulator; the evaluation seeds and leader SLAM pool). ``obstacle_knowledge="map"``
policies are bound to the simulator's :meth:`~fleet_env.sim.FleetSimulator.known_obstacles`
by the rollout; ``"sensor"`` ones read the tasks' 16-beam lidar in their observation. Cells
give the mean and the 95 % t-interval over the seeds. Columns:

* contacts: follower-steps in contact with an obstacle per episode (``obstacle_collisions``
  summed over the steps and followers; 20 steps is one second of one follower),
* clearance: the smallest ``min_obstacle_distance`` of the episode [m] (negative: the
  deepest penetration),
* E_shape: the shape error's RMS over the moving window [mm] (``shape_rms_moving``),
* effort: ``J_tau`` of the evaluation catalog,
* completed: the share of episodes that ran to the end of S2 without a runaway and with the
  formation recovered (shape error RMS over the last 10 s below 0.25 m).

One figure per task: the paths of the first seed's episode with C1-FF (map) among the
obstacles (``benchmarks/results/obstacles/<task>.png``).
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Sequence
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

from baselines.evaluation.catalog import format_interval
from baselines.evaluation.harness import FIRST_SEED, Case, evaluate
from baselines.evaluation.metrics import summarize
from baselines.jobs import print_written, write_text
from baselines.policies.registry import LABELS
from fleet_env.config import make_config
from fleet_env.control.policies.registry import make_policy
from fleet_env.presets import TASKS
from fleet_env.recording import EpisodeRecord

RESULTS = Path(__file__).resolve().parent / "results"
OUTPUT = RESULTS / "obstacles.md"
FIGURES = RESULTS / "obstacles"
OBSTACLE_TASKS = tuple(name for name in TASKS
                       if name.rstrip("35") in ("forest", "corridor", "gate", "traffic"))
CONTROLLERS = ("pf_fbl", "pf_fbl_ff", "nn_adaptive", "nn_pd")
KNOWLEDGE = ("map", "sensor")
#: the formation counts as recovered when its shape error's RMS over the last RECOVERY_WINDOW
#: seconds is below RECOVERED [m]
RECOVERY_WINDOW, RECOVERED = 10.0, 0.25
HEADERS = ("task", "controller", "knowledge", "contacts", "clearance [m]", "E_shape [mm]",
           "effort", "completed [%]")


def obstacle_values(record: EpisodeRecord, dt: float) -> dict[str, np.ndarray]:
    """Per episode (B,): contact follower-steps, the smallest clearance [m] and whether it
    completed (module docstring)."""
    contacts = record.metrics["obstacle_collisions"][:, 1:].sum(axis=(1, 2))
    clearance = record.metrics["min_obstacle_distance"].min(axis=(1, 2))
    tail = max(1, int(round(RECOVERY_WINDOW / dt)))
    shape = record.metrics["shape_error"][:, -tail:]
    recovered = np.sqrt(np.mean(shape**2, axis=(1, 2))) < RECOVERED
    completed = record.truncated & ~record.terminated & recovered
    return {"contacts": contacts, "clearance": clearance, "completed": completed.astype(float)}


def factory(controller: str, knowledge: str):
    """A policy factory ``config -> policy`` of the harness."""
    return lambda config: make_policy(controller, config, obstacle_knowledge=knowledge)


def run_task(task: str, seeds: Sequence[int]) -> tuple[list[list[str]], EpisodeRecord | None]:
    """The task's rows and the C1-FF (map) record of its first seed (for the figure)."""
    n = TASKS[task].overrides["n_followers"]
    case = Case("thesis_s2", "known", n, task=task)
    dt = make_config(task=task).control_dt
    rows, figure_record = [], None
    for controller in CONTROLLERS:
        for knowledge in KNOWLEDGE:
            label = f"{LABELS[controller]} ({knowledge})"
            start = time.perf_counter()
            cell = evaluate({label: factory(controller, knowledge)}, cases=[case],
                            seeds=seeds, keep_records=None).result(case, label)
            if cell.failure or cell.record is None:
                rows.append([task, LABELS[controller], knowledge, cell.failure or "no record",
                             "", "", "", ""])
                continue
            values = obstacle_values(cell.record, dt)
            rows.append([task, LABELS[controller], knowledge,
                         format_interval(summarize(values["contacts"]), decimals=1),
                         format_interval(summarize(values["clearance"]), decimals=3),
                         format_interval(summarize(cell.values["shape_rms_moving"]),
                                         scale=1e3, decimals=0),
                         format_interval(summarize(cell.values["effort"]), decimals=2),
                         f"{100 * values['completed'].mean():.0f}"])
            if controller == "pf_fbl_ff" and knowledge == "map":
                figure_record = cell.record
            print(f"{task} {label}: {time.perf_counter() - start:.1f} s", flush=True)
    return rows, figure_record


def task_figure(task: str, record: EpisodeRecord, seed: int, path: Path) -> Path:
    """The first episode's leader and follower paths among the task's obstacles."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from fleet_env.sim import FleetSimulator

    sim = FleetSimulator(make_config(task=task), 1)
    sim.reset_env(0, np.random.default_rng(seed))    # the episode's own obstacles
    fig, ax = plt.subplots(figsize=(7.0, 5.0))
    world = sim.world
    for j, (x, y, r) in enumerate(world.discs[0]):
        if r > 0.0 and j < world.static:
            ax.add_patch(plt.Circle((x, y), r, color="0.45"))
    for k in range(world.movers.count):         # each mover's beat
        c, u, h = world.movers.centre[0, k], world.movers.direction[0, k], \
            world.movers.half_length[0, k]
        ax.plot(*np.stack((c - h * u, c + h * u)).T, color="tab:orange", lw=6, alpha=0.3)
    ax.plot(*record.leader_positions[0].T, color="k", lw=1.5, label="leader")
    for i in range(record.follower_states.shape[2]):
        ax.plot(*record.follower_states[0, :, i, :2].T, lw=0.9, label=f"follower {i}")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{task}: C1-FF knowing the map, seed {seed}")
    ax.legend(loc="best", fontsize=7)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def markdown(rows: Sequence[Sequence[str]], seeds: Sequence[int], figures: Sequence[Path],
             wall: float) -> str:
    lines = ["# Obstacles: the reference controllers on the obstacle tasks (issue 13)", "",
             f"`python -m benchmarks.obstacle_results`: {len(seeds)} seeds ({seeds[0]} ... "
             f"{seeds[-1]}), {wall / 60:.1f} min. "
             "Each cell: mean ± 95 % t-interval over the seeds. The tasks are docs/tasks.md's "
             "(S2, EKF-SLAM leader estimate, 16-beam lidar); the avoidance is docs/obstacles.md "
             "\"Avoidance\"; the columns are in the module docstring of "
             "`benchmarks/obstacle_results.py`. Without avoidance "
             "(`obstacle_knowledge=\"none\"`) C1-FF is in contact with a tree for hundreds of "
             "follower-steps per forest episode (tests/test_obstacle_tasks.py).", "",
             "| " + " | ".join(HEADERS) + " |", "|" + "---|" * len(HEADERS)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    lines += ["", "## Figures", ""]
    lines += [f"![{p.stem}](obstacles/{p.name})" for p in figures]
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.obstacle_results",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=20, help="episodes per cell")
    parser.add_argument("--tasks", nargs="+", default=list(OBSTACLE_TASKS),
                        choices=OBSTACLE_TASKS, help="obstacle tasks to run")
    parser.add_argument("--output", type=Path, default=OUTPUT, help="the page to write")
    args = parser.parse_args(argv)
    if args.seeds < 2:
        parser.error("--seeds must be >= 2 (the intervals need two)")
    seeds = list(range(FIRST_SEED, FIRST_SEED + args.seeds))
    start = time.perf_counter()
    rows, figures = [], []
    for task in args.tasks:
        task_rows, record = run_task(task, seeds)
        rows += task_rows
        if record is not None:
            figures.append(task_figure(task, record, seeds[0],
                                       args.output.parent / "obstacles" / f"{task}.png"))
    page = write_text(args.output, markdown(rows, seeds, figures,
                                            time.perf_counter() - start))
    print_written([page, *figures])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
