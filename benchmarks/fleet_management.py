"""Every reference controller on every named fleet task (issue 12), with 95 % intervals.

Usage::

    python -m benchmarks.fleet_management                  # 20 seeds, the tasks' EKF-SLAM
    python -m benchmarks.fleet_management --seeds 2 --max-cycles 2200 --localization truth \\
        --output /tmp/fleet.md --figures /tmp/fleet_figures          # a quick end-to-end check

For each task of :data:`fleet_env.presets.TASKS` and each controller (``pf_fbl``,
``pf_fbl_ff``, ``nn_adaptive``, ``nn_pd``, made by :func:`baselines.make_policy` for the
task's config) one batched rollout over the seeds (:func:`baselines.evaluate`, evaluation
seeds and SLAM pool), reduced by :mod:`baselines.evaluation.metrics`: formation error over
the live followers in the moving window, reconfiguration time after each event kind (until
the error stays below 0.05 L), collisions (all, and during reconfiguration), control effort
and the mean message age. A controller that cannot run a task (e.g. one that does not read
the task's observation) is a failed cell, reported with its error. Writes
``benchmarks/results/fleet_management.md`` (a table per task) and a figure per task
(``benchmarks/results/figures/fleet_<task>.png``: paths through the events and the error
traces).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from baselines.evaluation.catalog import headers, markdown_table, metric_cells
from baselines.evaluation.harness import (
    FIRST_SEED,
    REFERENCE_LABELS,
    Case,
    Evaluation,
    Result,
    evaluate,
)
from baselines.jobs import int_at_least, print_written, write_text
from fleet_env.config import LOCALIZATIONS, make_config
from fleet_env.presets import TASKS

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
CONTROLLERS = ("pf_fbl", "pf_fbl_ff", "nn_adaptive", "nn_pd")
#: The table's metrics (catalog keys); a task's table keeps those some cell has.
COLUMNS = ("formation_rms_moving", "reconfiguration_time", "reconfiguration_time_switch",
           "reconfiguration_time_failure", "reconfiguration_time_arrival",
           "reconfiguration_collisions", "collision_steps", "effort", "broadcast_age_mean")


def task_case(task: str, localization: str | None, max_cycles: int | None) -> Case:
    """The evaluation case of ``task``: its preset, with the localization and episode cap
    when given (validated by the config)."""
    extra = {"localization": localization, "max_cycles": max_cycles}
    overrides = tuple((k, v) for k, v in extra.items() if v is not None)
    config = make_config(task=task, **dict(overrides))
    fleet = config.fleet
    times = [t for t, _ in fleet.formation_schedule + fleet.failures + fleet.arrivals]
    if max_cycles is not None and times and max(times) > max_cycles * config.control_dt:
        raise ValueError(f"--max-cycles {max_cycles} ends {task}'s episodes at "
                         f"{max_cycles * config.control_dt:g} s, before its event at "
                         f"{max(times):g} s")
    return Case(config.scenario, config.dynamics, config.n_followers, overrides, task=task)


def run_task(case: Case, controllers: Sequence[str], seeds: Sequence[int]) -> Evaluation:
    """Every controller on ``case`` over ``seeds`` (one batched rollout each); a controller
    that raises ``ValueError`` (e.g. an observation it does not read) is a failed cell."""
    results: dict[tuple[Case, str], Result] = {}
    labels = []
    for name in controllers:
        label = REFERENCE_LABELS.get(name, name)
        labels.append(label)
        try:
            cell = evaluate({label: name}, cases=[case], seeds=seeds, keep_records=1)
            results[(case, label)] = cell.result(case, label)
        except ValueError as error:
            print(f"{case.task}, {label}: failed: {error}", file=sys.stderr)
            results[(case, label)] = Result(case, label, failure=f"failed ({error})")
    return Evaluation([case], labels, list(seeds), results, labels[0])


def task_table(evaluation: Evaluation) -> str:
    """The task's markdown table: a row per controller, the :data:`COLUMNS` its cells
    have (the event-kind columns of its events)."""
    case = evaluation.cases[0]
    cells = [evaluation.result(case, label) for label in evaluation.policies]
    keys = ([k for k in COLUMNS if any(k in c.summary for c in cells)]
            or [k for k in COLUMNS if not k.startswith("reconfiguration_time_")])  # none ran
    rows = [[c.policy] + metric_cells(c.summary, keys, c.failure) for c in cells]
    text = markdown_table(["controller"] + headers(keys), rows)
    notes = [f"- {c.policy}: {c.failure}" for c in cells if c.failure]
    return text + ("\nFailed cells:\n\n" + "\n".join(notes) + "\n" if notes else "")


def task_figure(evaluation: Evaluation, folder: Path) -> Path | None:
    """Paths through the events and the error traces of the first seed, every controller
    that ran (None if none did)."""
    from fleet_env.render.plots import plot_fleet_events, save_figure

    case = evaluation.cases[0]
    records = {label: evaluation.result(case, label).record for label in evaluation.policies}
    records = {label: r for label, r in records.items() if r is not None}
    if not records:
        return None
    fig = plot_fleet_events(records)
    fig.suptitle(f"{case.label}, seed {evaluation.seeds[0]}")
    return save_figure(fig, folder / f"fleet_{case.task}.png", dpi=90)


def report(evaluations: Sequence[Evaluation], figures: dict[str, Path | None], output: Path,
           settings: str) -> str:
    """The markdown report: settings, then per task its card summary, table and figure."""
    legend = ("Mean ± half-width of the 95 % Student-t interval over the seeds. E_f: RMS "
              "formation error over the live followers (slot distance, or the live polygon's "
              "shape error) in the moving window. t_r: time from a fleet event until E_f "
              "stays below 0.05 L up to the next event or the episode's end (k/B: settled in "
              "k of B episodes; `never`: in none). Collisions: follower-steps in collision, "
              "over the episode and between the events and their settling. J_τ: Σ_i ∫ ‖τ_i‖² "
              "dt of the live followers [N² m² s]. Message age: mean age of the leader "
              "message the live followers hold.")
    lines = ["# Fleet management: the reference controllers on the named tasks", "",
             settings, "", legend, ""]
    for evaluation in evaluations:
        case = evaluation.cases[0]
        lines += [f"## {case.task}", "", TASKS[case.task].summary, "", task_table(evaluation)]
        figure = figures.get(case.task)
        if figure is not None:
            lines += [f"![{case.task}]({_relative(figure, output.parent)})", ""]
    lines += ["Regenerate: `python -m benchmarks.fleet_management`.", ""]
    return "\n".join(lines)


def _relative(path: Path, start: Path) -> str:
    try:
        return str(path.resolve().relative_to(start.resolve()))
    except ValueError:
        return str(path.resolve())


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--task", action="append", choices=sorted(TASKS), default=None,
                        help="a named task (repeatable; default: every task)")
    parser.add_argument("--controller", action="append", choices=CONTROLLERS, default=None,
                        help="a reference controller (repeatable; default: all four)")
    parser.add_argument("--seeds", type=int_at_least(1), default=20,
                        help="episodes per cell (default 20)")
    parser.add_argument("--first-seed", type=int, default=FIRST_SEED,
                        help=f"first seed (default {FIRST_SEED}, the evaluation seeds)")
    parser.add_argument("--localization", choices=LOCALIZATIONS, default=None,
                        help="the followers' view of the leader (default: the task's, "
                             "EKF-SLAM)")
    parser.add_argument("--max-cycles", type=int_at_least(1), default=None,
                        help="cap on the episode length in env steps, at or after every "
                             "task's last event (default: the scenario's end)")
    parser.add_argument("--output", type=Path, default=RESULTS / "fleet_management.md",
                        help="markdown report (default: %(default)s)")
    parser.add_argument("--figures", type=Path, default=RESULTS / "figures",
                        help="folder of the per-task figures (default: %(default)s)")
    parser.add_argument("--no-figures", action="store_true", help="tables only")


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.fleet_management",
                                     description=__doc__.split("\n\n")[0])
    add_arguments(parser)
    args = parser.parse_args(argv)
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    try:
        cases = [task_case(t, args.localization, args.max_cycles)
                 for t in args.task or list(TASKS)]
    except ValueError as error:        # e.g. a --max-cycles before a task's last event
        parser.error(str(error))
    evaluations, figures = [], {}
    for case in cases:
        print(f"{case.label} ...", file=sys.stderr, flush=True)
        evaluation = run_task(case, args.controller or CONTROLLERS, seeds)
        evaluations.append(evaluation)
        if not args.no_figures:
            figures[case.task] = task_figure(evaluation, args.figures)
    length = ("to the scenario's end" if args.max_cycles is None
              else f"capped at {args.max_cycles} steps")
    settings = (f"{len(seeds)} seeds ({seeds[0]}-{seeds[-1]}), localization "
                f"{args.localization or 'as the task (EKF-SLAM)'}, episodes {length}.")
    text = report(evaluations, figures, args.output, settings)
    print(text)
    print_written([write_text(args.output, text)] + [f for f in figures.values() if f])
    return 0


if __name__ == "__main__":
    sys.exit(main())
